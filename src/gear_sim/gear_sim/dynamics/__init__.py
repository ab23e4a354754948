"""The 19-dof dynamic model: model assembly, bearings, mesh forces, the Numba integrator.

``stepper`` is the public API (a :class:`~gear_sim.dynamics.stepper.RigStepper` advances the rig
block by block); ``integrator.advance`` is the typed kernel boundary below it and
``integrator.step`` the per-lane step. The kernels are decorated lazily and Numba is imported at
the first kernel call (:mod:`gear_sim.dynamics._jit_cache`), whose on-disk cache of this package
is keyed on the source of all its modules; where the ahead-of-time build of
:mod:`gear_sim.dynamics._aot` exists, the stepper runs on it without importing Numba.
"""
from pathlib import Path

from gear_sim.dynamics import _jit_cache

_jit_cache.register(Path(__file__).resolve().parent)
