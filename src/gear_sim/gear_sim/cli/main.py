"""``gear-sim``: offline commands of the simulator.

Each subcommand lives in its own module exposing ``register(subparsers)``, which adds an argparse
subparser whose ``func(args) -> int`` runs it:

* ``gear-sim quasistatic``: quasi-static mesh sweep (``gear_sim.cli.quasistatic``)
* ``gear-sim simulate``: dynamic run straight to an MCAP bag (``gear_sim.cli.simulate``)
* ``gear-sim sweep``: labelled data sets on Dask (``gear_sim.cli.sweep``)
"""
from __future__ import annotations

import argparse
import importlib
import sys

from gear_sim.params import ConfigError

SUBCOMMAND_MODULES = ('gear_sim.cli.quasistatic', 'gear_sim.cli.simulate', 'gear_sim.cli.sweep')


def build_parser() -> argparse.ArgumentParser:
    """The ``gear-sim`` argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(prog='gear-sim', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit status (2 for a bad configuration)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f'gear-sim {args.command}: configuration error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
