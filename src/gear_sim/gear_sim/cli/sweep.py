"""``gear-sim sweep``: many labelled runs on Dask, one bag per case plus a manifest.

::

    gear-sim sweep SPEC.yaml --output DIR [--workers N | --scheduler ADDRESS]
        [--lane-width W] [--manifest parquet|csv] [--retry-failed] [--quiet]

The spec (:mod:`gear_sim.sweep.spec`) lists explicit cases, a grid and seeded random draws of
rig-file keys; the runner (:mod:`gear_sim.sweep.runner`) writes ``DIR/bags/<case_id>`` and
``DIR/manifest.parquet``. Re-running the same command resumes; Ctrl-C leaves every finished bag
and the manifest consistent. Exit status: 0 all done, 1 some cases failed, 2 bad spec, 130
interrupted.
"""
from __future__ import annotations

import argparse


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand."""
    p = subparsers.add_parser('sweep', help='many labelled runs on Dask (bags + manifest)',
                              description=__doc__.splitlines()[0])
    p.add_argument('spec', help='sweep spec (YAML; see gear_sim.sweep.spec)')
    p.add_argument('--output', required=True, metavar='DIR', help='sweep folder (resumable)')
    p.add_argument('--workers', type=int, default=2, metavar='N',
                   help='processes of the local Dask cluster (default 2)')
    p.add_argument('--scheduler', default=None, metavar='ADDRESS',
                   help='a running Dask scheduler (tcp://host:8786) instead of a local cluster')
    p.add_argument('--lane-width', type=int, default=None, metavar='W',
                   help='cases per lane-batched kernel (default: lane_width of the spec, 1)')
    p.add_argument('--manifest', default='parquet', choices=('parquet', 'csv'),
                   help='manifest format (default parquet)')
    p.add_argument('--retry-failed', action='store_true',
                   help='run the cases recorded as failed again')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Load the spec and run the sweep; returns the exit status."""
    from gear_sim.params import ConfigError
    from gear_sim.sweep.runner import run_sweep
    from gear_sim.sweep.spec import MAX_LANE_WIDTH, load_spec

    if args.workers < 1:
        raise ConfigError(f'--workers must be at least 1, got {args.workers}')
    if args.lane_width is not None and not 1 <= args.lane_width <= MAX_LANE_WIDTH:
        raise ConfigError(f'--lane-width must be in [1, {MAX_LANE_WIDTH}], got {args.lane_width}')
    spec = load_spec(args.spec)
    return run_sweep(spec, args.output, workers=args.workers, scheduler=args.scheduler,
                     manifest_format=args.manifest, retry_failed=args.retry_failed,
                     progress=not args.quiet, lane_width=args.lane_width)
