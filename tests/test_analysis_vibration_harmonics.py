"""Vibration: the per-harmonic order-1 tests and the weights of the order-1 AM/PM split.

Issue 9: ``vibration.harmonic_order1_log10p`` and the features ``order1_harmonic_log10p`` and
``am_pm_amplitude``.

References: ``F(2, 2R - 2)`` as the exact null of ``|mean|^2 / (s^2 / R)`` for Gaussian scatter
(checked by seeded Monte Carlo within binomial tolerances); Fisher's method for two independent
tests; Bonferroni's inequality; the small-modulation identities of
``vibration.order1_modulation`` for the synthetic records.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gear_analysis.diagnosis import vibration as vb

from dataset_script import load_dataset_script



def _dataset_script(monkeypatch):
    """``scripts/make_vibration_dataset.py`` as a module (scripts/ on the path for it)."""
    return load_dataset_script()

def test_per_harmonic_tests_keep_their_false_alarm_rate_with_correlated_channels():
    # No synchronous sideband: the rate at which a harmonic's -log10 p exceeds 1.3 / 2 must be
    # p = 0.05 / 0.01, within 4 binomial standard deviations over 9000 seeded values (3000
    # records x 3 harmonics; 0.0092 and 0.0042). The noise is mostly common to the 8 channels
    # (correlation 0.64) and their levels differ by 10x, as the housing's channels do; the
    # channel weights come from the scatter pooled over the band's orders (weights from order
    # 1's own 10 revolutions gave 6.5 % and 1.4 % at 7 teeth).
    rng = np.random.default_rng(11)
    z, n_rev, n_ch, n_h = 13, 10, 8, 3
    n_orders = n_h * z + 8
    scale = np.geomspace(1.0, 10.0, n_ch)
    levels = {1.3: 0, 2.0: 0}
    total = 0
    for _ in range(3000):
        common = rng.standard_normal((n_rev, n_orders, 1)) + 1j * rng.standard_normal(
            (n_rev, n_orders, 1))
        own = rng.standard_normal((n_rev, n_orders, n_ch)) + 1j * rng.standard_normal(
            (n_rev, n_orders, n_ch))
        coef = 0.01 * scale * (0.8 * common + 0.6 * own)
        coef[:, np.arange(1, n_h + 1) * z, :] += (1.0 + 0.5j) * np.linspace(1.0, 2.0, n_ch)
        lp = vb.harmonic_order1_log10p(coef, z, np.arange(1, n_h + 1))
        assert lp.shape == (n_h,) and np.all(lp >= 0.0)
        for level in levels:
            levels[level] += int(np.sum(lp > level))
        total += lp.size
    for level, hits in levels.items():
        p = 10.0 ** -level
        assert abs(hits / total - p) < 4.0 * math.sqrt(p * (1.0 - p) / total), (level, hits)


def _revolutions(rng, *, z, n, n_rev, amps, p, turns, noise):
    """(R, n, 1) revolutions: mesh harmonic ``h`` with a once-per-turn PM ``h p cos(phi + t_h)``.

    ``turns[h - 1]`` = ``t_h``: the phase by which the response turns harmonic ``h``'s sideband
    pair (a run-out seen through a dynamic response that differs from harmonic to harmonic).
    """
    phi = 2 * np.pi * np.arange(n) / n
    out = []
    for r in range(n_rev):
        ph = phi + 2 * np.pi * r
        x = sum(a * np.cos(m * z * ph + m * p * np.cos(ph + turns[m - 1]))
                for m, a in enumerate(amps, start=1) if a)
        out.append(x + noise * rng.standard_normal(n))
    return np.array(out)[..., None]


def test_per_harmonic_test_finds_an_order_1_pm_whose_phase_turns_between_harmonics():
    # 13 teeth, 512 points per revolution: 15 harmonics in the passband. The carrier is 30x
    # stronger at harmonics 9-11 (a housing resonance) than at 1-6; a 1.5 mrad order-1 PM whose
    # phase turns by 0, 2.1, 4.2 rad at harmonics 9, 10, 11. The coherent mesh-wide test of the
    # first 6 harmonics does not see it; the per-harmonic tests do (harmonic 10, the strongest
    # carrier), at a Bonferroni-corrected -log10 p far above 4 (p = 1e-4); without the PM they
    # stay below 4. (The coherent test over the first 6 harmonics, as shipped until vib11; the
    # shipped one takes every passband harmonic, MESH_WIDE_HARMONICS None, and sees it too.)
    z, n, n_rev = 13, 512, 10
    amps = [0.03] * 6 + [0.0, 0.0, 0.3, 1.0, 0.3]
    turns = [0.0] * 8 + [0.0, 2.1, 4.2]
    for p, seed in ((1.5e-3, 8), (0.0, 9)):
        revs = _revolutions(np.random.default_rng(seed), z=z, n=n, n_rev=n_rev, amps=amps,
                            p=p, turns=turns, noise=0.02)
        coef = np.fft.rfft(revs, axis=1) * (2.0 / n)
        f, _ = vb.features_from_coefficients(coef, n, n_teeth=z, mesh_wide_harmonics=6)
        per_h = vb.harmonic_order1_log10p(coef, z, np.arange(1, 16))
        # Bonferroni over the coherent test and the 15 per-harmonic ones
        assert f.order1_harmonic_log10p == pytest.approx(
            max(0.0, max(f.order1_log10p, per_h.max()) - math.log10(16)), abs=1e-12)
        assert f.order1_best_harmonic == int(np.argmax(per_h)) + 1
        if p:
            assert f.order1_log10p < 4.0 < 8.0 < f.order1_harmonic_log10p
            assert f.order1_best_harmonic == 10
        else:
            assert f.order1_harmonic_log10p < 4.0


def test_rule_reads_the_per_harmonic_test_only_when_told():
    # module docstring: order1 = (order1_harmonic_log10p if order1_per_harmonic else
    # order1_log10p) / order1_log10p_thr, then the run-out split by am_pm_amplitude
    quiet = dict(carrier_rms_m_s2=1.0, modulation_ratio=0.01, sideband_1_ratio=0.01,
                 tooth_wise_ratio=1.0, sideband_snr=1.0, am_order1=0.0, pm_order1_rad=0.0,
                 pm_tooth_wise_rad=0.0, demod_harmonic=1, n_revolutions=10,
                 order1_log10p=1.0, order1_harmonic_log10p=9.0, am_pm_amplitude=2.0,
                 tooth_log10p=0.5)
    f = vb.VibrationFeatures(**quiet)
    coherent = vb.VibrationThresholds(index_modulation=0.08, index_snr=8.0,
                                      runout_sideband_1=math.inf, source='test',
                                      order1_log10p=4.0, tooth_log10p=4.5,
                                      runout_am_pm_amplitude=0.6)
    assert vb.classify_vibration(f, coherent).fault == 'healthy'
    per_h = vb.VibrationThresholds(**{**coherent.__dict__, 'order1_per_harmonic': True})
    v = vb.classify_vibration(f, per_h)
    assert v.fault == 'runout' and v.runout_score == pytest.approx(min(9.0 / 4.0, 2.0 / 0.6))
    # not shipped: the per-harmonic tests near their threshold on the default healthy rig
    # (docs/analysis.md, Calibration); the aliasing-fold guard off (the fold is the simulator's)
    assert vb.VIBRATION_CALIBRATED.order1_per_harmonic is False
    assert vb.VIBRATION_CALIBRATED.alias_guard == 0.0


def test_tuner_detects_order_1_with_the_chosen_test(monkeypatch):
    # scripts/make_vibration_dataset.tune_vibration: the order-1 threshold starts at the higher of
    # 4 (p = 1e-4) and 1.05 x the tuning half's largest healthy value *of the feature the test
    # reads*. Ten healthy targets (per-harmonic values up to 4.4, coherent ones up to 2) and ten
    # run-outs that only the per-harmonic test sees (per-harmonic 7-9, coherent 1-2, AM/PM
    # amplitude 3): with the per-harmonic test (vib9's, not shipped) the threshold is 1.05 x 4.4 =
    # 4.62 and every target is right; with the coherent one the run-outs read healthy.
    mvd = _dataset_script(monkeypatch)
    base = dict(carrier_rms_m_s2=1.0, modulation_ratio=0.005, sideband_1_ratio=0.005,
                tooth_wise_ratio=1.0, sideband_snr=1.0, am_order1=0.0, pm_order1_rad=0.0,
                pm_tooth_wise_rad=0.0, demod_harmonic=1, n_revolutions=10, tooth_log10p=0.5,
                am_pm_amplitude=3.0)
    rows = []
    for i in range(10):
        healthy = vb.VibrationFeatures(**base, order1_log10p=0.2 * (i + 1),
                                       order1_harmonic_log10p=0.44 * (i + 1))
        runout = vb.VibrationFeatures(**base, order1_log10p=1.0 + 0.1 * i,
                                      order1_harmonic_log10p=7.0 + 0.2 * i)
        for k, (f, lab) in enumerate(((healthy, 'healthy'), (runout, 'runout'))):
            rows.append({'vibration': {'gear_1': f.as_dict()}, 'truth': {'gear_1': lab},
                         'id': 2 * i + k})
    per_h = mvd.tune_vibration(rows, 'harmonics')
    assert per_h.order1_per_harmonic is True
    assert per_h.order1_log10p == pytest.approx(1.05 * 4.4, abs=1e-3)
    assert [vb.classify_vibration(mvd._feat(r['vibration']['gear_1']), per_h).fault
            for r in rows] == [r['truth']['gear_1'] for r in rows]
    coherent = mvd.tune_vibration(rows, 'coherent')      # the rule before vib9
    assert mvd.tune_vibration(rows).order1_per_harmonic is False      # the tuner's default
    assert coherent.order1_per_harmonic is False and coherent.order1_log10p == 4.0
    assert {vb.classify_vibration(mvd._feat(r['vibration']['gear_1']), coherent).fault
            for r in rows} == {'healthy'}


def _am_pm_record(seed, carrier_2, line_below, line_amplitude, noise, z=13, n=512, n_rev=10):
    """Coefficients ``(n_rev, n // 2 + 1, 1)`` of a seeded 13-tooth record.

    Two mesh harmonics (carriers 1 and ``carrier_2``) with an order-1 AM of 4e-3 and PM of
    h x 2e-3 rad, an asynchronous line at order ``Z - line_below`` (``line_amplitude``, a new
    phase every revolution) and white noise of RMS ``noise``.
    """
    phi = 2 * np.pi * np.arange(n) / n
    rng = np.random.default_rng(seed)
    revs = []
    for r in range(n_rev):
        ph = phi + 2 * np.pi * r
        x = sum(c * (1 + 4e-3 * np.cos(ph)) * np.cos(m * z * ph + m * 2e-3 * np.cos(ph))
                for m, c in ((1, 1.0), (2, carrier_2)))
        x = x + line_amplitude * np.cos((z - line_below) * ph + rng.uniform(0.0, 2.0 * np.pi))
        revs.append(x + noise * rng.standard_normal(n))
    return np.fft.rfft(np.array(revs)[..., None], axis=1) * (2.0 / n)


def test_an_asynchronous_line_at_one_order_does_not_take_the_weight_off_a_harmonic():
    # Two mesh harmonics (13 teeth, 512 points, 10 revolutions), carriers 1 and 0.05, with an
    # order-1 AM of 4e-3 and PM of 2e-3 rad (h x 2e-3 at harmonic h): |A_1| / |P_1| = 2. An
    # asynchronous line at order Z - 3 of harmonic 1 (0.3 x its carrier, a new phase every
    # revolution, as the ball-pass lines are to the shaft) inflates that harmonic's scatter at
    # order 3 only. Weighted by the *mean* scatter over the orders 1..6 (the rule before) the
    # tests and the split lean on the weak harmonic 2: order1_log10p 0.9-2.4, the split anywhere
    # from 0.4 to 3.1 over these seeds (measured). With the median over the orders (the tests,
    # WEIGHT_POOL) the order-1 test is far beyond p = 1e-4 (28.6-31.0 measured) and the
    # tooth-wise one stays below it; weighted by order 1's own scatter (the split) the split is
    # within 8 % of 2 on every seed.
    assert vb.WEIGHT_POOL == 'median'
    z = 13
    for seed in range(5):
        coef = _am_pm_record(seed, 0.05, 3, 0.3, 0.003)
        mw = vb.mesh_wide_features(coef, z, np.arange(1, 3), np.arange(2, 7))
        assert mw['am_pm_amplitude'] == pytest.approx(2.0, rel=0.08), seed
        assert mw['order1_log10p'] > 20.0 and mw['tooth_log10p'] < 4.0, seed


def test_a_dead_channel_takes_no_weight_instead_of_making_every_test_nan():
    # vibration._carriers: an accelerometer channel that reads exactly zero or a constant has
    # no mesh carrier, c_{mZ} = 0, and its ratios c_{mZ +- k} / c_{mZ} are 0 / 0. Before, that
    # NaN went through every combined estimate (order1_log10p, tooth_log10p, am_pm_amplitude,
    # order1_harmonic_log10p), and a clear once-per-turn PM (3 mrad over 10 revolutions:
    # order1_log10p 7.3 on the live channels, beyond p = 1e-4) read healthy. Now such a channel
    # takes no weight: the features equal those of the records with it left out (up to
    # rounding), and the rule sees the PM.
    z, n, n_rev = 13, 512, 10
    amps, turns = [1.0, 0.6, 0.3], [0.0, 0.0, 0.0]
    live = np.concatenate([_revolutions(np.random.default_rng(s), z=z, n=n, n_rev=n_rev,
                                        amps=amps, p=3e-3, turns=turns, noise=0.02)
                           for s in (21, 22, 23)], axis=2)                # (R, n, 3)
    dead = np.zeros_like(live[..., :1])
    stuck = np.full_like(live[..., :1], 0.25)     # a constant reading: exactly 0 at every order
    coef = np.fft.rfft(np.concatenate((live, dead, stuck), axis=2), axis=1) * (2.0 / n)
    assert np.all(coef[:, z * np.arange(1, 4), 3:] == 0.0)
    ref, _ = vb.features_from_coefficients(coef[..., :3], n, n_teeth=z, own_channels=[0, 1])
    with np.errstate(all='raise'):            # no 0 / 0 left anywhere on the way
        f, _ = vb.features_from_coefficients(coef, n, n_teeth=z, own_channels=[0, 1])
        lone, _ = vb.features_from_coefficients(coef, n, n_teeth=z, own_channels=[0, 3])
    assert ref.order1_log10p > 5.0 and ref.n_channels == 3 and f.n_channels == 3
    for name in ('pm1_log10p', 'am1_log10p', 'order1_log10p', 'tooth_log10p',
                 'am_pm_amplitude', 'order1_harmonic_log10p', 'pm_high_z', 'am1_snr',
                 'pm1_snr'):
        assert getattr(f, name) == pytest.approx(getattr(ref, name), rel=1e-9, abs=1e-12), name
    assert f.order1_best_harmonic == ref.order1_best_harmonic
    # the gear's own accelerometer with one dead axis: its own-channel features are those of
    # the live axis alone
    one, _ = vb.features_from_coefficients(coef[..., :1], n, n_teeth=z)
    for name in ('am1_snr', 'pm1_snr', 'pm_high_z', 'am_order1', 'pm_order1_rad'):
        assert getattr(lone, name) == pytest.approx(getattr(one, name), rel=1e-9), name
    assert np.isfinite(lone.am1_xy_diff_snr)
    th = vb.VIBRATION_CALIBRATED
    assert vb.classify_vibration(f, th).fault == vb.classify_vibration(ref, th).fault != 'healthy'


def test_the_split_weights_each_harmonic_by_its_own_order_1_scatter():
    # mesh_wide_features: am_pm_amplitude = |A_1| / |P_1| from mesh_modulation's pm_own and
    # am_own, the harmonics weighted by order 1's *own* revolution scatter, not by the tests'
    # scatter pooled over the orders. Two harmonics (13 teeth, carriers 1 and 0.3) with an
    # order-1 AM of 4e-3 and PM of h x 2e-3 rad (ratio 2), and an asynchronous line at order
    # Z - 1 (0.01, a new phase every revolution) that sits on harmonic 1's order-1 sideband
    # only: the pooled (median) weights keep leaning on harmonic 1 and read 0.53-1.95 over these
    # seeds (measured); order 1's own weights lean on harmonic 2 and read 1.85-2.11.
    z = 13
    for seed in range(8):
        coef = _am_pm_record(seed, 0.3, 1, 0.01, 0.0015)
        mw = vb.mesh_wide_features(coef, z, np.arange(1, 3), np.arange(2, 7))
        assert mw['am_pm_amplitude'] == pytest.approx(2.0, rel=0.1), seed


def test_the_default_healthy_rig_reads_healthy_by_both_sources_and_why_per_harmonic_is_off(
        monkeypatch):
    # The default healthy rig (config/scenarios/healthy.yaml: Table 1, 28/28, 1000 rpm, 20 N m,
    # accelerometer noise 0.05 m/s^2), 8-revolution windows as the live analyser takes them,
    # six seeds of the sensor noise. Measured 2026-12-16 over 20 seeds: the coherent order-1 test
    # reads 0.22-0.97 (threshold 4.0), the per-harmonic one 2.79-4.78 at mesh harmonic 10 for
    # 18 of 20 (threshold 4.881 when shipped): the bearings' eighth ball-pass harmonic (8 BPFO =
    # Z + 0.966) intermodulated with the mesh, 0.034 orders from an order-1 sideband, inside the
    # 8-revolution resolution (it falls to 0.0 at 40 revolutions), which a live window once took
    # over the threshold (test_two_namespaced_rigs_...). So the
    # shipped rule reads the coherent test, and this rig must read healthy by both sources.
    from gear_analysis.diagnosis import sources
    from gear_analysis.diagnosis.pipeline import AnalysisSettings

    mvd = _dataset_script(monkeypatch)

    per_harmonic = []
    for seed in range(1, 7):
        case = {'id': seed, 'seed_set': 0, 'z1': 28, 'z2': 28, 'label': 'healthy',
                'torque_n_m': 20.0, 'speed_rad_s': -104.71975511965977,
                'accelerometer_noise_m_s2': 0.05, 'seed': seed,
                'faults': {'gear_1': {}, 'gear_2': {}}, 'kinds': {}, 'window': 8}
        signals, geometry = mvd.simulate(case)
        result = sources.diagnose(signals, geometry, source='auto',
                                  settings=AnalysisSettings(window_revolutions=8,
                                                            vibration_window_revolutions=8))
        for src in ('vibration', 'lte'):
            assert [g.fault for g in result.by_source[src].gears] == ['healthy'], (seed, src)
        f = result.by_source['vibration'].gears[0].features()
        assert f['order1_log10p'] < 0.5 * vb.VIBRATION_CALIBRATED.order1_log10p, (seed, f)
        per_harmonic.append(f['order1_harmonic_log10p'])
    # the per-harmonic test sits near the level it would need (4.881) on this healthy rig
    assert np.median(per_harmonic) > 2.5, per_harmonic


def test_the_default_healthy_rig_with_every_harmonic_and_the_bearing_line_fit(monkeypatch):
    # The same rig and windows (28/28, 1000 rpm, 20 N m, 0.05 m/s^2, 8 revolutions, seeds 1-3)
    # with every passband harmonic in the coherent order-1 test (MESH_WIDE_HARMONICS None, the
    # variant vib11 measured): the bearings' 8 BPFO line, 0.034 orders below every order-1
    # sideband (tests/test_analysis_vibration_bearings.py), reads as a once-per-turn modulation,
    # 2.47-3.44 over 10 seeds (the threshold 4.0). Fitting the lines k BPFO, k <= 10, within one
    # cycle of the tested orders (LINE_FIT_HARMONICS 10) takes it to 0.013-0.22 over the same
    # seeds (docs/analysis.md, Calibration, vib11). Bounds: half the smallest without the fit,
    # twice the largest with it.
    from gear_analysis.diagnosis import sources
    from gear_analysis.diagnosis.pipeline import AnalysisSettings

    mvd = _dataset_script(monkeypatch)
    monkeypatch.setattr(vb, 'MESH_WIDE_HARMONICS', None)
    read = {0: [], 10: []}
    for seed in range(1, 4):
        case = {'id': seed, 'seed_set': 0, 'z1': 28, 'z2': 28, 'label': 'healthy',
                'torque_n_m': 20.0, 'speed_rad_s': -104.71975511965977,
                'accelerometer_noise_m_s2': 0.05, 'seed': seed,
                'faults': {'gear_1': {}, 'gear_2': {}}, 'kinds': {}, 'window': 8}
        signals, geometry = mvd.simulate(case)
        for fit in read:
            monkeypatch.setattr(vb, 'LINE_FIT_HARMONICS', fit)
            d = sources.analyze_vibration(signals, geometry,
                                          settings=AnalysisSettings(window_revolutions=8,
                                                                    vibration_window_revolutions=8))
            read[fit].append(d.gears[0].features()['order1_log10p'])
    assert min(read[0]) > 1.2, read
    assert max(read[10]) < 0.45, read
