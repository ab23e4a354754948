"""Vibration diagnosis: synchronous power, order tracking, the rule, and the measured simulator.

End to end: tachometer + accelerometers, and the LTE of the measured encoders.

References: the unbiased estimator's expectation (a^2 for a synchronous cosine of amplitude a, 0
for noise) and its standard error; angles of an analytic speed ramp; the issue's example (one
tooth displaced by 10 um on both flanks, 28/28, 2000 rpm, 50 N m: a local pitch defect).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gear_analysis.diagnosis import sources
from gear_analysis.diagnosis import vibration as vb
from gear_analysis.diagnosis.pipeline import AnalysisSettings, RigSignals
from gear_analysis.dsp.order_tracking import angle_from_counts, angle_from_tach
from gear_analysis.errors import AnalysisError, MissingTopicError
from gear_analysis.io.blocks import rig_signals_from_block
from gear_rig.contract import channels
from gear_rig.contract.truth import NominalGearing

ROOT = Path(__file__).resolve().parents[1]
FS = 75000.0


def test_synchronous_power_from_given_coefficients_is_the_same():
    # vibration_features passes the rfft it already has: the same numbers, bit for bit
    rng = np.random.default_rng(5)
    revs = rng.standard_normal((10, 256, 8))
    coef = np.fft.rfft(revs, axis=1) * (2.0 / 256)
    for cols in ([0, 1], [3], list(range(8))):
        p0, s0 = vb.synchronous_power(revs[..., cols])
        p1, s1 = vb.synchronous_power(revs[..., cols], coefficients=coef[..., cols])
        assert np.array_equal(p0, p1) and np.array_equal(s0, s1)
    p0, s0 = vb.synchronous_power(revs[..., 2])
    p1, s1 = vb.synchronous_power(revs[..., 2], coefficients=coef[..., 2])
    assert np.array_equal(p0, p1) and np.array_equal(s0, s1)


def test_synchronous_power_expectation_and_standard_error():
    rng = np.random.default_rng(3)
    n_rev, n = 40, 256
    theta = 2 * np.pi * np.arange(n) / n
    a, k, sigma = 0.3, 17, 1.0
    revs = a * np.cos(k * theta + 0.5) + sigma * rng.standard_normal((n_rev, n))
    power, se = vb.synchronous_power(revs)
    # white noise of variance sigma^2 puts 2 sigma^2 / n per coefficient (scaled by 2/n)
    a_noise = 2 * sigma ** 2 / n * 2
    noise_bins = [j for j in range(5, 120) if j != k]
    p_noise = power[noise_bins, 0]
    # expectation 0 on noise bins: the mean of 114 estimates is within 4 standard errors
    assert abs(np.mean(p_noise)) < 4 * np.mean(se[noise_bins, 0]) / math.sqrt(len(noise_bins))
    # the scatter of the estimates on noise is A / sqrt(R (R - 1)) (the estimator is the mean
    # of the R (R - 1) cross products of the revolutions); within 25 % for 114 samples. The
    # reported standard error is that plus the 2 S A / R term evaluated at the (noisy) S itself:
    # conservative on average, by at most 1.5 (A itself is estimated: 16 % scatter per bin).
    expect = a_noise / math.sqrt(n_rev * (n_rev - 1))
    assert np.std(p_noise) == pytest.approx(expect, rel=0.25)
    assert 0.95 * expect < np.mean(se[noise_bins, 0]) < 1.5 * expect
    # the synchronous line: a^2, within 4 standard errors
    assert abs(power[k, 0] - a * a) < 4 * se[k, 0]
    # whereas the plain TSA power keeps 1/R of the noise: biased by a_noise / R
    tsa_power = np.abs(np.fft.rfft(revs.mean(axis=0)) * 2 / n) ** 2
    assert np.mean(tsa_power[noise_bins]) == pytest.approx(a_noise / n_rev, rel=0.25)


def test_angle_from_tachometer_on_a_speed_ramp():
    # speed 20 -> 30 rev/s over 1 s: phi = 2 pi (20 t + 5 t^2)
    t = np.arange(int(FS)) / FS
    phi = 2 * np.pi * (20 * t + 5 * t ** 2)
    k = np.arange(0, 25)
    pulses = (-20 + np.sqrt(400 + 20 * k)) / 10        # phi(t_k) = 2 pi k
    est, valid = angle_from_tach(t, pulses, k)
    assert valid.sum() > 0.9 * t.size
    err = est[valid] - phi[valid]
    # linear interpolation within a revolution of a constant acceleration a = 10 rev/s^2:
    # error at most 2 pi a T^2 / 8 with T <= 1/20 s the revolution time
    assert np.max(np.abs(err)) < 2 * np.pi * 10 * (1 / 20) ** 2 / 8 * 1.01
    assert np.all(np.isnan(est[~valid]))


def test_window_angles_on_the_trailing_stretch_equal_the_whole_record_bit_for_bit():
    # analyze_vibration forms the tachometer angles only on the trailing stretch the window
    # needs (doubled until it reaches back far enough): the angles and the samples the window
    # uses must be those of the whole record, to the bit. Reference: _shaft_angle on every
    # sample, then the same trailing selection. A speed ramp (the slowest turn sets the first
    # guess), a missing input pulse, the output pulses ending before the record, a record that
    # starts at a sample index other than 0 and a window longer than the first guess.
    n = int(FS * 3.0)
    t = np.arange(n) / FS
    phi1 = 2 * np.pi * (20 * t + 2 * t ** 2)               # 20 -> 32 rev/s
    k1 = np.arange(0, int(phi1[-1] / (2 * np.pi)) + 1)
    p1 = (-20 + np.sqrt(400 + 8 * k1)) / 4
    keep = k1 != k1[-5]                                    # one pulse lost
    k2 = np.arange(0, int(phi1[-1] / (2 * np.pi) * 25 / 31) - 3)   # stops 3 turns early
    p2 = (-20 + np.sqrt(400 + 8 * k2 * 31 / 25)) / 4
    sig = RigSignals(fs_hz=FS, sample_index=np.arange(n) + 12345, theta_1_rad=phi1,
                     theta_2_rad=-phi1 * 25 / 31, start_time_s=0.0,
                     tach={'input': (p1[keep], k1[keep]), 'output': (p2, k2)},
                     output_torque_n_m=10.0, input_speed_rad_s=2 * np.pi * 20)
    index = np.asarray(sig.sample_index, dtype=np.int64)
    for shafts in ((1,), (1, 2)):
        tt = sig.start_time_s + (index - index[0]) / sig.fs_hz
        full = {g: sources._shaft_angle(sig, g, tt) for g in shafts}
        valid = full[1][1] if len(shafts) == 1 else full[1][1] & full[2][1]
        for revs in (5, 40):
            span = (revs + 1.5) * 2 * np.pi
            sel = np.flatnonzero(valid)
            sel = sel[full[1][0][sel] >= full[1][0][sel][-1] - span]
            got, got_sel = sources._window_angles(sig, shafts, index, span)
            got_sel = got_sel[got[1][0][got_sel] >= got[1][0][got_sel][-1] - span]
            np.testing.assert_array_equal(got_sel, sel)
            for g in shafts:
                assert np.array_equal(got[g][0][sel], full[g][0][sel])     # the same bits
                assert got[g][2] == full[g][2]
            assert sel.size < n or revs == 40
    # pulses without revolution numbers (0, 1, 2, ...): the same
    sig = RigSignals(fs_hz=FS, sample_index=np.arange(n), theta_1_rad=phi1,
                     theta_2_rad=-phi1 * 25 / 31, tach={'input': (p1, None)},
                     output_torque_n_m=10.0, input_speed_rad_s=2 * np.pi * 20)
    index = np.asarray(sig.sample_index, dtype=np.int64)
    full, _ = sources._window_angles(sig, (1,), index, np.inf)       # reaches back to 0
    got, got_sel = sources._window_angles(sig, (1,), index, 6.5 * 2 * np.pi)
    assert got_sel.size < n // 2
    assert np.array_equal(got[1][0][got_sel], full[1][0][got_sel])


def test_angle_from_counts_smooths_quantised_slow_encoder():
    q = 2 * np.pi / 4000
    t = np.arange(20000) / FS
    true = -(2 * np.pi * 5.0 * t + 0.02 * np.sin(2 * np.pi * 7 * t))   # < 1 count per sample
    counts = (np.floor(true / q) + 0.5) * q
    assert np.any(np.diff(counts) == 0)                 # not strictly monotonic
    est = angle_from_counts(counts)
    assert np.all(np.diff(est) < 0)
    err = est - true
    assert np.max(np.abs(err[10:-10])) < 0.5 * q
    assert np.sqrt(np.mean(err ** 2)) < 0.3 * q / math.sqrt(12)


def _features(**kw):
    base = dict(carrier_rms_m_s2=10.0, modulation_ratio=0.1, sideband_1_ratio=0.1,
                tooth_wise_ratio=1.0, sideband_snr=20.0, am_order1=0.0, pm_order1_rad=0.0,
                pm_tooth_wise_rad=0.0, demod_harmonic=1, n_revolutions=10)
    base.update(kw)
    return vb.VibrationFeatures(**base)


def test_rule_scores():
    th = vb.VibrationThresholds(index_modulation=0.05, index_snr=8.0, runout_sideband_1=0.01,
                                source='test')
    v = vb.classify_vibration(_features(), th)
    assert v.index_error_score == pytest.approx(min(0.1 / 0.05, 20 / 8))
    assert v.fault == 'index_error' and not v.runout_detected
    # significant but weak once-per-turn modulation: run-out
    v = vb.classify_vibration(_features(modulation_ratio=0.02, sideband_1_ratio=0.02), th)
    assert v.fault == 'runout' and v.runout_score == pytest.approx(min(2.0, 2.5, 2.5))
    # strong sidebands in noise (not significant): nothing
    assert vb.classify_vibration(_features(sideband_snr=3.0), th).fault == 'healthy'


def test_rule_pm_term_flags_an_index_error_the_sidebands_miss():
    th = vb.VibrationThresholds(index_modulation=0.05, index_snr=8.0, runout_sideband_1=0.01,
                                source='test', index_pm_snr=4.0)
    quiet = _features(sideband_snr=3.0)
    assert vb.classify_vibration(quiet, th).fault == 'healthy'
    v = vb.classify_vibration(_features(sideband_snr=3.0, pm1_snr=6.0), th)
    assert v.fault == 'index_error' and v.index_error_score == pytest.approx(6.0 / 4.0)
    th_z = vb.VibrationThresholds(0.05, 8.0, 0.01, 'test', index_pm_high_z=5.0)
    v = vb.classify_vibration(_features(sideband_snr=3.0, pm_high_z=10.0), th_z)
    assert v.fault == 'index_error' and v.index_error_score == pytest.approx(2.0)
    # the default (infinite) thresholds leave the rule as it was
    th_off = vb.VibrationThresholds(0.05, 8.0, 0.01, 'test')
    assert vb.classify_vibration(_features(sideband_snr=3.0, pm1_snr=60.0, pm_high_z=60.0),
                                 th_off).fault == 'healthy'


def test_rule_order1_terms_split_runout_from_index_by_the_am_to_pm_ratio():
    # order1 = hypot(am1_snr, pm1_snr) / order1_snr; am_pm = am1_snr / pm1_snr (module doc)
    th = vb.VibrationThresholds(index_modulation=0.05, index_snr=8.0, runout_sideband_1=math.inf,
                                source='test', index_pm_high_z=5.0, order1_snr=4.0,
                                runout_am_pm_ratio=0.5)
    quiet = dict(sideband_snr=3.0, modulation_ratio=0.01, sideband_1_ratio=0.01)
    assert vb.classify_vibration(_features(**quiet, am1_snr=2.0, pm1_snr=2.0), th).fault \
        == 'healthy'
    # once-per-turn PM with the AM of the centre-distance swing: run-out
    v = vb.classify_vibration(_features(**quiet, am1_snr=6.0, pm1_snr=8.0), th)
    assert v.fault == 'runout'
    assert v.runout_score == pytest.approx(min(10.0 / 4.0, 0.75 / 0.5, 5.0))
    # nearly pure PM (an eq. 3 staircase's order 1): index error
    v = vb.classify_vibration(_features(**quiet, am1_snr=1.0, pm1_snr=8.0), th)
    assert v.fault == 'index_error'
    assert v.index_error_score == pytest.approx(min(math.hypot(1.0, 8.0) / 4.0, 0.5 / 0.125))
    # tooth-wise PM vetoes the run-out term (a local pitch defect carries AM too)
    v = vb.classify_vibration(_features(**quiet, am1_snr=6.0, pm1_snr=8.0, pm_high_z=10.0), th)
    assert v.fault == 'index_error'
    # strong sidebands veto it as well
    v = vb.classify_vibration(_features(am1_snr=6.0, pm1_snr=8.0, sideband_snr=20.0,
                                        modulation_ratio=0.1), th)
    assert v.fault == 'index_error'


def test_order1_modulation_recovers_am_and_pm_of_every_harmonic():
    # x(phi) = (1 + a cos(phi + pa)) sum_m A_m cos(m Z phi + p cos(phi + pp)) + noise: the
    # order-1 AM a e^{i pa} and PM p e^{i pp} (small-modulation identities of the docstring;
    # the neglected terms are O(p^2) = 1e-6 relative). Two channels, the second with the AM of
    # opposite sign (a force whose direction swings): am1_xy_diff_snr sees it.
    rng = np.random.default_rng(11)
    z, n, n_rev = 13, 512, 30
    phi = 2 * np.pi * np.arange(n) / n
    a, pa, p, pp = 2e-3, 0.7, 1e-3, -1.1
    harmonics = np.arange(1, 5)
    amps = np.array([1.0, 0.6, 0.3, 0.2])

    def channel(sign):
        car = sum(A * np.cos(m * z * phi + p * np.cos(phi + pp)) for A, m in zip(amps, harmonics))
        return (1 + sign * a * np.cos(phi + pa)) * car

    sigma = 0.02
    clean = np.stack([channel(1.0), channel(-1.0)], axis=-1)
    revs = clean[None] + sigma * rng.standard_normal((n_rev, n, 2))
    am, am_var, pm, pm_var = vb.order1_modulation(revs, z, harmonics)
    # noise per coefficient (scaled 2/n): var = 2 sigma^2 / n * 2 per coefficient per rev; the
    # estimate's standard deviation is sqrt(var_u + var_l) / |c0| / sqrt(R), combined over m
    sd = np.sqrt(am_var)
    expect_var = 1.0 / np.sum(amps ** 2 / (2 * (4 * sigma ** 2 / n) / n_rev))
    assert am_var == pytest.approx([expect_var] * 2, rel=0.3)
    for ch, sign in ((0, 1.0), (1, -1.0)):
        assert abs(am[ch] - sign * a * np.exp(1j * pa)) < 4 * sd[ch]
        assert abs(pm[ch] - p * np.exp(1j * pp)) < 4 * np.sqrt(pm_var[ch])
    # the features: the x/y AM difference is 2a over its standard error
    res = type('R', (), {'revolutions': revs})()
    feats, _ = vb.vibration_features(res, n_teeth=z, max_harmonics=4)
    assert feats.am1_xy_diff_snr == pytest.approx(2 * a / np.sqrt(2 * expect_var), rel=0.3)
    assert feats.pm1_snr == pytest.approx(p / np.sqrt(expect_var) * math.sqrt(2), rel=0.3)


def test_f2_survival_and_fisher_combination_match_scipy():
    # independent references: scipy.stats.f and scipy.stats.chi2 (Fisher: -2 sum ln p ~ chi2(2n))
    from scipy import stats
    for t, nu in ((0.5, 18.0), (16.0, 18.0), (40.0, 8.0), (3.0, 58.0)):
        assert vb.f2_log10_sf(t, nu) == pytest.approx(-np.log10(stats.f.sf(t, 2, nu)), rel=1e-9)
    for lp in ([1.0], [2.0, 0.5], [0.1] * 12, [3.0, 4.0, 0.2, 0.01]):
        x = 2 * math.log(10) * sum(lp)
        assert vb.fisher_log10p(lp) == pytest.approx(
            -stats.chi2.logsf(x, 2 * len(lp)) / math.log(10), rel=1e-9)
    assert vb.fisher_log10p([]) == 0.0


def _mesh_record(rng, *, z, n, n_rev, harmonics, amps, p=0.0, pp=0.0, a=0.0, pa=0.0,
                 common=0.0, own=0.0, n_ch=4):
    """Revolutions (R, n, C) of mesh harmonics with a once-per-turn PM and AM.

    PM ``h p cos(phi + pp)`` at harmonic ``h``, AM ``a cos(phi + pa)``, a different carrier
    gain and phase per channel, noise partly common to all channels (``common``) and partly
    the channel's own (``own``).
    """
    phi = 2 * np.pi * np.arange(n) / n
    gains = np.linspace(0.5, 1.5, n_ch)
    phases = np.linspace(0.0, 2.5, n_ch)
    clean = np.stack([(1 + a * np.cos(phi + pa)) * g * sum(
        A * np.cos(m * z * phi + c0 * m + m * p * np.cos(phi + pp))
        for A, m in zip(amps, harmonics)) for g, c0 in zip(gains, phases)], axis=-1)
    shared = common * rng.standard_normal((n_rev, n, 1))
    return clean[None] + shared + own * rng.standard_normal((n_rev, n, n_ch))


def test_mesh_modulation_false_alarms_follow_f_2_2r_minus_2_with_correlated_channels():
    # noise that is mostly common to the channels (as asynchronous housing content is) makes the
    # channels' estimates correlated; the test statistic uses the scatter of the combined
    # per-revolution estimate, so it stays F(2, 2R - 2) (exact for Gaussian scatter). Reference:
    # scipy.stats.f; 400 seeded records, the rate at p = 0.05 within 3 binomial standard
    # deviations (0.033).
    from scipy import stats
    rng = np.random.default_rng(21)
    z, n, n_rev = 13, 256, 6
    harmonics = np.arange(1, 4)
    amps = np.array([1.0, 0.5, 0.3])
    orders = np.arange(1, 6)
    crit = stats.f.isf(0.05, 2, 2 * n_rev - 2)
    hits_pm = hits_am = 0
    for _ in range(400):
        revs = _mesh_record(rng, z=z, n=n, n_rev=n_rev, harmonics=harmonics, amps=amps,
                            common=0.05, own=0.02)
        coef = np.fft.rfft(revs, axis=1) * (2.0 / n)
        mm = vb.mesh_modulation(coef, z, harmonics, orders)
        assert mm['nu'] == 2 * n_rev - 2
        hits_pm += int(mm['t_pm'][0] > crit)
        hits_am += int(mm['t_am'][0] > crit)
    assert abs(hits_pm / 400 - 0.05) < 0.033
    assert abs(hits_am / 400 - 0.05) < 0.033


def test_mesh_modulation_recovers_a_pm_that_scales_with_the_harmonic_and_the_am():
    # run-out's mesh phase: PM h p at harmonic h, the same in every channel; the AM a common to
    # all. Small-modulation identities (order1_modulation's docstring), neglected terms O(p^2):
    # the estimates within 4 standard errors of the truth (standard error from the scatter).
    rng = np.random.default_rng(12)
    z, n, n_rev = 13, 512, 20
    harmonics = np.arange(1, 5)
    amps = np.array([1.0, 0.6, 0.3, 0.2])
    p, pp, a, pa = 2e-3, -1.1, 3e-3, 0.7
    revs = _mesh_record(rng, z=z, n=n, n_rev=n_rev, harmonics=harmonics, amps=amps, p=p,
                        pp=pp, a=a, pa=pa, common=0.01, own=0.02)
    coef = np.fft.rfft(revs, axis=1) * (2.0 / n)
    mm = vb.mesh_modulation(coef, z, harmonics, np.arange(1, 4))
    se_pm = abs(mm['pm'][0]) / math.sqrt(mm['t_pm'][0])
    se_am = abs(mm['am'][0]) / math.sqrt(mm['t_am'][0])
    assert abs(mm['pm'][0] - p * np.exp(1j * pp)) < 4 * se_pm
    assert abs(mm['am'][0] - a * np.exp(1j * pa)) < 4 * se_am
    assert se_pm < 0.1 * p                       # well out of the noise: a real check
    # orders 2, 3 carry nothing: their statistics are noise-sized (F(2, 38): p > 1e-3)
    assert np.all(vb.f2_log10_sf(mm['t_pm'][1:], mm['nu']) < 3.0)
    # the features: order 1 detected far beyond p = 1e-4, no tooth-wise content
    res = type('R', (), {'revolutions': revs})()
    feats, _ = vb.vibration_features(res, n_teeth=z, max_harmonics=4)
    assert feats.order1_log10p > 10 and feats.tooth_log10p < 4.0
    assert feats.am_pm_amplitude == pytest.approx(a / p, rel=0.2)
    assert feats.n_channels == 4


def test_tooth_orders_leave_out_the_orders_the_other_shaft_nearly_shares():
    # 25/31, gear 2 averaged over 8 revolutions: order 4 of shaft 1 lies at 4 x 31/25 = 4.96 of
    # shaft 2, 0.04 < 0.5 / 8 from order 5: left out; 8 x 1.24 = 9.92 is 0.08 from 10: kept
    assert list(vb.tooth_orders(31, 8, 25)) == [k for k in range(2, 16) if k != 5]
    # gear 1 over 10 revolutions: shaft-2 order 5 at 5 x 25/31 = 4.03 of shaft 1
    assert list(vb.tooth_orders(25, 10, 31)) == [k for k in range(2, 13) if k != 4]
    # a 1:1 pair (or no other gear): every order 2..B
    assert list(vb.tooth_orders(28, 10, 28)) == list(range(2, 14))
    assert list(vb.tooth_orders(28, 10)) == list(range(2, 14))


def test_rule_mesh_wide_terms():
    # module docstring: order1 = order1_log10p / order1_log10p_thr; split by am_pm_amplitude;
    # tooth-wise modulation and strong sidebands are index errors and veto run-out
    th = vb.VibrationThresholds(index_modulation=0.08, index_snr=8.0, runout_sideband_1=math.inf,
                                source='test', order1_log10p=4.0, tooth_log10p=4.5,
                                runout_am_pm_amplitude=0.6)
    quiet = dict(sideband_snr=3.0, modulation_ratio=0.02, sideband_1_ratio=0.02)
    assert vb.classify_vibration(_features(**quiet, order1_log10p=3.0, am_pm_amplitude=2.0),
                                 th).fault == 'healthy'
    v = vb.classify_vibration(_features(**quiet, order1_log10p=8.0, am_pm_amplitude=0.9), th)
    assert v.fault == 'runout'
    assert v.runout_score == pytest.approx(min(2.0, 0.9 / 0.6, 0.08 / 0.02))
    v = vb.classify_vibration(_features(**quiet, order1_log10p=8.0, am_pm_amplitude=0.3), th)
    assert v.fault == 'index_error' and v.index_error_score == pytest.approx(2.0)
    v = vb.classify_vibration(_features(**quiet, order1_log10p=8.0, am_pm_amplitude=0.9,
                                        tooth_log10p=9.0), th)
    assert v.fault == 'index_error' and v.index_error_score == pytest.approx(2.0)
    v = vb.classify_vibration(_features(order1_log10p=8.0, am_pm_amplitude=0.9,
                                        sideband_snr=20.0, modulation_ratio=0.16), th)
    assert v.fault == 'index_error' and not v.runout_detected
    # the shipped constants use these terms, at or above the false-alarm level p = 1e-4 (since
    # vib9 1.05 x the tuning half's largest healthy per-harmonic value, 4.65)
    assert vb.VIBRATION_CALIBRATED.order1_log10p >= 4.0
    assert math.isinf(vb.VIBRATION_CALIBRATED.order1_snr)


def test_tooth_wise_pm_z_score_is_standard_on_noise_and_large_for_one_displaced_tooth():
    # one tooth of 13 late by delta: the mesh phase steps by 2 pi m delta / p_b during that
    # tooth's pitch; every order 1..Z/2 of the PM gets about the same share (a rectangle of
    # width 1/Z). Noise alone: the z-score's expectation is 0 and its scatter 1 (each term
    # |PM_k|^2 / var_k ~ Exp(1)); over 40 seeded draws the mean is within 4 / sqrt(40).
    z, n, n_rev = 13, 512, 30
    phi = 2 * np.pi * np.arange(n) / n
    harmonics = np.arange(1, 5)
    tooth = ((phi // (2 * np.pi / z)) == 5).astype(float)
    step = 0.02 * tooth                                     # [rad] of mesh phase at m = 1

    def record(rng, phase):
        car = sum(np.cos(m * z * phi + m * phase) for m in harmonics)
        return car[None, :, None] + 0.05 * rng.standard_normal((n_rev, n, 2))

    rng = np.random.default_rng(5)
    res = type('R', (), {})()
    zs = []
    for _ in range(40):
        res.revolutions = record(rng, 0.0)
        zs.append(vb.vibration_features(res, n_teeth=z, max_harmonics=4)[0].pm_high_z)
    assert abs(np.mean(zs)) < 4 / math.sqrt(40)
    assert 0.6 < np.std(zs) < 1.6
    res.revolutions = record(rng, step)
    assert vb.vibration_features(res, n_teeth=z, max_harmonics=4)[0].pm_high_z > 20


# ------------------------------------------------------------------------ measured simulator
_TABLES: dict = {}


def _simulate(z1: int, z2: int, rpm: float, torque: float, faults: dict, revolutions: int = 14):
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config

    sets = [f'gears.n_teeth_1={z1}', f'gears.n_teeth_2={z2}',
            f'operating.output_torque_n_m={torque}',
            f'operating.input_speed_rad_s={-rpm * 2 * math.pi / 60}']
    sets += [f'faults.{k}={json.dumps(v)}' for k, v in faults.items()]
    cfg = load_config(ROOT / 'config' / 'table1_rig.yaml', sets)
    st = RigStepper(cfg, mesh_tables=_TABLES.get((z1, z2)))
    _TABLES[(z1, z2)] = st.mesh_tables
    n = int(FS * revolutions / (rpm / 60))
    signals = rig_signals_from_block(st.advance(n), output_torque_n_m=torque,
                                     input_speed_rad_s=-rpm * 2 * math.pi / 60)
    return signals, NominalGearing(z1, z2, cfg.gears.module_m, cfg.gears.pressure_angle_rad)


def _verdicts(signals, geometry):
    res = sources.diagnose(signals, geometry, source='auto',
                           settings=AnalysisSettings(window_revolutions=10,
                                                     vibration_window_revolutions=10))
    return {src: {g.target: g.fault for g in d.gears} for src, d in res.by_source.items()}, res


def test_local_pitch_defect_is_an_index_error_from_vibration_and_from_the_encoders():
    # the example: one tooth displaced by 10 um on both flanks, 28/28, 2000 rpm, 50 N m
    table = [0.0] * 9 + [10e-6] + [0.0] * 18
    signals, geometry = _simulate(28, 28, 2000.0, 50.0, {
        'gear_1.index_error_left_table_m': table, 'gear_1.index_error_right_table_m': table})
    v, res = _verdicts(signals, geometry)
    assert v == {'vibration': {'pair': 'index_error'}, 'lte': {'pair': 'index_error'}}
    assert res.agree is True
    # the LTE from the measured encoders (named as from a bag), not the model's exact LTE
    assert res.by_source['lte'].source_topic == f'{channels.ENCODERS_TOPIC} (LTE by eq. 5)'


def test_healthy_and_runout_from_the_measured_rig():
    signals, geometry = _simulate(28, 28, 1200.0, 40.0, {})
    v, _ = _verdicts(signals, geometry)
    assert v == {'vibration': {'pair': 'healthy'}, 'lte': {'pair': 'healthy'}}
    signals, geometry = _simulate(28, 28, 1200.0, 40.0, {'gear_2.runout_eccentricity_m': 10e-6})
    v, res = _verdicts(signals, geometry)
    # run-out is a smooth once-per-turn error: seen in the LTE of the measured encoders. In the
    # vibration it is a once-per-turn PM of every mesh harmonic (0.5 h Z e / r_b) with the AM of
    # the centre-distance swing, but at 1200 rpm and 40 N m the housing response carries little
    # of it: the mesh-wide order-1 test over all 8 channels and 10 revolutions gives
    # order1_log10p = 0.96 (measured), far below the false-alarm level 4 (p = 1e-4), so the
    # vibration says healthy and the sources disagree (docs/analysis.md)
    assert v['lte'] == {'pair': 'runout'}
    assert v['vibration'] == {'pair': 'healthy'}
    assert res.agree is False
    # at 2900 rpm the order-1 modulation is well out of the noise (order1_log10p = 16.1) and
    # carries AM (am_pm_amplitude = 0.81 > runout_am_pm_amplitude = 0.67) with no tooth-wise
    # modulation (tooth_log10p = 0.0): run-out
    signals, geometry = _simulate(28, 28, 2900.0, 40.0, {'gear_2.runout_eccentricity_m': 12e-6})
    v, res = _verdicts(signals, geometry)
    assert v == {'vibration': {'pair': 'runout'}, 'lte': {'pair': 'runout'}}
    assert res.agree is True


def test_unequal_pair_index_error_on_gear_2_by_vibration():
    signals, geometry = _simulate(25, 31, 1500.0, 30.0, {
        'gear_2.index_error_amplitudes_m': [8e-6], 'gear_2.index_error_reference_tooth': 4})
    v, _ = _verdicts(signals, geometry)
    assert v['vibration'] == {'gear_1': 'healthy', 'gear_2': 'index_error'}
    assert v['lte'] == {'gear_1': 'healthy', 'gear_2': 'index_error'}


def test_clipped_vibration_gives_no_verdict_but_the_lte_still_does():
    signals, geometry = _simulate(28, 28, 1500.0, 20.0, {}, revolutions=12)
    flags = np.zeros(signals.n_samples, dtype=np.int64)
    flags[signals.n_samples // 2] = 1 << 1     # 1b1_y clipped once, inside the window
    clipped = RigSignals(**{**signals.__dict__, 'accelerometer_clip_flags': flags})
    st = AnalysisSettings(vibration_window_revolutions=8)    # 12 revolutions simulated
    with pytest.raises(AnalysisError, match='clipped'):
        sources.diagnose(clipped, geometry, source='vibration', settings=st)
    res = sources.diagnose(clipped, geometry, source='auto', settings=st)
    assert list(res.by_source) == ['lte'] and 'clipped' in res.errors['vibration']
    flags[signals.n_samples // 2] = 1 << 5     # another bearing's channel: left out of the
    # mesh-wide tests, the verdict stands
    ok = sources.diagnose(clipped, geometry, source='vibration',
                          settings=st).by_source['vibration']
    assert ok.gears[0].fault == 'healthy'


def test_the_two_windows_are_strict_and_the_vibration_one_defaults_to_40():
    st = AnalysisSettings()
    assert (st.window_revolutions, st.vibration_window_revolutions) == (8, 40)
    for name in ('window_revolutions', 'vibration_window_revolutions'):
        for bad in (0, -3, 1001, 8.0, True, '8'):
            with pytest.raises(ValueError, match=f'{name} = .* must be an integer from 1 to '
                                                 '1000'):
                AnalysisSettings(**{name: bad})
        assert getattr(AnalysisSettings(**{name: 1000}), name) == 1000
        assert getattr(AnalysisSettings(**{name: np.int64(1)}), name) == 1


def test_the_vibration_source_reads_its_own_window():
    # 12 revolutions simulated: the default vibration window (40) is too long and says so; with
    # vibration_window_revolutions 8 the vibration window is 8 whatever the LTE's (4)
    signals, geometry = _simulate(28, 28, 1500.0, 20.0, {}, revolutions=12)
    res = sources.diagnose(signals, geometry, source='auto',
                           settings=AnalysisSettings(window_revolutions=4))
    assert list(res.by_source) == ['lte'] and res.by_source['lte'].window.revolutions == 4
    assert 'the window needs 40 complete revolutions' in res.errors['vibration']
    res = sources.diagnose(signals, geometry, source='auto', settings=AnalysisSettings(
        window_revolutions=4, vibration_window_revolutions=8))
    assert res.by_source['vibration'].window.revolutions == 8
    assert res.by_source['lte'].window.revolutions == 4


def test_auto_lists_a_source_the_signals_do_not_allow():
    signals, geometry = _simulate(28, 28, 1500.0, 20.0, {}, revolutions=12)
    bare = RigSignals(fs_hz=FS, sample_index=signals.sample_index,
                      theta_1_rad=signals.theta_1_rad, theta_2_rad=signals.theta_2_rad)
    res = sources.diagnose(bare, geometry, source='auto')
    assert list(res.by_source) == ['lte'] and 'vibration' in res.errors
    assert res.agree is None
    with pytest.raises(MissingTopicError):
        sources.diagnose(bare, geometry, source='vibration')


@pytest.mark.slow
def test_runout_phase_modulates_the_mesh_against_the_input_tachometer():
    # Physics: a gear whose centre runs out by e moves its flanks along the line of action by
    # e sin(theta); the contact-path end set by the other gear's tip circle stays put in
    # space, so the mesh cycle against the shaft angle shifts by up to Z e / r_b per turn; the
    # quasi-static contact solver gives about half of h Z e / r_b at mesh harmonic h (test
    # below). Asserted: at least 0.3 x at h = 3 (30 mrad for 15 um, 28 teeth, r_b = 41.8 mm),
    # run-out minus healthy with the same seed, no sensor noise, 20 revolutions (standard error
    # about 2 mrad, measured). Before the issue-9 fix of gear_sim's mesh_forces (tables read at
    # the roll of gear 1 alone) this was a strict xfail at 0.19 mrad; after it 0.415 x h Z e /
    # r_b at h = 3 over 12 revolutions (docs/measurements.md).
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config
    from gear_analysis.dsp.tsa import tsa

    rpm, e, z, h, revs = 1000.0, 15e-6, 28, 3, 20
    pm = {}
    for name, faults in (('healthy', {}), ('runout', {'gear_1.runout_eccentricity_m': e,
                                                       'gear_1.runout_angle_rad': 2.0})):
        sets = ['operating.output_torque_n_m=50',
                f'operating.input_speed_rad_s={-rpm * math.pi / 30}',
                'sensors.accelerometer_noise_m_s2=0.0', 'simulation.seed=11']
        sets += [f'faults.{k}={json.dumps(v)}' for k, v in faults.items()]
        cfg = load_config(ROOT / 'config' / 'table1_rig.yaml', sets)
        st = RigStepper(cfg, mesh_tables=_TABLES.get((28, 28)))
        _TABLES[(28, 28)] = st.mesh_tables
        n = int(st.sample_rate_hz * (revs + 3) / (rpm / 60))
        block = st.advance(n)
        tach = next(tb for tb in block.tach if tb.shaft == 'input')
        phi, valid = angle_from_tach(np.arange(n) / st.sample_rate_hz, tach.pulse_times_s)
        acc = block.signals[channels.ACCELEROMETERS_TOPIC]
        y = acc.data[:, acc.channel_names.index('1b1_y')]
        res = tsa(y[valid], phi[valid], fs=st.sample_rate_hz, n_per_rev=2048, n_revolutions=revs)
        _, _, p, var = vb.order1_modulation(res.revolutions, z, np.array([h]))
        pm[name] = (complex(p[0]), float(var[0]))
    rb = cfg.gears.module_m * z / 2 * math.cos(cfg.gears.pressure_angle_rad)
    added = abs(pm['runout'][0] - pm['healthy'][0])
    se = math.sqrt(pm['runout'][1] + pm['healthy'][1])
    assert se < 0.1 * h * z * e / rb          # the measurement can tell (about 2 mrad)
    assert added >= 0.3 * h * z * e / rb


def test_quasi_static_contact_solver_phase_modulates_the_mesh_under_runout():
    # The reference of the strict xfail above: the quasi-static solver searches the involute
    # contacts with the displaced centres, so a run-out moves the mesh cycle against theta_1.
    # Half of h Z e / r_b expected (one end of the contact path moves with the displaced gear,
    # the other does not); measured 0.51-0.52 at h = 1-4 for 15 um at 50 N m (0.40-0.57 over
    # 10-50 N m and 5-15 um). Bounds 0.35-0.65: a solver that ignored the centres gives 0.
    from gear_sim.mesh.quasistatic import solve_quasistatic
    from gear_sim.params import load_config

    z, e, harmonics = 28, 15e-6, np.arange(1, 4)

    def pm(extra):
        cfg = load_config(ROOT / 'config' / 'table1_rig.yaml',
                          ['operating.input_speed_rad_s=-104.72', *extra])
        lte = solve_quasistatic(cfg, 50.0, positions_per_mesh_cycle=64,
                                n_mesh_cycles=z).lte_loa_m
        c = np.fft.rfft(lte) * 2 / lte.size
        c0, u, lo = c[harmonics * z], c[harmonics * z + 1], c[harmonics * z - 1]
        return (u / c0 - np.conj(lo / c0)) / 1j, cfg

    healthy, cfg = pm([])
    for gear in ('gear_1', 'gear_2'):
        runout, _ = pm([f'faults.{gear}.runout_eccentricity_m={e}',
                        f'faults.{gear}.runout_angle_rad=2.0'])
        rb = cfg.gears.module_m * z / 2 * math.cos(cfg.gears.pressure_angle_rad)
        ratio = np.abs(runout - healthy) / (harmonics * z * e / rb)
        assert np.all((ratio > 0.35) & (ratio < 0.65)), (gear, ratio)


def _qs_pm(extra, z, harmonics, torque):
    """Complex order-1 PM of mesh harmonics of the quasi-static LTE against theta_1 [rad]."""
    from gear_sim.mesh.quasistatic import solve_quasistatic
    from gear_sim.params import load_config

    cfg = load_config(ROOT / 'config' / 'table1_rig.yaml',
                      ['operating.input_speed_rad_s=-104.72', *extra])
    lte = solve_quasistatic(cfg, torque, positions_per_mesh_cycle=64,
                            n_mesh_cycles=z).lte_loa_m
    c = np.fft.rfft(lte) * 2 / lte.size
    c0, u, lo = c[harmonics * z], c[harmonics * z + 1], c[harmonics * z - 1]
    return (u / c0 - np.conj(lo / c0)) / 1j


@pytest.mark.slow
def test_dynamic_mesh_phase_under_runout_matches_the_quasi_static_solver():
    # The dynamic model's mesh (total mesh force, model truth, TSA on the exact theta_1, no
    # sensor noise) against the quasi-static contact solver with the displaced centres: the
    # order-1 PM that 15 um of run-out on either gear adds at mesh harmonic h = 2, in units of
    # h Z e / r_b. Measured (issue 9 fix): dynamic 0.558 / 0.507 (gear 1 / gear 2, standard
    # error 0.05 over 12 revolutions), quasi-static 0.51-0.52. Asserted: within 0.2 (4 standard
    # errors; the dynamic response is not quasi-static, but h = 2 lies far from the mesh
    # resonance at 1000 rpm); the kernel before the fix gave 0.005.
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config
    from gear_analysis.dsp.tsa import tsa

    rpm, e, z, h, revs, torque = 1000.0, 15e-6, 28, np.array([2]), 12, 50.0
    qs_healthy = _qs_pm([], z, h, torque)
    pm = {}
    cases = (('healthy', {}),
             ('gear_1', {'gear_1.runout_eccentricity_m': e, 'gear_1.runout_angle_rad': 2.0}),
             ('gear_2', {'gear_2.runout_eccentricity_m': e, 'gear_2.runout_angle_rad': 2.0}))
    for name, faults in cases:
        sets = [f'operating.output_torque_n_m={torque}',
                f'operating.input_speed_rad_s={-rpm * math.pi / 30}',
                'sensors.accelerometer_noise_m_s2=0.0', 'simulation.seed=11']
        sets += [f'faults.{k}={json.dumps(v)}' for k, v in faults.items()]
        cfg = load_config(ROOT / 'config' / 'table1_rig.yaml', sets)
        st = RigStepper(cfg, mesh_tables=_TABLES.get((28, 28)))
        _TABLES[(28, 28)] = st.mesh_tables
        n = int(st.sample_rate_hz * (revs + 3) / (rpm / 60))
        block = st.advance(n)
        theta = -block.signals[channels.TRUTH_ENCODERS_TOPIC].data[:, 0]   # clockwise rig
        mesh = block.signals[channels.MESH_FORCES_TOPIC]
        force = mesh.data[:, mesh.channel_names.index('total')]
        res = tsa(force[:, None], theta - theta[0], fs=st.sample_rate_hz, n_per_rev=2048,
                  n_revolutions=revs)
        _, _, p, var = vb.order1_modulation(res.revolutions, z, h)
        pm[name] = (complex(p[0]), float(var[0]))
    rb = cfg.gears.module_m * z / 2 * math.cos(cfg.gears.pressure_angle_rad)
    unit = float(h[0]) * z * e / rb
    for gear, faults in cases[1:]:
        extra = [f'faults.{k}={v}' for k, v in faults.items()]
        qs = abs(_qs_pm(extra, z, h, torque)[0] - qs_healthy[0]) / unit
        dyn = abs(pm[gear][0] - pm['healthy'][0]) / unit
        se = math.sqrt(pm[gear][1] + pm['healthy'][1]) / unit
        assert se < 0.1, (gear, se)
        assert abs(dyn - qs) < 0.2, (gear, dyn, qs, se)
