"""Order-tracked TSA: exactness, speed ramps, 1/sqrt(N) noise, gaps, bad input.

Tolerances: the TSA's only approximations are the cubic-spline interpolation of the samples
(error <= 5/384 (omega h)^4 per unit amplitude, omega h the phase advance per sample: about 1e-7
for order 28 at 22 Hz and 75 kHz) and the anti-alias filter (flat to 1e-12 at the orders used).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import interpolate

from gear_analysis.dsp import _kernels
from gear_analysis.errors import InsufficientDataError, NonFiniteSampleError
from gear_analysis.errors import NonMonotonicAngleError
from gear_analysis.dsp.tsa import decompose, tsa

FS_HZ = 75_000.0


def _spline_bound(order: float, shaft_hz: float) -> float:
    omega_h = 2 * np.pi * order * shaft_hz / FS_HZ
    return 5.0 / 384.0 * omega_h ** 4


def test_exact_shaft_order_constant_speed_non_integer_samples_per_rev():
    shaft_hz = 17.3                                   # 4335.26 samples per revolution
    t = np.arange(int(FS_HZ * 9 / shaft_hz)) / FS_HZ
    theta = 2 * np.pi * shaft_hz * t + 0.4            # the encoder zero is not at sample 0
    x = 0.7 * np.cos(28 * theta + 0.3) + 0.2 * np.sin(3 * theta)
    res = tsa(x, theta, fs=FS_HZ, n_per_rev=1024)
    expected = 0.7 * np.cos(28 * res.angle_rad + 0.3) + 0.2 * np.sin(3 * res.angle_rad)
    assert res.n_revolutions >= 6
    assert np.max(np.abs(res.average - expected)) < 10 * _spline_bound(28, shaft_hz) + 1e-9
    assert res.mean_shaft_frequency_hz == pytest.approx(shaft_hz, rel=1e-9)


def test_negative_rotation_is_tracked_in_the_direction_of_rotation():
    shaft_hz = 1000.0 / 60.0
    t = np.arange(int(FS_HZ * 6 / shaft_hz)) / FS_HZ
    phi = 2 * np.pi * shaft_hz * t
    x = np.cos(28 * phi + 1.0)
    res = tsa(x, -phi, fs=FS_HZ)
    assert res.direction == -1
    np.testing.assert_allclose(res.average, np.cos(28 * res.angle_rad + 1.0), atol=1e-7)


def test_speed_ramp_recovered_by_order_tracking_but_not_by_time_averaging():
    t = np.arange(int(FS_HZ * 0.8)) / FS_HZ
    theta = 2 * np.pi * (10.0 * t + 0.5 * 15.0 * t ** 2)   # 10 Hz -> 22 Hz
    x = np.cos(28 * theta) + 0.3 * np.cos(theta + 0.5)
    res = tsa(x, theta, fs=FS_HZ)
    expected = np.cos(28 * res.angle_rad) + 0.3 * np.cos(res.angle_rad + 0.5)
    assert res.n_revolutions >= 9
    np.testing.assert_allclose(res.average, expected, atol=1e-6)
    # A time-domain average with the mean revolution period smears the mesh order away.
    period = int(round(FS_HZ / res.mean_shaft_frequency_hz))
    naive = x[: (x.size // period) * period].reshape(-1, period).mean(axis=0)
    assert np.max(np.abs(naive)) < 0.9


def test_asynchronous_noise_falls_as_one_over_sqrt_n():
    rng = np.random.default_rng(12345)
    shaft_hz = 50.0
    n_rev = 64
    t = np.arange(int(FS_HZ * (n_rev + 1.5) / shaft_hz)) / FS_HZ
    theta = 2 * np.pi * shaft_hz * t
    noise = rng.standard_normal(t.size)
    res = tsa(noise, theta, fs=FS_HZ, n_per_rev=512)
    single = np.sqrt(np.mean(res.revolutions ** 2))     # filtered noise level per revolution
    for n in (4, 16, 64):
        avg = res.revolutions[:n].mean(axis=0)
        ratio = np.sqrt(np.mean(avg ** 2)) * np.sqrt(n) / single
        # Relative sampling spread of an RMS over 512 correlated samples: a few percent.
        assert ratio == pytest.approx(1.0, abs=0.12), n


def test_revolutions_never_span_a_gap():
    shaft_hz = 20.0
    t = np.arange(int(FS_HZ * 8 / shaft_hz)) / FS_HZ
    theta = 2 * np.pi * shaft_hz * t
    x = np.cos(28 * theta) + 0.5 * np.cos(theta)
    lost = slice(12_000, 12_777)                       # 777 lost samples inside revolution 3
    keep = np.ones(t.size, dtype=bool)
    keep[lost] = False
    xs, th = x[keep], theta[keep]
    segments = [(0, lost.start), (lost.start, xs.size)]
    res = tsa(xs, th, fs=FS_HZ, segments=segments)
    np.testing.assert_allclose(res.average, np.cos(28 * res.angle_rad)
                               + 0.5 * np.cos(res.angle_rad), atol=1e-6)
    # Revolution 3 holds the gap; 0 and 7 touch the record's ends (filter transient guard).
    assert res.revolution_index.tolist() == [1, 2, 4, 5, 6]
    # Treating the record as contiguous corrupts the revolution across the gap.
    bad = tsa(xs, th, fs=FS_HZ)
    assert np.max(np.abs(bad.average - res.average)) > 1e-3


def test_short_record_says_what_it_needs_and_has():
    t = np.arange(int(FS_HZ * 3.2 / 20.0)) / FS_HZ
    theta = 2 * np.pi * 20.0 * t
    with pytest.raises(InsufficientDataError) as info:
        tsa(np.cos(theta), theta, fs=FS_HZ, n_revolutions=5)
    assert info.value.needed_revolutions == 5
    assert info.value.available_revolutions == 2       # revolutions 1 and 2 are complete
    assert 'needs 5' in str(info.value) and 'has 2' in str(info.value)


def test_bad_angles_and_samples_are_errors():
    t = np.arange(20_000) / FS_HZ
    theta = 2 * np.pi * 20.0 * t
    wrapped = np.mod(theta, 2 * np.pi)
    with pytest.raises(NonMonotonicAngleError, match='not strictly monotonic'):
        tsa(np.cos(theta), wrapped, fs=FS_HZ)
    x = np.cos(theta)
    x[777] = np.nan
    with pytest.raises(NonFiniteSampleError, match='777'):
        tsa(x, theta, fs=FS_HZ)


def test_spline_kernel_matches_scipy_natural_spline():
    rng = np.random.default_rng(7)
    y = rng.standard_normal((500, 3))
    pos = np.sort(rng.uniform(0, 499, 3000))
    m, inv_diag, out = np.empty((500, 3)), np.empty(500), np.empty((3000, 3))
    _kernels.spline_moments(y, m, inv_diag)
    _kernels.spline_eval(y, m, pos, out)
    ref = interpolate.CubicSpline(np.arange(500.0), y, bc_type='natural', axis=0)(pos)
    np.testing.assert_allclose(out, ref, atol=1e-12)


def test_filtfilt_kernel_matches_scipy_sosfiltfilt():
    # independent reference: scipy.signal.sosfiltfilt (odd padding, default length); the kernel
    # does the same operations in the same order, channels in the inner loop
    from scipy import signal as sps
    from gear_analysis.dsp.tsa import _filtfilt
    rng = np.random.default_rng(3)
    for order, cutoff in ((8, 6800.0), (4, 1200.0)):
        sos = sps.butter(order, cutoff, output='sos', fs=FS_HZ)
        for shape in ((5000, 8), (5000,), (3000, 2, 3)):
            x = rng.standard_normal(shape)
            np.testing.assert_allclose(_filtfilt(sos, x), sps.sosfiltfilt(sos, x, axis=0),
                                       rtol=0, atol=1e-12)
    # a record no longer than the padding: scipy's own error
    with pytest.raises(ValueError):
        _filtfilt(sps.butter(8, 6800.0, output='sos', fs=FS_HZ), np.ones(20))


def test_non_finite_samples_are_found_where_the_filter_runs_and_where_it_does_not():
    # The filter kernel checks the samples as it copies them in (analyze_vibration relies on
    # it): a NaN or an inf anywhere in x raises, with the index of the first bad sample, in a
    # filtered stretch, in a stretch too fast to need the filter (cut-off above 0.45 fs) and in
    # a stretch too short to be tracked.
    from scipy import signal as sps
    from gear_analysis.dsp.tsa import _filtfilt
    sos = sps.butter(8, 6800.0, output='sos', fs=FS_HZ)
    rng = np.random.default_rng(5)
    x = rng.standard_normal((4000, 3))
    assert _filtfilt(sos, x) is not None
    for bad in (np.nan, np.inf, -np.inf):
        y = x.copy()
        y[1234, 2] = bad
        assert _filtfilt(sos, y) is None
    # no longer than the padding (scipy's own path): checked too
    assert _filtfilt(sos, np.where(np.arange(20)[:, None] == 3, np.nan, x[:20])) is None
    for shaft_hz in (1000.0 / 60.0, 250.0):          # filtered; unfiltered (cut-off > 0.45 fs)
        n = int(FS_HZ * 6 / shaft_hz)
        theta = 2 * np.pi * shaft_hz * np.arange(n) / FS_HZ
        sig = np.cos(28 * theta)[:, None] * np.ones(2)
        for where in (n // 2, n - 2, 2):
            y = sig.copy()
            y[where, 1] = np.nan
            y[where + 1, 0] = np.inf
            with pytest.raises(NonFiniteSampleError, match=f'index {where}$'):
                tsa(y, theta, fs=FS_HZ)
            # in a stretch of 2 samples (too short to be tracked): still checked
            with pytest.raises(NonFiniteSampleError, match=f'index {where}$'):
                tsa(y, theta, fs=FS_HZ,
                    segments=[(0, where), (where, where + 2), (where + 2, n)])
        res = tsa(sig, theta, fs=FS_HZ, check_finite=False)
        assert np.all(np.isfinite(res.average))


def test_regular_residual_difference_split():
    n = 64
    theta = 2 * np.pi * np.arange(n) / n
    regular = 1.0 + 0.4 * np.cos(theta) + 2.0 * np.cos(4 * theta) + 0.5 * np.cos(8 * theta)
    sidebands = 0.3 * np.cos(5 * theta) + 0.2 * np.cos(7 * theta)
    other = 0.1 * np.cos(6 * theta + 0.2) + 0.05 * np.cos(10 * theta)   # not m Z, m Z +- 1
    comps = decompose(regular + sidebands + other, n_teeth=4, n_shaft_harmonics=2,
                      n_sidebands=1)
    np.testing.assert_allclose(comps.regular, regular, atol=1e-12)
    np.testing.assert_allclose(comps.residual, sidebands + other, atol=1e-12)
    np.testing.assert_allclose(comps.difference, other, atol=1e-12)


def test_tsa_without_jit_matches_the_jitted_kernels():
    # The Numba kernels are plain Python under NUMBA_DISABLE_JIT=1: same numbers, run as such.
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = ('import numpy as np; from gear_analysis.dsp.tsa import tsa; fs = 75000.0; '
            't = np.arange(20000) / fs; th = 2 * np.pi * 25.0 * t; '
            'r = tsa(np.cos(28 * th) + 0.1 * np.sin(th), th, fs=fs); '
            'print(repr(float(np.sum(r.average * np.cos(28 * r.angle_rad)))))')
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root / 'src' / 'gear_analysis'), NUMBA_DISABLE_JIT='1')
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=300, check=True).stdout
    t = np.arange(20000) / FS_HZ
    th = 2 * np.pi * 25.0 * t
    r = tsa(np.cos(28 * th) + 0.1 * np.sin(th), th, fs=FS_HZ)
    assert float(out) == pytest.approx(float(np.sum(r.average * np.cos(28 * r.angle_rad))),
                                       rel=1e-12)
    assert float(out) == pytest.approx(512.0, rel=1e-6)     # sum cos^2 over 1024 samples


def test_cached_spline_pivots_give_the_per_call_spline_bit_for_bit():
    # The TSA forms the spline's pivots once (they depend on the index alone) and reuses a
    # longer array for shorter records; reference: the kernel forming them per call. The
    # pivots converge to 2 - sqrt(3) (the root of p = 1 / (4 - p)).
    from gear_analysis.dsp.tsa import _spline_pivots, _spline_resample
    rng = np.random.default_rng(11)
    _spline_pivots(5000)                                 # the cache is now longer than needed
    for n in (3, 4, 17, 1200):
        y = rng.standard_normal((n, 3))
        pos = np.sort(rng.uniform(0, n - 1, 300))
        m, inv_diag, ref = np.empty((n, 3)), np.empty(n), np.empty((300, 3))
        _kernels.spline_moments(y, m, inv_diag)
        _kernels.spline_eval(y, m, pos, ref)
        assert np.array_equal(_spline_resample(y, pos), ref)
    assert _spline_pivots(100)[99] == pytest.approx(2.0 - np.sqrt(3.0), rel=1e-15)


def test_tsa_check_finite_off_gives_the_same_result():
    # check_finite=False only skips the scan (callers that checked the window): same result
    shaft_hz = 20.0
    t = np.arange(int(FS_HZ * 6 / shaft_hz)) / FS_HZ
    theta = 2 * np.pi * shaft_hz * t + 0.1
    x = np.column_stack([np.cos(28 * theta), np.sin(3 * theta)])
    a = tsa(x, theta, fs=FS_HZ, n_per_rev=512)
    b = tsa(x, theta, fs=FS_HZ, n_per_rev=512, check_finite=False)
    assert np.array_equal(a.revolutions, b.revolutions)
