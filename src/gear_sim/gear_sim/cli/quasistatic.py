"""``gear-sim quasistatic``: quasi-static mesh sweep over the hunting period to an ``.npz``.

Example::

    gear-sim quasistatic config/scenarios/runout_gear1.yaml --torque 10 --torque 100
    --output runout.npz --plot figs/     (one line)

Arrays (leading axis = torque, in the order given) are documented in docs/mesh.md.
Finite or nothing: the npz holds a boolean ``solved`` array (torque, position); a position where
the model found no contact solution is ``False`` there and the command exits with status 3
(the other positions are kept). ``contact_normal_angle_rad`` is 0 in columns without contact
(``contact_kind`` -1). The size of the sweep is estimated before anything is allocated.
"""
from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from gear_sim.params import ConfigError, load_config

# Per-torque arrays copied from QuasiStaticResult, in the npz under the same names.
RESULT_ARRAYS = ('lte_rad', 'lte_loa_m', 'nlte_rad', 'contact_forces_n', 'back_contact_forces_n',
                 'contact_gear1_tooth', 'contact_gear2_tooth', 'contact_kind',
                 'contact_normal_angle_rad', 'load_sharing_ratio', 'pressure_angle_rad',
                 'mesh_stiffness_n_per_m', 'mesh_secant_stiffness_n_per_m', 'input_torque_n_m')
HEALTHY_ARRAYS = ('lte_rad', 'lte_loa_m', 'contact_forces_n', 'load_sharing_ratio',
                  'pressure_angle_rad', 'mesh_stiffness_n_per_m')
#: Default memory limit of one sweep [GiB].
DEFAULT_MAX_MEMORY_GIB = 4.0


def register(subparsers) -> None:
    """Add the ``quasistatic`` subcommand."""
    p = subparsers.add_parser('quasistatic', help='quasi-static loaded mesh sweep (LTE, LSR, '
                              'pressure angle, mesh stiffness) to an npz',
                              description=__doc__.splitlines()[0])
    p.add_argument('config', help='rig parameter file (ROS 2 layout, see config/)')
    p.add_argument('--torque', type=float, action='append', metavar='NM',
                   help='output torque [N m] (> 0); repeat for several (default: '
                   'operating.output_torque_n_m)')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='override a parameter (dotted key, YAML value)')
    p.add_argument('--positions-per-mesh-cycle', type=int, default=64, metavar='N',
                   help='input positions per angular pitch (default 64)')
    p.add_argument('--mesh-cycles', type=int, default=None, metavar='N',
                   help='mesh cycles to sweep (default: the hunting period lcm(Z1, Z2))')
    p.add_argument('--max-memory-gib', type=float, default=DEFAULT_MAX_MEMORY_GIB, metavar='GIB',
                   help='refuse sweeps whose estimated memory exceeds this (default '
                   '%(default)g GiB)')
    p.add_argument('--output', required=True, metavar='FILE.npz', help='output file')
    p.add_argument('--plot', metavar='DIR', help='write the Figs. 6-10 and 12 PNGs here')
    p.set_defaults(func=run)


def _finite_or_marked(res) -> np.ndarray:
    """Positions of one result with a finite solution (LTE, forces, pressure angle, stiffness)."""
    ok = np.isfinite(res.lte_rad) & np.isfinite(res.pressure_angle_rad)
    for name in ('contact_forces_n', 'back_contact_forces_n', 'load_sharing_ratio'):
        ok &= np.all(np.isfinite(getattr(res, name)), axis=1)
    for name in ('mesh_stiffness_n_per_m', 'mesh_secant_stiffness_n_per_m', 'input_torque_n_m',
                 'nlte_rad'):
        ok &= np.isfinite(getattr(res, name))
    return ok


def sweep(cfg, torques, positions_per_mesh_cycle: int, label: str,
          n_mesh_cycles: int | None = None) -> dict:
    """Faulty and healthy sweeps at every torque, as the npz mapping (with ``solved``)."""
    from gear_sim.mesh.quasistatic import solve_quasistatic

    kw = dict(positions_per_mesh_cycle=positions_per_mesh_cycle, n_mesh_cycles=n_mesh_cycles)
    results = [solve_quasistatic(cfg, t, **kw) for t in torques]
    healthy = [solve_quasistatic(cfg, t, with_errors=False, **kw) for t in torques]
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
    # No contact in a column is marked by contact_kind = -1; its normal angle is then 0.
    out['contact_normal_angle_rad'] = np.where(out['contact_kind'] >= 0,
                                               out['contact_normal_angle_rad'], 0.0)
    out['solved'] = np.stack([_finite_or_marked(r) for r in results])
    out['healthy_solved'] = np.stack([_finite_or_marked(r) for r in healthy])
    return out


