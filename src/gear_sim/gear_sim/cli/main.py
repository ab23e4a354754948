"""``gear-sim``: offline commands of the simulator.

Each subcommand lives in its own module exposing ``register(subparsers)``, which adds an argparse
subparser whose ``func(args) -> int`` runs it:

* ``gear-sim quasistatic``: quasi-static mesh sweep (``gear_sim.cli.quasistatic``)
* ``gear-sim simulate``: dynamic run straight to an MCAP bag (``gear_sim.cli.simulate``)
* ``gear-sim sweep``: labelled data sets on Dask (``gear_sim.cli.sweep``)
* ``gear-sim build-kernels``: the stepper's kernels compiled ahead of time
  (``gear_sim.cli.build_kernels``)

Exit statuses (every failure prints exactly one line on stderr, ``gear-sim COMMAND: ...``):

=====  =====================================================================================
0      success
1      the output cannot be written (it exists, or the disk refuses it)
2      bad input: command line, parameter file, ``--set`` value, physically invalid rig
3      the model cannot solve this rig (no static equilibrium, divergence, positions without
       a contact solution); what was computed before is kept and marked
4      internal error (a bug: please report it; ``GEAR_SIM_DEBUG=1`` shows the traceback)
130    interrupted (SIGINT / Ctrl-C); 143: terminated (SIGTERM). Output is closed cleanly.
=====  =====================================================================================
"""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

from gear_sim.cli.errors import EXIT_INPUT, EXIT_INTERNAL, EXIT_MODEL, EXIT_OUTPUT
from gear_sim.cli.errors import ModelError, Terminated
from gear_sim.params import ConfigError

SUBCOMMAND_MODULES = ('gear_sim.cli.quasistatic', 'gear_sim.cli.simulate', 'gear_sim.cli.sweep',
                      'gear_sim.cli.build_kernels')


def _on_sigterm(signum, frame):   # noqa: ARG001 - signal handler signature
    raise Terminated()


def build_parser() -> argparse.ArgumentParser:
    """The ``gear-sim`` argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(prog='gear-sim', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _one_line(text: object) -> str:
    return ' '.join(str(text).split())


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit status (table in the module docstring)."""
    # Installed first, so that a SIGTERM during start-up (imports, Numba compilation, the mesh
    # tables) ends the command at once, with its status, instead of after start-up.
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    command = 'gear-sim'
    try:
        args = build_parser().parse_args(argv)
        command = f'gear-sim {args.command}'
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f'{command}: configuration error: {_one_line(exc)}', file=sys.stderr)
        return EXIT_INPUT
    except ModelError as exc:
        print(f'{command}: model error: {_one_line(exc)}', file=sys.stderr)
        return EXIT_MODEL
    except KeyboardInterrupt:
        print(f'{command}: interrupted', file=sys.stderr)
        return 128 + signal.SIGINT
    except Terminated:
        print(f'{command}: terminated', file=sys.stderr)
        return 128 + signal.SIGTERM
    except OSError as exc:
        print(f'{command}: cannot write output: {_one_line(exc)}', file=sys.stderr)
        return EXIT_OUTPUT
    except Exception as exc:   # noqa: BLE001 - the promise is one line, never a traceback
        if os.environ.get('GEAR_SIM_DEBUG'):
            raise
        print(f'{command}: internal error: {type(exc).__name__}: {_one_line(exc)} (please '
              'report it; GEAR_SIM_DEBUG=1 shows the traceback)', file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == '__main__':
    sys.exit(main())
