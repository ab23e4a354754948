"""Vibration mesh-wide tests: every mesh harmonic of the passband, and a scatter robust to lines.

References: Renyi's representation of exponential order statistics (the trimmed scatter's exact
null distribution), checked against seeded Monte Carlo within binomial tolerances; the
small-modulation identities of ``vibration.order1_modulation`` for the synthetic records.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gear_analysis.diagnosis import vibration as vb


def test_trimmed_survival_without_trimming_is_f_2_2r_minus_2():
    # keep = 1: all R - 1 periodogram bins, the sample variance, so T is F(2, 2R - 2) exactly
    for n_rev in (2, 5, 10, 40):
        a = vb.scatter_weights(n_rev, 1.0)
        assert np.allclose(a, 1.0) and a.size == n_rev - 1
        for t in (0.3, 4.0, 16.0, 60.0):
            assert vb.trimmed_log10_sf(t, a) == pytest.approx(
                vb.f2_log10_sf(t, 2.0 * n_rev - 2.0), rel=1e-12)
    rng = np.random.default_rng(3)
    x = rng.standard_normal((10, 7)) + 1j * rng.standard_normal((10, 7))
    # the periodogram bins sum to the scatter about the mean (Parseval)
    assert vb.trimmed_scatter(x, 1.0) == pytest.approx(
        np.sum(np.abs(x - x.mean(axis=0)) ** 2, axis=0) / 9, rel=1e-12)


@pytest.mark.parametrize('n_rev,keep', [(10, 5 / 9), (10, 1 / 3), (5, 0.5)])
def test_trimmed_scatter_false_alarms_follow_the_exact_null(n_rev, keep):
    # Gaussian white scatter over the revolutions, no synchronous part: the rate at which
    # -log10 p exceeds 1.3 and 2 (p = 0.05, 0.01) must be that p, within 4 binomial standard
    # deviations over 40000 seeded trials (1.1e-3 and 5.0e-4); the trimmed variance is unbiased
    # (its mean within 4 standard errors: relative sd sqrt(sum a_j^2) / sum a_j per trial).
    rng = np.random.default_rng(int(100 * keep) + n_rev)
    trials = 40000
    sigma = 0.7
    x = sigma * (rng.standard_normal((n_rev, trials))
                 + 1j * rng.standard_normal((n_rev, trials))) / math.sqrt(2.0)
    var = vb.trimmed_scatter(x, keep)
    a = vb.scatter_weights(n_rev, keep)
    rel_se = math.sqrt(np.sum(a ** 2)) / np.sum(a) / math.sqrt(trials)
    assert np.mean(var) == pytest.approx(sigma ** 2, rel=4 * rel_se)
    t = np.abs(x.mean(axis=0)) ** 2 / (var / n_rev)
    lp = vb.trimmed_log10_sf(t, vb.scatter_weights(n_rev, keep))
    for level, p in ((1.3, 10 ** -1.3), (2.0, 0.01)):
        sd = math.sqrt(p * (1 - p) / trials)
        assert abs(np.mean(lp > level) - p) < 4 * sd


def _revolutions(rng, *, z, n, n_rev, amps, p, line=0.0, noise=0.002):
    """(R, n, 1) revolutions of mesh harmonics with a once-per-turn PM and a ball-pass line.

    Mesh harmonics ``amps`` (harmonic 1, 2, ...) with a once-per-turn PM ``h p cos(phi)`` at
    harmonic ``h``, plus a line *not* locked to the shaft at order ``h Z - 3.6`` of each
    harmonic (the bearings' ball pass modulating the mesh) of ``line`` times the carrier, and
    white noise.
    """
    phi = 2 * np.pi * np.arange(n) / n
    out = []
    for r in range(n_rev):
        ph = phi + 2 * np.pi * r
        x = sum(a * np.cos(m * z * ph + m * p * np.cos(ph))
                + line * a * np.cos((m * z - 3.6) * ph + 0.3 * m)
                for m, a in enumerate(amps, start=1) if a)
        out.append(x + noise * rng.standard_normal(n))
    return np.array(out)[..., None]


def test_ball_pass_line_does_not_hide_an_order_1_pm_with_the_trimmed_scatter():
    # a 1.5 mrad once-per-turn PM over 10 revolutions. Without the line it stands out either
    # way. A non-synchronous line at h Z - 3.6 (R frac = 4: it averages out of the mean) at 0.3 x
    # the carrier inflates the sample scatter (all bins): the PM falls below p = 1e-4 (T ~ F(2,
    # 18) far from its tail); from the quietest 5 of 9 bins it stays far beyond it.
    rng = np.random.default_rng(5)
    z, n, n_rev = 13, 512, 10
    harmonics = np.arange(1, 5)
    amps = [1.0, 0.6, 0.3, 0.2]
    clean = _revolutions(rng, z=z, n=n, n_rev=n_rev, amps=amps, p=1.5e-3)
    lined = _revolutions(rng, z=z, n=n, n_rev=n_rev, amps=amps, p=1.5e-3, line=0.3)
    for revs, keep, above in ((clean, 1.0, True), (clean, 5 / 9, True),
                              (lined, 1.0, False), (lined, 5 / 9, True)):
        coef = np.fft.rfft(revs, axis=1) * (2.0 / n)
        mm = vb.mesh_modulation(coef, z, harmonics, np.array([1, 2]), scatter_keep=keep)
        assert (mm['log10p_pm'][0] > 6.0) == above, (keep, mm['log10p_pm'])
        # the estimate itself is the same: only its reference scatter changed
        assert abs(mm['pm'][0]) == pytest.approx(1.5e-3, rel=0.05)
        assert mm['log10p_pm'][1] < 4.0                   # order 2 carries nothing
    assert vb.mesh_modulation(np.fft.rfft(lined, axis=1) * (2.0 / n), z, harmonics,
                              np.array([1]), scatter_keep=1.0)['log10p_pm'][0] < 2.0


def test_mesh_wide_tests_use_every_harmonic_of_the_passband():
    # 13 teeth at 512 points per revolution: bands of +-6 orders below 0.8 x 256 = 204.8 up to
    # harmonic 15; the cap of 6 is the sideband features' only
    assert vb.n_mesh_harmonics(13, 512, None) == 15
    assert vb.n_mesh_harmonics(13, 512) == 6
    assert vb.n_mesh_harmonics(28, 1024, None) == 14
    # the mesh response peaks at harmonic 10 (a housing resonance): harmonics 1..6 carry a
    # carrier 30x weaker, so a 1 mrad order-1 PM (h mrad at harmonic h) is lost in the noise
    # there and stands out at harmonics 9-11
    rng = np.random.default_rng(8)
    z, n, n_rev = 13, 512, 10
    amps = [0.03] * 6 + [0.0, 0.0, 0.3, 1.0, 0.3]
    revs = _revolutions(rng, z=z, n=n, n_rev=n_rev, amps=amps, p=1e-3, noise=0.02)
    coef = np.fft.rfft(revs, axis=1) * (2.0 / n)
    few, _ = vb.features_from_coefficients(coef, n, n_teeth=z, mesh_wide_harmonics=6,
                                           scatter_keep=1.0)
    every, _ = vb.features_from_coefficients(coef, n, n_teeth=z, mesh_wide_harmonics=None,
                                             scatter_keep=1.0)
    assert few.order1_log10p < 4.0 < 8.0 < every.order1_log10p
    assert every.tooth_log10p < 4.0
    # vibration_features from the revolutions equals the coefficient form
    res = type('R', (), {'revolutions': revs})()
    same, _ = vb.vibration_features(res, n_teeth=z, mesh_wide_harmonics=None, scatter_keep=1.0)
    assert same.order1_log10p == pytest.approx(every.order1_log10p, rel=1e-9)
