#!/usr/bin/env python3
r"""Expected staircase gain of an eq. 3 index error against the mesh load (quasi-static model).

The LTE rule's index test compares ``staircase_ratio`` (the sidebands ``Z +- 1`` relative to
those of a sharp, unsmeared staircase of the same order-1 line; ``gear_analysis.diagnosis.
features``) with a threshold. Load sharing smears each index step over the double-contact zone,
and how much depends on the load: the zone of shared contact grows as the teeth deflect. This
script measures that physics noise-free: for each pair of the labelled sets (28/28, 25/31,
21/37), a pure eq. 3 index error (one harmonic, 2 and 12 um, on either gear, both directions)
is solved by :func:`gear_sim.mesh.quasistatic.solve_quasistatic` over the hunting period at
several output torques; the TSA on the faulted gear's shaft gives ``staircase_ratio`` (no floor
subtracted: there is no noise). The nominal mesh force along the line of action,
``F = T_out / r_b2`` (what a bag's nominal operating point and the nominal gearing give), is
the load variable: the per-pair curves collapse on it. A power law ``kappa = a (F / 1 kN)^b`` is
fitted by least squares in log-log and printed as the constants of
``gear_analysis.diagnosis.thresholds`` (``load_gain_n``, ``load_gain_exponent``).

Usage::

    PYTHONPATH=src/gear_rig:src/gear_sim:src/gear_analysis .venv/bin/python \
        scripts/staircase_load_gain.py
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / p) for p in ('gear_analysis', 'gear_sim', 'gear_rig')]

from dataset_cases import load_case_config  # noqa: E402
from gear_analysis.diagnosis.features import lte_features  # noqa: E402
from gear_sim.mesh.quasistatic import solve_quasistatic  # noqa: E402

PAIRS = ((28, 28), (25, 31), (21, 37))
TORQUES_N_M = (10.0, 15.0, 20.0, 30.0, 50.0, 80.0, 110.0, 150.0)
AMPLITUDES_UM = (2.0, 12.0)


def index_case_config(z1: int, z2: int, torque_n_m: float, gear: str, amplitude_um: float,
                      *, direction: int = 1, phase_rad: float = 0.3):
    """Rig config of a pure one-harmonic eq. 3 index error on ``gear`` (the labelled sets' rig)."""
    case = {'torque_n_m': torque_n_m, 'speed_rad_s': direction * 1000 * 2 * math.pi / 60,
            'accelerometer_noise_m_s2': 0.05, 'seed': 1,
            'faults': {'gear_1': {}, 'gear_2': {}}}
    case['faults'][gear].update({'index_error_amplitudes_m': [amplitude_um * 1e-6],
                                 'index_error_reference_tooth': 1,
                                 'index_error_phase_rad': phase_rad})
    return load_case_config(case, first=(f'gears.n_teeth_1={z1}', f'gears.n_teeth_2={z2}'))


def quasistatic_staircase(cfg, torque_n_m: float, gear: str,
                          positions_per_mesh_cycle: int = 64) -> tuple[float, float]:
    """``(staircase_ratio, F)``: noise-free ratio on ``gear``'s shaft, ``T_out / r_b2`` [1, N]."""
    res = solve_quasistatic(cfg, torque_n_m, positions_per_mesh_cycle=positions_per_mesh_cycle)
    z1, z2 = cfg.gears.n_teeth_1, cfg.gears.n_teeth_2
    z = z1 if gear == 'gear_1' else z2
    per = z * positions_per_mesh_cycle
    n = res.lte_rad.size // per
    record = res.lte_rad[:n * per].reshape(n, per).mean(axis=0)
    f = lte_features(record, n_teeth=z, base_radius_1_m=res.base_radius_1_m,
                     staircase_gain=1.0, floor_factor=0.0)
    rb2 = res.base_radius_1_m * z2 / z1
    return f.staircase_ratio, torque_n_m / rb2


def sweep(positions_per_mesh_cycle: int = 64, directions=(1, -1)) -> list[dict]:
    """Every (pair, gear, amplitude, direction, torque): its ratio and mesh force."""
    rows = []
    for z1, z2 in PAIRS:
        for gear in ('gear_1', 'gear_2') if z1 != z2 else ('gear_1',):
            for amp in AMPLITUDES_UM:
                for direction in directions:
                    for torque in TORQUES_N_M:
                        cfg = index_case_config(z1, z2, torque, gear, amp, direction=direction)
                        sr, force = quasistatic_staircase(cfg, torque, gear,
                                                          positions_per_mesh_cycle)
                        rows.append({'pair': f'{z1}/{z2}', 'gear': gear, 'amplitude_um': amp,
                                     'direction': direction, 'torque_n_m': torque,
                                     'mesh_force_n': force, 'staircase_ratio': sr})
    return rows


def fit(rows: list[dict]) -> tuple[float, float, float]:
    """``(a, b, worst |ln(ratio / fit)|)`` of ``kappa = a (F / 1 kN)^b``."""
    x = np.log([r['mesh_force_n'] / 1e3 for r in rows])
    y = np.log([r['staircase_ratio'] for r in rows])
    b, log_a = np.polyfit(x, y, 1)
    worst = float(np.max(np.abs(y - (log_a + b * x))))
    return float(math.exp(log_a)), float(b), worst


def main(argv=None) -> int:
    """Sweep, print the table per pair and the fitted constants."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--positions-per-mesh-cycle', type=int, default=64)
    args = p.parse_args(argv)
    rows = sweep(args.positions_per_mesh_cycle)
    a, b, worst = fit(rows)
    print('| pair | gear | F at 10 / 150 N m [N] | ' + ' | '.join(
        f'{t:g} N m' for t in TORQUES_N_M) + ' |')
    print('|---' * (3 + len(TORQUES_N_M)) + '|')
    for pair in sorted({r['pair'] for r in rows}, key=lambda s: -int(s.split('/')[0])):
        for gear in ('gear_1', 'gear_2'):
            sel = [r for r in rows if r['pair'] == pair and r['gear'] == gear]
            if not sel:
                continue
            f_lo = min(r['mesh_force_n'] for r in sel)
            f_hi = max(r['mesh_force_n'] for r in sel)
            cells = []
            for t in TORQUES_N_M:
                v = [r['staircase_ratio'] for r in sel if r['torque_n_m'] == t]
                cells.append(f'{min(v):.3f}-{max(v):.3f}')
            print(f'| {pair} | {gear} | {f_lo:.0f} / {f_hi:.0f} | ' + ' | '.join(cells) + ' |')
    print(f'\nkappa(F) = {a:.4f} (F / 1 kN)^{b:.4f}  over {len(rows)} solves; worst '
          f'|ln(ratio / fit)| = {worst:.3f} (x{math.exp(worst):.3f})')
    for amp in AMPLITUDES_UM:
        sel = [r for r in rows if r['amplitude_um'] == amp]
        dev = [abs(math.log(r['staircase_ratio'] / (a * (r['mesh_force_n'] / 1e3) ** b)))
               for r in sel]
        w = sel[int(np.argmax(dev))]
        print(f'  {amp:g} um: worst |ln(ratio / fit)| {max(dev):.3f} ({w["pair"]} {w["gear"]} '
              f'{w["torque_n_m"]:g} N m, direction {w["direction"]:+d})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