def _check_size(cfg, n_torques: int, args) -> None:
    from gear_sim.mesh.geometry import pair_geometry
    from gear_sim.mesh.quasistatic import hunting_mesh_cycles
    from gear_sim.validity import quasistatic_cost

    if args.positions_per_mesh_cycle < 2:
        raise ConfigError('--positions-per-mesh-cycle must be >= 2, got '
                          f'{args.positions_per_mesh_cycle}')
    if args.mesh_cycles is not None and args.mesh_cycles < 1:
        raise ConfigError(f'--mesh-cycles must be >= 1, got {args.mesh_cycles}')
    if not (math.isfinite(args.max_memory_gib) and args.max_memory_gib > 0):
        raise ConfigError(f'--max-memory-gib must be > 0, got {args.max_memory_gib}')
    g = cfg.gears
    n_cyc = (hunting_mesh_cycles(g.n_teeth_1, g.n_teeth_2) if args.mesh_cycles is None
             else args.mesh_cycles)
    if args.plot and n_cyc < g.n_teeth_1:
        raise ConfigError(f'--plot needs at least one revolution of gear 1: --mesh-cycles >= '
                          f'{g.n_teeth_1}, got {n_cyc}')
    cost = quasistatic_cost(g, n_torques, args.positions_per_mesh_cycle, n_cyc,
                            pair_geometry(g).contact_ratio)
    gib = cost.peak_bytes / 2**30
    if gib > args.max_memory_gib:
        fit = max(1, int(n_cyc * args.max_memory_gib / gib))
        raise ConfigError(
            f'{g.n_teeth_1}/{g.n_teeth_2} teeth: {n_cyc} mesh cycles x '
            f'{args.positions_per_mesh_cycle} positions x {n_torques} torque(s) need about '
            f'{gib:.3g} GiB and {cost.seconds / 60.0:.3g} min, over --max-memory-gib '
            f'{args.max_memory_gib:g}; sweep fewer with --mesh-cycles {fit} (or fewer '
            '--positions-per-mesh-cycle), or raise --max-memory-gib')


def run(args: argparse.Namespace) -> int:
    """Run the sweep, write the npz and the figures; 3 if some position has no solution."""
    from gear_sim.cli.errors import ModelError
    from gear_sim.validity import check_load

    cfg = load_config(args.config, args.set)
    torques = args.torque if args.torque else [cfg.operating.output_torque_n_m]
    key = '--torque' if args.torque else 'operating.output_torque_n_m'
    for t in torques:
        if not (math.isfinite(t) and t > 0.0):
            raise ConfigError(f'{key} = {t:g}: the loaded sweep needs a torque > 0 N m (without '
                              'load the pressure angle and mesh stiffness are undefined; the '
                              'no-load transmission error is nlte_rad of any loaded sweep)')
        check_load(cfg, t, key=key)
    _check_size(cfg, len(torques), args)
    label = os.path.splitext(os.path.basename(args.config))[0]
    t0 = time.perf_counter()
    try:
        data = sweep(cfg, torques, args.positions_per_mesh_cycle, label, args.mesh_cycles)
    except (ArithmeticError, ValueError) as exc:
        raise ModelError(f'the mesh model cannot solve this rig: {type(exc).__name__}: {exc}; '
                         'move the geometry towards config/table1_rig.yaml') from None
    elapsed = time.perf_counter() - t0
    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    np.savez(args.output, **data)
    solved = data['solved'] & data['healthy_solved']
    lte = data['lte_loa_m'] * 1e6
    print(f'gear-sim quasistatic: {len(torques)} torque(s) x {lte.shape[1]} positions in '
          f'{elapsed:.2f} s; contact ratio {data["contact_ratio"]:.3f}')
    for t, row, k, ok in zip(torques, lte, data['mesh_stiffness_n_per_m'], solved):
        if ok.any():
            print(f'  {t:8.2f} N m: LTE {row[ok].min():7.3f} .. {row[ok].max():7.3f} um (LOA), '
                  f'mean mesh stiffness {k[ok].mean() / 1e6:7.2f} N/um')
    print(f'  wrote {args.output}')
    if not solved.all():
        bad = int((~solved).sum())
        raise ModelError(f'{bad} of {solved.size} positions have no contact solution (marked '
                         f'solved = False in {args.output}); the errors or the load move the '
                         'teeth outside the contact the model searches: reduce them')
    if args.plot:
        from gear_sim.mesh.plots import write_all

        for p in write_all(data, args.plot):
            print(f'  wrote {p}')
    return 0
