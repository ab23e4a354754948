"""Lazy kernels and the ahead-of-time build (``gear_sim.dynamics._jit_cache``, ``_aot``).

Sources of truth: the JIT kernels themselves. The ahead-of-time module wraps the very kernels the
JIT path runs (the same compiled code, linked into an extension module), so every block must be
equal bit for bit (``np.array_equal``, no tolerance), with faults, noise, an operating-point
ramp and both integrators of interest; and a fresh process on a build must never import Numba.
The build (``numba.pycc`` and the C compiler) takes about 7 CPU s (15 s wall at load 4.4) when the
Numba cache of the wrapped kernels is warm (minutes when cold), hence ``slow``.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from gear_sim.dynamics import _aot, _jit_cache
from gear_sim.dynamics.stepper import RigStepper, table_torques
from gear_sim.mesh.table_cache import cached_mesh_tables
from gear_sim.params import load_config
from test_dyn_reference import REPO

SRC = os.pathsep.join(str(REPO / 'src' / p) for p in ('gear_rig', 'gear_sim'))
RIG = REPO / 'config' / 'scenarios' / 'index_error_gear1.yaml'
#: faults on both gears (index error of the scenario, run-out on gear 2) and sensor noise
FAULTS = ('faults.gear_2.runout_eccentricity_m=1.5e-5', 'faults.gear_2.runout_angle_rad=0.7',
          'sensors.accelerometer_noise_m_s2=0.3', 'operating.output_torque_n_m=60')


def _env(**extra) -> dict:
    env = dict(os.environ, PYTHONPATH=SRC)
    env.pop('PYTHONDONTWRITEBYTECODE', None)
    env.update(extra)
    return env


def _run(code: str, env: dict, timeout: float = 600) -> str:
    proc = subprocess.run([sys.executable, '-c', textwrap.dedent(code)], env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:]
    return proc.stdout


_LAZY = """
import sys
sys.path.insert(0, sys.argv[1])
import gear_sim.dynamics.stepper, gear_sim.dynamics.batched, gear_sim.mesh.quasistatic
from gear_sim.dynamics import _jit_cache
with _jit_cache.no_compiles():
    pass
print('numba' in sys.modules)
import lazy_kernels as lk
kept = lk.outer                            # a reference outside module globals
print(type(lk.inner).__name__, lk.outer(1.0), lk.unrolled(2.0))
print('numba' in sys.modules, type(lk.inner).__name__, lk.alias is lk.inner, kept(2.0),
      len(kept.signatures), type(gear_sim.dynamics.integrator._advance).__name__)
import numba
@_jit_cache.njit
def late(x):
    return lk.inner(x) - 1.0
print(type(late).__name__, late(1.0), _jit_cache.NUMBA_WITHOUT_COVERAGE)
"""
_LAZY_MODULE = """
from gear_sim.dynamics._jit_cache import literal_unroll, njit

@njit
def inner(x):
    return x + 1.0

alias = inner

@njit(error_model='numpy')
def outer(x):
    return 2.0 * alias(x)

_TERMS = (1.0, 2, 3.0)

@njit
def unrolled(x):
    s = 0.0
    for t in literal_unroll(_TERMS):
        s += t * x
    return s
"""


def test_kernels_are_lazy_until_the_first_call(tmp_path):
    """Import without Numba; the first call makes every dispatcher and rebinds the globals."""
    (tmp_path / 'lazy_kernels.py').write_text(_LAZY_MODULE)
    code = _LAZY.replace('sys.argv[1]', repr(str(tmp_path)))
    out = _run(code, _env()).split('\n')
    assert out[0] == 'False'                           # imports and no_compiles: no Numba
    assert out[1] == 'LazyKernel 4.0 12.0'             # 2 (1 + 1); (1 + 2 + 3) 2
    # after the call: Numba imported, every lazy kernel of every module is a dispatcher (the
    # alias too), a kept reference forwards to it
    assert out[2] == 'True CPUDispatcher True 6.0 1 CPUDispatcher'
    assert out[3] == 'CPUDispatcher 1.0 True'           # decorated later: a dispatcher at once


def test_kernels_are_dispatchers_at_once_when_numba_was_imported_first(tmp_path):
    """Nothing to save then, and other code's kernels may call ours: no lazy kernel is made."""
    (tmp_path / 'lazy_kernels.py').write_text(_LAZY_MODULE)
    code = f"""
import sys
sys.path.insert(0, {str(tmp_path)!r})
import numba
import lazy_kernels as lk
from gear_sim.dynamics import _jit_cache

@numba.njit
def theirs(x):
    return lk.outer(x) + 1.0

print(type(lk.inner).__name__, lk.alias is lk.inner, _jit_cache.numba_loaded(), theirs(1.0),
      lk.unrolled(1.0))
"""
    assert _run(code, _env()).split() == ['CPUDispatcher', 'True', 'True', '5.0', '6.0']


