#!/usr/bin/env python3
r"""Labelled set for the *measured* rig: vibration and LTE-from-measured-encoders verdicts.

Simulates short runs with ``gear_sim`` through the measured sensor chain (accelerometers with DAQ,
quadrature encoders with graduation error and eccentricity, tachometers) over three gear pairs
(28/28, 25/31, 21/37), input speed 600-3000 rpm (both directions), torque 10-150 N m
(log-uniform), fault amplitudes 2-15 um (log-uniform) on either gear: eq. 3 with 1-3 harmonics,
per-tooth tables (1-3 displaced teeth, a local pitch defect: an index error), run-out, combined
faults, and healthy runs; accelerometer noise 0.05, 0.5 or 2 m/s^2.

Every run is analysed exactly as a bag is, by
:func:`gear_analysis.diagnosis.sources.analyze_vibration` (tachometer order tracking) and
:func:`gear_analysis.diagnosis.pipeline.analyze` on the *measured* encoders. Labels are per
target (per gear; per pair for 1:1). The features and the LTE TSA records are cached as JSON
under ``--cache`` (outside git), so the rules can be re-tuned without simulating again.

``--seed A --tune`` tunes the vibration constants on a seeded half of set A and prints the
confusion matrices of both sources on the other half; ``--holdout-seed B`` adds an
independently seeded set B. Usage::

    nice -n 10 .venv/bin/python scripts/make_vibration_dataset.py --cases 240 --jobs 2 \\
        --holdout-seed 777 --holdout-cases 120 --tune
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / p) for p in ('gear_analysis', 'gear_sim', 'gear_rig')]

from gear_analysis.diagnosis.classifier import FAULTS, classify, fault_label  # noqa: E402
from gear_analysis.diagnosis.features import (NESTED_GAIN_FLOOR_MULTIPLE,  # noqa: E402
                                              lte_features, tooth_residuals)
from gear_analysis.diagnosis.pipeline import (AnalysisSettings, RigSignals,  # noqa: E402
                                              nominal_mesh_force_n)
from gear_analysis.io.blocks import rig_signals_from_block  # noqa: E402
from dataset_cases import add_runout, load_case_config, log_uniform  # noqa: E402
from gear_analysis.diagnosis import sources  # noqa: E402
from gear_analysis.diagnosis import vibration as vb  # noqa: E402
from gear_analysis.diagnosis.thresholds import CALIBRATED, ClassifierThresholds  # noqa: E402
from gear_rig.contract.truth import NominalBearings, NominalGearing, bearing_kinematics  # noqa: E402,E501

PAIRS = ((28, 28), (25, 31), (21, 37))
LABEL_WEIGHTS = {'healthy': 0.25, 'index_error': 0.35, 'runout': 0.25, 'index_error+runout': 0.15}
#: the LTE source's window [input-shaft revolutions] (``--window``; a case's ``window``)
WINDOW = 10
#: the vibration source's window [input-shaft revolutions] (``--vibration-window``; a case's
#: ``vibration_window``, absent: the case's ``window``), the analysis' default
VIBRATION_WINDOW = AnalysisSettings.vibration_window_revolutions
#: bumped when the vibration features or the simulated model change (cached runs of an older
#: version are redone); 4: the run-out mesh phase of the dynamic model (issue 9); 5: the
#: mesh-wide AM/PM tests on every accelerometer channel (``vibration.mesh_modulation``); 6:
#: without the tooth-wise orders the other shaft shares (``vibration.tooth_orders``); 7: the
#: mesh-wide weights from the scatter pooled over the orders; 8: the per-harmonic order-1 tests
#: over the whole passband (``vibration.harmonic_order1_log10p``, ``order1_harmonic_log10p``);
#: 9: ``am_pm_amplitude`` weighted by order 1's own scatter; 10: the mesh-wide weights from the
#: median of the scatter over the orders (``vibration.WEIGHT_POOL``); 11: the LTE targets'
#: per-revolution tooth residuals (``features.tooth_residuals``) kept with their records; 12:
#: the LTE from the encoders less their aliased quantisation lines
#: (``pipeline.remove_quantisation_beats``); 13: the mesh tables read on a C1 grid 8x finer
#: (``simulation.mesh_table_refinement``, issue 9's step fold, fold8), merged with 12; (14: the
#: verlet_mm default, reverted); 15: the aliasing-fold offset ``alias_fold_offset`` (vib9);
#: 16: the bearings' ball-pass lines left out of the modulation tests (``NominalGearing.
#: bearings`` from the case's configuration, ``vibration.bearing_modulation_orders``, bpf9)
#: (vib11's bearing-line fit, ``--line-fit-harmonics``, is a feature variant with its own cache
#: entries; off, the features are those of 16)
#: 17: the rig file's step-averaged mesh reading, every passband harmonic in the mesh-wide
#: tests, the bearings' lines fitted (vib11's variant S1)
#: (vib13's order-1 AM axis, ``--am-axis``, is a feature variant with its own cache entries -
#: give it its own ``--cache``; off, the features are those of 17)
FEATURES_VERSION = 17


def _index_fault(rng, z: int) -> dict:
    amp = log_uniform(rng, 2e-6, 15e-6)
    if rng.random() < 0.35:                      # a local pitch defect: 1-3 displaced teeth
        table = [0.0] * z
        first = int(rng.integers(0, z))
        for j in range(int(rng.integers(1, 4))):
            table[(first + j) % z] = amp * float(rng.choice([-1.0, 1.0]))
        return {'index_error_left_table_m': table, 'index_error_right_table_m': table,
                'kind': 'table'}
    n = int(rng.integers(1, 4))
    amps = [amp] + [float(rng.uniform(0.2, 0.6)) * amp for _ in range(n - 1)]
    return {'index_error_amplitudes_m': amps,
            'index_error_reference_tooth': int(rng.integers(1, z + 1)),
            'index_error_phase_rad': float(rng.uniform(-math.pi, math.pi)), 'kind': f'eq3x{n}'}


def make_cases(n: int, seed: int) -> list[dict]:
    """``n`` case descriptions (seeded), pairs in turn."""
    rng = np.random.default_rng(seed)
    cases = []
    for i in range(n):
        z1, z2 = PAIRS[i % len(PAIRS)]
        label = str(rng.choice(list(LABEL_WEIGHTS), p=list(LABEL_WEIGHTS.values())))
        rpm = float(rng.uniform(600.0, 3000.0))
        case = {'id': i, 'seed_set': seed, 'z1': z1, 'z2': z2, 'label': label,
                'torque_n_m': log_uniform(rng, 10.0, 150.0),
                'speed_rad_s': float(rng.choice([-1.0, 1.0]) * rpm * 2 * math.pi / 60.0),
                'accelerometer_noise_m_s2': float(rng.choice([0.05, 0.5, 2.0])),
                'seed': int(rng.integers(1, 2**31 - 1)), 'faults': {'gear_1': {}, 'gear_2': {}},
                'kinds': {}, 'features_version': FEATURES_VERSION}
        if 'index_error' in label:
            gear = f'gear_{int(rng.integers(1, 3))}'
            f = _index_fault(rng, z1 if gear == 'gear_1' else z2)
            case['kinds'][gear] = f.pop('kind')
            case['faults'][gear].update(f)
        if 'runout' in label:
            add_runout(rng, case)
        cases.append(case)
    return cases


def target_labels(case: dict) -> dict:
    """Truth per target: per gear, or the pair's union for 1:1."""
    def flags(f):
        return ('index_error_amplitudes_m' in f or 'index_error_left_table_m' in f,
                'runout_eccentricity_m' in f)
    g1, g2 = flags(case['faults']['gear_1']), flags(case['faults']['gear_2'])
    if case['z1'] == case['z2']:
        return {'pair': fault_label(g1[0] or g2[0], g1[1] or g2[1])}
    return {'gear_1': fault_label(*g1), 'gear_2': fault_label(*g2)}


