"""On-disk caches: the mesh tables (key, invalidation, corrupt files) and the Numba kernels.

The Numba test edits a copy of the dynamics package (an inlined kernel in another file than the
cached entry point) and checks that the next fresh process compiles the edited code instead of
loading the old machine code; the mesh-table tests compare the cached tables with a fresh build
array for array.
"""
from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys

import numpy as np

from gear_sim.mesh import table_cache
from gear_sim.mesh.quasistatic import build_mesh_tables
from test_dyn_reference import REPO, config

N_ROLL = 33               # a coarse roll grid keeps each build short; the key includes it
TORQUES = (10.0, 100.0)


def _assert_same(a, b):
    for f in dataclasses.fields(a):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)


def test_mesh_tables_cached_equal_the_build_and_are_reused(tmp_path):
    cfg = config()
    first = table_cache.cached_mesh_tables(cfg, TORQUES, n_roll=N_ROLL, directory=tmp_path)
    files = list(tmp_path.glob('*.npz'))
    assert len(files) == 1
    _assert_same(first, build_mesh_tables(cfg, TORQUES, n_roll=N_ROLL))
    # a second call reads the file: make it recognisable and see it come back
    stamp = os.stat(files[0]).st_mtime_ns
    again = table_cache.cached_mesh_tables(cfg, TORQUES, n_roll=N_ROLL, directory=tmp_path)
    _assert_same(first, again)
    assert os.stat(files[0]).st_mtime_ns == stamp
    # faults and operating point do not enter the key (the tables are healthy, nominal)
    faulty = config('faults.gear_1.runout_eccentricity_m=7e-6', 'operating.output_torque_n_m=70')
    assert (table_cache.table_key(faulty.gears, TORQUES, N_ROLL)
            == table_cache.table_key(cfg.gears, TORQUES, N_ROLL))


def test_mesh_table_key_changes_with_every_input(monkeypatch):
    cfg = config()
    base = table_cache.table_key(cfg.gears, TORQUES, N_ROLL)
    other = config('gears.backlash_m=1.5e-4').gears
    assert table_cache.table_key(other, TORQUES, N_ROLL) != base
    # the smallest change of a float changes the key (exact hex, not a rounded repr)
    nudged = dataclasses.replace(cfg.gears, module_m=np.nextafter(cfg.gears.module_m, 1.0))
    assert table_cache.table_key(nudged, TORQUES, N_ROLL) != base
    assert table_cache.table_key(cfg.gears, (10.0, 101.0), N_ROLL) != base
    assert table_cache.table_key(cfg.gears, TORQUES, N_ROLL + 2) != base
    assert table_cache.table_key(cfg.gears, TORQUES[::-1], N_ROLL) == base
    # a code change (the source hash) changes it too
    monkeypatch.setattr(table_cache, '_CODE_VERSION', ['edited source'])
    assert table_cache.table_key(cfg.gears, TORQUES, N_ROLL) != base
    sources = {p.name for p in table_cache.SOURCE_FILES}
    assert {'quasistatic.py', 'compliance.py', 'contacts.py', 'tables.py', 'faults.py'} <= sources


def test_mesh_table_key_follows_the_mesh_and_mesh_forces_sources(tmp_path, monkeypatch):
    """An edit of any mesh/ module or of dynamics/mesh_forces.py gives another key.

    The real sources are copied (the code version hashes file content), one copy is edited, and
    the key is recomputed from the copies with the memo cleared.
    """
    sources = {p.relative_to(p.parents[1]).as_posix() for p in table_cache.SOURCE_FILES}
    assert 'dynamics/mesh_forces.py' in sources
    mesh_dir = REPO / 'src' / 'gear_sim' / 'gear_sim' / 'mesh'
    assert {f'mesh/{p.name}' for p in mesh_dir.glob('*.py')} <= sources
    copies = []
    for i, p in enumerate(table_cache.SOURCE_FILES):
        c = tmp_path / f'{i}' / p.name
        c.parent.mkdir()
        shutil.copyfile(p, c)
        copies.append(c)
    monkeypatch.setattr(table_cache, 'SOURCE_FILES', tuple(copies))
    cfg = config()

    def key():
        monkeypatch.setattr(table_cache, '_CODE_VERSION', [])
        return table_cache.table_key(cfg.gears, TORQUES, N_ROLL)

    base = key()
    assert key() == base                      # content, not time: the same text, the same key
    for name in ('mesh_forces.py', 'quasistatic.py'):
        (edited,) = [c for c in copies if c.name == name]
        text = edited.read_text()
        edited.write_text(text + '\n# edited\n')
        assert key() != base, name
        edited.write_text(text)
        assert key() == base, name


