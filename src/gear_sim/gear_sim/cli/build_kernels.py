"""``gear-sim build-kernels``: the stepper's kernels compiled ahead of time (no Numba at start).

::

    gear-sim build-kernels [--directory DIR] [--check RIG.yaml | --no-check] [--force]

Builds the extension module of :mod:`gear_sim.dynamics._aot` for the current source, Numba,
NumPy, Python and CPU (its key) into the kernel cache (``$GEAR_SIM_CACHE_DIR/kernels``, else
``~/.cache/gear_sim/kernels``), unless a build with that key is there already (then it only
says so, in well under a second); checks a new build against the JIT kernels on a rig
(``config/table1_rig.yaml`` of the checkout, or ``--check``: the first blocks of ODE3 and
verlet_mm equal bit for bit) before it is put in place (a build that differs, or whose check
cannot run, is not installed; an existing one that fails ``--check`` is removed) and prints one
line saying where and with what key.
``make setup`` runs it. Needs a C and C++ compiler and Python's headers; without them it fails
with one line (exit 1) and the simulator keeps using the Numba JIT kernels; so it does with
``NUMBA_DISABLE_JIT`` set (the kernels are plain Python then). A cold build also
compiles (and caches) the JIT kernels it wraps: a few minutes of CPU (137-182 CPU s measured);
a warm one about 7 CPU s (15.6 s wall at load 4.4).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from gear_sim.cli.errors import EXIT_OUTPUT

#: the checkout's Table 1 rig (src/gear_sim/gear_sim/cli -> the repository root)
DEFAULT_RIG = Path(__file__).resolve().parents[4] / 'config' / 'table1_rig.yaml'


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``build-kernels`` subcommand."""
    p = subparsers.add_parser('build-kernels', help='compile the stepper kernels ahead of time '
                              '(warm start without importing Numba)',
                              description=__doc__.splitlines()[0])
    p.add_argument('--directory', metavar='DIR', default=None,
                   help='where to build (default: the kernel cache, see gear_sim.dynamics._aot)')
    p.add_argument('--check', metavar='RIG.yaml', default=None,
                   help=f'rig file of the check against the JIT kernels (default {DEFAULT_RIG})')
    p.add_argument('--no-check', action='store_true', help='skip that check')
    p.add_argument('--force', action='store_true', help='rebuild even when the build exists')
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Build (or find) the module, check it, print one line; returns the exit status."""
    import os
    import sys

    from gear_sim.dynamics import _aot

    if os.environ.get('NUMBA_DISABLE_JIT', '0').strip() not in ('', '0'):
        # numba.njit gives plain Python functions then, which numba.pycc cannot compile
        print('gear-sim build-kernels: cannot build: NUMBA_DISABLE_JIT is set (the kernels are '
              'plain Python then); unset it to build. The simulator keeps using the kernels '
              'as plain Python while it is set', file=sys.stderr)
        return EXIT_OUTPUT
    if not _aot.enabled():
        print(f'gear-sim build-kernels: note: {_aot.ENV_SWITCH}=0 is set, so the simulator '
              'will not load what this builds', file=sys.stderr)
    fields = _aot.key_fields()
    key = _aot.build_key()
    path = _aot.module_path(args.directory, key)
    what = (f"key {key}: dynamics source {fields['stamps']['dynamics'][:12]}, numba "
            f"{fields['numba']}, numpy {fields['numpy']}, {fields['abi']}, cpu {fields['cpu']}")
    t0 = time.perf_counter()
    # a new build is checked (on the checkout's rig when there is one) before it is put in
    # place; an existing one only with --check
    up_to_date = path.is_file() and not args.force
    rig = Path(args.check) if args.check else None
    if rig is None and not up_to_date and not args.no_check and DEFAULT_RIG.is_file():
        rig = DEFAULT_RIG
    if args.no_check:
        rig = None
    checked = f'; equal to the JIT kernels on {rig.name} (ode3, verlet_mm)' if rig else ''
    if up_to_date:
        done = 'up to date'
        if rig is not None:
            try:
                _aot.check(rig, args.directory)
            except _aot.BuildError as exc:
                path.unlink(missing_ok=True)
                raise RuntimeError(f'the build failed its check and was removed: {exc}'
                                   ) from None
    else:
        try:
            _aot.build(args.directory, check_rig=rig)
        except _aot.BuildError as exc:
            print(f'gear-sim build-kernels: cannot build: {exc}; the simulator keeps using the '
                  'Numba JIT kernels', file=sys.stderr)
            return EXIT_OUTPUT
        done = f'built in {time.perf_counter() - t0:.1f} s'
    print(f'gear-sim build-kernels: {done}: {path} ({what}){checked}')
    return 0
