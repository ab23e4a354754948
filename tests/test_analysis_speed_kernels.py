"""The fused TSA kernels and fast paths (issue 9, vibspeed9) against the plain paths.

Every one must give the same result bit for bit (same operations on the same values, in the
same order): ``_kernels.spline_solve_eval`` against ``spline_moments`` + ``spline_eval``,
``_kernels.sos_filtfilt`` (padding read straight from the input) against a plain Python
transcription of scipy's ``sosfiltfilt`` steps (copy in, forward pass, backward pass), the
tachometer angle and ``check_angle``'s fast path against their mask-and-scan forms.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from gear_analysis.dsp import _kernels
from gear_analysis.dsp.order_tracking import TWO_PI, angle_from_tach
from gear_analysis.dsp.tsa import _sos_zi, check_angle
from gear_analysis.errors import NonFiniteSampleError, NonMonotonicAngleError


@pytest.mark.parametrize('n', [2, 3, 4, 17, 300, 1200])
def test_spline_solve_eval_equals_solve_then_eval(n):
    rng = np.random.default_rng(n)
    y = rng.standard_normal((n, 3))
    # ascending, with repeats, points on the knots and beyond both ends (clamped intervals)
    pos = np.sort(np.concatenate((rng.uniform(-0.7, n - 0.3, 2000), np.arange(n, dtype=float),
                                  [n - 1.0, n + 0.4, -0.2, 0.0, 0.0])))
    m_ref, piv, ref = np.empty((n, 3)), np.empty(n), np.empty((pos.size, 3))
    _kernels.spline_moments(y, m_ref, piv)
    _kernels.spline_eval(y, m_ref, pos, ref)
    m, out = np.empty((n, 3)), np.full((pos.size, 3), np.nan)
    _kernels.spline_solve_eval(y, m, piv, pos, out)
    assert np.array_equal(out, ref)
    assert np.array_equal(m, m_ref)


def _plain_filtfilt(sos, zi, x, edge):
    """The steps of scipy's sosfiltfilt (odd padding, transposed direct form II) in Python."""
    n = x.shape[0]
    buf = np.concatenate((2.0 * x[0] - x[edge:0:-1], x, 2.0 * x[-1] - x[-2:-edge - 2:-1]))

    def run(order, start):
        z = zi[:, :, None] * start[None, None, :]
        z0, z1 = z[:, 0].copy(), z[:, 1].copy()
        for i in order:
            for s in range(sos.shape[0]):
                b0, b1, b2, _, a1, a2 = sos[s]
                v = buf[i].copy()
                y = b0 * v + z0[s]
                z0[s] = b1 * v - a1 * y + z1[s]
                z1[s] = b2 * v - a2 * y
                buf[i] = y

    m = n + 2 * edge
    run(range(m), buf[0].copy())
    run(range(m - 1, -1, -1), buf[m - 1].copy())
    return buf


def test_fused_filtfilt_equals_the_plain_steps_and_flags_non_finite():
    rng = np.random.default_rng(3)
    sos = np.ascontiguousarray(sps.butter(8, 6800.0, output='sos', fs=75_000.0))
    zi = _sos_zi(sos)
    x = rng.standard_normal((1500, 3)) + np.linspace(0, 5, 1500)[:, None]
    edge = 27
    buf = np.empty((x.shape[0] + 2 * edge, 3))
    assert _kernels.sos_filtfilt(sos, zi, x, edge, buf)
    assert np.array_equal(buf, _plain_filtfilt(sos, zi, x, edge))
    # and scipy's own result (same steps; its C loop may round differently: 1e-12 of the scale)
    np.testing.assert_allclose(buf[edge:-edge], sps.sosfiltfilt(sos, x, axis=0),
                               rtol=0, atol=1e-12 * np.max(np.abs(x)))
    for bad in (0, 1, edge, 700, 1499):
        for value in (np.nan, np.inf, -np.inf):
            y = x.copy()
            y[bad, 1] = value
            assert not _kernels.sos_filtfilt(sos, zi, y, edge, buf)


def test_tach_angle_slices_equal_the_masked_form():
    pulses = np.array([0.013, 0.071, 0.129, 0.188])
    t = np.arange(0.0, 0.2, 1 / 75_000.0)
    angle, valid = angle_from_tach(t, pulses)
    ref = np.full(t.shape, np.nan)
    ref[valid] = TWO_PI * np.interp(t[valid], pulses, np.arange(4.0))
    assert np.array_equal(angle, ref, equal_nan=True)
    # times not in order: the valid samples are no single stretch (the masked form)
    shuffled = np.random.default_rng(1).permutation(t)
    a2, v2 = angle_from_tach(shuffled, pulses)
    assert np.array_equal(a2[np.argsort(shuffled)], ref, equal_nan=True)
    assert np.array_equal(v2[np.argsort(shuffled)], valid)


def test_check_angle_fast_path_keeps_every_error():
    a = np.linspace(0.0, 10.0, 1000)
    assert check_angle(a) == 1 and check_angle(-a) == -1
    for i, value in ((0, np.nan), (500, np.nan), (500, np.inf), (500, -np.inf), (999, np.inf)):
        b = a.copy()
        b[i] = value
        with pytest.raises(NonFiniteSampleError, match=f'index {i}'):
            check_angle(b)
    b = a.copy()
    b[400] = b[399]                                   # a stopped sample
    with pytest.raises(NonMonotonicAngleError, match='sample 399'):
        check_angle(b)
    with pytest.raises(NonMonotonicAngleError):
        check_angle(np.mod(a, 2 * np.pi))             # wrapped
