#!/usr/bin/env python3
"""Labelled data set for the index-error / run-out classifier, its calibration and hold-out test.

Simulates short runs of the Table 1 rig with ``gear_sim`` (the only module of the project that
uses it besides the simulator itself): torque 10-100 N m (log-uniform), input speed 600-1500 rpm
in both directions, fault amplitudes 2-15 um (log-uniform) on gear 1 or gear 2, index error as
the paper's eq. 3 (one harmonic, or two), run-out at a random angle, accelerometer noise
0.05-2 m/s^2 and, for a third of the runs each, encoder noise of 2 or 10 urad (then the LTE is
derived from the noisy encoders, as on a real rig, instead of the simulator's ``lte`` channel).

Every run is analysed by ``gear_analysis.diagnosis.pipeline.analyze`` exactly as a bag would be;
the raw
LTE TSA record is kept so that calibration can re-evaluate the features with any constants.
Cases are cached under ``out/classifier_dataset`` (ignored by git). Half of the cases (a seeded
random split) tune the constants; the other half is the held-out test, reported as a confusion
matrix. Usage (the script puts both packages on ``sys.path`` itself)::

    .venv/bin/python scripts/make_classifier_dataset.py --cases 240 --jobs 2

``--synthetic`` builds the same kind of set from ``gear_analysis.synthetic`` instead (the fallback
while no simulator exists).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / p) for p in ('gear_analysis', 'gear_sim', 'gear_rig')]

from gear_analysis.diagnosis.classifier import FAULTS, classify, fault_label  # noqa: E402
from gear_analysis.diagnosis.features import lte_features  # noqa: E402
from gear_analysis.diagnosis.pipeline import (AnalysisSettings, RigSignals, analyze,  # noqa: E402
                                              nominal_mesh_force_n)
from gear_analysis.io.blocks import rig_signals_from_block  # noqa: E402
from dataset_cases import add_runout, load_case_config, log_uniform  # noqa: E402
from gear_rig.contract import channels  # noqa: E402
from gear_rig.contract.truth import NominalGearing  # noqa
from gear_analysis.diagnosis.thresholds import CALIBRATED, ClassifierThresholds  # noqa: E402

FS_HZ = 75_000.0
GEOMETRY = NominalGearing(28, 28, 3.175e-3, 0.3490658503988659)
#: the vibration channel of the metrics: line-of-action force of bearing 1b1 (model truth)
VIBRATION = f'{channels.BEARING_FORCES_TOPIC}:1b1_loa'
LABEL_WEIGHTS = {'healthy': 0.25, 'index_error': 0.30, 'runout': 0.30, 'index_error+runout': 0.15}


def make_cases(n: int, seed: int) -> list[dict]:
    """Draw ``n`` case descriptions (seeded)."""
    rng = np.random.default_rng(seed)
    labels = rng.choice(list(LABEL_WEIGHTS), size=n, p=list(LABEL_WEIGHTS.values()))
    cases = []
    for i, label in enumerate(labels):
        rpm = float(rng.uniform(600.0, 1500.0))
        case = {
            'id': i, 'label': str(label),
            'torque_n_m': log_uniform(rng, 10.0, 100.0),
            'speed_rad_s': float(rng.choice([-1.0, 1.0]) * rpm * 2 * math.pi / 60.0),
            'accelerometer_noise_m_s2': float(rng.choice([0.05, 0.5, 2.0])),
            'encoder_noise_rad': float(rng.choice([0.0, 2e-6, 1e-5])),
            'seed': int(rng.integers(1, 2**31 - 1)),
            'faults': {'gear_1': {}, 'gear_2': {}},
        }
        if 'index_error' in label:
            gear = f'gear_{int(rng.integers(1, 3))}'
            amp = log_uniform(rng, 2e-6, 15e-6)
            amps = [amp] if rng.random() < 0.7 else [amp, float(rng.uniform(0.2, 0.5)) * amp]
            case['faults'][gear].update({
                'index_error_amplitudes_m': amps,
                'index_error_reference_tooth': int(rng.integers(1, 29)),
                'index_error_phase_rad': float(rng.uniform(-math.pi, math.pi))})
        if 'runout' in label:
            add_runout(rng, case)
        cases.append(case)
    return cases


_TABLES = {}


def simulate(case: dict, revolutions: int) -> RigSignals:
    """Run ``gear_sim`` for one case and return its aligned signals."""
    from gear_sim.dynamics.stepper import RigStepper

    cfg = load_case_config(case)
    stepper = RigStepper(cfg, mesh_tables=_TABLES.get('table'))
    _TABLES['table'] = stepper.mesh_tables          # the mesh tables do not depend on the faults
    shaft_hz = abs(case['speed_rad_s']) / (2 * math.pi)
    n = int(math.ceil(FS_HZ * revolutions / shaft_hz))
    signals = rig_signals_from_block(
        stepper.advance(n), lte=f'{channels.TRANSMISSION_ERROR_TOPIC}:lte', vibration=VIBRATION,
        accelerometers=None, output_torque_n_m=case['torque_n_m'],
        input_speed_rad_s=case['speed_rad_s'])
    return _with_encoder_noise(case, signals)


def synthesize(case: dict, revolutions: int) -> RigSignals:
    """The same case from the quasi-static synthetic model (no dynamics)."""
    from gear_analysis.synthetic import SyntheticPair, eq3_index_error, quasi_static_signals

    pair = SyntheticPair()
    shaft_hz = abs(case['speed_rad_s']) / (2 * math.pi)
    t = np.arange(int(math.ceil(FS_HZ * revolutions / shaft_hz))) / FS_HZ
    phi = 2 * math.pi * shaft_hz * t
    kw = {}
    for g, fault in case['faults'].items():
        if 'index_error_amplitudes_m' in fault:
            e = eq3_index_error(28, fault['index_error_amplitudes_m'],
                                reference_tooth=fault['index_error_reference_tooth'],
                                phase_rad=fault['index_error_phase_rad'])
            kw['index_error_1_m' if g == 'gear_1' else 'index_error_2_m'] = e * math.cos(0.349)
        if 'runout_eccentricity_m' in fault:
            kw['runout_m'] = fault['runout_eccentricity_m'] * math.cos(0.349)
            kw['runout_angle_rad'] = fault['runout_angle_rad']
    s = quasi_static_signals(phi, torque_n_m=case['torque_n_m'], pair=pair, modulation=0.05,
                             force_noise_n=10 * case['accelerometer_noise_m_s2'],
                             seed=case['seed'], **kw)
    sign = 1.0 if case['speed_rad_s'] > 0 else -1.0
    theta_1 = sign * phi
    signals = RigSignals(fs_hz=FS_HZ, sample_index=np.arange(theta_1.size), theta_1_rad=theta_1,
                         theta_2_rad=-sign * s['theta_2_rad'], lte_rad=sign * s['lte_rad'],
                         vibration=s['force_n'], vibration_name=VIBRATION,
                         output_torque_n_m=case['torque_n_m'],
                         input_speed_rad_s=case['speed_rad_s'])
    return _with_encoder_noise(case, signals)


def _with_encoder_noise(case, signals: RigSignals) -> RigSignals:
    """The case's encoder noise added (seeded); the LTE is then derived from the encoders."""
    sigma = case['encoder_noise_rad']
    if sigma <= 0:
        return signals
    rng = np.random.default_rng(case['seed'])
    theta_1 = signals.theta_1_rad + sigma * rng.standard_normal(signals.n_samples)
    theta_2 = signals.theta_2_rad + sigma * rng.standard_normal(signals.n_samples)
    return dataclasses.replace(signals, theta_1_rad=theta_1, theta_2_rad=theta_2, lte_rad=None)


