"""The physics and signal cores never import rclpy.

Every module of gear_sim and gear_analysis is imported, one after the other, in a fresh
interpreter; after each one ``sys.modules`` must hold no ``rclpy``. ROS-facing modules are exempt
and are recognised by name: ``node``, ``recorder`` or ``ros`` as a word of the module name
(``node.py``, ``sim_node.py``, ``recorder.py``, ``ros_bridge.py``), or anything inside a
``ros``/``nodes`` subpackage. Everything else (``params``, the models, the CLI and its
subcommands, the analysis cores) must stay importable without ROS. ``__main__`` modules are
skipped: importing one runs its program.
"""
from __future__ import annotations

import json
import os
import pkgutil
import re
import subprocess
import sys

from conftest import REPO_ROOT

PACKAGES = {'gear_sim': REPO_ROOT / 'src' / 'gear_sim' / 'gear_sim',
            'gear_analysis': REPO_ROOT / 'src' / 'gear_analysis' / 'gear_analysis',
            'gear_rig': REPO_ROOT / 'src' / 'gear_rig' / 'gear_rig'}
ROS_FACING = re.compile(r'(^|_)(node|nodes|recorder|ros)(_|$)')

PROBE = r"""
import importlib, json, sys
result = {}
for name in json.loads(sys.argv[1]):
    try:
        importlib.import_module(name)
    except Exception as exc:  # report, keep going: one broken module must not hide the others
        result[name] = 'import failed: %s: %s' % (type(exc).__name__, exc)
        continue
    if 'rclpy' in sys.modules:
        result[name] = 'imports rclpy'
        break
print(json.dumps(result))
"""


def core_modules() -> list[str]:
    """Dotted names of every non-ROS module of both packages, the packages first."""
    names = []
    for package, path in PACKAGES.items():
        names.append(package)
        for info in pkgutil.walk_packages([str(path)], prefix=package + '.'):
            parts = info.name.split('.')[1:]
            if parts[-1] == '__main__':  # importing it runs the program
                continue
            if not any(ROS_FACING.search(part) for part in parts):
                names.append(info.name)
    return names


def test_core_modules_include_the_known_cores():
    names = core_modules()
    assert {'gear_sim.params', 'gear_sim.mesh.tables', 'gear_sim.cli.main'} <= set(names)
    assert not any(ROS_FACING.search(n.split('.')[-1]) for n in names)


def test_importing_core_modules_leaves_rclpy_out():
    names = core_modules()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(REPO_ROOT / 'src' / p) for p in PACKAGES]))
    out = subprocess.run([sys.executable, '-c', PROBE, json.dumps(names)], env=env,
                         capture_output=True, text=True, stdin=subprocess.DEVNULL, timeout=300,
                         check=False)
    assert out.returncode == 0, out.stdout + out.stderr
    problems = json.loads(out.stdout.strip().splitlines()[-1])
    assert problems == {}, problems
