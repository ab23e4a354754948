"""The 19-dof dynamic model: model assembly, bearings, mesh forces, the Numba integrator.

``stepper`` is the public API (a :class:`~gear_sim.dynamics.stepper.RigStepper` advances the rig
block by block); ``integrator.advance`` is the typed kernel boundary below it and
``integrator.step`` the per-lane step. The Numba on-disk cache of this package is keyed on the
source of all its modules (:mod:`gear_sim.dynamics._jit_cache`), which also keeps Numba's BLAS
probe from importing all of scipy.linalg at the first kernel load.
"""
from pathlib import Path

from gear_sim.dynamics import _jit_cache

_jit_cache.register(Path(__file__).resolve().parent)
_jit_cache.load_cython_blas_alone()