def run_case(args) -> dict:
    """Simulate (or synthesise) and analyse one case; cached as JSON."""
    case, revolutions, window, cache, synthetic = args
    path = Path(cache) / f'case_{case["id"]:04d}.json'
    settings = {'revolutions_simulated': revolutions, 'window_setting': window}
    if path.exists():
        cached = json.loads(path.read_text())
        # the file name holds only the case number: a cache made with another --seed, --cases,
        # --revolutions or --window holds other cases under the same names; recompute those
        # (caches written before the settings were stored are taken as made with them)
        if (all(cached.get(k) == v for k, v in case.items())
                and all(cached.get(k, v) == v for k, v in settings.items())):
            return cached
    t0 = time.perf_counter()
    signals = (synthesize if synthetic else simulate)(case, revolutions)
    t_sim = time.perf_counter() - t0
    d = analyze(signals, GEOMETRY, settings=AnalysisSettings(window_revolutions=window),
                keep_products=True)
    rec = d.products.lte_tsa['pair'].average
    out = dict(case)
    out.update(settings)
    out.update({'lte_tsa_rad': rec.tolist(), 'metrics': d.metrics,
                'sim_wall_s': t_sim, 'window_revolutions': d.window.revolutions})
    path.write_text(json.dumps(out))
    return out