_TABLES: dict = {}


def simulate(case: dict) -> tuple[RigSignals, NominalGearing]:
    """Run the measured rig for one case; signals as the bag reader builds them."""
    from gear_sim.dynamics.stepper import RigStepper

    first = [f'gears.n_teeth_1={case["z1"]}', f'gears.n_teeth_2={case["z2"]}']
    if 'substeps' in case:             # integration steps per output sample (see --substeps)
        first.append(f'simulation.substeps_per_sample={int(case["substeps"])}')
    if 'mesh_table_refinement' in case:    # 1: the linear table reading before the C1 grid
        first.append(f'simulation.mesh_table_refinement={int(case["mesh_table_refinement"])}')
    if 'mesh_antialias' in case:           # point: the mesh reading before FEATURES_VERSION 17
        first.append(f'simulation.mesh_antialias={case["mesh_antialias"]}')
    cfg = load_case_config(case, first=tuple(first))
    key = (case['z1'], case['z2'])
    if key not in _TABLES:
        # The mesh tables depend on the gears only; one fixed torque grid per pair, so that a
        # case's result does not depend on which case a worker process happened to run first.
        from gear_sim.dynamics.stepper import TABLE_TORQUES_N_M
        from gear_sim.mesh.quasistatic import build_mesh_tables
        _TABLES[key] = build_mesh_tables(cfg, np.array(sorted(TABLE_TORQUES_N_M)))
    stepper = RigStepper(cfg, mesh_tables=_TABLES[key])
    fs = stepper.sample_rate_hz
    shaft_hz = abs(case['speed_rad_s']) / (2 * math.pi)
    n = int(math.ceil(fs * (max(_windows(case)) + 4) / shaft_hz))
    # measured encoders, accelerometers (with their clip flags) and tachometers, as from a bag
    signals = rig_signals_from_block(stepper.advance(n), output_torque_n_m=case['torque_n_m'],
                                     input_speed_rad_s=case['speed_rad_s'])
    # the bearings as the configuration names them (one section for both shafts, as the
    # GroundTruth's config_yaml gives them to the analyser: truth.gearing_from_config_yaml)
    kin = bearing_kinematics(dataclasses.asdict(cfg.bearings))
    geometry = NominalGearing(case['z1'], case['z2'], cfg.gears.module_m,
                              cfg.gears.pressure_angle_rad, NominalBearings(kin, kin))
    return signals, geometry


def _windows(case: dict) -> tuple[int, int]:
    """The (LTE, vibration) windows of a case [input-shaft revolutions]."""
    w = int(case.get('window', WINDOW))
    return w, int(case.get('vibration_window', w))


def head_of_run(signals: RigSignals, revolutions: float, shaft_hz: float) -> RigSignals:
    """The first ``revolutions`` [1] of a run (``shaft_hz`` [Hz]): what a run of that length had.

    The LTE source reads the run as every set before vib12 simulated it, ``window + 4``
    revolutions, when the vibration source's longer window makes the run longer: its trailing
    window then sits where it did, and its figures stay those the LTE constants were tuned on
    (the same samples: the stepper's output does not depend on how far it is advanced).
    """
    n = int(math.ceil(signals.fs_hz * revolutions / shaft_hz))
    if n >= signals.n_samples:
        return signals
    cut = {name: getattr(signals, name)[:n] for name in (
        'sample_index', 'theta_1_rad', 'theta_2_rad', 'lte_rad', 'vibration', 'accelerometers',
        'accelerometer_clip_flags') if getattr(signals, name) is not None}
    t_end = signals.start_time_s + (n - 1) / signals.fs_hz   # a pulse after the last sample
    # is not seen by a run that ends there
    tach = {shaft: (np.asarray(t)[np.asarray(t) <= t_end], np.asarray(k)[np.asarray(t) <= t_end])
            for shaft, (t, k) in signals.tach.items()}
    return dataclasses.replace(signals, tach=tach, **cut)


