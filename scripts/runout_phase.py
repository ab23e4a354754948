#!/usr/bin/env python3
r"""Is the run-out's mesh phase modulation in the simulated vibration? Physics versus gear_sim.

A gear whose centre runs out by ``e`` moves its teeth along the line of action by about
``e sin(theta)``: the mesh phase against the shaft angle moves by ``h Z e sin(theta) / r_b`` at
mesh harmonic ``h`` (a smooth once-per-turn phase modulation, PM), whatever the housing transfer
path does to the carrier. This script simulates the Table 1 rig (28/28) healthy and with run-out
of either gear (same seed, so the same noise sequence) and prints, per mesh harmonic, the
order-1 PM of the TSA (order 1 of ``(u / c0 - conj(l / c0)) / i`` with ``c0, u, l`` the
synchronous coefficients at ``hZ, hZ + 1, hZ - 1``, :func:`order1_modulation` per harmonic) that
the run-out adds, against

* the physical expectation ``h Z e / r_b``,
* its revolution-to-revolution standard error,

for the 1b1 accelerometer (y axis, sensor noise off and on), for the 1b1 line-of-action bearing
force (model truth) and for the total mesh force (model truth),
each order-tracked on the input tachometer and on the exact output-shaft angle. It also prints
the once-per-turn line of the exact LTE (eq. 5) against ``e``, and the reference of the
project's own quasi-static contact solver (:func:`gear_sim.mesh.quasistatic.solve_quasistatic`,
full involute contact search with the displaced centres): the order-1 PM that the run-out adds
to the mesh harmonics of the quasi-static LTE against ``theta_1``. Usage::

    nice -n 10 .venv/bin/python scripts/runout_phase.py [--revolutions 40]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / p) for p in ('gear_analysis', 'gear_sim', 'gear_rig')]

from gear_analysis.diagnosis.vibration import order1_modulation  # noqa: E402
from gear_analysis.dsp.order_tracking import angle_from_tach  # noqa: E402
from gear_analysis.dsp.tsa import tsa  # noqa: E402
from gear_rig.contract import channels  # noqa: E402

Z = 28
HARMONICS = np.arange(1, 5)


def run(torque: float, rpm: float, faults: dict, tables, *, noise: float, revolutions: int):
    """Channels (accel 1b1_y, force 1b1_loa, mesh force sum) and two angles of one run."""
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config

    sets = [f'operating.output_torque_n_m={torque}',
            f'operating.input_speed_rad_s={-rpm * 2 * math.pi / 60}',
            f'sensors.accelerometer_noise_m_s2={noise}', 'simulation.seed=11']
    sets += [f'faults.{k}={json.dumps(v)}' for k, v in faults.items()]
    cfg = load_config(ROOT / 'config' / 'table1_rig.yaml', sets)
    st = RigStepper(cfg, mesh_tables=tables)
    fs = st.sample_rate_hz
    n = int(fs * (revolutions + 3) / (rpm / 60))
    b = st.advance(n)
    tach = next(tb for tb in b.tach if tb.shaft == 'input')
    t = np.arange(n) / fs
    phi_in, valid = angle_from_tach(t, tach.pulse_times_s, np.arange(tach.pulse_times_s.size))
    truth = b.signals[channels.TRUTH_ENCODERS_TOPIC].data
    acc = b.signals[channels.ACCELEROMETERS_TOPIC]
    ay = acc.data[:, acc.channel_names.index('1b1_y')]
    force = b.signals[channels.BEARING_FORCES_TOPIC]
    loa = force.data[:, force.channel_names.index('1b1_loa')]
    mesh = b.signals[channels.MESH_FORCES_TOPIC]
    fmesh = mesh.data[:, mesh.channel_names.index('total')]
    lte = b.signals[channels.TRANSMISSION_ERROR_TOPIC].data[:, 0]
    x = np.column_stack([ay, loa, fmesh, lte])
    # the rig turns clockwise: angles in the direction of rotation
    phi_out = -truth[:, 1]
    phi_out = phi_out - phi_out[0]
    return x, phi_in, valid, phi_out, fs, st.mesh_tables, cfg


def pm_per_harmonic(revs):
    """Complex order-1 PM per harmonic and channel, and its variance."""
    out, var = [], []
    for h in HARMONICS:
        _, _, pm, v = order1_modulation(revs, Z, np.array([h]))
        out.append(pm)
        var.append(v)
    return np.array(out), np.array(var)


def quasi_static_pm(cfg_sets: list[str], torque: float) -> np.ndarray:
    """Complex order-1 PM of mesh harmonics ``HARMONICS`` of the quasi-static LTE [rad]."""
    from gear_sim.mesh.quasistatic import solve_quasistatic
    from gear_sim.params import load_config

    cfg = load_config(ROOT / 'config' / 'table1_rig.yaml', cfg_sets)
    lte = solve_quasistatic(cfg, torque, positions_per_mesh_cycle=64,
                            n_mesh_cycles=Z).lte_loa_m          # one revolution of gear 1
    c = np.fft.rfft(lte) * 2 / lte.size
    c0, u, lo = c[HARMONICS * Z], c[HARMONICS * Z + 1], c[HARMONICS * Z - 1]
    return (u / c0 - np.conj(lo / c0)) / 1j


def main(argv=None) -> int:
    """Print the tables."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--revolutions', type=int, default=40)
    p.add_argument('--torque', type=float, default=50.0)
    p.add_argument('--rpm', type=float, default=1000.0)
    p.add_argument('--eccentricity-um', type=float, default=15.0)
    args = p.parse_args(argv)
    e = args.eccentricity_um * 1e-6
    tables = None
    cases = {'healthy': {},
             'run-out gear 1': {'gear_1.runout_eccentricity_m': e, 'gear_1.runout_angle_rad': 2.0},
             'run-out gear 2': {'gear_2.runout_eccentricity_m': e, 'gear_2.runout_angle_rad': 2.0}}
    names = ('accel 1b1_y', 'force 1b1_loa (truth)', 'mesh force (truth)')
    speed = [f'operating.input_speed_rad_s={-args.rpm * 2 * math.pi / 60}']
    healthy = quasi_static_pm(speed, args.torque)
    print(f'Quasi-static contact solver, {args.torque:g} N m: order-1 PM added to the mesh '
          'harmonics of the LTE against theta_1, in units of h Z e / r_b')
    for case, faults in cases.items():
        if not faults:
            continue
        sets = speed + [f'faults.{k}={json.dumps(v)}' for k, v in faults.items()]
        added = np.abs(quasi_static_pm(sets, args.torque) - healthy)
        cfg0 = __import__('gear_sim.params', fromlist=['load_config']).load_config(
            ROOT / 'config' / 'table1_rig.yaml', sets)
        rb0 = cfg0.gears.module_m * Z / 2 * math.cos(cfg0.gears.pressure_angle_rad)
        ratio = added / (HARMONICS * Z * e / rb0)
        print(f'  {case}: ' + ', '.join(f'h = {h}: {r:.3f}' for h, r in zip(HARMONICS, ratio)))
    for noise in (0.0, 0.5):
        res = {}
        for case, faults in cases.items():
            x, phi_in, valid, phi_out, fs, tables, cfg = run(
                args.torque, args.rpm, faults, tables, noise=noise,
                revolutions=args.revolutions)
            for track, phi in (('input tach', phi_in), ('exact output angle', phi_out)):
                sel = valid if track == 'input tach' else np.ones(phi.size, bool)
                r = tsa(x[sel], phi[sel], fs=fs, n_per_rev=2048,
                        n_revolutions=args.revolutions)
                res[case, track] = r
        rb = cfg.gears.module_m * Z / 2 * math.cos(cfg.gears.pressure_angle_rad)
        print(f'\n### {args.torque:g} N m, {args.rpm:g} rpm, accelerometer noise {noise} m/s^2, '
              f'{args.revolutions} revolutions, e = {args.eccentricity_um:g} um, '
              f'r_b = {rb * 1e3:.2f} mm')
        print('| run-out on | tracked on | channel | h | PM added [mrad] | expected h Z e / r_b '
              '[mrad] | standard error [mrad] |')
        print('|---|---|---|---|---|---|---|')
        for case in ('run-out gear 1', 'run-out gear 2'):
            for track in ('input tach', 'exact output angle'):
                pm_f, var_f = pm_per_harmonic(res[case, track].revolutions[..., :3])
                pm_h, var_h = pm_per_harmonic(res['healthy', track].revolutions[..., :3])
                for ch, name in enumerate(names):
                    if noise > 0 and ch > 0:
                        continue
                    for i, h in enumerate(HARMONICS):
                        added = abs(pm_f[i, ch] - pm_h[i, ch]) * 1e3
                        se = math.sqrt(var_f[i, ch] + var_h[i, ch]) * 1e3
                        print(f'| {case[-6:]} | {track} | {name} | {h} | {added:.3g} | '
                              f'{h * Z * e / rb * 1e3:.3g} | {se:.2g} |')
        if noise == 0.0:
            for case in cases:
                lte = res[case, 'input tach'].average[:, 3]
                c1 = abs(np.fft.rfft(lte)[1]) * 2 / lte.size * rb * 1e6
                print(f'LTE once-per-turn line, {case}: {c1:.3f} um along the line of action')
    return 0


if __name__ == '__main__':
    sys.exit(main())