def features_of(result: dict, th: ClassifierThresholds):
    """LTE features of a cached case under the constants ``th``.

    With the case's nominal mesh force, as :func:`gear_analysis.diagnosis.pipeline.analyze`
    gives them (the load-following index threshold of ``CALIBRATED`` needs it: without it the
    fixed ``index_ratio`` fallback would be evaluated instead).
    """
    return lte_features(np.asarray(result['lte_tsa_rad']), n_teeth=28,
                        base_radius_1_m=GEOMETRY.base_radius_m(1), staircase_gain=th.gain,
                        floor_factor=th.floor_factor,
                        mesh_force_n=nominal_mesh_force_n(result['torque_n_m'], GEOMETRY))


def calibrate(tune: list[dict], source: str) -> ClassifierThresholds:
    """Tune the constants on the tuning cases (rules in docs/analysis.md, "Calibration")."""
    raw = ClassifierThresholds(1.0, 0.0, 2.0, 1.0, 1.0, 1.0, 0.5, 'raw')
    feats = [features_of(r, raw) for r in tune]
    labels = [r['label'] for r in tune]
    # 1. kappa(mesh_um): power law through the pure index cases' staircase ratios.
    pure = [(f.mesh_um, f.staircase_ratio) for f, lab in zip(feats, labels)
            if lab == 'index_error' and f.staircase_ratio > 0]
    x, y = np.log([p[0] for p in pure]), np.log([p[1] for p in pure])
    b, log_a = np.polyfit(x, y, 1)
    # 2. index_ratio: geometric mean of the largest ratio without index error (healthy excluded:
    #    its once-per-turn line is noise) and the smallest with.
    no_index = [f.staircase_ratio for f, lab in zip(feats, labels) if lab == 'runout']
    with_index = [f.staircase_ratio for f, lab in zip(feats, labels) if 'index_error' in lab]
    index_ratio = math.sqrt(max(no_index) * min(with_index)) if max(no_index) < min(
        with_index) else float(np.median(no_index + with_index))
    # 3. the um thresholds: a quarter of the smallest fault (2 um along the pitch circle gives
    #    1.9 um along the line of action), and at least 3 x the largest healthy value.
    th0 = ClassifierThresholds(float(math.exp(log_a)), float(b), 2.0, index_ratio, 0.5, 0.5,
                               0.5, 'tmp')
    feats = [features_of(r, th0) for r in tune]
    healthy_idx = max(f.index_um for f, lab in zip(feats, labels) if lab == 'healthy')
    healthy_ro = max(f.runout_um for f, lab in zip(feats, labels) if lab == 'healthy')
    index_um = max(0.5, 3 * healthy_idx)
    runout_um = max(0.5, 3 * healthy_ro)
    # 4. runout_fraction: best tuning accuracy over a grid.
    best = None
    for frac in np.linspace(0.05, 0.9, 35):
        th = ClassifierThresholds(th0.staircase_gain, th0.staircase_gain_exponent, 2.0,
                                  index_ratio, index_um, runout_um, float(frac), 'tmp')
        acc = np.mean([classify(f, th).fault == lab for f, lab in zip(feats, labels)])
        if best is None or acc > best[0] + 1e-12:
            best = (acc, frac)
    return ClassifierThresholds(
        staircase_gain=round(float(math.exp(log_a)), 4),
        staircase_gain_exponent=round(float(b), 4), floor_factor=2.0,
        index_ratio=round(float(index_ratio), 4), index_um=round(float(index_um), 3),
        runout_um=round(float(runout_um), 3), runout_fraction=round(float(best[1]), 3),
        source=source)


def confusion(results: list[dict], th: ClassifierThresholds):
    """Confusion matrix (rows: truth, columns: verdict, order FAULTS) and the misses."""
    m = np.zeros((4, 4), dtype=int)
    misses = []
    for r in results:
        v = classify(features_of(r, th), th)
        m[FAULTS.index(r['label']), FAULTS.index(v.fault)] += 1
        if v.fault != r['label']:
            misses.append((r['id'], r['label'], v.fault, round(r['torque_n_m'], 1),
                           round(v.index_error_score, 2), round(v.runout_score, 2)))
    return m, misses


