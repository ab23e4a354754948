"""The simulator node's start-up, without rclpy: the stepper built with its kernels from the cache.

A Numba compile leaves its memory in the process that ran it (820 MB against 193 MB of RSS for
the simulator, docs/measurements.md), so the node never compiles: :func:`build_streaming_stepper`
builds under :func:`gear_sim.dynamics._jit_cache.no_compiles` and, when the cache is cold, lets a
short-lived child fill it first (:func:`gear_sim.dynamics._jit_cache.build_compiled_elsewhere`).
What the model cannot start (no static equilibrium, a divergence in the first block, a rig whose
geometry gives no finite set-up) becomes a :class:`gear_sim.params.ConfigError` with what to
change, which the node reports as one FATAL line and exit 2 (docs/errors.md).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path


def build_streaming_stepper(cfg, config_path: Path, overrides: Sequence[str] = (),
                            log: Callable[[str], None] | None = None):
    """Build the :class:`~gear_sim.dynamics.stepper.RigStepper` a streaming node runs.

    Parameters
    ----------
    cfg : gear_sim.params.RigConfig
        The loaded rig file (with ``overrides`` applied).
    config_path : pathlib.Path
        The rig file, for the compile child (it loads the same file and overrides).
    overrides : sequence of str
        The ``key=value`` overrides ``cfg`` was loaded with.
    log : callable, optional
        Takes one message per start-up step (the node's logger ``info``).

    Returns
    -------
    (stepper, how) : tuple
        The stepper, reset after a first block, and where its kernels came from: ``'ahead-of-time
        build'`` (:mod:`gear_sim.dynamics._aot`), else ``'cache'``, ``'child'`` or
        ``'in process'``.

    Raises
    ------
    gear_sim.params.ConfigError
        For what the model cannot start, with the keys to change.
    """
    from gear_sim.dynamics._jit_cache import build_compiled_elsewhere, warm_rig_argv
    from gear_sim.dynamics.stepper import RigStepper, SimulationDiverged
    from gear_sim.params import ConfigError
    from gear_sim.validity import EQUILIBRIUM_HINT

    def build():
        try:
            stepper = RigStepper(cfg)
        except SimulationDiverged as exc:
            raise ConfigError(f'no static equilibrium at start-up ({exc}); '
                              f'{EQUILIBRIUM_HINT}') from None
        except ArithmeticError as exc:
            raise ConfigError(f'the model cannot be set up for this rig ({type(exc).__name__}: '
                              f'{exc}); move the values towards config/table1_rig.yaml') from None
        try:
            stepper.advance(16)       # loads the block kernel before streaming starts
        except SimulationDiverged as exc:
            raise ConfigError(f'the model diverges at start-up ({exc}); a step too long for a '
                              'stiff or strongly damped mode: raise '
                              'simulation.substeps_per_sample') from None
        stepper.reset()
        return stepper

    stepper, how = build_compiled_elsewhere(build, warm_rig_argv(config_path, list(overrides)),
                                            log)
    if stepper.kernels.name == 'aot':      # gear-sim build-kernels: Numba not even imported
        how = 'ahead-of-time build'
    return stepper, how
