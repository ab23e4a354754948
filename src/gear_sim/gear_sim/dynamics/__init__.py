"""The 19-dof dynamic model: model assembly, bearings, mesh forces, the Numba integrator.

``stepper`` is the public API (a :class:`~gear_sim.dynamics.stepper.RigStepper` advances the rig
block by block); the kernels in ``integrator``, ``mesh_forces``, ``bearings`` and ``sensors`` are
private to it.
"""
