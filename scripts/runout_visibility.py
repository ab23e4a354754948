#!/usr/bin/env python3
"""How much of a run-out reaches the housing accelerometers: healthy versus 15 um run-out.

Simulates the Table 1 rig (28/28) through the measured chain, healthy and with 15 um of run-out
on gear 1, same seed (so the noise is the same sequence), and prints from the tachometer TSA over
10 revolutions: the order-1 line of the 1b1 line-of-action bearing force (model truth), of the
1b1_y accelerometer, and the accelerometer's synchronous sideband power at ``m Z +- 1``
(m = 1..6) with its standard error. A second table, without sensor noise
(``sensors.accelerometer_noise_m_s2 = 0``) and over 20 revolutions, gives the order-1 AM of the
mesh harmonics of the 1b1 x and y axes
(:func:`gear_analysis.diagnosis.vibration.order1_modulation`) that the run-out adds (run-out minus
healthy, same seed) against the AM's standard error (the rig's own asynchronous scatter). Usage::

    nice -n 10 .venv/bin/python scripts/runout_visibility.py
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / p) for p in ('gear_analysis', 'gear_sim', 'gear_rig')]

from gear_analysis.diagnosis.vibration import order1_modulation, synchronous_power  # noqa: E402
from gear_analysis.dsp.order_tracking import angle_from_tach  # noqa: E402
from gear_analysis.dsp.tsa import tsa  # noqa: E402
from gear_rig.contract import channels  # noqa: E402

Z = 28


def run(torque: float, rpm: float, faults: dict, tables=None, *, noise: bool = True,
        revolutions: int = 10):
    """TSA records of (force 1b1_loa, accelerometer 1b1_y, 1b1_x) and the mesh tables."""
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config

    sets = [f'operating.output_torque_n_m={torque}',
            f'operating.input_speed_rad_s={-rpm * 2 * math.pi / 60}']
    if not noise:
        sets.append('sensors.accelerometer_noise_m_s2=0.0')
    sets += [f'faults.{k}={json.dumps(v)}' for k, v in faults.items()]
    st = RigStepper(load_config(ROOT / 'config' / 'table1_rig.yaml', sets), mesh_tables=tables)
    fs = st.sample_rate_hz
    n = int(fs * (revolutions + 3) / (rpm / 60))
    b = st.advance(n)
    tach = next(tb for tb in b.tach if tb.shaft == 'input')
    t = np.arange(n) / fs
    phi, valid = angle_from_tach(t, tach.pulse_times_s, np.arange(tach.pulse_times_s.size))
    force = b.signals[channels.BEARING_FORCES_TOPIC].data[:, 2]
    acc = b.signals[channels.ACCELEROMETERS_TOPIC]
    ay = acc.data[:, acc.channel_names.index('1b1_y')]
    ax = acc.data[:, acc.channel_names.index('1b1_x')]
    res = tsa(np.column_stack([force, ay, ax])[valid], phi[valid], fs=fs, n_per_rev=1024,
              n_revolutions=revolutions)
    return res, st.mesh_tables


def main() -> int:
    """Print the table."""
    tables = None
    print('| torque [N m] | rpm | case | force 1b1_loa order 1 [N] | accel 1b1_y order 1 [m/s^2]'
          ' | accel sideband mZ+-1 power [(m/s^2)^2] | its standard error |')
    print('|---|---|---|---|---|---|---|')
    for torque in (10.0, 100.0):
        for rpm in (1000.0, 2500.0):
            for name, faults in (('healthy', {}), ('run-out 15 um', {
                    'gear_1.runout_eccentricity_m': 15e-6, 'gear_1.runout_angle_rad': 2.0})):
                res, tables = run(torque, rpm, faults, tables)
                c = np.fft.rfft(res.average, axis=0) * 2 / 1024
                p, se = synchronous_power(res.revolutions[..., 1])
                side = np.concatenate([np.arange(1, 7) * Z + 1, np.arange(1, 7) * Z - 1])
                print(f'| {torque:g} | {rpm:g} | {name} | {abs(c[1, 0]):.3g} | '
                      f'{abs(c[1, 1]):.2g} | {p[side, 0].sum():.3g} | '
                      f'{math.sqrt(np.sum(se[side, 0] ** 2)):.2g} |')
    print('\nNo sensor noise, 20 revolutions: order-1 AM of mesh harmonics 1..6 (jointly)')
    print('| torque [N m] | rpm | axis | AM added by 15 um run-out [1] | AM standard error [1] |')
    print('|---|---|---|---|---|')
    for torque, rpm in ((40.0, 1500.0), (100.0, 2500.0)):
        am = {}
        for name, faults in (('healthy', {}), ('runout', {
                'gear_1.runout_eccentricity_m': 15e-6, 'gear_1.runout_angle_rad': 2.0})):
            res, tables = run(torque, rpm, faults, tables, noise=False, revolutions=20)
            am[name] = order1_modulation(res.revolutions[..., 1:], Z, np.arange(1, 7))
        for i, axis in ((1, 'x'), (0, 'y')):
            added = abs(am['runout'][0][i] - am['healthy'][0][i])
            print(f'| {torque:g} | {rpm:g} | {axis} | {added:.2g} | '
                  f'{math.sqrt(am["healthy"][1][i]):.2g} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
