"""Generate gear_msgs with rosidl and install it into the virtual environment's prefix.

The venv that holds the ``ros-jazzy-*`` wheels is itself a ROS install prefix
(``$VENV/share/ament_index``, ``$VENV/lib/lib*.so``), so the interface package is configured with
plain CMake against that prefix and installed into it; ``import gear_msgs.msg`` then works with no
environment at all (see ``/work/shared/ros2-jazzy-from-pypi.md``, "Building an interface package").

Such an install is invisible to pip, so this script keeps its own manifest of the files it put
there. A reinstall is staged first (``DESTDIR``), then files of the previous install that the new
one no longer has are removed and the new files are moved into place one by one with
``os.replace``: another process that imports ``gear_msgs`` meanwhile sees the old or the new file,
never a missing one. This matters because the venv is shared by several people at once.

Usage (with the venv's interpreter)::

    .venv/bin/python scripts/install_gear_msgs.py [--uninstall]
"""
from __future__ import annotations

import argparse
import glob
import os
import shutil
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCE = os.path.join(REPO, 'src', 'gear_msgs')
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from fix_rosidl_exports import fix_prefix  # noqa: E402  (sibling script, not a package)


def build_dir(prefix: str) -> str:
    """Build folder of gear_msgs: inside the venv, so it lives and dies with the install."""
    return os.path.join(prefix, '.build', 'gear_msgs')


def manifest_path(prefix: str) -> str:
    """Our record of the files installed into ``prefix`` (absolute paths, one per line)."""
    return os.path.join(prefix, '.build', 'gear_msgs-installed_files.txt')


def read_manifest(prefix: str) -> list[str]:
    """Files of the previous install; earlier locations and CMake's own manifest as fallbacks."""
    candidates = (manifest_path(prefix), os.path.join(build_dir(prefix), 'installed_files.txt'),
                  os.path.join(build_dir(prefix), 'install_manifest.txt'))
    for path in candidates:
        if os.path.isfile(path):
            with open(path, encoding='utf-8') as handle:
                return [line.strip() for line in handle if line.strip()]
    return []


def write_manifest(prefix: str, paths: list[str]) -> None:
    """Record the installed files (atomically: a crash leaves the old record or the new one)."""
    path = manifest_path(prefix)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path + '.tmp', 'w', encoding='utf-8') as handle:
        handle.write(''.join(line + '\n' for line in sorted(paths)))
    os.replace(path + '.tmp', path)


def remove_files(paths: list[str], prefix: str) -> int:
    """Remove files (never outside ``prefix``), then the folders they leave empty."""
    removed = 0
    folders = set()
    root = os.path.realpath(prefix) + os.sep
    for path in paths:
        if not (os.path.realpath(os.path.dirname(path)) + os.sep).startswith(root):
            continue
        if os.path.islink(path) or os.path.isfile(path):
            os.remove(path)
            removed += 1
        if path.endswith('.py'):  # and its bytecode, which Python wrote beside it
            stem = os.path.basename(path)[:-3]
            cache = os.path.join(os.path.dirname(path), '__pycache__')
            for pyc in glob.glob(os.path.join(glob.escape(cache), stem + '.*.pyc')):
                os.remove(pyc)
        folders.add(os.path.dirname(path))
    remove_empty_folders(folders, prefix)
    return removed


def remove_empty_folders(folders: set[str], prefix: str) -> None:
    """Remove each folder (and its parents below ``prefix``) that is empty or holds only caches."""
    stop = os.path.realpath(prefix)
    for folder in sorted(folders, key=len, reverse=True):
        while os.path.realpath(folder).startswith(stop + os.sep) and os.path.isdir(folder):
            cache = os.path.join(folder, '__pycache__')
            entries = os.listdir(folder)
            if entries == ['__pycache__'] and not any(
                    os.path.exists(os.path.join(folder, n.split('.')[0] + '.py'))
                    for n in os.listdir(cache)):
                shutil.rmtree(cache, ignore_errors=True)
                entries = os.listdir(folder)
            if entries:
                break
            os.rmdir(folder)
            folder = os.path.dirname(folder)


def remove_empty_egg_info(prefix: str) -> None:
    """Remove empty ``gear_msgs-*.egg-info`` folders: pip crashes on them (InvalidVersion None)."""
    import sysconfig
    site = sysconfig.get_paths()['purelib']
    for name in os.listdir(site):
        path = os.path.join(site, name)
        if name.startswith('gear_msgs-') and name.endswith('.egg-info') and os.path.isdir(path):
            if not any(files for _, _, files in os.walk(path)):
                shutil.rmtree(path)