def print_matrix(title: str, m: np.ndarray) -> None:
    """Print a confusion matrix as a markdown table."""
    print(f'\n{title}: {int(np.trace(m))}/{int(m.sum())} correct '
          f'({100.0 * np.trace(m) / max(1, m.sum()):.1f} %), healthy flagged: '
          f'{int(m[0, 1:].sum())}/{int(m[0].sum())}')
    print('| truth \\ verdict | ' + ' | '.join(FAULTS) + ' |')
    print('|---' * 5 + '|')
    for i, name in enumerate(FAULTS):
        print(f'| {name} | ' + ' | '.join(str(v) for v in m[i]) + ' |')


def main(argv=None) -> int:
    """Build (or reuse) the data set, calibrate, and print the report."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--cases', type=int, default=240)
    p.add_argument('--revolutions', type=int, default=10, help='simulated per run')
    p.add_argument('--window', type=int, default=AnalysisSettings.window_revolutions)
    p.add_argument('--jobs', type=int, default=2, help='processes (at most 2 on this machine)')
    p.add_argument('--seed', type=int, default=20261214)
    p.add_argument('--synthetic', action='store_true', help='use gear_analysis.synthetic')
    p.add_argument('--cache', default=None, help='default out/classifier_dataset[_synthetic]')
    p.add_argument('--evaluate-only', action='store_true',
                   help='report the shipped thresholds on the held-out part, no tuning')
    args = p.parse_args(argv)
    cache = Path(args.cache or ROOT / 'out' / ('classifier_dataset'
                                               + ('_synthetic' if args.synthetic else '')))
    cache.mkdir(parents=True, exist_ok=True)
    cases = make_cases(args.cases, args.seed)
    work = [(c, args.revolutions, args.window, str(cache), args.synthetic) for c in cases]
    t0 = time.perf_counter()
    jobs = max(1, min(2, args.jobs))
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            results = list(pool.map(run_case, work, chunksize=4))
    else:
        results = [run_case(w) for w in work]
    print(f'{len(results)} cases ready in {time.perf_counter() - t0:.0f} s ({jobs} processes, '
          f'cache {os.path.relpath(cache, ROOT)})')
    split = np.random.default_rng(args.seed + 1).permutation(len(results))
    tune = [results[i] for i in sorted(split[: len(results) // 2])]
    hold = [results[i] for i in sorted(split[len(results) // 2:])]
    kind = 'gear_analysis.synthetic quasi-static model' if args.synthetic else 'gear_sim'
    source = (f'scripts/make_classifier_dataset.py --cases {args.cases} --seed {args.seed}'
              f'{" --synthetic" if args.synthetic else ""}: tuned on {len(tune)} {kind} runs, '
              f'held-out {len(hold)}')
    th = CALIBRATED if args.evaluate_only else calibrate(tune, source)
    print('\nthresholds:', th)
    total = np.zeros((4, 4), dtype=int)
    for name, part in (('tuning part', tune), ('held-out part', hold)):
        m, misses = confusion(part, th)
        total += m
        print_matrix(name, m)
        if misses:
            print('misclassified (id, truth, verdict, torque, index score, runout score):')
            for miss in misses:
                print('  ', miss)
    if args.evaluate_only:
        # Nothing of this set tuned the shipped constants unless it is their own data set.
        print_matrix('all cases, shipped thresholds', total)
    counts = {lab: sum(r['label'] == lab for r in results) for lab in FAULTS}
    print('\ndata set:', counts, '| torque %.0f-%.0f N m | speed %.0f-%.0f rpm' % (
        min(r['torque_n_m'] for r in results), max(r['torque_n_m'] for r in results),
        min(abs(r['speed_rad_s']) for r in results) * 60 / (2 * math.pi),
        max(abs(r['speed_rad_s']) for r in results) * 60 / (2 * math.pi)))
    sim_s = [r['sim_wall_s'] for r in results]
    print(f'simulation wall time per run: median {np.median(sim_s):.2f} s')
    (cache / 'calibration.json').write_text(json.dumps(th.__dict__, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())


__all__ = ['make_cases', 'fault_label']
