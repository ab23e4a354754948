"""The sweep workers' preload: kernels loaded from Numba's on-disk cache, never compiled.

``gear_sim.sweep.preload`` runs in the forkserver every local sweep worker forks from, before
the first fork. It must never compile (a cold compile there would stall the cluster's start for
minutes), and the code it loads must be the code a first call would load: the same results to
the bit. Both are checked in fresh processes.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

from test_dyn_reference import REPO

#: a fresh process: optionally import the preload, then a short single run and a 2-lane batch
#: on each lane kernel, on rectangular tables; prints the kernels' signature and cache-miss
#: counts and the results
_SCRIPT = r"""
import importlib, json, sys
sys.path.insert(0, sys.argv[1])
counts = {}
if sys.argv[2] == 'preload':
    import gear_sim.sweep.preload as pre
    kernels = [getattr(importlib.import_module(m), n) for m, n in pre.WORKER_KERNELS]
    counts['after_import'] = [len(k.signatures) for k in kernels]
    counts['misses_after_import'] = [sum(k.stats.cache_misses.values()) for k in kernels]
    counts['again'] = pre.load_worker_kernels()
if sys.argv[3] == 'run':
    from test_dyn_reference import config, rectangular_tables, zero_errors
    from gear_sim.dynamics.batched import BatchedStepper
    from gear_sim.dynamics.stepper import RigStepper
    cfg = config('operating.output_torque_n_m=50')
    cfg2 = config('operating.output_torque_n_m=50', 'faults.gear_1.runout_eccentricity_m=4e-6')
    tables = rectangular_tables(cfg)
    st = RigStepper(cfg, mesh_tables=tables, index_errors=zero_errors(cfg))
    single = st.advance(20)
    lanes = BatchedStepper([cfg, cfg2], mesh_tables=tables).advance(20)
    lanes += BatchedStepper([cfg, cfg2], mesh_tables=tables, kernel='lane_major').advance(20)
    out = [single.signals[t].data.tolist() for t in sorted(single.signals)]
    out += [b.signals[t].data.tolist() for b in lanes for t in sorted(b.signals)]
    counts['results'] = out
if sys.argv[2] == 'preload':
    counts['misses_at_end'] = [sum(k.stats.cache_misses.values()) for k in kernels]
print(json.dumps(counts))
"""


#: hang guard of one child, not a speed goal: a run on a cold cache compiles the single-run
#: kernel and both lane kernels with the JIT (the lane kernel alone took 13-22 min beside two
#: CPU-bound processes, 2026-12-17)
CHILD_TIMEOUT_S = 3600


def _run(mode: str, run: str, env_extra: dict | None = None) -> dict:
    env = dict(os.environ, **(env_extra or {}))
    proc = subprocess.run([sys.executable, '-c', _SCRIPT, str(REPO / 'tests'), mode, run],
                          env=env, capture_output=True, text=True, timeout=CHILD_TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_preload_with_an_empty_cache_loads_and_compiles_nothing(tmp_path):
    got = _run('preload', 'none', {'NUMBA_CACHE_DIR': str(tmp_path / 'empty_cache')})
    n = len(got['after_import'])
    assert n == 7
    assert got['after_import'] == [0] * n          # no signature: nothing compiled
    assert got['misses_after_import'] == [0] * n
    assert got['again'] == 0


def test_preloaded_kernels_are_the_cached_ones_and_give_the_same_results():
    # both children on the JIT kernels: with the ahead-of-time build of `make setup` the single
    # run never calls (so never caches) the JIT's _advance, _rhs, ...; a fresh clone's in-tree
    # cache then had nothing for the preload to load (CI at 5a3c174); here the plain run warms
    # every one of the seven and the preloaded run must need no compile of its own
    jit = {'GEAR_SIM_AOT': '0'}
    plain = _run('plain', 'run', jit)              # warms the cache if it is cold
    pre = _run('preload', 'run', jit)
    n = len(pre['after_import'])
    assert all(c >= 1 for c in pre['after_import']), pre['after_import']
    assert pre['misses_after_import'] == [0] * n   # loaded from disk, not compiled
    assert pre['misses_at_end'] == [0] * n         # and the run needed nothing else
    assert pre['again'] == 0                       # a second load finds them in place
    assert pre['results'] == plain['results']      # bit for bit (JSON floats round-trip)