def split_halves(set_a: list[dict], n_cases: int, seed: int) -> tuple[list[dict], list[dict]]:
    """The tuning and held-out halves of set A (``n_cases`` cases of seed ``seed``), by case id.

    The ids are drawn over all the cases of the set, so a case the simulator cannot do leaves
    its own half one shorter and moves no other case to the other half (the split once
    permuted the cases that ran, and one case that became simulable reshuffled both halves).
    """
    tune_ids = set(np.random.default_rng(seed + 1).permutation(n_cases)[: n_cases // 2].tolist())
    return ([r for r in set_a if r['id'] in tune_ids],
            [r for r in set_a if r['id'] not in tune_ids])


def run_case(args) -> dict:
    """Simulate and analyse one case (cached as JSON)."""
    case, cache = args
    path = Path(cache) / f'set{case["seed_set"]}_case_{case["id"]:04d}.json'
    if path.exists():
        cached = json.loads(path.read_text())
        # a run whose simulation or analysis raised is redone (either may have changed since:
        # a steady window that the stationarity check of an older version refused, an initial
        # equilibrium an older stepper did not find)
        if (all(cached.get(k) == v for k, v in case.items()) and 'sim_error' not in cached
                and 'lte_error' not in cached and 'vibration_error' not in cached):
            return cached
    t0 = time.perf_counter()
    try:
        signals, geometry = simulate(case)
    except Exception as exc:                      # a run the simulator cannot do: left out
        out = dict(case)
        out.update(sim_error=f'{type(exc).__name__}: {exc}', truth=target_labels(case),
                   sim_wall_s=time.perf_counter() - t0, vib_wall_s=0.0)
        path.write_text(json.dumps(out))
        return out
    t_sim = time.perf_counter() - t0
    w_lte, w_vib = _windows(case)
    settings = AnalysisSettings(window_revolutions=w_lte, vibration_window_revolutions=w_vib)
    out = dict(case)
    out['sim_wall_s'] = t_sim
    out['truth'] = target_labels(case)
    t0 = time.perf_counter()
    try:
        d = sources.analyze_vibration(signals, geometry, settings=settings)
        out['vibration'] = {g.target: g.features() for g in d.gears}
    except Exception as exc:                      # recorded, counted as a miss
        out['vibration_error'] = f'{type(exc).__name__}: {exc}'
    out['vib_wall_s'] = time.perf_counter() - t0
    if case.get('lte_samples') == 'head':
        # the LTE's trailing window where a run of window + 4 revolutions had it (head_of_run)
        signals = head_of_run(signals, w_lte + 4, abs(case['speed_rad_s']) / (2 * math.pi))
    try:
        d = sources.diagnose(signals, geometry, source='lte', settings=settings,
                             keep_products=True).by_source['lte']
        out['lte'] = {}
        for t, r in d.products.lte_tsa.items():
            z = case['z1'] if t in ('pair', 'gear_1') else case['z2']
            out['lte'][t] = {'record': r.average.tolist(), 'n_teeth': z,
                             'tooth_revolutions': tooth_residuals(r.revolutions, z).tolist()}
    except Exception as exc:
        out['lte_error'] = f'{type(exc).__name__}: {exc}'
    path.write_text(json.dumps(out))
    return out


# ------------------------------------------------------------------------------ evaluation
def vib_verdicts(r: dict, th: vb.VibrationThresholds) -> dict:
    """Vibration verdict per target of a cached case."""
    out = {}
    for target in r['truth']:
        f = r.get('vibration', {}).get(target)
        if f is None:
            out[target] = 'error'
            continue
        feats = _feat(f)
        out[target] = vb.classify_vibration(feats, th).fault
    return out


#: the staircase part of the sidebands in the phase the mesh line gives it (``features.
#: lte_features(coherent=True)``, shipped); ``--incoherent-staircase``: its modulus (the rule
#: before)
COHERENT_STAIRCASE = True

#: floor multiple at which orders 2 and 3 measure the staircase gain for the nested run-out
#: split (``features.lte_features(nested_multiple=...)``, lte10, shipped);
#: ``--nested-multiple inf``: never (the run-out estimate before)
NESTED_MULTIPLE = NESTED_GAIN_FLOOR_MULTIPLE


def _lte_feats(r: dict, target: str, th: ClassifierThresholds):
    rec = r.get('lte', {}).get(target)
    if rec is None:
        return None
    g = NominalGearing(r['z1'], r['z2'], 3.175e-3, 0.3490658503988659)
    return lte_features(np.asarray(rec['record']), n_teeth=rec['n_teeth'],
                        base_radius_1_m=g.base_radius_m(1), staircase_gain=th.gain,
                        floor_factor=th.floor_factor,
                        mesh_force_n=nominal_mesh_force_n(r['torque_n_m'], g),
                        coherent=COHERENT_STAIRCASE,
                        tooth_revolutions=rec.get('tooth_revolutions'),
                        tooth_floor_factor=th.tooth_floor_factor,
                        nested_multiple=NESTED_MULTIPLE)


def lte_verdicts(r: dict, th: ClassifierThresholds = CALIBRATED) -> dict:
    """LTE (measured encoders) verdict per target."""
    out = {}
    for target in r['truth']:
        f = _lte_feats(r, target, th)
        out[target] = 'error' if f is None else classify(f, th).fault
    return out


def tune_lte(tune: list[dict], gain_fractions=None, index_rule: str = 'load',
             tooth_floor_factors=None) -> ClassifierThresholds:
    """The LTE rule's constants, by the steps of ``make_classifier_dataset.calibrate``.

    Per target with its own tooth count; ``tooth_um``, ``index_ratio``, ``index_gain_fraction``
    and ``runout_fraction`` by grid search, for every ``floor_factor`` of
    :data:`FLOOR_FACTORS` (the multiple of the sideband floor taken off the sidebands). The best
    tuning accuracy wins; among the settings that reach it (the tuning half cannot tell them
    apart by accuracy), the one of the largest classification margin (:func:`margin_key`:
    max-min, as a support-vector machine chooses its boundary), so that the tuning targets'
    scores lie as far from the threshold 1 as the grid allows. ``gain_fractions``: the
    ``index_gain_fraction`` grid (default :data:`GAIN_FRACTIONS`). The same for every
    ``tooth_floor_factor`` of ``tooth_floor_factors`` (default :data:`TOOTH_FLOOR_FACTORS`:
    the standard errors of the revolutions' tooth residuals taken off the tooth step).

    ``index_rule``: ``'load'`` (default) puts ``index_load_fraction`` on the grid in place of
    ``index_ratio``: the staircase threshold of each target is that fraction of the
    quasi-static staircase gain at its nominal mesh force (``load_kappa``, fitted by
    ``scripts/staircase_load_gain.py``); ``index_ratio``, then only the fallback for a window
    of unknown torque, is the best fixed ratio at the chosen point (largest margin among the
    best). ``'fixed'``: the one fixed ``index_ratio`` for every load (the rule before).
    """
    grid = GAIN_FRACTIONS if gain_fractions is None else np.asarray(gain_fractions, dtype=float)
    tooth_factors = TOOTH_FLOOR_FACTORS if tooth_floor_factors is None else tooth_floor_factors
    best = None
    for tooth_floor_factor in tooth_factors:
        for floor_factor in FLOOR_FACTORS:
            acc, key, th = _tune_lte_at(tune, floor_factor, grid, index_rule,
                                        tooth_floor_factor)
            if best is None or acc > best[0] + 1e-12 or (abs(acc - best[0]) <= 1e-12
                                                         and key > best[1]):
                best = (acc, key, th)
    return best[2]


def margin_key(margins: np.ndarray) -> tuple:
    """Leximin key of a setting's decision margins (larger is better).

    ``margins`` are ``|ln score|`` of the correctly made decisions (index and run-out of every
    tuning target; a score >= 1 means detected, so ``|ln score|`` is the factor by which the
    thresholds behind it would have to move to flip it, in log units, the same for every
    constant). The key compares the smallest margin first, then the next smallest, and so on
    (the hard margin of a support-vector machine, with its ties broken by the next-closest
    decisions), over the :data:`MARGIN_TERMS` smallest, rounded to 1e-9 so that rounding noise
    does not decide.
    """
    return tuple(np.round(np.sort(margins)[:MARGIN_TERMS], 9))


def max_margin_point(acc, idx_score, ok_i, ro_score, ok_r) -> tuple[tuple, tuple]:
    """``(margin key, (i_r, i_f, i_t, i_g))`` of the largest-margin point of the best accuracy.

    ``acc`` has shape ``(r, f, t, g)``; ``idx_score`` and ``ok_i`` (index score, decision
    correct) ``(r, g, t, n)``; ``ro_score`` and ``ok_r`` ``(f, n)``, for ``n`` targets.
    """
    with np.errstate(divide='ignore'):
        m_i = np.abs(np.log(idx_score))
        m_r = np.abs(np.log(ro_score))
    key, pick = None, None
    for i_r, i_f, i_t, i_g in zip(*np.nonzero(acc > acc.max() - 1e-12)):
        k = margin_key(np.concatenate((m_i[i_r, i_g, i_t][ok_i[i_r, i_g, i_t]],
                                       m_r[i_f][ok_r[i_f]])))
        if key is None or k > key:
            key, pick = k, (int(i_r), int(i_f), int(i_t), int(i_g))
    return key, pick


#: margins compared by :func:`margin_key` (the closest targets; beyond these, equal)
MARGIN_TERMS = 64


#: ``index_gain_fraction`` values tried by :func:`_tune_lte_at` (``inf``: the test off)
GAIN_FRACTIONS = np.concatenate(([math.inf], np.geomspace(1.5, 0.4, 23)))

#: floor factors tried by :func:`tune_lte` (ascending: a tie goes to the later, larger one)
FLOOR_FACTORS = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0)


#: ``tooth_floor_factor`` values tried by :func:`tune_lte` (0: the plain tooth step, shipped;
#: ``--tooth-floor-factors 0,1,1.5,2,2.5,3`` tries the tooth step less that many standard
#: errors of its revolution scatter: measured, not shipped, docs/analysis.md Calibration)
TOOTH_FLOOR_FACTORS = (0.0,)

#: ``tooth_min_t`` of the tuned rule: fixed, not tuned (a tooth step must stand this many
#: standard errors out of its revolution scatter; the tuning half alone would put it at
#: 0.6-2.1, docs/analysis.md Calibration); ``--tooth-min-t 0`` turns the test off
TOOTH_MIN_T = 4.0

#: ``index_load_fraction`` values tried by :func:`_tune_lte_at` (the ``'load'`` rule)
LOAD_FRACTIONS = np.geomspace(0.2, 2.0, 55)


def _tune_lte_at(tune: list[dict], floor_factor: float, gain_fractions: np.ndarray,
                 index_rule: str = 'load', tooth_floor_factor: float = 0.0
                 ) -> tuple[float, tuple, ClassifierThresholds]:
    """Accuracy, margin key (:func:`margin_key`) and constants at one pair of floor factors."""
    if index_rule not in ('load', 'fixed'):
        raise ValueError(f"index_rule must be 'load' or 'fixed', not {index_rule!r}")
    raw = ClassifierThresholds(1.0, 0.0, floor_factor, 1.0, 1.0, 1.0, 0.5, 'raw',
                               tooth_floor_factor=tooth_floor_factor, tooth_min_t=TOOTH_MIN_T)
    rows = [(r, t, lab) for r in tune for t, lab in r['truth'].items()
            if r.get('lte', {}).get(t) is not None]
    labels = [lab for _, _, lab in rows]
    feats = [_lte_feats(r, t, raw) for r, t, _ in rows]
    pure = [(f.mesh_um, f.staircase_ratio) for f, lab in zip(feats, labels)
            if lab == 'index_error' and f.staircase_ratio > 0]
    b, log_a = np.polyfit(np.log([p[0] for p in pure]), np.log([p[1] for p in pure]), 1)
    no_index = [f.staircase_ratio for f, lab in zip(feats, labels) if lab == 'runout']
    with_index = [f.staircase_ratio for f, lab in zip(feats, labels) if 'index_error' in lab]
    index_ratio = (math.sqrt(max(no_index) * min(with_index)) if max(no_index) < min(with_index)
                   else float(np.median(no_index + with_index)))
    th0 = ClassifierThresholds(float(math.exp(log_a)), float(b), floor_factor, index_ratio,
                               0.5, 0.5, 0.5, 'tmp', tooth_floor_factor=tooth_floor_factor,
                               tooth_min_t=TOOTH_MIN_T)
    feats = [_lte_feats(r, t, th0) for r, t, _ in rows]
    healthy_idx = max(f.index_um for f, lab in zip(feats, labels) if lab == 'healthy')
    healthy_ro = max(f.runout_um for f, lab in zip(feats, labels) if lab == 'healthy')
    healthy_tooth = max(f.tooth_step_um for f, lab in zip(feats, labels) if lab == 'healthy')
    # the grid, vectorised: index decision per (ratio, gain fraction, tooth), run-out per frac
    sr = np.array([f.staircase_ratio for f in feats])
    iu = np.array([f.index_um for f in feats])
    ts = np.array([f.tooth_step_um for f in feats])
    # the tooth step's significance term (fixed threshold): the score is the lower of the two
    tt = (np.array([f.tooth_step_t for f in feats]) / TOOTH_MIN_T if TOOTH_MIN_T > 0
          else np.full(len(feats), np.inf))
    kappa = np.array([th0.gain(f.mesh_um) for f in feats])
    load_kappa = np.array([th0.load_kappa(f.mesh_force_n) for f in feats])
    ru = np.array([f.runout_um for f in feats])
    once = np.array([f.once_per_turn_um for f in feats])
    fr = np.divide(ru, once, out=np.zeros_like(ru), where=once > 0)
    truth_i = np.array(['index_error' in lab for lab in labels])
    truth_r = np.array(['runout' in lab for lab in labels])
    index_um, runout_um = max(0.5, 1.2 * healthy_idx), max(0.5, 1.2 * healthy_ro)
    ratios = np.geomspace(1e-3, 0.5, 55)
    fracs = np.linspace(0.05, 0.9, 35)
    teeth = healthy_tooth * np.geomspace(1.2, 3.0, 9)
    # staircase threshold per grid point and target: a fixed ratio, or a fraction of the
    # quasi-static gain at the target's mesh force
    thr = (ratios[:, None] * np.ones_like(sr) if index_rule == 'fixed'
           else LOAD_FRACTIONS[:, None] * load_kappa)                            # (r, n)
    stair = np.maximum(sr / thr[:, None, None, :],
                       sr / (gain_fractions[None, :, None, None] * kappa))       # (r, g, 1, n)
    idx_score = np.maximum(np.minimum(stair, iu / index_um),
                           np.minimum(ts / teeth[None, None, :, None], tt))
    ro_score = np.minimum(ru / runout_um, fr / fracs[:, None])                   # (f, n)
    ok_i = (idx_score >= 1.0) == truth_i                                           # (r, g, t, n)
    ok_r = (ro_score >= 1.0) == truth_r                                            # (f, n)
    acc = np.einsum('rgtn,fn->rftg', ok_i.astype(float), ok_r.astype(float)) / len(labels)
    key, (i_r, i_f, i_t, i_g) = max_margin_point(acc, idx_score, ok_i, ro_score, ok_r)
    if index_rule == 'fixed':
        index_ratio, load_fraction = float(ratios[i_r]), math.inf
    else:
        # the fallback for a window of unknown torque: the best fixed ratio with the rest of
        # the chosen point held, the largest margin among the best
        load_fraction = float(LOAD_FRACTIONS[i_r])
        st = np.maximum(sr / ratios[:, None], sr / (gain_fractions[i_g] * kappa))      # (q, n)
        s_fix = np.maximum(np.minimum(st, iu / index_um), np.minimum(ts / teeth[i_t], tt))
        ok_fix = (s_fix >= 1.0) == truth_i
        a_fix = (ok_fix & ok_r[i_f]).mean(axis=1)
        _, (i_q, _, _, _) = max_margin_point(a_fix[:, None, None, None], s_fix[:, None, None],
                                             ok_fix[:, None, None], ro_score[i_f:i_f + 1],
                                             ok_r[i_f:i_f + 1])
        index_ratio = float(ratios[i_q])
    best = (float(acc[i_r, i_f, i_t, i_g]), ClassifierThresholds(
        th0.staircase_gain, th0.staircase_gain_exponent, floor_factor, index_ratio,
        index_um, runout_um, float(fracs[i_f]), 'tmp', tooth_um=float(teeth[i_t]),
        index_gain_fraction=float(gain_fractions[i_g]), index_load_fraction=load_fraction,
        tooth_floor_factor=tooth_floor_factor, tooth_min_t=TOOTH_MIN_T))
    th = best[1]
    return float(best[0]), key, ClassifierThresholds(
        staircase_gain=round(th.staircase_gain, 4),
        staircase_gain_exponent=round(th.staircase_gain_exponent, 4), floor_factor=floor_factor,
        index_ratio=round(th.index_ratio, 4), index_um=round(th.index_um, 3),
        runout_um=round(th.runout_um, 3), runout_fraction=round(th.runout_fraction, 3),
        source='tuned', tooth_um=round(th.tooth_um, 3),
        index_gain_fraction=round(th.index_gain_fraction, 3),
        index_load_fraction=round(th.index_load_fraction, 4),
        tooth_floor_factor=tooth_floor_factor, tooth_min_t=TOOTH_MIN_T)


def cv_lte(tune: list[dict], *, folds: int = 5, repeats: int = 3, seed: int = 1) -> dict:
    """Seeded k-fold cross-validation of :func:`tune_lte` *within* the tuning half.

    For each structural variant of the rule (the load-following or the fixed index threshold;
    the ``index_gain_fraction`` test in the grid, or off), the tuner runs on ``folds - 1``
    folds and its constants are scored on the fold left out; the same folds for every variant
    (``repeats`` seeded permutations). Returns ``{variant: (correct, targets)}``: a check on
    the margin choice that never looks at the held-out half or set B.
    """
    off = np.array([math.inf])
    variants = {'load-following index threshold, index_gain_fraction in the grid (the tuner)':
                (GAIN_FRACTIONS, 'load'),
                'load-following index threshold, index_gain_fraction off': (off, 'load'),
                'fixed index_ratio, index_gain_fraction off': (off, 'fixed'),
                'fixed index_ratio, index_gain_fraction in the grid': (GAIN_FRACTIONS, 'fixed')}
    out = {}
    for name, (grid, rule) in variants.items():
        rng = np.random.default_rng(seed)
        correct = total = 0
        for _ in range(repeats):
            perm = rng.permutation(len(tune))
            for k in range(folds):
                left = set(perm[k::folds].tolist())
                th = tune_lte([tune[i] for i in range(len(tune)) if i not in left], grid,
                              rule)
                m, _ = confusion([tune[i] for i in sorted(left)], lambda r: lte_verdicts(r, th))
                correct += int(np.trace(m[:, :4]))
                total += int(m.sum())
        out[name] = (correct, total)
    return out


def tune_vibration(tune: list[dict], order1_test: str = 'coherent',
                   alias_guard: float | None = None, split: str | None = None
                   ) -> vb.VibrationThresholds:
    """Tune the vibration constants on the tuning half: best accuracy, no healthy target flagged.

    The mesh-wide rule (issue 9): ``order1_log10p`` and ``tooth_log10p`` are false-alarm
    levels, ``-log10 p``; each grid starts at :data:`FALSE_ALARM_LOG10P` (p = 1e-4 per target)
    or 1.05 x the largest healthy value of the tuning half, whichever is higher, so the
    theoretical false-alarm rate holds where the statistic follows its null distribution and
    the measured one where its tail is heavier. ``index_snr`` is fixed at 8 (a sideband sum 8
    standard errors out of the asynchronous scatter); ``index_modulation`` (strong sidebands:
    index) and ``runout_am_pm_amplitude`` (the AM/PM split of a detected order-1 modulation:
    run-out above, index below) on a grid. The older ``order1_snr``, ``pm_high_z`` and
    sideband-1 run-out terms are off (the mesh-wide terms replace them). On a tie the first
    grid point wins. Documented in docs/analysis.md (Calibration).

    ``order1_test``: ``'harmonics'`` detects the order-1 modulation with
    ``order1_harmonic_log10p`` (the coherent test and one test per passband harmonic,
    Bonferroni; ``order1_per_harmonic`` set; measured, not shipped), ``'coherent'`` (default)
    with ``order1_log10p`` alone (the rule before vib9).

    ``alias_guard`` (default :data:`ALIAS_GUARD`): the aliasing-fold guard of the rule
    (``VibrationThresholds.alias_guard``); the guarded targets' order-1 evidence is taken as 0
    here too, so the order-1 floor is the largest healthy value the rule actually reads.

    ``split`` (default :data:`SPLIT`): the AM/PM split of a detected order-1 modulation,
    ``'axis'`` (``runout_am_axis_rad`` on a grid of -89 to 60 degrees of ``am_axis_angle_rad``,
    vib13, measured, not shipped; -89 degrees reads every one with AM as run-out, as the
    amplitude split's grid floor does) or ``'amplitude'`` (``runout_am_pm_amplitude``, shipped).
    """
    split = SPLIT if split is None else split
    guard = ALIAS_GUARD if alias_guard is None else float(alias_guard)
    o1_name = 'order1_harmonic_log10p' if order1_test == 'harmonics' else 'order1_log10p'
    rows = [(_feat(r['vibration'][t]), lab) for r in tune if 'vibration' in r
            for t, lab in r['truth'].items()]
    snr_thr = 8.0
    feats = [f for f, _ in rows]
    labels = np.array([lab for _, lab in rows])
    truth_i = np.array(['index_error' in lab for lab in labels])
    truth_r = np.array(['runout' in lab for lab in labels])
    healthy = [f for f, lab in rows if lab == 'healthy']

    def arr(name):
        return np.array([getattr(f, name) for f in feats], dtype=float)
    mod, sb_snr = arr('modulation_ratio'), arr('sideband_snr')
    guarded = np.array([vb.alias_fold_guarded(f, guard) for f in feats], dtype=bool)
    o1, tooth, ratio = arr(o1_name), arr('tooth_log10p'), arr('am_pm_amplitude')
    o1 = np.where(guarded, 0.0, o1)
    o1_floor = max(FALSE_ALARM_LOG10P, 1.05 * float(np.max(o1[labels == 'healthy'])))
    t_floor = max(FALSE_ALARM_LOG10P, 1.05 * max(f.tooth_log10p for f in healthy))
    o1_grid = o1_floor * np.geomspace(1.0, 3.0, 12)
    t_grid = t_floor * np.geomspace(1.0, 3.0, 12)
    if split == 'axis':
        # the axis split: run-out where the AM's axis leads the PM by at least the threshold
        # (from -90 degrees up: a tie keeps the split that changes least)
        ang = arr('am_axis_angle_rad')
        ang = np.where(np.isfinite(ang), ang, -0.5 * math.pi)
        ratio_grid = np.radians(np.arange(-89.0, 61.0, 1.0))
        split_rr = (ang[None, :] + 0.5 * math.pi) / (ratio_grid[:, None] + 0.5 * math.pi)
    else:
        ratio_grid = np.geomspace(0.05, 5.0, 40)
        split_rr = ratio[None, :] / ratio_grid[:, None]
    best = None
    for mod_thr in np.geomspace(0.01, 0.3, 25):
        sb = np.minimum(mod / mod_thr, sb_snr / snr_thr)                       # (n,)
        strong = mod / mod_thr
        det = o1[None, :] / o1_grid[:, None]                                   # (o, n)
        tw = tooth[None, :] / t_grid[:, None]                                  # (t, n)
        rr = split_rr                                                          # (q, n)
        o, t, q = det[:, None, None, :], tw[None, :, None, :], rr[None, None, :, :]
        idx = np.maximum(np.maximum(sb, t), np.minimum(o, 1.0 / np.maximum(q, 1e-300)))
        ro = np.minimum(np.minimum(o, q), np.minimum(1.0 / np.maximum(strong, 1e-300),
                                                     1.0 / np.maximum(t, 1e-300)))
        acc = np.mean(((idx >= 1) == truth_i) & ((ro >= 1) == truth_r), axis=-1)   # (o, t, q)
        i, j, k = np.unravel_index(int(np.argmax(acc)), acc.shape)
        if best is None or acc[i, j, k] > best[0] + 1e-12:
            best = (float(acc[i, j, k]), float(mod_thr), float(o1_grid[i]), float(t_grid[j]),
                    float(ratio_grid[k]))
    return vb.VibrationThresholds(
        index_modulation=round(best[1], 5), index_snr=snr_thr, runout_sideband_1=math.inf,
        source='tuned', index_pm_snr=math.inf, index_pm_high_z=math.inf,
        order1_log10p=round(best[2], 3), tooth_log10p=round(best[3], 3),
        runout_am_pm_amplitude=round(best[4], 4) if split != 'axis' else 0.05,
        order1_per_harmonic=order1_test == 'harmonics', alias_guard=guard,
        runout_am_axis_rad=round(best[4], 4) if split == 'axis' else math.inf)


#: false-alarm probability per target and test of the mesh-wide terms, as ``-log10 p``
FALSE_ALARM_LOG10P = 4.0
#: the tuner's AM/PM split of a detected order-1 modulation (``--split``): ``'axis'``, the
#: order-1 AM's axis against the PM (``am_axis_angle_rad``, vib13), or
#: ``'amplitude'``, ``am_pm_amplitude`` (the rule before)
SPLIT = 'amplitude'
#: the tuner's aliasing-fold guard (``VibrationThresholds.alias_guard``, cycles over the
#: window; ``--alias-guard``): off (0), as shipped; the fold it would guard against is the
#: simulator's fixed-step artefact, not a rig's (0.5, the half cycle that
#: ``vibration.tooth_orders`` leaves out for the other shaft's orders, was measured: same figures
#: on the held-out half and sets B, C, two tuning targets fewer)
ALIAS_GUARD = 0.0


def _vibration_variant(mesh_harmonics, scatter_keep, weight_pool=None, line_fit=None,
                       am_axis: bool = False) -> str:
    """Set the mesh-wide test variant; returns its name for the cache ('' if shipped).

    The variant is set in the module constants of ``vibration`` (inherited by the worker
    processes).
    """
    parts = []
    if mesh_harmonics is not None:
        m = None if str(mesh_harmonics) == 'all' else int(mesh_harmonics)
        if m != vb.MESH_WIDE_HARMONICS:
            vb.MESH_WIDE_HARMONICS = m
            parts.append(f'harmonics={mesh_harmonics}')
    if scatter_keep is not None and scatter_keep != vb.SCATTER_KEEP:
        vb.SCATTER_KEEP = float(scatter_keep)
        parts.append(f'scatter_keep={scatter_keep:g}')
    if weight_pool is not None and weight_pool != vb.WEIGHT_POOL:
        vb.WEIGHT_POOL = weight_pool
        parts.append(f'weight_pool={weight_pool}')
    if line_fit is not None and int(line_fit) != vb.LINE_FIT_HARMONICS:
        vb.LINE_FIT_HARMONICS = int(line_fit)
        parts.append(f'line_fit={int(line_fit)}')
    if am_axis and not vb.AM_AXIS_FEATURE:
        vb.AM_AXIS_FEATURE = True
        parts.append('am_axis')
    return ','.join(parts)


def _feat(f: dict) -> vb.VibrationFeatures:
    # a feature a cached run of this FEATURES_VERSION lacks is one its variant does not compute
    # (``am_axis_angle_rad`` without ``--am-axis``): its default, NaN
    return vb.VibrationFeatures(**{x.name: f[x.name] if x.name in f or
                                   x.default is dataclasses.MISSING else x.default
                                   for x in dataclasses.fields(vb.VibrationFeatures)})


def confusion(results: list[dict], verdicts) -> tuple[np.ndarray, list]:
    """Confusion matrix (rows truth, columns verdict, order FAULTS + error) and the misses."""
    m = np.zeros((4, 5), dtype=int)
    misses = []
    for r in results:
        v = verdicts(r)
        for target, lab in r['truth'].items():
            col = FAULTS.index(v[target]) if v[target] in FAULTS else 4
            m[FAULTS.index(lab), col] += 1
            if v[target] != lab:
                misses.append((r['seed_set'], r['id'], f'{r["z1"]}/{r["z2"]}', target, lab,
                               v[target], round(r['torque_n_m']),
                               round(abs(r['speed_rad_s']) * 60 / 2 / math.pi),
                               r['kinds']))
    return m, misses


def print_matrix(title: str, m: np.ndarray) -> float:
    """Print a confusion matrix as a markdown table; returns the fraction correct."""
    correct = int(np.trace(m[:, :4]))
    frac = correct / max(1, m.sum())
    print(f'\n{title}: {correct}/{int(m.sum())} correct ({100.0 * frac:.1f} %), healthy '
          f'flagged: {int(m[0, 1:4].sum())}/{int(m[0].sum())}, errors: {int(m[:, 4].sum())}')
    print('| truth \\ verdict | ' + ' | '.join(FAULTS) + ' | error |')
    print('|---' * 6 + '|')
    for i, name in enumerate(FAULTS):
        print(f'| {name} | ' + ' | '.join(str(v) for v in m[i]) + ' |')
    return frac


def main(argv=None) -> int:
    """Build (or reuse) the sets, tune, report."""
    global COHERENT_STAIRCASE, TOOTH_MIN_T, NESTED_MULTIPLE
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--cases', type=int, default=240)
    p.add_argument('--seed', type=int, default=20261216)
    p.add_argument('--holdout-seed', type=int, default=None)
    p.add_argument('--holdout-cases', type=int, default=120)
    p.add_argument('--jobs', type=int, default=2)
    p.add_argument('--cache', default='/tmp/gear_vibration_dataset')
    p.add_argument('--tune', action='store_true', help='tune the vibration constants on half A')
    p.add_argument('--show-misses', action='store_true')
    p.add_argument('--cv', action='store_true',
                   help='5-fold cross-validation (3 seeded repeats) of the LTE tuner within the '
                        'tuning half: the load-following and the fixed index threshold, each '
                        'with and without the index_gain_fraction test')
    p.add_argument('--incoherent-staircase', action='store_true',
                   help="the LTE rule's staircase part of the sidebands by its modulus, whatever "
                        "its phase (the rule before), instead of in the phase the mesh line "
                        "gives it")
    p.add_argument('--index-rule', choices=('load', 'fixed'), default='load',
                   help="the LTE tuner's index threshold: a fraction of the quasi-static "
                        "staircase gain at the nominal mesh force (default) or one fixed ratio")
    p.add_argument('--window', type=int, default=WINDOW,
                   help="the LTE source's window: revolutions analysed per run (default "
                        "%(default)s)")
    p.add_argument('--vibration-window', type=int, default=VIBRATION_WINDOW,
                   help="the vibration source's window: revolutions analysed per run (default "
                        "%(default)s, AnalysisSettings.vibration_window_revolutions); each run "
                        "simulates the longer of the two windows plus 4 revolutions")
    p.add_argument('--lte-trailing', action='store_true',
                   help='the LTE source reads the trailing window of the whole (longer) run '
                        'instead of that of its first window + 4 revolutions (head_of_run)')
    p.add_argument('--mesh-harmonics', default=None,
                   help='mesh harmonics of the mesh-wide vibration tests: a number or "all" '
                        '(default: vibration.MESH_WIDE_HARMONICS)')
    p.add_argument('--scatter-keep', type=float, default=None,
                   help='share of the quietest revolution-periodogram bins the mesh-wide tests '
                        'take their scatter from (default: vibration.SCATTER_KEEP)')
    p.add_argument('--weight-pool', choices=('median', 'mean'), default=None,
                   help='how the mesh-wide tests pool the revolution scatter over the orders '
                        'into their weights (default: vibration.WEIGHT_POOL)')
    p.add_argument('--line-fit-harmonics', type=int, default=None,
                   help='harmonics of the ball pass whose lines the mesh-wide tests fit where one '
                        'lies within one cycle over the window of a tested order (default: '
                        'vibration.LINE_FIT_HARMONICS; 0: none)')
    p.add_argument('--order1-test', choices=('harmonics', 'coherent'), default='coherent',
                   help="the vibration tuner's order-1 detection: the coherent mesh-wide test "
                        "alone (default, shipped), or it and one test per passband harmonic, "
                        "Bonferroni (order1_harmonic_log10p; vib9, measured, not shipped: it "
                        "nears its threshold on the default healthy rig)")
    p.add_argument('--am-axis', action='store_true',
                   help="compute the order-1 AM's axis against the PM (am_axis_angle_rad, "
                        "vibration.AM_AXIS_FEATURE; vib13, measured, not shipped): a feature "
                        "variant with its own cache entries; --split axis needs it")
    p.add_argument('--split', choices=('axis', 'amplitude'), default=SPLIT,
                   help="the vibration tuner's AM/PM split of a detected order-1 modulation: "
                        "the order-1 AM's axis against the PM (am_axis_angle_rad) or the "
                        "amplitude ratio am_pm_amplitude (default %(default)s)")
    p.add_argument('--alias-guard', type=float, default=ALIAS_GUARD,
                   help="the vibration rule's aliasing-fold guard: no order-1 evidence where "
                        "(fs / f_shaft) mod Z lies within this many cycles over the window of "
                        "order 1 (default %(default)s; 0: off)")
    p.add_argument('--substeps', type=int, default=1,
                   help="integration steps per output sample of the simulated runs (default "
                        "%(default)s, the rig file's): the fixed-step integrator folds the mesh "
                        "force's harmonics near the step rate onto modulation order "
                        "(substeps fs / f_shaft) mod Z (docs/analysis.md, Calibration); 4 "
                        "shrinks that 2-24x; runs of another value have their own cache entries")
    p.add_argument('--tooth-floor-factors', default=None,
                   help="comma-separated tooth_floor_factor values for the LTE tuner's grid "
                        '(default: TOOTH_FLOOR_FACTORS, 0: the plain tooth step)')
    p.add_argument('--tooth-min-t', type=float, default=TOOTH_MIN_T,
                   help="the LTE rule's tooth-step significance (standard errors of its "
                        'revolution scatter; fixed, not tuned; 0: off; default %(default)s)')
    p.add_argument('--nested-multiple', type=float, default=NESTED_GAIN_FLOOR_MULTIPLE,
                   help="the LTE rule's nested run-out split: orders 2 and 3 measure the "
                        'staircase gain where their line stands this many times out of the '
                        'sideband floor (default %(default)s; inf: never, the estimate before)')
    args = p.parse_args(argv)
    TOOTH_MIN_T = args.tooth_min_t
    NESTED_MULTIPLE = args.nested_multiple
    COHERENT_STAIRCASE = not args.incoherent_staircase
    if args.split == 'axis' and not args.am_axis:
        p.error('--split axis reads am_axis_angle_rad: give --am-axis')
    variant = _vibration_variant(args.mesh_harmonics, args.scatter_keep, args.weight_pool,
                                 args.line_fit_harmonics, args.am_axis)
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    cases = make_cases(args.cases, args.seed)
    if args.holdout_seed is not None:
        cases += make_cases(args.holdout_cases, args.holdout_seed)
    for c in cases:                    # the same cases, analysed over the two windows
        if args.window != WINDOW:
            c['window'] = args.window
        c['vibration_window'] = args.vibration_window
        if args.vibration_window > c.get('window', WINDOW) and not args.lte_trailing:
            c['lte_samples'] = 'head'  # the LTE's window where the shorter runs had it
    if variant:
        for c in cases:                # a feature variant: its own cache entries
            c['vibration_variant'] = variant
    if args.substeps != 1:
        for c in cases:                # the same cases, integrated with a finer step
            c['substeps'] = args.substeps
    work = sorted([(c, str(cache)) for c in cases], key=lambda w: (w[0]['z1'], w[0]['id']))
    t0 = time.perf_counter()
    if args.jobs > 1:
        # fork: a feature variant (``_vibration_variant``) sets module constants in this process,
        # which a spawned or forkserver worker would not see (its cache entries would then
        # carry the variant's name with the shipped rule's features)
        with ProcessPoolExecutor(min(2, args.jobs), mp_context=mp.get_context('fork')) as pool:
            results = list(pool.map(run_case, work, chunksize=8))
    else:
        results = [run_case(w) for w in work]
    print(f'{len(results)} cases ready in {time.perf_counter() - t0:.0f} s, cache {cache}')
    failed = [r for r in results if 'sim_error' in r]
    for r in failed:
        print(f'  left out (simulation failed): set {r["seed_set"]} case {r["id"]}: '
              f'{r["sim_error"][:120]}')
    results = [r for r in results if 'sim_error' not in r]
    set_a = sorted([r for r in results if r['seed_set'] == args.seed], key=lambda r: r['id'])
    set_b = [r for r in results if r['seed_set'] == args.holdout_seed]
    tune, hold = split_halves(set_a, args.cases, args.seed)
    th = (tune_vibration(tune, args.order1_test, args.alias_guard, args.split) if args.tune
          else vb.VIBRATION_CALIBRATED)
    th = dataclasses.replace(th, source=(
        f'scripts/make_vibration_dataset.py --cases {args.cases} --seed {args.seed}: tuned on '
        f'{len(tune)} gear_sim runs (half of set A)') if args.tune else th.source)
    print('\nvibration thresholds:', th)
    tooth_factors = (None if args.tooth_floor_factors is None
                     else [float(v) for v in args.tooth_floor_factors.split(',')])
    th_lte = (tune_lte(tune, index_rule=args.index_rule, tooth_floor_factors=tooth_factors)
              if args.tune else CALIBRATED)
    print('\nLTE thresholds:', th_lte)
    if args.cv:
        for name, (correct, total) in cv_lte(tune).items():
            print(f'LTE tuner, 5-fold x 3 cross-validation within the tuning half, {name}: '
                  f'{correct}/{total} ({100.0 * correct / total:.1f} %)')
    parts = [('tuning half of set A', tune), ('held-out half of set A', hold)]
    if set_b:
        parts.append((f'set B (seed {args.holdout_seed})', set_b))
    for name, part in parts:
        for src, fn in (('vibration', lambda r: vib_verdicts(r, th)),
                        ('lte (measured encoders)', lambda r: lte_verdicts(r, th_lte))):
            m, misses = confusion(part, fn)
            print_matrix(f'{name}, source {src}', m)
            if args.show_misses and misses:
                for miss in misses:
                    print('   miss', miss)
    sim = [r['sim_wall_s'] for r in results]
    vib = [r['vib_wall_s'] for r in results]
    print(f'\nsimulation per run: median {np.median(sim):.2f} s; vibration analysis per run: '
          f'median {np.median(vib) * 1e3:.0f} ms')
    (cache / 'vibration_thresholds.json').write_text(json.dumps(
        {k: (v if not isinstance(v, float) or math.isfinite(v) else str(v))
         for k, v in th.__dict__.items()}, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
