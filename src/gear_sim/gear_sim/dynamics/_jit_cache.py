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

:func:`load_cython_blas_alone` takes scipy.linalg out of the warm start: loading the first cached
kernel of a process makes Numba import ``numba.np.arraymath``, whose import-time BLAS probe runs
``import scipy.linalg.cython_blas`` and with it the whole ``scipy.linalg`` package (0.2-0.3 s
here). The probe only needs the extension module itself. Numba is imported without the
``coverage`` package when no coverage measurement runs (:func:`_import_numba_without_coverage`).
"""
from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path



def _import_numba_without_coverage() -> bool:
    """Import Numba without the ``coverage`` package when no coverage measurement runs.

    ``numba.misc.coverage_support`` imports ``coverage`` at Numba's import, if installed, only
    to ask later whether a measurement is active (``coverage.Coverage.current()``); the import
    costs 30-60 ms of a warm start. When ``coverage`` is not imported yet, no measurement can be
    active, so Numba is imported with ``coverage`` hidden (``sys.modules['coverage'] = None``:
    its ``ImportError`` branch, "not available") and the entry is removed again, so that a
    later ``import coverage`` works as usual. Under ``coverage run`` or pytest-cov the package
    is already imported and nothing changes. Returns whether it was hidden.
    """
    if 'numba' in sys.modules or 'coverage' in sys.modules:
        return False
    sys.modules['coverage'] = None
    try:
        import numba  # noqa: F401
    finally:
        if 'coverage' in sys.modules and sys.modules['coverage'] is None:
            del sys.modules['coverage']
    return True


NUMBA_WITHOUT_COVERAGE = _import_numba_without_coverage()

from numba.core import caching, event  # noqa: E402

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


_CYTHON_BLAS = 'scipy.linalg.cython_blas'


def load_cython_blas_alone() -> bool:
    """Load scipy's ``cython_blas`` extension without executing ``scipy/linalg/__init__.py``.

    The module is the real one, registered under its own name, so Numba's BLAS probe
    (``numba.np.linalg.ensure_blas``) finds it and every later ``import scipy.linalg`` uses the
    same module object (the package itself then imports normally; ``from scipy.linalg import
    cython_blas`` and C-level cimports find the module in ``sys.modules``, only the attribute
    ``scipy.linalg.cython_blas`` is not set on the package, as it is not by scipy itself until
    something imports the module). Nothing happens when scipy.linalg or the module is already
    loaded, or when the extension is not where scipy keeps it; then Numba's own import runs as
    before.

    Returns
    -------
    bool
        Whether the module was loaded here.
    """
    if _CYTHON_BLAS in sys.modules or 'scipy.linalg' in sys.modules:
        return False
    try:
        spec = importlib.util.find_spec('scipy')
        if spec is None or spec.origin is None:
            return False
        folder = Path(spec.origin).parent / 'linalg'
        path = next((folder / f'cython_blas{suffix}'
                     for suffix in importlib.machinery.EXTENSION_SUFFIXES
                     if (folder / f'cython_blas{suffix}').is_file()), None)
        if path is None:
            return False
        mod_spec = importlib.util.spec_from_file_location(_CYTHON_BLAS, path)
        module = importlib.util.module_from_spec(mod_spec)
        sys.modules[_CYTHON_BLAS] = module
        mod_spec.loader.exec_module(module)
    except Exception:          # any failure: leave it to Numba's own import
        sys.modules.pop(_CYTHON_BLAS, None)
        return False
    return True


# -- compiling in a short-lived process ---------------------------------------------------------
#
# A Numba compile leaves its memory behind: the simulator node started at 820 MB of RSS after
# compiling the rig's kernels in process, at 193 MB when it loaded them from this cache
# (measured here, ``RigStepper`` built and advanced once). A long-running process therefore
# compiles nothing itself: it builds with compiles forbidden, and when the cache is cold a
# child process compiles (and writes the cache) and exits, taking that memory with it.


class ColdCache(RuntimeError):
    """A Numba compile was about to start where :func:`no_compiles` forbids it."""


class _RefuseCompiles(event.Listener):
    """``numba:compile`` listener that refuses a compile started by one thread."""

    def __init__(self, thread_id: int) -> None:
        self.thread_id = thread_id

    def on_start(self, ev) -> None:
        import threading

        if threading.get_ident() == self.thread_id:
            disp = (ev.data or {}).get('dispatcher')
            name = getattr(getattr(disp, 'py_func', None), '__qualname__', repr(disp))
            raise ColdCache(f'{name} is not in the Numba cache')

    def on_end(self, ev) -> None:
        pass


def no_compiles():
    """Context: a Numba compile started by this thread raises :class:`ColdCache` instead.

    Loading from the on-disk cache is allowed (it emits no ``numba:compile`` event). Uses
    Numba's event API (``numba.core.event``).
    """
    import threading

    return event.install_listener('numba:compile', _RefuseCompiles(threading.get_ident()))


def build_compiled_elsewhere(build, child_argv: list[str], log=None, *,
                             timeout_s: float = 1800.0):
    """``build()`` with every Numba kernel it needs loaded from the cache, compiled in a child.

    ``build()`` runs under :func:`no_compiles`; when it needs a compile, ``child_argv`` (a
    process that calls the same kernels, e.g. :func:`warm_rig_main`) runs to fill the cache,
    then ``build()`` again. Where the cache cannot serve (not writable, ``NUMBA_CACHE_DIR``
    unusable, the child failed), the last try compiles in this process after all. ``log``:
    a callable taking one message (the node's logger ``info``).

    Returns
    -------
    (result, how) : tuple
        ``build()``'s result and ``'cache'``, ``'child'`` or ``'in process'``.
    """
    import subprocess
    import time

    say = log or (lambda _msg: None)
    try:
        with no_compiles():
            return build(), 'cache'
    except ColdCache as exc:
        say(f'compiling Numba kernels in a child process ({exc}) ...')
    t0 = time.perf_counter()
    res = subprocess.run(child_argv, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                         timeout=timeout_s, check=False)
    dt = time.perf_counter() - t0
    if res.returncode == 0:
        say(f'compiling Numba kernels in a child process took {dt:.1f} s')
        try:
            with no_compiles():
                return build(), 'child'
        except ColdCache as exc:
            say(f'the Numba cache did not serve after the child compiled ({exc}): compiling '
                'in this process')
    else:
        say(f'the compile process failed (exit {res.returncode}, {dt:.1f} s): '
            f'{res.stderr.strip()[-500:]}; compiling in this process')
    return build(), 'in process'


def warm_rig_argv(config_path, overrides=()) -> list[str]:
    """The command line of a child that compiles the rig's kernels (:func:`warm_rig_main`)."""
    import sys

    return [sys.executable, '-c', 'import sys; from gear_sim.dynamics._jit_cache import '
            'warm_rig_main; sys.exit(warm_rig_main(sys.argv[1:]))', str(config_path),
            *map(str, overrides)]


def warm_rig_main(argv: list[str]) -> int:
    """Compile (or load) what a streaming :class:`RigStepper` calls, then exit.

    ``argv``: the rig file and its ``key=value`` overrides. Runs what the simulator node runs:
    build, a first block, a live operating-point change, a reset.
    """
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config

    cfg = load_config(argv[0], list(argv[1:]))
    stepper = RigStepper(cfg)
    stepper.advance(16)
    stepper.set_operating_point(output_torque_n_m=stepper.output_torque_n_m)
    stepper.advance(16)
    stepper.reset()
    return 0
