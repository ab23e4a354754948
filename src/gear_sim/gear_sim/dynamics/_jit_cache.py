"""Numba on-disk cache keyed on the source of the whole kernel package, so it cannot go stale.

Numba stamps a cached kernel with its own source file only, but the integrator's kernels inline
kernels of ``mesh_forces.py``, ``bearings.py`` and read constants of ``model.py``: edit one of
those and the stale machine code of the old version would load. The locators here replace that
stamp, for the files of a registered package directory, by the sha256 of every ``.py`` file in
that directory (content, not modification times: a ``git checkout`` of the same text keeps the
cache). Any edit in the package recompiles its cached kernels once; nothing needs deleting by
hand.

Registered from ``gear_sim/dynamics/__init__.py`` (which runs before any kernel module is
decorated). The three locators mirror Numba's own order: ``NUMBA_CACHE_DIR`` if set, the
in-tree ``__pycache__`` if writable, else the user-wide cache directory. The kernels must only
inline kernels of their own package directory (true for ``gear_sim.dynamics``).
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba.core import caching

_DIRS: set[str] = set()
_STAMPS: dict[str, str] = {}


def package_stamp(directory: str) -> str:
    """sha256 of the names and contents of the ``.py`` files of ``directory`` (memoised)."""
    if directory not in _STAMPS:
        h = hashlib.sha256()
        for path in sorted(Path(directory).glob('*.py')):
            h.update(path.name.encode())
            h.update(path.read_bytes())
        _STAMPS[directory] = h.hexdigest()
    return _STAMPS[directory]


class _PackageStamp:
    """Mixin: package-wide source stamp, only for files of a registered directory."""

    def get_source_stamp(self):
        return package_stamp(os.path.dirname(os.path.abspath(self._py_file)))

    @classmethod
    def from_function(cls, py_func, py_file):
        if os.path.dirname(os.path.abspath(py_file)) not in _DIRS:
            return None
        return super().from_function(py_func, py_file)


class PackageUserProvidedLocator(_PackageStamp, caching.UserProvidedCacheLocator):
    """``NUMBA_CACHE_DIR`` with the package stamp."""


class PackageInTreeLocator(_PackageStamp, caching.InTreeCacheLocator):
    """In-tree ``__pycache__`` with the package stamp."""


class PackageUserWideLocator(_PackageStamp, caching.UserWideCacheLocator):
    """User-wide cache directory with the package stamp."""


_LOCATORS = (PackageUserProvidedLocator, PackageInTreeLocator, PackageUserWideLocator)


def register(directory: str | os.PathLike) -> None:
    """Key the cached kernels of the modules in ``directory`` on the whole directory."""
    _DIRS.add(os.path.abspath(os.fspath(directory)))
    classes = caching.CacheImpl._locator_classes
    for loc in reversed(_LOCATORS):
        if loc not in classes:
            classes.insert(0, loc)
