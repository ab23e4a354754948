"""Modules a sweep worker needs, imported once in the forkserver its worker processes fork from.

:func:`gear_sim.sweep.runner._local_cluster` starts the local Dask workers by ``forkserver``
where the platform has it. The forkserver imports this module once; every worker forked from it
then starts with NumPy, SciPy, Numba, rosbags and the simulator's modules already imported
(a spawned worker imports them afresh: about 1 CPU s each on this machine; the lazy kernels'
dispatchers are made here, :func:`gear_sim.dynamics._jit_cache.load_numba`). Compiled Numba
code is not loaded here: each worker loads it from the on-disk cache at its first case.
"""
from __future__ import annotations

import gear_sim.dynamics.batched  # noqa: F401
import gear_sim.dynamics.stepper  # noqa: F401
import gear_sim.io.simulate_bag  # noqa: F401
import gear_sim.mesh.table_cache  # noqa: F401
import gear_sim.sweep.runner  # noqa: F401
from gear_rig.contract.typestore import rig_typestore
from gear_sim.dynamics import _jit_cache

rig_typestore()       # the typestore with the rig's message types (cached per process)
# the kernels are decorated lazily (Numba is imported at the first kernel call): import Numba and
# make the dispatchers here, so that the workers fork with them (the lane kernel needs Numba)
_jit_cache.load_numba()
