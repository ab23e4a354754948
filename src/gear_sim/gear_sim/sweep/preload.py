"""What a sweep worker needs, made ready once in the forkserver its worker processes fork from.

:func:`gear_sim.sweep.runner._local_cluster` starts the local Dask workers by ``forkserver``
where the platform has it. The forkserver imports this module once; every worker forked from it
then starts with NumPy, SciPy, Numba, rosbags and the simulator's modules already imported
(a spawned worker imports them afresh: about 1 CPU s each on this machine; the lazy kernels'
dispatchers are made here, :func:`gear_sim.dynamics._jit_cache.load_numba`), and with the
machine code of :data:`WORKER_KERNELS` already loaded from Numba's on-disk cache
(:func:`load_cached`): a worker loading it itself spent 0.3-0.7 CPU s at its first case
(docs/datasets.md, "Where a sweep's CPU goes"). Nothing is compiled here: a kernel whose
cache is missing or stale is left to the worker's first call, as without this module.
"""
from __future__ import annotations

import importlib

import gear_sim.dynamics.batched  # noqa: F401
import gear_sim.dynamics.stepper  # noqa: F401
import gear_sim.io.simulate_bag  # noqa: F401
import gear_sim.mesh.table_cache  # noqa: F401
import gear_sim.sweep.runner  # noqa: F401
from gear_rig.contract.typestore import rig_typestore
from gear_sim.dynamics import _jit_cache

#: the compiled functions a sweep worker calls from Python, ``(module, name)``: the initial
#: equilibrium's right-hand side, load torque and bearing force (``stepper.static_equilibrium``),
#: the single-run and both lane-batched kernels and the measured sensor chain
WORKER_KERNELS = (
    ('gear_sim.dynamics.integrator', '_rhs'),
    ('gear_sim.dynamics.integrator', 'load_torque'),
    ('gear_sim.dynamics.bearings', '_bearing_force'),
    ('gear_sim.dynamics.integrator', '_advance'),
    ('gear_sim.dynamics.batched', '_advance_lanes'),
    ('gear_sim.dynamics.lanes', '_advance_ode3'),
    ('gear_sim.dynamics.measurement', '_chain_kernel'),
)


def load_cached(dispatcher) -> int:
    """Load every overload of a Numba dispatcher that its on-disk cache holds; compile nothing.

    What the dispatcher's first call does for its signature (``Dispatcher.compile``: the cache
    lookup, then ``add_overload``), for each signature in the cache index. An entry of another
    machine, Numba version or source is skipped (the cache's own key check). Returns the number
    of overloads loaded; 0 also when the cache or Numba's internals are not as expected.
    """
    try:
        from numba.core import sigutils
        from numba.core.compiler_lock import global_compiler_lock

        cache = dispatcher._cache
        ctx = dispatcher.targetctx
        index = cache._cache_file._load_index()
        magic = ctx.codegen().magic_tuple()
    except Exception:          # noqa: BLE001 - no cache (or other internals): nothing to load
        return 0
    n = 0
    with global_compiler_lock:
        for key in list(index):
            try:
                sig = key[0]
                if key[1] != magic:
                    continue
                args, _ = sigutils.normalize_signature(sig)
                if tuple(args) in dispatcher.overloads:
                    continue
                cres = cache.load_overload(sig, ctx)
                if cres is None:
                    continue
                if not cres.objectmode:
                    ctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
                dispatcher.add_overload(cres)
                n += 1
            except Exception:  # noqa: BLE001 - left to the worker's first call
                continue
    return n


def load_worker_kernels() -> int:
    """:func:`load_cached` for each of :data:`WORKER_KERNELS`; the number of overloads loaded."""
    return sum(load_cached(getattr(importlib.import_module(mod), name))
               for mod, name in WORKER_KERNELS)


rig_typestore()       # the typestore with the rig's message types (cached per process)
# the kernels are decorated lazily (Numba is imported at the first kernel call): import Numba and
# make the dispatchers here, so that the workers fork with them (the lane kernel needs Numba)
_jit_cache.load_numba()
load_worker_kernels()