def test_corrupt_cache_file_is_rebuilt(tmp_path):
    cfg = config()
    good = table_cache.cached_mesh_tables(cfg, TORQUES, n_roll=N_ROLL, directory=tmp_path)
    (path,) = tmp_path.glob('*.npz')
    path.write_bytes(b'not an npz file')
    rebuilt = table_cache.cached_mesh_tables(cfg, TORQUES, n_roll=N_ROLL, directory=tmp_path)
    _assert_same(good, rebuilt)
    _assert_same(good, table_cache._load(path))        # and the file was replaced


_JIT_SCRIPT = r"""
import sys
import numpy as np
from numba.core import caching
sys.path.insert(0, sys.argv[1])
from test_dyn_reference import config, rectangular_tables, zero_errors
from gear_sim.dynamics import integrator as it
from gear_sim.dynamics.stepper import RigStepper
cfg = config('operating.output_torque_n_m=50')
st = RigStepper(cfg, mesh_tables=rectangular_tables(cfg), index_errors=zero_errors(cfg))
du = it.rhs(st.model, 0.0, st.state, st.profile)
print(repr(float(du[19])), sum(it._rhs.stats.cache_hits.values()), it.__file__)
"""


def _run_rhs(pkg_root, cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    env['PYTHONPATH'] = os.pathsep.join([str(pkg_root), str(REPO / 'src' / 'gear_rig')])
    proc = subprocess.run([sys.executable, '-c', _JIT_SCRIPT, str(REPO / 'tests')], env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    value, hits, path = proc.stdout.split()
    assert path.startswith(str(pkg_root))
    return float(value), int(hits)


def test_numba_cache_recompiles_when_an_inlined_kernel_in_another_file_changes(tmp_path):
    pkg_root = tmp_path / 'src'
    shutil.copytree(REPO / 'src' / 'gear_sim' / 'gear_sim', pkg_root / 'gear_sim',
                    ignore=shutil.ignore_patterns('__pycache__'))
    cache = tmp_path / 'numba_cache'
    before, hits = _run_rhs(pkg_root, cache)
    assert hits == 0                          # compiled and stored
    again, hits = _run_rhs(pkg_root, cache)
    assert hits == 1 and again == before      # loaded from the cache
    # double every Hertz ball load of the bearings in bearings.py, inlined into _rhs of
    # integrator.py: the 1b1 node's acceleration (du[19], x) changes
    path = pkg_root / 'gear_sim' / 'dynamics' / 'bearings.py'
    text = path.read_text()
    old = '        load = stiffness * delta * math.sqrt(delta)\n        pc += load * cj'
    assert text.count(old) == 1
    path.write_text(text.replace(old, '        load = 2.0 * stiffness * delta * math.sqrt('
                                      'delta)\n        pc += load * cj'))
    edited, hits = _run_rhs(pkg_root, cache)
    assert hits == 0 and edited != before


_BLAS_PROBE = """
import sys
import gear_sim.dynamics
from gear_sim.dynamics import _jit_cache
assert 'numba' not in sys.modules             # the kernels are lazy: nothing imported yet
_jit_cache.load_numba()                       # loads scipy's cython_blas alone, then Numba
assert 'scipy.linalg.cython_blas' in sys.modules and 'scipy.linalg' not in sys.modules
import numpy as np
from numba import njit
from numba.np import arraymath


@njit
def dot(a, b):
    return np.dot(a, b)


# the first compile loads Numba's registries and runs its BLAS probe: satisfied by the module
# already loaded, so scipy.linalg stays out, and np.dot in Numba still goes through BLAS
assert dot(np.arange(3.0), np.arange(3.0)) == 5.0
assert arraymath._HAVE_BLAS and 'scipy.linalg' not in sys.modules
import scipy.linalg                            # the package itself still imports normally
from scipy.linalg import cython_blas
assert cython_blas is sys.modules['scipy.linalg.cython_blas']
assert scipy.linalg.blas.ddot(np.arange(3.0), np.arange(3.0)) == 5.0
print('ok')
"""


def test_numba_blas_probe_does_not_import_scipy_linalg():
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(str(REPO / 'src' / p) for p in ('gear_rig', 'gear_sim'))
    proc = subprocess.run([sys.executable, '-c', _BLAS_PROBE], env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip() == 'ok', proc.stdout + proc.stderr


_COVERAGE_PROBE = r"""
import sys
pre = sys.argv[1] == 'pre'
if pre:
    import coverage                           # a measurement tool loaded before the simulator
import gear_sim.dynamics  # noqa: F401
from gear_sim.dynamics import _jit_cache
_jit_cache.load_numba()                       # what the first kernel call runs
from numba.misc import coverage_support
print(int(_jit_cache.NUMBA_WITHOUT_COVERAGE), int(coverage_support.coverage_available),
      int('coverage' in sys.modules))
import coverage                               # still importable afterwards
print(coverage.Coverage.current() is None)
"""


def test_numba_is_imported_without_coverage_unless_coverage_is_loaded():
    """A fresh process: coverage stays out of Numba's import, unless it was imported first."""
    import importlib.util

    if importlib.util.find_spec('coverage') is None:
        import pytest

        pytest.skip('the coverage package is not installed: nothing to hide')
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(str(REPO / 'src' / p) for p in ('gear_rig', 'gear_sim'))
    out = {}
    for mode in ('plain', 'pre'):
        proc = subprocess.run([sys.executable, '-c', _COVERAGE_PROBE, mode], env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        out[mode] = proc.stdout.split()
    # hidden, so Numba saw no coverage and none was in sys.modules at the probe
    assert out['plain'] == ['1', '0', '0', 'True']
    # imported first: Numba's import is untouched and sees it
    assert out['pre'] == ['0', '1', '1', 'True']


_START_IMPORTS = r"""
import sys
from gear_sim.dynamics.stepper import RigStepper
from gear_sim.params import load_config
st = RigStepper(load_config(sys.argv[1]))
st.advance(1)
print(int('gear_sim.mesh.quasistatic' in sys.modules))
"""


def test_a_warm_start_does_not_import_the_quasistatic_solver(tmp_path):
    """Checking the rig file and loading cached tables leave the solver out (a warm start).

    The window constant validity.py holds is the solver's own.
    """
    from gear_sim import validity
    from gear_sim.mesh import quasistatic

    assert validity.MAX_GAP_PER_MODULE == quasistatic.MAX_GAP_PER_MODULE
    from gear_sim.dynamics import _aot

    # a table cache of its own, with the ahead-of-time kernels of this machine where `make setup`
    # built them ($GEAR_SIM_CACHE_DIR/kernels): without them the first start's advance compiled
    # the single-run kernel with the JIT (a fresh clone's cache is cold: minutes under load)
    if _aot.cache_directory().is_dir():
        (tmp_path / 'kernels').symlink_to(_aot.cache_directory(), target_is_directory=True)
    env = dict(os.environ, GEAR_SIM_CACHE_DIR=str(tmp_path))
    env['PYTHONPATH'] = os.pathsep.join(str(REPO / 'src' / p) for p in ('gear_rig', 'gear_sim'))
    cfg = str(REPO / 'config' / 'table1_rig.yaml')
    # hang guard (not a speed goal) wide enough for that cold compile where there is no build
    runs = [subprocess.run([sys.executable, '-c', _START_IMPORTS, cfg], env=env,
                           capture_output=True, text=True, timeout=1800) for _ in range(2)]
    for proc in runs:
        assert proc.returncode == 0, proc.stderr[-2000:]
    # the first start builds the tables (the solver), the second reads them from the cache
    assert [p.stdout.split()[-1] for p in runs] == ['1', '0']
