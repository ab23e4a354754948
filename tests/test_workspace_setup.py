"""The set-up step: a second run with nothing changed is a no-op; a missing tool is named.

``make test`` runs ``scripts/setup.sh`` before pytest, so here both runs are normally no-ops; if
the venv is stale the first run brings it up to date (which is what set-up is for) and the second
must then do nothing, however it is called: exit 0 within seconds, say so, and leave every stamp
and every installed gear_msgs file untouched (modification times compared to the nanosecond).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import time

import pytest
from conftest import REPO_ROOT, VENV

pytestmark = pytest.mark.slow

SETUP = REPO_ROOT / 'scripts' / 'setup.sh'


def _run_setup(env=None, command=None, cwd=None) -> tuple[subprocess.CompletedProcess, float]:
    start = time.monotonic()
    result = subprocess.run(command or [str(SETUP)], cwd=cwd,
                            env=env or dict(os.environ, GEAR_VENV=str(VENV)),
                            capture_output=True, text=True, stdin=subprocess.DEVNULL,
                            timeout=1800, check=False)
    return result, time.monotonic() - start


def _installed_state() -> dict[str, int]:
    """Modification times of the stamps and of every file the gear_msgs install recorded."""
    stamps = sorted((VENV / '.gear_setup').glob('*'))
    manifest = VENV / '.build' / 'gear_msgs-installed_files.txt'
    files = [p for p in stamps] + [manifest]
    files += [p for p in map(os.path.abspath, manifest.read_text().split())]
    return {str(p): os.stat(p).st_mtime_ns for p in files}


def test_second_setup_run_is_a_noop(tmp_path):
    # Called two ways (relative from the repo as make does, absolute from elsewhere): the stamps
    # must not depend on how the script was invoked.
    first, _ = _run_setup(command=['scripts/setup.sh'], cwd=REPO_ROOT)
    assert first.returncode == 0, first.stdout + first.stderr
    before = _installed_state()
    assert len(before) > 100  # the stamps plus the ~200 files of gear_msgs
    second, elapsed_s = _run_setup(cwd=tmp_path)
    assert second.returncode == 0, second.stdout + second.stderr
    assert 'setup: up to date' in second.stdout, second.stdout
    # its speed (about 0.7 s here) is a figure for docs/measurements.md, not an assertion: a
    # busy machine must not fail the suite
    print(f'no-op set-up: {elapsed_s:.2f} s')
    assert _installed_state() == before


def test_missing_system_tools_are_named_with_what_to_install(tmp_path):
    # A PATH with only what the script needs before its tool check: no cmake, compiler, make or
    # python3.11, and a venv that does not exist yet.
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir()
    for tool in ('bash', 'dirname', 'date', 'env', 'printf'):
        found = shutil.which(tool)
        if found:
            (bin_dir / tool).symlink_to(found)
    env = {'PATH': str(bin_dir), 'GEAR_VENV': str(tmp_path / 'venv'), 'HOME': str(tmp_path)}
    result, _ = _run_setup(env)
    assert result.returncode == 1
    message = result.stderr
    assert 'missing system tools' in message
    assert 'apt-get install cmake' in message
    assert 'apt-get install g++' in message
    assert 'python3.11' in message
    assert not (tmp_path / 'venv').exists()  # nothing was created


def test_venv_is_an_ament_prefix_of_the_four_packages():
    # With no ROS environment at all, as after `make setup`: the venv's Python finds each package
    # through the ament index, and its share folder holds that package's manifest.
    code = (
        'import os\n'
        'from ament_index_python.packages import get_package_share_directory\n'
        "for name in ('gear_msgs', 'gear_rig', 'gear_sim', 'gear_analysis'):\n"
        '    share = get_package_share_directory(name)\n'
        "    text = open(os.path.join(share, 'package.xml')).read()\n"
        "    assert f'<name>{name}</name>' in text, name\n"
        '    print(share)\n'
    )
    env = {k: v for k, v in os.environ.items()
           if k not in ('AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'PYTHONPATH')}
    result = subprocess.run([str(VENV / 'bin' / 'python'), '-c', code], env=env, cwd='/',
                            capture_output=True, text=True, stdin=subprocess.DEVNULL, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    shares = result.stdout.split()
    assert shares == [str(VENV / 'share' / n)
                      for n in ('gear_msgs', 'gear_rig', 'gear_sim', 'gear_analysis')]


def _load_script(name: str):
    import importlib.util
    spec = importlib.util.spec_from_file_location(name, REPO_ROOT / 'scripts' / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_export_path_rewrite_is_idempotent_and_keeps_other_entries(tmp_path):
    fix = _load_script('fix_rosidl_exports')
    # The string the ros-jazzy message wheels ship (std_msgs 5.3.6, before any rewrite).
    shipped = ('/opt/python/cp311-cp311/include/python3.11;'
               '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include')
    python_include, numpy_include = str(tmp_path / 'py'), str(tmp_path / 'np')
    once = fix.fixed_include_list(shipped, python_include, numpy_include)
    assert once == f'{python_include};{numpy_include}'
    assert fix.fixed_include_list(once, python_include, numpy_include) == once
    other = '${_IMPORT_PREFIX}/include/std_msgs'
    assert fix.fixed_include_list(f'{other};{shipped}', python_include, numpy_include) == (
        f'{other};{python_include};{numpy_include}')
    # NumPy 1 keeps its headers in numpy/core/include.
    numpy1 = '/x/site-packages/numpy/core/include'
    assert fix.fixed_include_list(numpy1, python_include, numpy_include) == numpy_include


def test_venv_export_files_point_at_existing_folders():
    fix = _load_script('fix_rosidl_exports')
    files = sorted(VENV.glob(fix.EXPORT_GLOB))
    assert len(files) >= 14  # the message wheels' files (14 for the pinned set) + gear_msgs
    for path in files:
        for match in fix.INCLUDE_PROPERTY.finditer(path.read_text()):
            for entry in match.group(2).split(';'):
                if '${' not in entry:
                    assert os.path.isdir(entry), f'{path}: {entry}'
