"""The workspace builds with ``colcon build``, the route of a user with a real ROS 2 Jazzy install.

``colcon build --base-paths src`` of all three packages into a temporary folder must succeed, and
its install tree must hold what ``ros2 run gear_sim <exe>`` looks up: the ament index marker
``share/ament_index/resource_index/packages/gear_sim`` (found through AMENT_PREFIX_PATH) and the
console scripts in ``lib/gear_sim/``. The built gear_msgs must import from the install tree, not
from the venv. ros2cli is not on PyPI, so the lookup ``ros2 run`` does (ament index prefix +
``lib/<package>/<executable>``) is done here with ament_index_python, which is what ros2run uses.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO_ROOT, VENV

pytestmark = pytest.mark.slow

PACKAGES = ('gear_msgs', 'gear_rig', 'gear_sim', 'gear_analysis')
SITE = f'lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages'


def _console_scripts(package: str) -> list[str]:
    """Console script names that ``src/<package>/setup.py`` declares, from setuptools itself."""
    code = (
        'import sys, setuptools\n'
        'captured = {}\n'
        'setuptools.setup = lambda **kw: captured.update(kw)\n'
        "sys.argv = ['setup.py']\n"
        "exec(open('setup.py').read())\n"
        "print('\\n'.join(s.split('=')[0].strip() for s in "
        "captured.get('entry_points', {}).get('console_scripts', [])))\n"
    )
    out = subprocess.run([sys.executable, '-c', code], cwd=REPO_ROOT / 'src' / package,
                         capture_output=True, text=True, check=True, stdin=subprocess.DEVNULL)
    return out.stdout.split()


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory) -> Path:
    """Build the whole workspace with colcon once; return the install base."""
    base = tmp_path_factory.mktemp('colcon')
    env = dict(os.environ)
    prefix = str(VENV)
    env.update(AMENT_PREFIX_PATH=prefix, CMAKE_PREFIX_PATH=prefix, VIRTUAL_ENV=prefix,
               PATH=f'{VENV / "bin"}{os.pathsep}{env.get("PATH", "")}', PYTHONNOUSERSITE='1')
    env.pop('PYTHONPATH', None)
    command = [
        str(VENV / 'bin' / 'colcon'), '--log-base', str(base / 'log'), 'build',
        '--base-paths', str(REPO_ROOT / 'src'),
        '--build-base', str(base / 'build'), '--install-base', str(base / 'install'),
        '--event-handlers', 'console_direct-', 'console_stderr-', 'status-', 'summary+',
        '--cmake-args', f'-DPython3_EXECUTABLE={VENV / "bin" / "python"}', '-DBUILD_TESTING=OFF',
    ]
    result = subprocess.run(command, cwd=base, env=env, capture_output=True, text=True,
                            stdin=subprocess.DEVNULL, timeout=900, check=False)
    logs = sorted((base / 'log').glob('latest_build/*/stdout_stderr.log'))
    tails = '\n'.join(f'--- {p}\n' + p.read_text(errors='replace')[-3000:] for p in logs)
    assert result.returncode == 0, result.stdout + result.stderr + tails
    n_packages = len(list((REPO_ROOT / 'src').glob('*/package.xml')))
    assert f'Summary: {n_packages} packages finished' in result.stdout, result.stdout
    return base / 'install'


def test_colcon_installs_every_package_with_its_ament_index_marker(colcon_install):
    for package in PACKAGES:
        marker = colcon_install / package / 'share/ament_index/resource_index/packages' / package
        assert marker.is_file(), f'{marker} missing'
        assert (colcon_install / package / 'share' / package / 'package.xml').is_file()


def test_ros2_run_lookup_finds_the_console_scripts(colcon_install):
    scripts = _console_scripts('gear_sim')
    assert 'gear-sim' in scripts
    prefixes = os.pathsep.join(str(colcon_install / p) for p in PACKAGES)
    # What `ros2 run gear_sim <exe>` does (ros2run.api.get_executable_path): the package's prefix
    # from the ament index, then prefix/lib/<package>/<exe>.
    code = (
        'import os, sys\n'
        'from ament_index_python.packages import get_package_prefix\n'
        "print(get_package_prefix('gear_sim'))\n"
    )
    env = dict(os.environ, AMENT_PREFIX_PATH=f'{prefixes}{os.pathsep}{VENV}')
    found = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                           check=True, stdin=subprocess.DEVNULL).stdout.strip()
    assert Path(found) == colcon_install / 'gear_sim'
    for name in scripts:
        executable = Path(found) / 'lib' / 'gear_sim' / name
        assert executable.is_file() and os.access(executable, os.X_OK), f'{executable} missing'
        text = executable.read_text()
        assert text.startswith('#!') and 'python' in text.splitlines()[0]
    # The installed copy of the package is importable on its own (what the script runs).
    site = colcon_install / 'gear_sim' / SITE
    out = subprocess.run(
        [sys.executable, '-c',
         'import gear_sim.cli.main, gear_sim.params; print(gear_sim.__file__)'],
        env=dict(os.environ, PYTHONPATH=str(site)), cwd=colcon_install, capture_output=True,
        text=True, check=True, stdin=subprocess.DEVNULL).stdout.strip()
    assert Path(out).is_relative_to(site), out


def test_built_gear_msgs_import_from_the_install_tree(colcon_install):
    prefix = colcon_install / 'gear_msgs'
    code = (
        'import gear_msgs, gear_msgs.msg, gear_msgs.srv\n'
        'block = gear_msgs.msg.SignalBlock(first_sample_index=2**63 + 1, n_samples=3)\n'
        'assert block.first_sample_index == 2**63 + 1\n'
        "assert gear_msgs.msg.GearDiagnosis.FAULT_BOTH == 'index_error+runout'\n"
        'assert gear_msgs.srv.SetPaused.Request(paused=True).paused\n'
        'print(gear_msgs.__file__)\n'
    )
    library_path = os.pathsep.join([str(prefix / 'lib'), os.environ.get('LD_LIBRARY_PATH', '')])
    env = dict(os.environ, PYTHONPATH=str(prefix / SITE), LD_LIBRARY_PATH=library_path)
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         stdin=subprocess.DEVNULL, check=False)
    assert out.returncode == 0, out.stdout + out.stderr
    assert Path(out.stdout.strip()).is_relative_to(prefix), out.stdout
