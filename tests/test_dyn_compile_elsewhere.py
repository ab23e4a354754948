"""Numba compiles kept out of a long-running process (``gear_sim.dynamics._jit_cache``).

A compile leaves its memory in the process (measured for the simulator node: 820 MB of RSS after
compiling the rig's kernels in process, 193 MB when loading them from the cache), so the node
builds under :func:`~gear_sim.dynamics._jit_cache.no_compiles` and lets a child process fill
the on-disk cache. These tests use a small cached kernel of their own, in a module written to
``tmp_path`` (its cache lands in ``tmp_path/__pycache__``), compiled for real by Numba.
"""
from __future__ import annotations

import importlib
import sys
import threading

import pytest

from gear_sim.dynamics._jit_cache import ColdCache, build_compiled_elsewhere, no_compiles

KERNEL = """
from numba import njit


@njit(cache=True)
def cube(x):
    return x * x * x
"""


@pytest.fixture
def kernel_module(tmp_path, monkeypatch):
    """A fresh module with one cached kernel, and the child command that compiles it."""
    name = f'live2_kernel_{tmp_path.name.replace("-", "_")}'
    (tmp_path / f'{name}.py').write_text(KERNEL)
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module(name)
    child = [sys.executable, '-c', f'import sys; sys.path.insert(0, {str(tmp_path)!r}); '
             f'import {name}; {name}.cube(2.0)']
    yield mod, child
    sys.modules.pop(name, None)


def test_a_compile_is_refused_under_no_compiles(kernel_module):
    mod, _ = kernel_module
    with no_compiles(), pytest.raises(ColdCache, match='cube is not in the Numba cache'):
        mod.cube(2.0)
    assert not mod.cube.overloads             # nothing compiled here
    assert mod.cube(2.0) == 8.0               # outside the guard it compiles as usual


def test_a_compile_in_another_thread_is_not_refused(kernel_module):
    mod, _ = kernel_module
    out = []
    with no_compiles():
        t = threading.Thread(target=lambda: out.append(mod.cube(3.0)))
        t.start()
        t.join()
    assert out == [27.0]


def test_a_cold_cache_is_filled_by_the_child_and_loaded_here(kernel_module):
    mod, child = kernel_module
    said = []
    result, how = build_compiled_elsewhere(lambda: mod.cube(2.0), child, said.append)
    assert (result, how) == (8.0, 'child')
    assert said[0].startswith('compiling Numba kernels in a child process (cube is not')
    assert said[1].startswith('compiling Numba kernels in a child process took ')
    stats = mod.cube.stats
    assert sum(stats.cache_hits.values()) == 1    # loaded from the file the child wrote
    # warm now: no child
    assert build_compiled_elsewhere(lambda: mod.cube(5.0), ['false'], said.append) \
        == (125.0, 'cache')
    assert len(said) == 2


def test_a_failing_child_falls_back_to_compiling_here(kernel_module):
    mod, _ = kernel_module
    said = []
    fail = [sys.executable, '-c', 'import sys; sys.stderr.write("boom"); sys.exit(3)']
    assert build_compiled_elsewhere(lambda: mod.cube(2.0), fail, said.append) == (8.0,
                                                                                 'in process')
    assert 'the compile process failed (exit 3' in said[-1] and 'boom' in said[-1]


def test_a_child_that_does_not_fill_the_cache_falls_back_too(kernel_module):
    mod, _ = kernel_module
    said = []
    idle = [sys.executable, '-c', 'pass']          # exits 0, compiles nothing
    assert build_compiled_elsewhere(lambda: mod.cube(2.0), idle, said.append) == (8.0,
                                                                                 'in process')
    assert 'did not serve after the child compiled' in said[-1]


@pytest.mark.slow
def test_the_rig_child_compiles_everything_the_simulator_node_loads(monkeypatch):
    """After :func:`warm_rig_argv`'s process, the node's start-up needs no compile at all.

    On the JIT kernels (``GEAR_SIM_AOT=0``, here and in the child): with an ahead-of-time build
    the node compiles nothing anyway.
    """
    import subprocess

    from gear_sim.dynamics._jit_cache import warm_rig_argv
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config
    from test_dyn_reference import REPO

    monkeypatch.setenv('GEAR_SIM_AOT', '0')
    path = REPO / 'config/scenarios/index_error_gear1.yaml'
    res = subprocess.run(warm_rig_argv(path, ['operating.output_torque_n_m=40']),
                         capture_output=True, text=True, check=False, timeout=1800)
    assert res.returncode == 0, res.stderr
    with no_compiles():           # what SimulatorNode.configure runs, then a live change
        stepper = RigStepper(load_config(path, ['operating.output_torque_n_m=40']))
        assert stepper.kernels.name == 'jit'
        stepper.advance(16)
        stepper.reset()
        stepper.set_operating_point(output_torque_n_m=40.0)
        stepper.advance(16)
        stepper.set_operating_point(output_torque_n_m=80.0)
        stepper.advance(16)
