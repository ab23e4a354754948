"""``gear-sim quasistatic``: quasi-static mesh sweep over the hunting period to an ``.npz``.

Example::

    gear-sim quasistatic config/scenarios/runout_gear1.yaml --torque 10 --torque 100
    --output runout.npz --plot figs/     (one line)

Arrays (leading axis = torque, in the order given) are documented in README.md ("Gear mesh model").
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from gear_sim.params import load_config

# Per-torque arrays copied from QuasiStaticResult, in the npz under the same names.
RESULT_ARRAYS = ('lte_rad', 'lte_loa_m', 'nlte_rad', 'contact_forces_n', 'back_contact_forces_n',
                 'contact_gear1_tooth', 'contact_gear2_tooth', 'contact_kind',
                 'contact_normal_angle_rad', 'load_sharing_ratio', 'pressure_angle_rad',
                 'mesh_stiffness_n_per_m', 'mesh_secant_stiffness_n_per_m', 'input_torque_n_m')
HEALTHY_ARRAYS = ('lte_rad', 'lte_loa_m', 'contact_forces_n', 'load_sharing_ratio',
                  'pressure_angle_rad', 'mesh_stiffness_n_per_m')


def register(subparsers) -> None:
    """Add the ``quasistatic`` subcommand."""
    p = subparsers.add_parser('quasistatic', help='quasi-static loaded mesh sweep (LTE, LSR, '
                              'pressure angle, mesh stiffness) to an npz',
                              description=__doc__.splitlines()[0])
    p.add_argument('config', help='rig parameter file (ROS 2 layout, see config/)')
    p.add_argument('--torque', type=float, action='append', metavar='NM',
                   help='output torque [N m]; repeat for several (default: '
                   'operating.output_torque_n_m)')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='override a parameter (dotted key, YAML value)')
    p.add_argument('--positions-per-mesh-cycle', type=int, default=64, metavar='N',
                   help='input positions per angular pitch (default 64)')
    p.add_argument('--output', required=True, metavar='FILE.npz', help='output file')
    p.add_argument('--plot', metavar='DIR', help='write the Figs. 6-10 and 12 PNGs here')
    p.set_defaults(func=run)


def sweep(cfg, torques, positions_per_mesh_cycle: int, label: str) -> dict:
    """Faulty and healthy sweeps at every torque, as the npz mapping."""
    from gear_sim.mesh.quasistatic import solve_quasistatic

    results = [solve_quasistatic(cfg, t, positions_per_mesh_cycle=positions_per_mesh_cycle)
               for t in torques]
    healthy = [solve_quasistatic(cfg, t, positions_per_mesh_cycle=positions_per_mesh_cycle,
                                 with_errors=False) for t in torques]
    r0 = results[0]
    out = {
        'torque_n_m': np.asarray(torques, dtype=float),
        'input_angle_rad': r0.input_angle_rad,
        'contact_ratio': np.float64(r0.contact_ratio),
        'base_radius_1_m': np.float64(r0.base_radius_1_m),
        'base_pitch_m': np.float64(r0.base_pitch_m),
        'positions_per_mesh_cycle': np.int64(r0.positions_per_mesh_cycle),
        'positions_per_revolution': np.int64(cfg.gears.n_teeth_1 * r0.positions_per_mesh_cycle),
        'n_teeth_1': np.int64(cfg.gears.n_teeth_1),
        'n_teeth_2': np.int64(cfg.gears.n_teeth_2),
        'direction': np.int64(r0.direction),
        'label': np.str_(label),
    }
    for name in RESULT_ARRAYS:
        out[name] = np.stack([getattr(r, name) for r in results])
    for name in HEALTHY_ARRAYS:
        out['healthy_' + name] = np.stack([getattr(r, name) for r in healthy])
    return out


def run(args: argparse.Namespace) -> int:
    """Run the sweep, write the npz and the figures."""
    cfg = load_config(args.config, args.set)
    torques = args.torque if args.torque else [cfg.operating.output_torque_n_m]
    if any(t < 0 for t in torques):
        print('gear-sim quasistatic: --torque must be >= 0', file=sys.stderr)
        return 2
    label = os.path.splitext(os.path.basename(args.config))[0]
    t0 = time.perf_counter()
    data = sweep(cfg, torques, args.positions_per_mesh_cycle, label)
    elapsed = time.perf_counter() - t0
    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    np.savez(args.output, **data)
    lte = data['lte_loa_m'] * 1e6
    print(f'gear-sim quasistatic: {len(torques)} torque(s) x {lte.shape[1]} positions in '
          f'{elapsed:.2f} s; contact ratio {data["contact_ratio"]:.3f}')
    for t, row, k in zip(torques, lte, data['mesh_stiffness_n_per_m']):
        print(f'  {t:8.2f} N m: LTE {row.min():7.3f} .. {row.max():7.3f} um (LOA), '
              f'mean mesh stiffness {k.mean() / 1e6:7.2f} N/um')
    print(f'  wrote {args.output}')
    if args.plot:
        from gear_sim.mesh.plots import write_all

        for p in write_all(data, args.plot):
            print(f'  wrote {p}')
    return 0
