"""Vibration: the aliasing-fold guard of the order-1 terms (issue 9, vib9).

``vibration.alias_fold_order``, ``alias_fold_offset``, ``alias_fold_guarded`` and the rule's
``VibrationThresholds.alias_guard``.

References: the aliasing identity (a line at ``N Z f`` sampled at ``fs`` appears at
``|fs - N Z f|``, i.e. at modulation order ``(fs / f) mod Z`` beside every mesh harmonic); the
leakage of a line at the non-integer order ``1 + d`` into the order-1 bin of an ``R``-revolution
average, ``|sinc(d R)|`` (so a fold within ``1 / (2 R)`` of order 1 keeps more than 64 % of its
amplitude there); the set-A case 182 of the labelled set (21/37 at 2121 rpm, the fold at order
0.983, docs/analysis.md, Calibration) for the simulated run.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from gear_analysis.diagnosis import sources
from gear_analysis.diagnosis import vibration as vb
from gear_analysis.diagnosis.pipeline import AnalysisSettings
from gear_analysis.dsp.tsa import TsaResult
from gear_analysis.io.blocks import rig_signals_from_block
from gear_rig.contract.truth import NominalGearing

from dataset_script import load_dataset_script

ROOT = Path(__file__).resolve().parents[1]


def dataset_script():
    """``scripts/make_vibration_dataset.py`` as a module (its ``simulate``, ``tune_vibration``)."""
    return load_dataset_script()


def test_fold_order_is_the_sample_count_per_revolution_modulo_the_teeth():
    # set A case 182: fs / f_1 = 2121.983 samples per revolution, 21 teeth = 21 x 101 + 0.983
    assert vb.alias_fold_order(2121.983, 21) == pytest.approx(0.983, abs=1e-9)
    assert vb.alias_fold_offset(2121.983, 21) == pytest.approx(0.017, abs=1e-9)
    # the image side: 27.3 of 28 is order -0.7 of the next harmonic, 0.3 from its order -1
    assert vb.alias_fold_order(28 * 257 + 27.3, 28) == pytest.approx(27.3, abs=1e-9)
    assert vb.alias_fold_offset(28 * 257 + 27.3, 28) == pytest.approx(0.3, abs=1e-9)
    # the direction of rotation does not matter (a speed's sign)
    assert vb.alias_fold_offset(-2121.983, 21) == vb.alias_fold_offset(2121.983, 21)


def _revolutions(rng, *, z, n, n_rev, n_ch, fold=None, fold_amp=0.0, pm=0.0, noise=0.0):
    """(R, n, C) TSA revolutions of 6 mesh harmonics of ``z`` teeth.

    ``fold``: a line at order ``h z + fold`` beside every harmonic ``h`` (the sampling fold,
    not synchronous unless ``fold`` is an integer), amplitude ``fold_amp`` of the carrier;
    ``pm``: a once-per-turn PM of ``h pm`` rad at harmonic ``h`` (a synchronous modulation).
    """
    out = np.empty((n_rev, n, n_ch))
    gains = np.linspace(0.6, 1.4, n_ch)
    for r in range(n_rev):
        phi = 2 * np.pi * (r + np.arange(n) / n)         # the shaft angle over the window
        x = np.zeros(n)
        for h in range(1, 7):
            x += np.cos(h * z * phi + h * pm * np.cos(phi))
            if fold is not None:
                x += fold_amp * np.cos((h * z + fold) * phi + 0.7 * h)
        out[r] = x[:, None] * gains + noise * rng.standard_normal((n, n_ch))
    return out


def _features(revs, z, samples_per_rev):
    res = TsaResult(average=revs.mean(axis=0), angle_rad=2 * np.pi * np.arange(revs.shape[1])
                    / revs.shape[1], revolutions=revs, revolution_index=np.arange(revs.shape[0]),
                    direction=1, mean_shaft_frequency_hz=1.0)
    f, _ = vb.vibration_features(res, n_teeth=z, own_channels=[0, 1])
    return dataclasses.replace(f, alias_fold_offset=vb.alias_fold_offset(samples_per_rev, z))


_RULE = vb.VibrationThresholds(index_modulation=0.08, index_snr=8.0, runout_sideband_1=math.inf,
                               source='test', order1_log10p=4.9, tooth_log10p=4.0,
                               runout_am_pm_amplitude=0.67, order1_per_harmonic=True)


def test_a_fold_next_to_order_1_reads_as_modulation_and_the_guard_takes_it_out():
    # A non-synchronous line at order h Z + 0.983 (case 182's fold) of 0.3 % of the carrier,
    # over 10 revolutions: it turns by 0.17 cycles, leaks sinc(0.17) = 95 % into order 1 and
    # the order-1 tests read it as a once-per-turn modulation far beyond p = 1e-4.
    rng = np.random.default_rng(5)
    z, spr = 21, 21 * 101 + 0.983
    revs = _revolutions(rng, z=z, n=512, n_rev=10, n_ch=4, fold=0.983, fold_amp=3e-3,
                        noise=0.02)
    f = _features(revs, z, spr)
    assert f.order1_harmonic_log10p > 10.0 and f.tooth_log10p < 4.0
    assert vb.classify_vibration(f, _RULE).fault != 'healthy'
    guarded = dataclasses.replace(_RULE, alias_guard=0.5)
    assert vb.alias_fold_guarded(f, 0.5)                        # 0.017 < 0.5 / 10
    assert vb.classify_vibration(f, guarded).fault == 'healthy'


def test_the_guard_leaves_a_true_once_per_turn_modulation_alone_away_from_the_fold():
    # A synchronous 2 mrad once-per-turn PM (a run-out's order-1 mesh phase) with the fold far
    # from order 1 (the same speed's 2121.983 samples on 25 teeth: order 21.983, 2.017 from the
    # image order Z - 1 = 24):
    # the guard changes nothing, the verdict is the unguarded one and it is a detection
    rng = np.random.default_rng(6)
    z, spr = 25, 2121.983
    revs = _revolutions(rng, z=z, n=512, n_rev=10, n_ch=4, pm=2e-3, noise=0.02)
    f = _features(revs, z, spr)
    assert f.alias_fold_offset == pytest.approx(2.017, abs=1e-9)
    assert not vb.alias_fold_guarded(f, 0.5)
    plain = vb.classify_vibration(f, _RULE)
    guarded = vb.classify_vibration(f, dataclasses.replace(_RULE, alias_guard=0.5))
    assert plain.fault != 'healthy' and guarded == plain
    # a fold 0.06 from order 1 over 10 revolutions (0.6 cycles) is outside the guard of 0.5
    assert not vb.alias_fold_guarded(dataclasses.replace(f, alias_fold_offset=0.06), 0.5)
    assert vb.alias_fold_guarded(dataclasses.replace(f, alias_fold_offset=0.04), 0.5)
    # unknown sample rate (NaN) or the guard off: never guarded
    assert not vb.alias_fold_guarded(dataclasses.replace(f, alias_fold_offset=math.nan), 0.5)
    assert not vb.alias_fold_guarded(dataclasses.replace(f, alias_fold_offset=0.0), 0.0)


def test_the_guard_takes_no_true_verdict_of_noise_away_and_adds_no_false_alarm():
    # Seeded noise records with the fold *on* order 1 (offset 0, every target guarded): the
    # guarded rule can only say healthy where the order-1 terms decided; 200 records of pure
    # noise give no false alarm either way at p = 1e-4 per test (expected 0.02 per 200 x 2
    # tests; the tooth-wise and sideband terms are not guarded).
    rng = np.random.default_rng(7)
    z = 21
    guarded_rule = dataclasses.replace(_RULE, alias_guard=0.5)
    flagged = 0
    for _ in range(200):
        revs = _revolutions(rng, z=z, n=512, n_rev=10, n_ch=4, noise=0.05)
        f = _features(revs, z, 21 * 101 + 1.0)
        assert f.alias_fold_offset == pytest.approx(0.0, abs=1e-9)
        g = vb.classify_vibration(f, guarded_rule)
        assert g.runout_score == 0.0
        flagged += g.fault != 'healthy' or vb.classify_vibration(f, _RULE).fault != 'healthy'
    assert flagged == 0


def test_a_simulated_run_carries_its_fold_offset():
    # gear_sim through the measured chain: 21/37 at case 182's speed, healthy. The feature is
    # (fs / f_shaft) mod Z from the tachometer's mean shaft rate: 75 kHz / (2121.0 rpm / 60) =
    # 2121.641 samples per revolution of shaft 1, 21 x 101 + 0.641 (offset 0.359); shaft 2
    # turns 21 / 37 as fast: 3738.13 = 37 x 101 + 1.13 (offset 0.129). The tachometer's mean
    # rate over the window agrees with the commanded one: measured 5e-5 and 8e-4 samples off
    # (2e-8 and 2e-7 relative); tolerance 0.005 samples (1.3e-6 relative, the steady state's
    # speed ripple over 10 revolutions is smaller).
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config

    rpm, torque = 2121.0, 37.0
    cfg = load_config(ROOT / 'config' / 'table1_rig.yaml', [
        'gears.n_teeth_1=21', 'gears.n_teeth_2=37', f'operating.output_torque_n_m={torque}',
        f'operating.input_speed_rad_s={rpm * 2 * math.pi / 60}'])
    st = RigStepper(cfg)
    fs = st.sample_rate_hz
    signals = rig_signals_from_block(st.advance(int(fs * 14 / (rpm / 60))),
                                     output_torque_n_m=torque,
                                     input_speed_rad_s=rpm * 2 * math.pi / 60)
    d = sources.analyze_vibration(signals, NominalGearing(21, 37, cfg.gears.module_m,
                                                          cfg.gears.pressure_angle_rad),
                                  settings=AnalysisSettings(window_revolutions=10,
                                                            vibration_window_revolutions=10))
    offsets = {g.target: g.features()['alias_fold_offset'] for g in d.gears}
    spr1 = fs / (rpm / 60)
    assert offsets['gear_1'] == pytest.approx(vb.alias_fold_offset(spr1, 21), abs=0.005)
    assert offsets['gear_2'] == pytest.approx(vb.alias_fold_offset(spr1 * 37 / 21, 37),
                                             abs=0.005)
    assert {g.target: g.fault for g in d.gears} == {'gear_1': 'healthy', 'gear_2': 'healthy'}


def test_a_simulated_runout_the_coherent_test_misses_is_found_per_harmonic(monkeypatch):
    # gear_sim through the measured chain, set A case 114 of the labelled set (28/28, 1471 rpm,
    # 23 N m, 0.5 m/s^2 accelerometer noise, 6.7 um run-out of gear 2; the dataset script's
    # overrides and its fixed torque grid of the mesh tables). Measured in the labelled set
    # (FEATURES_VERSION 16: the point mesh reading, the coherent test over 6 harmonics, no line
    # fit, pinned here): coherent order1_log10p 2.69 (below the false-alarm level 4: the rule
    # before vib9 read it healthy), order1_harmonic_log10p 29.8, am_pm_amplitude 3.55, no
    # tooth-wise modulation. The shipped rule since vib11 (the rig file's step-averaged reading,
    # every passband harmonic, the bearing lines fitted; FEATURES_VERSION 17) reads it run-out
    # with the coherent test alone: 18.66 in the labelled set. The runs are seeded
    # (deterministic); the tolerances cover floating-point differences only.
    mvd = dataset_script()
    case = {'id': 114, 'seed_set': 20261216, 'z1': 28, 'z2': 28, 'label': 'runout',
            'torque_n_m': 23.006541700289482, 'speed_rad_s': 154.08702495256637,
            'accelerometer_noise_m_s2': 0.5, 'seed': 1476761157,
            'faults': {'gear_1': {}, 'gear_2': {'runout_eccentricity_m': 6.706021642287944e-06,
                                                'runout_angle_rad': 3.4095140344721684}},
            'kinds': {}}
    signals, geometry = mvd.simulate(case)
    d = sources.analyze_vibration(signals, geometry,
                                  settings=AnalysisSettings(window_revolutions=10,
                                                            vibration_window_revolutions=10))
    (g,) = d.gears
    assert g.features()['order1_log10p'] == pytest.approx(18.66, abs=0.3)   # shipped (vib11)
    assert g.fault == 'runout'
    with monkeypatch.context() as mp:             # the model and rule of FEATURES_VERSION 16
        load = mvd.load_case_config
        mp.setattr(mvd, 'load_case_config', lambda c, first=(): load(
            c, first=tuple(first) + ('simulation.mesh_antialias=point',)))
        mp.setattr(vb, 'MESH_WIDE_HARMONICS', 6)
        mp.setattr(vb, 'LINE_FIT_HARMONICS', 0)
        signals, geometry = mvd.simulate(case)
        d = sources.analyze_vibration(signals, geometry,
                                      settings=AnalysisSettings(window_revolutions=10,
                                                                vibration_window_revolutions=10))
    (g,) = d.gears
    f = g.features()
    assert f['order1_log10p'] == pytest.approx(2.69, abs=0.05)
    assert f['order1_harmonic_log10p'] == pytest.approx(29.8, abs=0.5)
    assert f['tooth_log10p'] < 1.0 and f['alias_fold_offset'] > 1.0
    # the coherent test of FEATURES_VERSION 16 misses it; vib9's per-harmonic rule found it
    assert vb.classify_vibration(vb.VibrationFeatures(**f)).fault == 'healthy'
    per_harmonic = dataclasses.replace(vb.VIBRATION_CALIBRATED, order1_log10p=4.881,
                                       order1_per_harmonic=True, alias_guard=0.0)
    assert vb.classify_vibration(vb.VibrationFeatures(**f), per_harmonic).fault == 'runout'


def test_the_tuner_takes_the_guarded_targets_order_1_evidence_as_zero():
    # scripts/make_vibration_dataset.tune_vibration: the order-1 floor is 1.05 x the largest
    # healthy value the rule reads. Ten healthy targets with per-harmonic values 0.4-4.0 and one
    # more at 13.3 whose fold is 0.017 from order 1 (set A case 182 on the verlet_mm model), and
    # ten run-outs at 7-8.8: with the guard at 0.5 (the tuner's default is 0, off) the floor
    # is 1.05 x 4.0 = 4.2 and every target is right; without it 1.05 x 13.3 and the run-outs
    # read healthy.
    mvd = dataset_script()
    base = dict(carrier_rms_m_s2=1.0, modulation_ratio=0.005, sideband_1_ratio=0.005,
                tooth_wise_ratio=1.0, sideband_snr=1.0, am_order1=0.0, pm_order1_rad=0.0,
                pm_tooth_wise_rad=0.0, demod_harmonic=1, n_revolutions=10, tooth_log10p=0.5,
                am_pm_amplitude=3.0, order1_log10p=0.5, alias_fold_offset=3.0)
    rows = []

    def add(lab, **kw):
        f = vb.VibrationFeatures(**{**base, **kw})
        rows.append({'vibration': {'gear_1': f.as_dict()}, 'truth': {'gear_1': lab},
                     'id': len(rows)})
    for i in range(10):
        add('healthy', order1_harmonic_log10p=0.4 * (i + 1))
        add('runout', order1_harmonic_log10p=7.0 + 0.2 * i)
    add('healthy', order1_harmonic_log10p=13.3, alias_fold_offset=0.017)
    assert mvd.ALIAS_GUARD == 0.0
    guarded = mvd.tune_vibration(rows, 'harmonics', alias_guard=0.5)
    assert guarded.alias_guard == 0.5
    assert guarded.order1_log10p == pytest.approx(1.05 * 4.0, abs=1e-3)
    assert [vb.classify_vibration(mvd._feat(r['vibration']['gear_1']), guarded).fault
            for r in rows] == [r['truth']['gear_1'] for r in rows]
    plain = mvd.tune_vibration(rows, 'harmonics', alias_guard=0.0)
    assert plain.alias_guard == 0.0 and plain.order1_log10p >= 1.05 * 13.3 - 1e-3
    assert {vb.classify_vibration(mvd._feat(r['vibration']['gear_1']), plain).fault
            for r in rows} == {'healthy'}
