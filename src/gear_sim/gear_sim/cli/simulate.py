"""``gear-sim simulate``: a dynamic run straight to a rosbag2 MCAP bag.

::

    gear-sim simulate CONFIG --duration S [--set key=value ...] --output BAG [--scenario NAME]

Streams block by block (``simulation.block_size_samples``), so memory does not grow with the
duration; writes the same topics and messages as the live simulator (see
:mod:`gear_rig.contract.channels`), ground truth first. Progress goes to stderr.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``simulate`` subcommand."""
    p = subparsers.add_parser('simulate', help='dynamic run straight to an MCAP bag',
                              description=__doc__.splitlines()[0])
    p.add_argument('config', help='parameter file (ROS 2 layout, e.g. config/table1_rig.yaml)')
    p.add_argument('--duration', type=float, required=True, metavar='S',
                   help='simulated duration [s]')
    p.add_argument('--set', dest='overrides', action='append', default=[], metavar='KEY=VALUE',
                   help='override a parameter (dotted key, YAML value); repeatable')
    p.add_argument('--output', required=True, metavar='BAG', help='bag folder to create')
    p.add_argument('--scenario', default=None,
                   help='ground-truth scenario label (default: the config file name)')
    p.add_argument('--quiet', action='store_true', help='no progress output')
    p.set_defaults(func=run)
    return p


def _peak_rss_mib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


#: What to change when the start-up equilibrium is not found (the model's usual culprits).
_EQUILIBRIUM_HINT = ('change what carries the load: more bearings.n_balls, a stiffer '
                     'bearings.contact_stiffness_n_per_m1p5 or shaft, less clearance, or a '
                     'smaller operating.output_torque_n_m; config/table1_rig.yaml solves')


def run(args: argparse.Namespace) -> int:
    """Run the simulation; returns the exit status (table in :mod:`gear_sim.cli.main`)."""
    from gear_sim.cli.errors import EXIT_MODEL, ModelError
    from gear_sim.params import ConfigError, load_config
    from gear_sim.io.bag_writer import RigBagWriter
    from gear_sim.dynamics.stepper import RigStepper, SimulationDiverged

    if not (math.isfinite(args.duration) and args.duration > 0.0):
        raise ConfigError(f'--duration must be a positive number of seconds, got {args.duration}')
    if os.path.lexists(args.output):
        print(f'gear-sim simulate: {args.output} exists; choose a new bag path', file=sys.stderr)
        return 1
    cfg = load_config(args.config, args.overrides)
    fs = float(cfg.simulation.output_sample_rate_hz)
    n_total = int(round(args.duration * fs))
    if n_total < 1:
        raise ConfigError(f'--duration {args.duration} s is shorter than one sample')
    scenario = args.scenario if args.scenario is not None else Path(args.config).stem
    wall0 = time.monotonic()
    try:
        stepper = RigStepper(cfg)
    except SimulationDiverged as exc:
        raise ModelError(f'no static equilibrium at start-up ({exc}); {_EQUILIBRIUM_HINT}') \
            from None
    except (ArithmeticError, ValueError) as exc:
        raise ModelError(f'the model cannot be set up for this rig (mesh tables, bearings, '
                         f'start-up state: {type(exc).__name__}: {exc}); move the values towards '
                         'config/table1_rig.yaml') from None
    stepper.scenario = scenario
    block = cfg.simulation.block_size_samples
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    log(f'gear-sim simulate: {scenario}, {args.duration:g} s at {fs:g} Hz '
        f'({stepper.substeps} ODE3 steps per sample), set-up {time.monotonic() - wall0:.1f} s')
    wall1 = time.monotonic()
    last = wall1
    try:
        with RigBagWriter(args.output) as bag:
            bag.write_ground_truth(stepper.ground_truth())
            done = 0
            while done < n_total:
                blk = stepper.advance(min(block, n_total - done))
                bag.write_block(blk)
                done += blk.n_samples
                now = time.monotonic()
                if now - last >= 1.0 or done == n_total:
                    last = now
                    sim = done / fs
                    log(f'  {sim:8.3f} / {args.duration:g} s simulated '
                        f'({100.0 * done / n_total:5.1f} %), '
                        f'{sim / max(now - wall1, 1e-9):5.2f}x real time')
    except SimulationDiverged as exc:
        # within the first 100 samples it is usually the step, not the physics
        hint = ('; it diverged at once: the step may be too long for a stiff or strongly damped '
                'mode, try a larger simulation.substeps_per_sample'
                if exc.time_s * fs < 100 else '')
        print(f'gear-sim simulate: model error: {exc}; the bag holds the samples before it'
              f'{hint}', file=sys.stderr)
        return EXIT_MODEL
    wall = time.monotonic() - wall1
    log(f'gear-sim simulate: wrote {args.output} ({bag.n_messages} messages) in {wall:.1f} s, '
        f'{args.duration / max(wall, 1e-9):.2f}x real time, peak RSS {_peak_rss_mib():.0f} MiB')
    return 0
