"""Numba, imported late, and its on-disk cache keyed on the source of the whole kernel package.

**Lazy kernels.** Every kernel module of gear_sim decorates with :func:`njit` of this module, not
Numba's: the decorator only records the function and its options (a :class:`LazyKernel`), so
importing the simulator does not import Numba (0.6-0.9 s of a warm start here). The first call
of any lazy kernel from Python runs :func:`load_numba`: it imports Numba, registers the cache
locators below, makes the real ``numba.njit(**options)(func)`` dispatcher of every recorded
kernel in definition order and rebinds it wherever a lazy kernel is bound in a loaded module's
globals (so jitted code that calls another kernel sees the dispatcher, as with a plain
``@numba.njit``), then makes the call. Kernels decorated later get the dispatcher at once. The
functions are the very ones Numba would have seen at import, so the cache stays valid. Where
the ahead-of-time kernels of :mod:`gear_sim.dynamics._aot` exist, the stepper calls those and
Numba is never imported at all.

**Cache key.** Numba stamps a cached kernel with its own source file only, but the integrator's
kernels inline kernels of ``mesh_forces.py``, ``bearings.py`` and read constants of
``model.py``: edit one of those and the stale machine code of the old version would load. The
locators here replace that stamp, for the files of a registered package directory, by the
sha256 of every ``.py`` file in that directory (content, not modification times: a ``git
checkout`` of the same text keeps the cache). Any edit in the package recompiles its cached
kernels once; nothing needs deleting by hand.

Directories are registered from ``gear_sim/dynamics/__init__.py`` and ``gear_sim/mesh/__init__.py``
(before any kernel module is decorated). The three locators mirror Numba's own order:
``NUMBA_CACHE_DIR`` if set, the in-tree ``__pycache__`` if writable, else the user-wide cache
directory. The kernels must only inline kernels of their own package directory (true for
``gear_sim.dynamics``).

:func:`load_cython_blas_alone` takes scipy.linalg out of the warm start: loading the first cached
kernel of a process makes Numba import ``numba.np.arraymath``, whose import-time BLAS probe runs
``import scipy.linalg.cython_blas`` and with it the whole ``scipy.linalg`` package (0.2-0.3 s
here). The probe only needs the extension module itself. Numba is imported without the
``coverage`` package when no coverage measurement runs (:func:`_import_numba_without_coverage`).
Both run in :func:`load_numba`, right before Numba's import.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.machinery
import importlib.util
import os
import sys
import threading
from pathlib import Path

#: whether :func:`load_numba` imported Numba with ``coverage`` hidden (None: not imported yet)
NUMBA_WITHOUT_COVERAGE: bool | None = None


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


# -- lazy kernels -------------------------------------------------------------------------------

_LOCK = threading.RLock()
#: every lazy kernel, in definition order
_PENDING: list[LazyKernel] = []
#: the numba module once :func:`load_numba` ran
_NUMBA: list = []


class LazyKernel:
    """A kernel function and its ``njit`` options; the Numba dispatcher made on first use.

    Calling it (or reading any dispatcher attribute: ``signatures``, ``stats``, ...) runs
    :func:`load_numba` and forwards to the dispatcher. After :func:`load_numba` no module
    global still holds it, so the wrapper only remains where a caller kept a reference.
    """

    def __init__(self, func, options: dict, signatures: tuple = ()) -> None:
        self.py_func = func
        self.options = dict(options)
        #: ``numba.njit``'s positional arguments (eager signatures), if any
        self.eager = tuple(signatures)
        self.dispatcher = None
        functools.update_wrapper(self, func)

    # ``_NUMBA``, not ``self.dispatcher``, says whether :func:`load_numba` has finished: while
    # one thread runs it, this kernel may have its dispatcher and another kernel, whose global
    # this one's compile would type, not yet; a second thread waits for the lock instead

    def __call__(self, *args, **kwargs):
        if not _NUMBA:
            load_numba()
        return self.dispatcher(*args, **kwargs)

    def __getattr__(self, name):
        if name.startswith('__') or name in ('py_func', 'options', 'eager', 'dispatcher'):
            raise AttributeError(name)
        if not _NUMBA:
            load_numba()
        return getattr(self.dispatcher, name)

    def __repr__(self) -> str:
        state = 'dispatcher' if self.dispatcher is not None else 'not compiled yet'
        return f'<lazy kernel {self.py_func.__module__}.{self.py_func.__qualname__} ({state})>'


def njit(*args, **options):
    """Drop-in for ``numba.njit`` (``@njit``, ``@njit(**options)``) that defers Numba's import.

    Before :func:`load_numba` it returns a :class:`LazyKernel`; afterwards, or when other code
    has imported Numba already (nothing to save then, and that code's own kernels may call this
    one), the dispatcher itself. Positional arguments (signatures) are passed on to
    ``numba.njit`` as they are.
    """
    if len(args) == 1 and callable(args[0]) and not options:
        return njit()(args[0])

    def decorate(func):
        with _LOCK:
            if _NUMBA or 'numba' in sys.modules:
                return load_numba().njit(*args, **numba_options(options))(func)
            kernel = LazyKernel(func, options, args)
            _PENDING.append(kernel)
            return kernel

    return decorate


def numba_options(options: dict) -> dict:
    """``numba.njit``'s options of a kernel: ``noalias=True`` becomes its compiler class.

    ``noalias=True`` (an option of this module, not Numba's) compiles the kernel with Numba's
    ``noalias`` flag: the data pointers of its array arguments are declared not to alias
    (LLVM's ``noalias``), so that loops over several arrays vectorise without run-time
    overlap checks. Only for kernels whose callers never pass overlapping arrays where one of
    them is written. The class is made here, on Numba's import.
    """
    if not options.get('noalias'):
        return options
    options = {k: v for k, v in options.items() if k != 'noalias'}
    options['pipeline_class'] = _noalias_compiler()
    return options


@functools.lru_cache(maxsize=None)
def _noalias_compiler():
    """Numba's compiler with its ``noalias`` flag set (see :func:`numba_options`)."""
    from numba.core.compiler import Compiler

    class NoAliasCompiler(Compiler):
        def __init__(self, typingctx, targetctx, library, args, return_type, flags, locals):
            flags = flags.copy()
            flags.noalias = True
            super().__init__(typingctx, targetctx, library, args, return_type, flags, locals)

    return NoAliasCompiler


def literal_unroll(container):
    """Stand-in for ``numba.literal_unroll``, rebound to it by :func:`load_numba`.

    Only meaningful inside a kernel; in plain Python it is the identity.
    """
    return container


_UNROLL_STAND_IN = literal_unroll


def numba_loaded() -> bool:
    """Whether :func:`load_numba` has run in this process."""
    return bool(_NUMBA)


def load_numba():
    """Import Numba and turn every lazy kernel into its dispatcher (once per process).

    Loads scipy's ``cython_blas`` alone and imports Numba without ``coverage`` (see the module
    docstring), registers the cache locators of :func:`register`'s directories and the compile
    guard of :func:`no_compiles`, makes the dispatchers in definition order and rebinds them
    (and ``numba.literal_unroll`` for :func:`literal_unroll`) in the globals of every loaded
    module. Returns the ``numba`` module.
    """
    global NUMBA_WITHOUT_COVERAGE
    with _LOCK:
        if _NUMBA:
            return _NUMBA[0]
        load_cython_blas_alone()
        NUMBA_WITHOUT_COVERAGE = _import_numba_without_coverage()
        import numba
        from numba.core import typing

        _install_locators()
        _install_compile_guard()

        @typing.typeof.typeof_impl.register(LazyKernel)
        def _typeof_lazy(val, c):          # a reference kept outside module globals
            return typing.typeof.typeof_impl(val.dispatcher, c)

        for kernel in _PENDING:
            kernel.dispatcher = numba.njit(*kernel.eager, **numba_options(kernel.options))(
                kernel.py_func)
        stand_in = _UNROLL_STAND_IN        # (the loop rebinds that global too)
        for module in list(sys.modules.values()):
            space = getattr(module, '__dict__', None)
            if not isinstance(space, dict):
                continue
            for name, value in list(space.items()):
                if type(value) is LazyKernel and value.dispatcher is not None:
                    space[name] = value.dispatcher
                elif value is stand_in:
                    space[name] = numba.literal_unroll
        _NUMBA.append(numba)
        return numba


# -- cache locators -----------------------------------------------------------------------------

_DIRS: set[str] = set()
_STAMPS: dict[str, str] = {}


def package_stamp(directory: str) -> str:
    """sha256 of the names and contents of the ``.py`` files of ``directory`` (memoised)."""
    directory = os.path.abspath(os.fspath(directory))
    if directory not in _STAMPS:
        h = hashlib.sha256()
        for path in sorted(Path(directory).glob('*.py')):
            h.update(path.name.encode())
            h.update(path.read_bytes())
        _STAMPS[directory] = h.hexdigest()
    return _STAMPS[directory]


_LOCATORS: list = []


def _install_locators() -> None:
    """Put the package-stamp locators first in Numba's list (classes made once, lazily)."""
    from numba.core import caching

    if not _LOCATORS:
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

        _LOCATORS.extend((PackageUserProvidedLocator, PackageInTreeLocator,
                          PackageUserWideLocator))
    classes = caching.CacheImpl._locator_classes
    for loc in reversed(_LOCATORS):
        if loc not in classes:
            classes.insert(0, loc)


def register(directory: str | os.PathLike) -> None:
    """Key the cached kernels of the modules in ``directory`` on the whole directory."""
    with _LOCK:
        _DIRS.add(os.path.abspath(os.fspath(directory)))
        if _NUMBA:
            _install_locators()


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


#: thread id -> depth of :func:`no_compiles` contexts active in that thread
_REFUSING: dict[int, int] = {}
_GUARD: list = []


def _install_compile_guard() -> None:
    """Register (once) the ``numba:compile`` listener that enforces :func:`no_compiles`."""
    if _GUARD:
        return
    from numba.core import event

    class _RefuseCompiles(event.Listener):
        """``numba:compile`` listener that refuses a compile started under no_compiles."""

        def on_start(self, ev) -> None:
            if _REFUSING.get(threading.get_ident()):
                disp = (ev.data or {}).get('dispatcher')
                name = getattr(getattr(disp, 'py_func', None), '__qualname__', repr(disp))
                raise ColdCache(f'{name} is not in the Numba cache')

        def on_end(self, ev) -> None:
            pass

    listener = _RefuseCompiles()
    event.register('numba:compile', listener)
    _GUARD.append(listener)


class _NoCompiles:
    def __enter__(self):
        if 'numba' in sys.modules:      # imported by other code: kernels of its own may compile
            with _LOCK:
                _install_compile_guard()
        tid = threading.get_ident()
        _REFUSING[tid] = _REFUSING.get(tid, 0) + 1
        return self

    def __exit__(self, *exc) -> None:
        tid = threading.get_ident()
        _REFUSING[tid] -= 1
        if not _REFUSING[tid]:
            del _REFUSING[tid]


def no_compiles():
    """Context: a Numba compile started by this thread raises :class:`ColdCache` instead.

    Loading from the on-disk cache is allowed (it emits no ``numba:compile`` event). Uses
    Numba's event API (``numba.core.event``), through one listener that :func:`load_numba`
    registers: entering the context does not import Numba (a stepper on the ahead-of-time
    kernels never needs it).
    """
    return _NoCompiles()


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