def _blocks(stepper: RigStepper, n: int = 400) -> list:
    out = [stepper.advance(n)]
    stepper.set_operating_point(output_torque_n_m=90.0)
    out.append(stepper.advance(n))
    out.append(stepper.advance(n))
    return out


def _assert_equal_blocks(a: list, b: list) -> None:
    for x, y in zip(a, b, strict=True):
        assert x.signals.keys() == y.signals.keys()
        for topic in x.signals:
            assert np.array_equal(x.signals[topic].data, y.signals[topic].data), topic
        for tx, ty in zip(x.tach, y.tach, strict=True):
            assert tx.first_pulse_index == ty.first_pulse_index
            assert np.array_equal(tx.pulse_times_s, ty.pulse_times_s)


def test_key_and_switch(monkeypatch, tmp_path):
    """Any source change gives a new key (so no stale build loads); GEAR_SIM_AOT=0 turns it off."""
    key = _aot.build_key()
    assert len(key) == 20
    assert _aot.module_path(tmp_path).name.startswith(f'_gear_sim_kernels_{key}')
    folder = str(_aot.SOURCE_DIRS[0])
    monkeypatch.setitem(_jit_cache._STAMPS, folder, '0' * 64)
    assert _aot.build_key() != key
    monkeypatch.undo()
    assert _aot.build_key() == key
    assert _aot.load(tmp_path) is None and _aot.kernels(tmp_path) is _aot.JIT
    fields = _aot.key_fields()
    assert fields['numba'] and fields['numba'][0].isdigit()
    assert fields['abi'] == __import__('sysconfig').get_config_var('EXT_SUFFIX')
    monkeypatch.setenv(_aot.ENV_SWITCH, '0')
    assert not _aot.enabled() and _aot.kernels() is _aot.JIT


def test_a_build_loaded_from_one_directory_is_not_the_answer_for_another(monkeypatch, tmp_path):
    """``load(directory)`` answers for that directory only.

    CI at e755815: ``make setup`` had built into the user cache, the stepper had loaded it, and
    ``load(empty folder)`` returned it.
    """
    other = tmp_path / 'other'
    other.mkdir()
    elsewhere = _aot.module_path(other)
    elsewhere.write_bytes(b'')                   # the file exists there; its module is loaded
    monkeypatch.setitem(_aot._LOADED, str(elsewhere.resolve()), object())
    empty = tmp_path / 'empty'
    empty.mkdir()
    assert _aot.load(empty) is None
    assert _aot.load(other) is _aot._LOADED[str(elsewhere.resolve())]


def test_build_without_a_compiler_fails_with_one_line(tmp_path):
    out = subprocess.run([sys.executable, '-m', 'gear_sim.cli.main', 'build-kernels',
                          '--directory', str(tmp_path)],
                         env=_env(CC=str(tmp_path / 'no-such-cc')), capture_output=True,
                         text=True, timeout=600, check=False)
    assert out.returncode == 1, out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('gear-sim build-kernels: cannot build: no '
                                                   'working C and C++ compiler'), out.stderr
    assert 'keeps using the Numba JIT kernels' in lines[0]
    assert not list(tmp_path.glob('_gear_sim_kernels_*'))


