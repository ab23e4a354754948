"""RSS left by the Numba compile: the simulator's start-up in process vs in a child process.

Each case runs in a fresh process, as the simulator node starts: load the rig, build a
:class:`~gear_sim.dynamics.stepper.RigStepper`, advance one block of 16 samples, reset, then
stream 100 blocks of 750 samples; it prints the RSS after the build and after streaming [MB]
and the build time [s].

* ``--mode in-process``: build as the node did before (Numba compiles here when cold);
* ``--mode child``: build as the node does now
  (:func:`gear_sim.dynamics._jit_cache.build_compiled_elsewhere`: when cold, a short-lived
  child compiles and writes the cache, this process loads it).

``--cold`` points ``NUMBA_CACHE_DIR`` at a new empty folder (a first start after an install: a
compile of minutes on this machine); without it the cache in effect is used (warm after any
earlier run). Usage: ``python benchmarks/bench_jit_memory.py --mode child --cold``.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PATHS = [str(REPO / 'src' / p) for p in ('gear_rig', 'gear_sim', 'gear_analysis')]
CONFIG = REPO / 'config/scenarios/index_error_gear1.yaml'


def measure(mode: str) -> dict:
    """Build and stream in this process; return the figures."""
    import time

    import psutil

    from gear_sim.dynamics._jit_cache import build_compiled_elsewhere, warm_rig_argv
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config

    proc = psutil.Process()
    cfg = load_config(CONFIG, [])

    def build():
        st = RigStepper(cfg)
        st.advance(16)
        st.reset()
        return st
    t0 = time.perf_counter()
    if mode == 'child':
        stepper, how = build_compiled_elsewhere(build, warm_rig_argv(CONFIG), print)
    else:
        stepper, how = build(), 'in process (as it came)'
    build_s = time.perf_counter() - t0
    rss_build = proc.memory_info().rss / 1e6
    for _ in range(100):
        stepper.advance(750)
    return {'mode': mode, 'kernels': how, 'build_s': build_s, 'rss_after_build_mb': rss_build,
            'rss_after_100_blocks_mb': proc.memory_info().rss / 1e6}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--mode', choices=('in-process', 'child'), default='child')
    parser.add_argument('--cold', action='store_true', help='start from an empty Numba cache')
    parser.add_argument('--measure', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print('RESULT ' + json.dumps(measure(args.mode)), flush=True)
        return 0
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(PATHS + [os.environ.get('PYTHONPATH',
                                                                               '')]))
    if args.cold:
        env['NUMBA_CACHE_DIR'] = tempfile.mkdtemp(prefix='gear_numba_cold_')
    # the JIT kernels' memory: an ahead-of-time build (gear-sim build-kernels) would bypass them
    env['GEAR_SIM_AOT'] = '0'
    print(f'load average {os.getloadavg()[0]:.2f}; NUMBA_CACHE_DIR '
          f'{env.get("NUMBA_CACHE_DIR", "(not set: in-tree __pycache__)")}', flush=True)
    res = subprocess.run([sys.executable, __file__, '--measure', '--mode', args.mode],
                         env=env, capture_output=True, text=True, check=False)
    lines = res.stdout.splitlines()
    for line in lines:
        if not line.startswith('RESULT '):
            print('  ' + line)
    result = [json.loads(ln[7:]) for ln in lines if ln.startswith('RESULT ')]
    if res.returncode != 0 or not result:
        print(res.stderr[-2000:], file=sys.stderr)
        return 1
    r = result[0]
    print(f'{r["mode"]} ({"cold" if args.cold else "cache as it is"}): kernels {r["kernels"]}, '
          f'build {r["build_s"]:.1f} s, RSS after build {r["rss_after_build_mb"]:.1f} MB, after '
          f'100 blocks {r["rss_after_100_blocks_mb"]:.1f} MB; load average now '
          f'{os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