def ros_environment(prefix: str) -> dict[str, str]:
    """Environment for CMake: the venv is the ament prefix (else: no rosidl_typesupport_c)."""
    env = dict(os.environ)
    for name in ('AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH'):
        parts = [p for p in env.get(name, '').split(os.pathsep) if p and p != prefix]
        env[name] = os.pathsep.join([prefix] + parts)
    env['PYTHONNOUSERSITE'] = '1'
    return env


def run(cmd: list[str], env: dict[str, str], log: str) -> None:
    """Run a build step; on failure print its log tail and stop with a clear message."""
    with open(log, 'a', encoding='utf-8') as handle:
        handle.write('$ ' + ' '.join(cmd) + '\n')
        handle.flush()
        result = subprocess.run(cmd, env=env, stdout=handle, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, check=False)
    if result.returncode != 0:
        with open(log, encoding='utf-8', errors='replace') as handle:
            tail = handle.readlines()[-40:]
        sys.stderr.write(''.join(tail))
        raise SystemExit(f'install_gear_msgs: "{" ".join(cmd[:3])} ..." failed '
                         f'(exit {result.returncode}); full log: {log}')


def install(prefix: str) -> None:
    """Configure, build, stage and swap in gear_msgs."""
    for tool in ('cmake', 'c++'):
        if shutil.which(tool) is None:
            raise SystemExit(f'install_gear_msgs: "{tool}" not found; install it, e.g. '
                             f'"sudo apt-get install cmake g++"')
    start = time.monotonic()
    seen, rewritten = fix_prefix(prefix)
    if seen == 0:
        raise SystemExit(f'install_gear_msgs: no rosidl export files in {prefix}: '
                         'are the ros-jazzy message wheels installed?')
    build = build_dir(prefix)
    previous = read_manifest(prefix)
    if previous and not os.path.isfile(manifest_path(prefix)):
        write_manifest(prefix, previous)  # an older layout kept it in the build tree
    # A clean build every time: rosidl leaves the generated code of removed interfaces in the
    # build tree, and install(DIRECTORY) would install it again. This stage only runs when an
    # interface file changed, so the full build (about 30 s) is paid rarely.
    shutil.rmtree(build, ignore_errors=True)
    os.makedirs(build, exist_ok=True)
    log = os.path.join(build, 'build.log')
    with open(log, 'w', encoding='utf-8'):
        pass
    env = ros_environment(prefix)
    jobs = str(max(1, min(4, os.cpu_count() or 1)))
    run(['cmake', '-S', SOURCE, '-B', build, f'-DCMAKE_INSTALL_PREFIX={prefix}',
         f'-DPython3_EXECUTABLE={sys.executable}', '-DBUILD_TESTING=OFF',
         '-DCMAKE_BUILD_TYPE=Release'], env, log)
    run(['cmake', '--build', build, '--parallel', jobs], env, log)
    stage = os.path.join(build, 'stage')
    shutil.rmtree(stage, ignore_errors=True)
    run(['cmake', '--install', build], dict(env, DESTDIR=stage), log)

    staged_root = stage + os.path.realpath(prefix)
    if not os.path.isdir(staged_root):
        staged_root = stage + prefix
    new_files = []
    for folder, _, files in os.walk(staged_root):
        for name in files:
            new_files.append(os.path.join(folder, name))
    installed = [prefix + path[len(staged_root):] for path in new_files]
    stale = sorted(set(previous) - set(installed))
    removed = remove_files(stale, prefix)
    for src, dst in zip(new_files, installed):
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        os.replace(src, dst)
    shutil.rmtree(stage, ignore_errors=True)
    write_manifest(prefix, installed)
    remove_empty_egg_info(prefix)
    print(f'install_gear_msgs: {len(installed)} files installed into {prefix} '
          f'({removed} stale removed, {rewritten} export files fixed) '
          f'in {time.monotonic() - start:.1f} s')


def uninstall(prefix: str) -> None:
    """Remove every file of the recorded install."""
    removed = remove_files(read_manifest(prefix), prefix)
    if os.path.exists(manifest_path(prefix)):
        os.remove(manifest_path(prefix))
    shutil.rmtree(build_dir(prefix), ignore_errors=True)
    remove_empty_egg_info(prefix)
    print(f'install_gear_msgs: {removed} files removed from {prefix}')


def main() -> int:
    """Command line: install (default) or ``--uninstall``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--uninstall', action='store_true', help='remove the installed files')
    args = parser.parse_args()
    prefix = sys.prefix
    if prefix == sys.base_prefix:
        raise SystemExit("install_gear_msgs: run this with the virtual environment's python")
    if args.uninstall:
        uninstall(prefix)
    else:
        install(prefix)
    return 0


if __name__ == '__main__':
    sys.exit(main())