def test_build_with_numba_disabled_fails_with_one_line(tmp_path):
    # NUMBA_DISABLE_JIT makes the kernels plain Python, which numba.pycc cannot compile: the
    # command said 'GEAR_SIM_AOT=0 is set' and then 'internal error: TypingError' (exit 4)
    out = subprocess.run([sys.executable, '-m', 'gear_sim.cli.main', 'build-kernels',
                          '--directory', str(tmp_path)], env=_env(NUMBA_DISABLE_JIT='1'),
                         capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 1, out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('gear-sim build-kernels: cannot build: '
                                                   'NUMBA_DISABLE_JIT is set'), out.stderr
    assert not list(tmp_path.iterdir())


_TINY = """
import sys
from numba.pycc import CC
from gear_sim.dynamics import _aot

cc = CC('tiny_aot_module')
cc.output_dir = sys.argv[1]
cc.verbose = False


@cc.export('twice', 'f8(f8)')
def twice(x):
    return 2.0 * x


try:
    _aot.compile_module(cc)
except _aot.BuildError as exc:
    print('BuildError:', str(exc).splitlines()[0])
else:
    sys.path.insert(0, sys.argv[1])
    import tiny_aot_module
    print('built', tiny_aot_module.twice(2.5))
"""

#: gcc without Python's include directories, as where Python's headers (python3-dev) are missing
_NO_HEADERS_CC = """#!/bin/bash
args=()
for a in "$@"; do [[ $a == -I*include/python3* ]] || args+=("$a"); done
exec gcc "${args[@]}"
"""


@pytest.mark.slow
@pytest.mark.skipif(shutil.which('gcc') is None, reason='needs gcc')
def test_a_toolchain_failure_is_a_build_error_of_one_line(tmp_path):
    """The compiler probe passes, the module's C part fails: BuildError (build-kernels: exit 1).

    numba.pycc raises setuptools' ``CompileError`` there, which the command used to report as
    an internal error. The same snippet with gcc itself builds a module that computes.
    """
    script = tmp_path / 'cc-without-python-headers'
    script.write_text(_NO_HEADERS_CC)
    script.chmod(0o755)
    out = []
    for cc, folder in (('gcc', 'good'), (str(script), 'bad')):
        (tmp_path / folder).mkdir()
        proc = subprocess.run([sys.executable, '-c', _TINY, str(tmp_path / folder)],
                              env=_env(CC=cc), capture_output=True, text=True, timeout=600,
                              check=False)
        assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:]
        out.append(proc.stdout.strip().splitlines()[-1])
    assert out[0] == 'built 5.0'
    assert out[1].startswith('BuildError: the C compiler or linker failed on the module '
                             '(CompileError: '), out[1]


@pytest.mark.slow
def test_a_build_is_checked_before_it_is_put_in_place(tmp_path):
    """A build whose check does not pass (here: its rig file is refused) is never installed.

    Were the module renamed into place first, a check that raised, crashed or was interrupted
    would leave an unchecked build that every later run takes as up to date.
    """
    rig = tmp_path / 'bad_rig.yaml'
    rig.write_text((REPO / 'config' / 'table1_rig.yaml').read_text()
                   .replace('n_balls: 9', 'n_balls: -9'))
    folder = tmp_path / 'kernels'
    proc = subprocess.run([sys.executable, '-m', 'gear_sim.cli.main', 'build-kernels',
                           '--directory', str(folder), '--check', str(rig)], env=_env(),
                          capture_output=True, text=True, timeout=1800, check=False)
    assert proc.returncode == 2, proc.stdout + proc.stderr       # the check's ConfigError
    assert 'bearings.n_balls = -9' in proc.stderr
    assert sorted(p.name for p in folder.iterdir()) == []        # nothing installed, no debris


