"""``gear-sim simulate``: a dynamic run straight to a rosbag2 MCAP bag.

::

    gear-sim simulate CONFIG --duration S [--set key=value ...] --output BAG [--scenario NAME]
        [--profile PROFILE.yaml] [--topics all|cm|T1,T2] [--float32] [--compression none|zstd]

Streams block by block (``simulation.block_size_samples``), so memory does not grow with the
duration; writes the same topics and messages as the live simulator (see
:mod:`gear_rig.contract.channels`), ground truth first and again at every change of an
operating profile (:mod:`gear_sim.dynamics.profiles`). Compact bags: ``--topics cm`` (measured
encoders, accelerometers, the exact transmission error), ``--float32``
(``SignalBlock.data_f32``), ``--compression zstd`` (MCAP chunks). The bag is written as
``.NAME.partial`` and renamed when complete (after a divergence it holds the samples before
it). Progress goes to stderr.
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
    add_bag_options(p)
    p.add_argument('--profile', default=None, metavar='YAML',
                   help='operating profile: a YAML file holding a mapping with "kind" '
                        '(constant, steps, ramp, run_up, run_down, load_cycle)')
    p.set_defaults(func=run)
    return p


def add_bag_options(p: argparse.ArgumentParser, *, topics_default: str | None = 'all') -> None:
    """The compact-bag options of the offline commands, ``gear-rig run`` and the recorder.

    ``topics_default``: the recorder passes None (``--topics`` not given: every rig topic, or
    the ``--topic`` list it is exclusive with).
    """
    p.add_argument('--topics', default=topics_default, metavar='PRESET|LIST',
                   help='block topics to write: all (default), cm (measured encoders, '
                        'accelerometers, transmission error), sensors (encoders, '
                        'accelerometers) or a '
                        'comma-separated list (encoders,accelerometers,...); the other rig '
                        'topics (tachometers, ground truth, clock) are always written')
    p.add_argument('--float32', action='store_true',
                   help='store signal blocks as float32 (SignalBlock.data_f32; the encoders '
                        'stay float64)')
    p.add_argument('--compression', default='none', choices=('none', 'zstd'),
                   help='MCAP chunk compression (default none)')


def bag_options(args: argparse.Namespace):
    """:class:`~gear_sim.io.bag_writer.BagOptions` of the parsed options (ConfigError if bad)."""
    from gear_sim.io.bag_writer import BagOptions
    from gear_sim.params import ConfigError

    try:
        return BagOptions.from_strings(args.topics, args.float32, args.compression)
    except ValueError as exc:
        raise ConfigError(f'--topics: {exc}') from exc


def load_profile_file(path: str, *, duration_s: float, default_ramp_s: float):
    """The operating profile of a YAML file (ConfigError naming the file and key)."""
    from gear_sim.dynamics.profiles import profile_from_dict
    from gear_sim.params import ConfigError, yaml_load

    try:
        with open(path, encoding='utf-8') as fh:
            spec = yaml_load(fh)
    except OSError as exc:
        raise ConfigError(f'cannot read profile {path}: {exc.strerror}') from exc
    return profile_from_dict(spec, duration_s=duration_s, default_ramp_s=default_ramp_s,
                             where=f'{path}: profile')


def _peak_rss_mib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


#: What to change when the start-up equilibrium is not found (the model's usual culprits).


def run(args: argparse.Namespace) -> int:
    """Run the simulation; returns the exit status (table in :mod:`gear_sim.cli.main`)."""
    from gear_sim.cli.errors import EXIT_MODEL, ModelError
    from gear_sim.dynamics import profiles
    from gear_sim.dynamics.stepper import RigStepper, SimulationDiverged
    from gear_sim.io.simulate_bag import simulate_to_bag
    from gear_sim.params import ConfigError, load_config
    from gear_sim.validity import EQUILIBRIUM_HINT

    if not (math.isfinite(args.duration) and args.duration > 0.0):
        raise ConfigError(f'--duration must be a positive number of seconds, got {args.duration}')
    if os.path.lexists(args.output):
        print(f'gear-sim simulate: {args.output} exists; choose a new bag path', file=sys.stderr)
        return 1
    options = bag_options(args)
    cfg = load_config(args.config, args.overrides)
    profile = profiles.CONSTANT
    if args.profile is not None:
        profile = load_profile_file(args.profile, duration_s=args.duration,
                                    default_ramp_s=cfg.simulation.ramp_duration_s)
        cfg = load_config(args.config, list(args.overrides) + profiles.start_overrides(profile))
    scenario = args.scenario if args.scenario is not None else Path(args.config).stem
    wall0 = time.monotonic()
    try:
        stepper = RigStepper(cfg)
    except SimulationDiverged as exc:
        raise ModelError(f'no static equilibrium at start-up ({exc}); {EQUILIBRIUM_HINT}') \
            from None
    except (ArithmeticError, ValueError) as exc:
        raise ModelError(f'the model cannot be set up for this rig (mesh tables, bearings, '
                         f'start-up state: {type(exc).__name__}: {exc}); move the values towards '
                         'config/table1_rig.yaml') from None
    stepper.scenario = scenario
    fs = stepper.sample_rate_hz
    n_total = int(round(args.duration * fs))
    if n_total < 1:
        raise ConfigError(f'--duration {args.duration} s is shorter than one sample')
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    log(f'gear-sim simulate: {scenario}, {args.duration:g} s at {fs:g} Hz '
        f'({stepper.substeps} {stepper.integrator} steps per sample), profile {profile.kind}, '
        f'set-up {time.monotonic() - wall0:.1f} s')
    wall1 = time.monotonic()
    last = [wall1]

    def progress(done: int) -> None:
        now = time.monotonic()
        if now - last[0] >= 1.0 or done == n_total:
            last[0] = now
            sim = done / fs
            log(f'  {sim:8.3f} / {args.duration:g} s simulated '
                f'({100.0 * done / n_total:5.1f} %), '
                f'{sim / max(now - wall1, 1e-9):5.2f}x real time')

    try:
        stats = simulate_to_bag(stepper, args.output, n_total, profile=profile,
                                options=options, progress=progress, keep_partial=True)
    except SimulationDiverged as exc:
        # within the first 100 samples it is usually the step, not the physics
        hint = ('; it diverged at once: the step may be too long for a stiff or strongly damped '
                'mode, try a larger simulation.substeps_per_sample'
                if exc.time_s * fs < 100 else '')
        print(f'gear-sim simulate: model error: {exc}; the bag holds the samples before it'
              f'{hint}', file=sys.stderr)
        return EXIT_MODEL
    wall = time.monotonic() - wall1
    log(f'gear-sim simulate: wrote {args.output} ({stats["n_messages"]} messages, '
        f'{stats["bytes"] / 1e6:.1f} MB) in {wall:.1f} s, '
        f'{args.duration / max(wall, 1e-9):.2f}x real time, peak RSS {_peak_rss_mib():.0f} MiB')
    return 0
