"""Rewrite the wheel build machine's include paths in the rosidl Python export files.

The ``ros-*`` message wheels ship
``share/<pkg>/cmake/export_<pkg>__rosidl_generator_pyExport.cmake`` files whose
``INTERFACE_INCLUDE_DIRECTORIES`` name the Python and NumPy include folders of the machine the
wheels were built on (``/opt/python/cp311-cp311/...``). CMake refuses to configure a
package that links those targets ("includes non-existent path") until each path is replaced by this
interpreter's real folder (``sysconfig.get_paths()['include']``, ``numpy.get_include()``).

The rewrite is idempotent: every include entry that ends in ``include/python3.X`` or in NumPy's
``_core/include`` (``core/include`` for NumPy 1) is replaced by the right path, whatever it was
before, so a second run changes nothing and a run after a NumPy or message-wheel reinstall repairs
the files again. See ``/work/shared/ros2-jazzy-from-pypi.md`` (snag 3).

Run with the virtual environment's interpreter: ``.venv/bin/python scripts/fix_rosidl_exports.py``.
"""
from __future__ import annotations

import glob
import os
import re
import sys
import sysconfig

EXPORT_GLOB = 'share/*/cmake/*__rosidl_generator_pyExport.cmake'
INCLUDE_PROPERTY = re.compile(r'(INTERFACE_INCLUDE_DIRECTORIES\s+")([^"]*)(")')
PYTHON_INCLUDE = re.compile(r'.*/include/python3\.\d+$')
NUMPY_INCLUDE = re.compile(r'.*/numpy/(_core|core)/include$')


def fixed_include_list(entries: str, python_include: str, numpy_include: str) -> str:
    """Return the ``;``-separated include list with Python and NumPy folders replaced."""
    out = []
    for entry in entries.split(';'):
        if PYTHON_INCLUDE.match(entry):
            entry = python_include
        elif NUMPY_INCLUDE.match(entry):
            entry = numpy_include
        out.append(entry)
    return ';'.join(out)


def fix_prefix(prefix: str) -> tuple[int, int]:
    """Fix every export file under ``prefix``; return (files seen, files rewritten)."""
    import numpy

    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    for folder in (python_include, numpy_include):
        if not os.path.isdir(folder):
            raise SystemExit(f'fix_rosidl_exports: include folder {folder} does not exist')
    seen = rewritten = 0
    for path in sorted(glob.glob(os.path.join(prefix, EXPORT_GLOB))):
        seen += 1
        with open(path, encoding='utf-8') as handle:
            text = handle.read()
        new = INCLUDE_PROPERTY.sub(
            lambda m: m.group(1) + fixed_include_list(m.group(2), python_include, numpy_include)
            + m.group(3),
            text)
        if new != text:
            tmp = path + '.tmp'
            with open(tmp, 'w', encoding='utf-8') as handle:
                handle.write(new)
            os.replace(tmp, path)  # atomic: a concurrent cmake never reads half a file
            rewritten += 1
    return seen, rewritten


def main() -> int:
    """Fix the export files of the running interpreter's prefix (the venv)."""
    seen, rewritten = fix_prefix(sys.prefix)
    if seen == 0:
        print(f'fix_rosidl_exports: no rosidl export files under {sys.prefix}', file=sys.stderr)
        return 1
    print(f'fix_rosidl_exports: {rewritten} of {seen} export files rewritten')
    return 0


if __name__ == '__main__':
    sys.exit(main())