@pytest.fixture(scope='module')
def built(tmp_path_factory):
    """A build in a temporary cache directory, with the mesh tables of the rigs below."""
    root = tmp_path_factory.mktemp('aot_cache')
    proc = subprocess.run([sys.executable, '-m', 'gear_sim.cli.main', 'build-kernels',
                           '--directory', str(root / 'kernels'), '--no-check'],
                          env=_env(), capture_output=True, text=True, timeout=1800, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f'key {_aot.build_key()}' in proc.stdout and ': built in ' in proc.stdout
    # written under a temporary name and renamed: nothing else is left in the folder
    assert [p.name for p in (root / 'kernels').iterdir()] == [_aot.module_path(root).name]
    again = subprocess.run([sys.executable, '-m', 'gear_sim.cli.main', 'build-kernels',
                            '--directory', str(root / 'kernels')], env=_env(),
                           capture_output=True, text=True, timeout=600, check=False)
    assert again.returncode == 0 and ': up to date: ' in again.stdout, again.stdout + again.stderr
    module = _aot.load(root / 'kernels')
    assert module is not None
    cfg = load_config(RIG, list(FAULTS))
    cached_mesh_tables(cfg, table_torques(cfg), directory=root)
    return root, module


@pytest.mark.slow
@pytest.mark.parametrize('integrator', ['ode3', 'verlet_mm'])
def test_aot_blocks_equal_the_jit_blocks_bit_for_bit(built, integrator):
    _, module = built
    cfg = load_config(RIG, [*FAULTS, f'simulation.integrator={integrator}'])
    aot = RigStepper(cfg, kernels=_aot.AotKernels(module))
    jit = RigStepper(cfg, kernels=_aot.JIT)
    assert aot.kernels.name == 'aot' and jit.kernels.name == 'jit'
    assert np.array_equal(aot.state, jit.state)       # the equilibrium (rhs, bearing, torque)
    assert np.array_equal(aot.model.step_stiffness, jit.model.step_stiffness)
    _assert_equal_blocks(_blocks(aot), _blocks(jit))
    assert np.array_equal(aot.state, jit.state)
    # noise was on: the chains drew the same normals and left their generators alike
    assert aot.measurement.state()['noise'] == jit.measurement.state()['noise']


@pytest.mark.slow
def test_aot_entry_points_refuse_arrays_of_another_type(built):
    # review6 measured what the raw entry points do with them: an int64 array read as float64
    # (7.4e-323), a 2-D array as 0.0, a list crashes the process; the stepper's wrapper refuses
    _, module = built
    cfg = load_config(RIG, list(FAULTS))
    st = RigStepper(cfg, kernels=_aot.AotKernels(module))
    u = st.state.copy()
    du = np.empty_like(u)
    st.kernels.rhs(0.0, u, du, st.model.kernel, st._prof)            # the right types: runs
    with pytest.raises(TypeError, match='u must be a C-contiguous float64 array, got int64'):
        st.kernels.rhs(0.0, u.astype(np.int64), du, st.model.kernel, st._prof)
    with pytest.raises(TypeError, match='du must be .* got list'):
        st.kernels.rhs(0.0, u, list(du), st.model.kernel, st._prof)
    with pytest.raises(TypeError, match='non-C-ordered'):
        st.kernels.rhs(0.0, np.repeat(u, 2)[::2], du, st.model.kernel, st._prof)


_FRESH = """
import json, sys, time
t0 = time.perf_counter()
from gear_sim.dynamics.stepper import RigStepper
from gear_sim.params import load_config
st = RigStepper(load_config({rig!r}, {overrides!r}))
block = st.advance(750)
t1 = time.perf_counter()
import numpy as np
np.savez({out!r}, **{{t: s.data for t, s in block.signals.items()}})
print(json.dumps({{'numba': 'numba' in sys.modules, 'kernels': st.kernels.name,
                  'seconds': t1 - t0}}))
"""


@pytest.mark.slow
def test_a_fresh_process_on_a_build_runs_without_numba(built, tmp_path):
    root, _ = built
    out = tmp_path / 'block.npz'
    code = _FRESH.format(rig=str(RIG), overrides=list(FAULTS), out=str(out))
    fresh = json.loads(_run(code, _env(GEAR_SIM_CACHE_DIR=str(root))).strip().splitlines()[-1])
    assert fresh['kernels'] == 'aot' and fresh['numba'] is False
    print(f"fresh process on the build: first 750-sample block {fresh['seconds']:.3f} s after "
          'its start')
    jit = RigStepper(load_config(RIG, list(FAULTS)), kernels=_aot.JIT).advance(750)
    with np.load(out) as z:
        for topic, sig in jit.signals.items():
            assert np.array_equal(z[topic], sig.data), topic
    # the same process with the build switched off runs on Numba
    off = json.loads(_run(code, _env(GEAR_SIM_CACHE_DIR=str(root), GEAR_SIM_AOT='0'))
                     .strip().splitlines()[-1])
    assert off['kernels'] == 'jit' and off['numba'] is True
