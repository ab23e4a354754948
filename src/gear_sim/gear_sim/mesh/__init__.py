"""The quasi-static mesh model: generated tooth geometry, compliance, contacts, load sharing.

``geometry`` (rack-generated profiles) -> ``compliance`` (potential energy + Sainsot fillet +
Weber-Banaschek contact) -> ``contacts`` -> ``load_sharing`` (eq. 2) -> ``quasistatic`` (LTE,
load sharing, pressure angle, the dynamic model's ``tables``); ``plots`` draws the results.
"""
from pathlib import Path

from gear_sim.dynamics import _jit_cache

# the mesh kernels call each other across files (quasistatic -> contacts -> compliance), which
# Numba's own cache does not track: key the cached kernels on the whole folder instead
_jit_cache.register(Path(__file__).resolve().parent)
