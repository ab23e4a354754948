"""Ahead-of-time kernels: the stepper's warm start without importing Numba.

Importing Numba alone takes 0.6-0.9 s here, more than the whole warm-start goal (0.5 s to the
first sample). :func:`build` compiles, with Numba's ahead-of-time compiler (``numba.pycc``,
``target_cpu = 'host'``), flat-argument wrappers of every kernel that
:class:`~gear_sim.dynamics.stepper.RigStepper` calls from Python on its way from construction
to its blocks (found by instrumenting the dispatchers: ``integrator._advance``,
``integrator._rhs``, ``integrator.load_torque``, ``integrator.input_kinematics``,
``bearings._bearing_force`` and ``measurement._chain_kernel``) into one extension module. The
wrappers only rebuild the named tuples (``KernelModel``, ``OperatingProfile``,
``DampingSolve``) and call the very kernels the JIT path calls, so both paths run the same
compiled code: the blocks are equal bit for bit (tests/test_dyn_aot.py). :func:`load` imports
the module with ``importlib`` alone (no Numba) and :func:`kernels` gives the stepper its entry
points: :class:`AotKernels` when a build for this very key exists, else :data:`JIT`.

Key of a build (part of the module's file name, so a stale build is never loaded)::

    sha256(package stamp of gear_sim/dynamics, Numba's version, NumPy's version,
           the extension suffix (Python ABI and platform), the host CPU, FORMAT)

The package stamp is :func:`gear_sim.dynamics._jit_cache.package_stamp` (every ``.py`` file of the
directory, so any edit of a kernel, or of this module, gives a new key); the host CPU is a hash of
``/proc/cpuinfo``'s model name and flags (the code is compiled for this CPU's instruction set).

Directory: ``$GEAR_SIM_CACHE_DIR/kernels`` if set, else ``$XDG_CACHE_HOME/gear_sim/kernels``
(default ``~/.cache/gear_sim/kernels``), next to the mesh tables of
:mod:`gear_sim.mesh.table_cache`. A build is written under a temporary name and renamed into
place (safe with several processes); ``GEAR_SIM_AOT=0`` turns the ahead-of-time kernels off (and
so does ``NUMBA_DISABLE_JIT=1``).
Who builds: ``gear-sim build-kernels`` (``make setup`` runs it); it needs a C compiler.
"""
from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import re
import shutil
import sysconfig
import tempfile
from pathlib import Path

import numpy as np

from gear_sim.dynamics import _jit_cache
from gear_sim.dynamics import integrator as it
from gear_sim.dynamics import measurement as ms
from gear_sim.dynamics.bearings import _bearing_force
from gear_sim.dynamics.model import DampingSolve, KernelModel, OperatingProfile

#: environment switch: ``0`` keeps the stepper on the Numba JIT kernels
ENV_SWITCH = 'GEAR_SIM_AOT'
#: version of the module's layout (entry points and their arguments); part of the key
FORMAT = 1
#: directories whose kernels are compiled into the module (their package stamps key it)
SOURCE_DIRS = (Path(__file__).resolve().parent,)
_PREFIX = '_gear_sim_kernels_'


class BuildError(RuntimeError):
    """The ahead-of-time build cannot run here (no C compiler) or failed its check."""


# -- key and location ---------------------------------------------------------------------------

def cache_directory() -> Path:
    """Directory of the builds (see the module docstring)."""
    env = os.environ.get('GEAR_SIM_CACHE_DIR')
    if env:
        return Path(env) / 'kernels'
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'gear_sim' / 'kernels'


def numba_version() -> str:
    """Numba's version, read from its ``_version.py`` without importing it ('' if absent)."""
    spec = importlib.util.find_spec('numba')
    if spec is None or spec.origin is None:
        return ''
    path = Path(spec.origin).parent / '_version.py'
    try:
        text = path.read_text()
    except OSError:
        return ''
    match = re.search(r'"version"\s*:\s*"([^"]+)"', text)
    return match.group(1) if match else hashlib.sha256(text.encode()).hexdigest()[:16]


def host_cpu() -> str:
    """sha256 (16 hex digits) of this CPU's model name and feature flags."""
    lines = []
    try:
        with open('/proc/cpuinfo', encoding='utf-8', errors='replace') as f:
            for line in f:
                name = line.split(':', 1)[0].strip()
                if name in ('model name', 'flags', 'Features', 'CPU implementer', 'CPU part') \
                        and line not in lines:
                    lines.append(line)
                if not line.strip() and lines:
                    break                      # the first processor is enough
    except OSError:
        import platform

        lines = [platform.machine(), platform.processor()]
    return hashlib.sha256(''.join(lines).encode()).hexdigest()[:16]


_HOST: list[dict] = []


def key_fields() -> dict:
    """Everything a build depends on (see the module docstring).

    The package stamps are memoised by :func:`gear_sim.dynamics._jit_cache.package_stamp`, the
    versions, ABI and CPU here (read once per process).
    """
    if not _HOST:
        _HOST.append({'numba': numba_version(), 'numpy': np.__version__,
                      'abi': sysconfig.get_config_var('EXT_SUFFIX') or '', 'cpu': host_cpu(),
                      'format': FORMAT})
    return {'stamps': {d.name: _jit_cache.package_stamp(str(d)) for d in SOURCE_DIRS},
            **_HOST[0]}


def build_key() -> str:
    """Key of a build for this source, Numba, NumPy, Python and CPU (20 hex digits)."""
    doc = json.dumps(key_fields(), sort_keys=True)
    return hashlib.sha256(doc.encode()).hexdigest()[:20]


def module_path(directory: str | os.PathLike | None = None, key: str | None = None) -> Path:
    """File of the build with ``key`` (default: the current one) in ``directory``."""
    folder = Path(directory) if directory is not None else cache_directory()
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return folder / f'{_PREFIX}{key or build_key()}{suffix}'


# -- loading ------------------------------------------------------------------------------------

#: modules loaded in this process, by their file (a build of the same key in another
#: directory is another module: asking one directory never answers with another's build)
_LOADED: dict[str, object] = {}


def enabled() -> bool:
    """Whether the ahead-of-time kernels may be used.

    ``GEAR_SIM_AOT`` anything but ``0``, and ``NUMBA_DISABLE_JIT`` unset or ``0`` (whoever turns
    Numba off wants the kernels as plain Python, e.g. tests/test_dyn_integrator.py).
    """
    if os.environ.get('NUMBA_DISABLE_JIT', '0').strip() not in ('', '0'):
        return False
    return os.environ.get(ENV_SWITCH, '1').strip() != '0'


def load(directory: str | os.PathLike | None = None):
    """The built module for the current key, or None (none built, disabled, unloadable).

    Imports the extension module with ``importlib`` only: Numba is not imported.
    """
    if not enabled():
        return None
    path = module_path(directory)
    if not path.is_file():
        return None
    where = str(path.resolve())
    if where in _LOADED:
        return _LOADED[where]
    try:
        module = _import(path)
    except (ImportError, OSError):
        return None
    _LOADED[where] = module
    return module


def _import(path: Path):
    """Import the extension module at ``path`` (its name: the file name up to the first dot)."""
    spec = importlib.util.spec_from_file_location(path.name.split('.', 1)[0], path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class JitKernels:
    """The stepper's entry points on the Numba JIT kernels (module globals, read per call)."""

    name = 'jit'

    @staticmethod
    def advance(*args):
        """``integrator._advance``."""
        return it._advance(*args)

    @staticmethod
    def rhs(t, u, du, km, prof):
        """``integrator._rhs``."""
        return it._rhs(t, u, du, km, prof)

    @staticmethod
    def load_torque(t, prof):
        """``integrator.load_torque``."""
        return it.load_torque(t, prof)

    @staticmethod
    def input_kinematics(t, prof):
        """``integrator.input_kinematics``."""
        return it.input_kinematics(t, prof)

    @staticmethod
    def bearing_force(*args):
        """``bearings._bearing_force``."""
        return _bearing_force(*args)

    @staticmethod
    def chain(*args):
        """``measurement._chain_kernel``."""
        return ms._chain_kernel(*args)


#: the JIT entry points
JIT = JitKernels()


def _require(dtype, **arrays) -> None:
    """TypeError unless every array is a C-contiguous ndarray of ``dtype``.

    The ahead-of-time entry points read their arguments' memory as the types they were built
    for, without the JIT dispatcher's type check: an int64 array would be read as float64
    (values like 7e-323), another layout as garbage, a list would crash the process.
    """
    for name, a in arrays.items():
        if not (isinstance(a, np.ndarray) and a.dtype == dtype and a.flags.c_contiguous):
            got = f'{a.dtype} {"C" if a.flags.c_contiguous else "non-C"}-ordered array' \
                if isinstance(a, np.ndarray) else type(a).__name__
            raise TypeError(f'ahead-of-time kernels: {name} must be a C-contiguous '
                            f'{np.dtype(dtype)} array, got {got}')


class AotKernels:
    """The same entry points on a built module (named tuples passed as their fields)."""

    name = 'aot'

    def __init__(self, module) -> None:
        self.module = module

    def advance(self, u, first, fs, n_sub, n, method, km, prof, ds, enc, te, bear, mesh, status,
                work, resume):
        """``integrator._advance``."""
        _require(np.float64, u=u, enc=enc, te=te, bear=bear, mesh=mesh, work=work,
                 **{f'km[{i}]': a for i, a in enumerate(km)})
        _require(np.int64, status=status)
        self.module.advance(u, first, fs, n_sub, n, method, *km, *prof, *ds, enc, te, bear,
                            mesh, status, work, resume)

    def rhs(self, t, u, du, km, prof):
        """``integrator._rhs``."""
        _require(np.float64, u=u, du=du)
        self.module.rhs(t, u, du, *km, *prof)

    def load_torque(self, t, prof):
        """``integrator.load_torque``."""
        return self.module.load_torque(t, *prof)

    def input_kinematics(self, t, prof):
        """``integrator.input_kinematics``."""
        return self.module.input_kinematics(t, *prof)

    def bearing_force(self, *args):
        """``bearings._bearing_force``."""
        return self.module.bearing_force(*args)

    def chain(self, *args):
        """``measurement._chain_kernel``."""
        return self.module.chain(*args)


def kernels(directory: str | os.PathLike | None = None):
    """:class:`AotKernels` of the current build when there is one, else :data:`JIT`."""
    module = load(directory)
    return AotKernels(module) if module is not None else JIT


# -- the wrappers compiled ahead of time (plain functions, typed by build()) --------------------
# The named tuples are rebuilt inside, so the kernels are called with the very types the JIT path
# gives them (their compiled code is the JIT's, linked into the module).

def _w_advance(u, first, fs, n_sub, n, method, par, geo, torques, k_tab, gap_tab, ang_tab, e1,
               e2, p0, p1, p2, p3, p4, p5, p6, p7, p8, row_start, col, val, enc, te, bear, mesh,
               status, work, resume):
    it._advance(u, first, fs, n_sub, n, method,
                KernelModel(par, geo, torques, k_tab, gap_tab, ang_tab, e1, e2),
                OperatingProfile(p0, p1, p2, p3, p4, p5, p6, p7, p8),
                DampingSolve(row_start, col, val), enc, te, bear, mesh, status, work, resume)


def _w_rhs(t, u, du, par, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, p0, p1, p2, p3, p4,
           p5, p6, p7, p8):
    it._rhs(t, u, du, KernelModel(par, geo, torques, k_tab, gap_tab, ang_tab, e1, e2),
            OperatingProfile(p0, p1, p2, p3, p4, p5, p6, p7, p8))


def _w_load_torque(t, p0, p1, p2, p3, p4, p5, p6, p7, p8):
    return it.load_torque(t, OperatingProfile(p0, p1, p2, p3, p4, p5, p6, p7, p8))


def _w_input_kinematics(t, p0, p1, p2, p3, p4, p5, p6, p7, p8):
    return it.input_kinematics(t, OperatingProfile(p0, p1, p2, p3, p4, p5, p6, p7, p8))


def _w_bearing_force(x, y, vx, vy, cos_cage, sin_cage, stiffness, clearance, n_balls, damping,
                     cos_step, sin_step):
    return _bearing_force(x, y, vx, vy, cos_cage, sin_cage, stiffness, clearance, n_balls,
                          damping, cos_step, sin_step)


def _w_chain(force, force_cols, hb, ha, hz, sos, zs, noise, gen, z, rng_m_s2, step, acc, flags,
             theta, grad, line_rad, ecc_rad, ecc_phase, count_rad, enc, tach_cols, tach_last,
             tach_has_last, mark_rad, first, fs, resolution, tach_out, tach_counts):
    return ms._chain_kernel(force, force_cols, hb, ha, hz, sos, zs, noise, gen, z, rng_m_s2, step,
                            acc, flags, theta, grad, line_rad, ecc_rad, ecc_phase, count_rad, enc,
                            tach_cols, tach_last, tach_has_last, mark_rad, first, fs, resolution,
                            tach_out, tach_counts)


def _exports():
    """``(name, wrapper, signature)`` of every entry point (imports Numba)."""
    from numba import typeof, types as T

    f8 = T.float64
    i8 = T.int64
    a1, a2, a3 = T.float64[::1], T.float64[:, ::1], T.float64[:, :, ::1]
    i1 = T.int64[::1]
    km = (a1, a1, a1, a3, a2, a2, a2, a2)
    prof = (f8,) * 9
    ds = (i1, i1, a1)
    gen = typeof(np.random.default_rng(0))
    return (
        ('advance', _w_advance, T.void(a1, i8, f8, i8, i8, i8, *km, *prof, *ds, a2, a2, a2, a2,
                                       i1, a2, T.boolean)),
        ('rhs', _w_rhs, T.void(f8, a1, a1, *km, *prof)),
        ('load_torque', _w_load_torque, f8(f8, *prof)),
        ('input_kinematics', _w_input_kinematics, T.UniTuple(f8, 3)(f8, *prof)),
        ('bearing_force', _w_bearing_force,
         T.UniTuple(f8, 2)(f8, f8, f8, f8, f8, f8, f8, f8, i8, f8, f8, f8)),
        ('chain', _w_chain, T.boolean(a2, i1, a1, a1, a2, a2, a3, f8, gen, a2, f8, f8, a2, i1,
                                      a2, a2, f8, f8, a1, f8, a2, i1, a1, T.boolean[::1], f8,
                                      f8, f8, f8, a2, i1)),
    )


def compiler_problem() -> str | None:
    """Why no extension module can be compiled here (no working C compiler), or None."""
    from numba.pycc import platform

    if not platform.external_compiler_works():
        cc = os.environ.get('CC') or sysconfig.get_config_var('CC') or 'cc'
        # numba.pycc's probe compiles a .c and a .cxx file with it: gcc alone (no cc1plus)
        # fails the second
        return (f"no working C and C++ compiler ({cc.split()[0]!r}, from $CC or Python's build "
                "configuration, must compile numba.pycc's .c and .cxx probes): install them, "
                'e.g. apt-get install gcc g++')
    return None


def compile_module(cc) -> None:
    """``cc.compile()`` of a ``numba.pycc.CC``; a failure of the C toolchain as BuildError.

    The compiler probe of :func:`compiler_problem` compiles a trivial file only: the module's
    C part also needs Python's headers (``Python.h``, e.g. apt-get install python3-dev) and
    the linker, whose errors setuptools raises as ``CompileError`` / ``LinkError``.
    """
    from setuptools.errors import CCompilerError, ExecError

    try:
        cc.compile()
    except (CCompilerError, ExecError) as exc:
        include = sysconfig.get_paths().get('include', '')
        headers = os.path.join(include, 'Python.h')
        hint = ('' if os.path.isfile(headers) else
                f"; Python's headers are missing ({headers}: install them, e.g. apt-get "
                'install python3-dev)')
        raise BuildError(f'the C compiler or linker failed on the module ({type(exc).__name__}: '
                         f'{exc}){hint}') from exc


def build(directory: str | os.PathLike | None = None,
          check_rig: str | os.PathLike | None = None) -> Path:
    """Compile the module for the current key into ``directory`` (default: the cache).

    Imports Numba (the wrapped kernels are compiled, or loaded from Numba's cache, on the way)
    and writes the module under a temporary name; with ``check_rig`` (a rig file) it runs
    :func:`check` on the module there; then renames it into place. So a build that fails its
    check, or whose check raised, crashed or was interrupted, is never where :func:`load`
    finds it.

    Raises
    ------
    BuildError
        When no C compiler works here, the C toolchain fails on the module, or the module
        differs from the JIT kernels on ``check_rig``.
    """
    problem = compiler_problem()
    if problem:
        raise BuildError(problem)
    _jit_cache.load_numba()
    from numba.pycc import CC

    key = build_key()
    target = module_path(directory, key)
    target.parent.mkdir(parents=True, exist_ok=True)
    name = target.name.split('.', 1)[0]
    tmp = tempfile.mkdtemp(dir=target.parent, prefix='.build-')
    try:
        cc = CC(name)
        cc.target_cpu = 'host'
        cc.output_dir = tmp
        cc.verbose = False
        for entry, func, sig in _exports():
            cc.export(entry, sig)(func)
        compile_module(cc)
        built = Path(tmp) / Path(cc.output_file).name
        if not built.is_file():
            found = sorted(Path(tmp).glob(f'{name}*'))
            if not found:
                raise BuildError(f'numba.pycc wrote no module into {tmp}')
            built = found[0]
        if check_rig is not None:
            check(check_rig, module=_import(built))
        os.replace(built, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    _LOADED.pop(str(Path(target).resolve()), None)
    return target


def check(path: str | os.PathLike, directory=None, n_samples: int = 64, *,
          module=None) -> None:
    """Run a rig's first blocks on the build and on the JIT kernels; BuildError if they differ.

    ``path``: a rig file. Both integrators of interest (``ode3``, ``verlet_mm``) are run.
    ``module``: the imported build to check (default: the current key's in ``directory``).
    """
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config

    if module is None:
        module = load(directory)
    if module is None:
        raise BuildError('the build cannot be loaded back')
    for integrator in ('ode3', 'verlet_mm'):
        cfg = load_config(path, [f'simulation.integrator={integrator}'])
        blocks = [RigStepper(cfg, kernels=k).advance(n_samples)
                  for k in (AotKernels(module), JIT)]
        for topic, sig in blocks[0].signals.items():
            if not np.array_equal(sig.data, blocks[1].signals[topic].data, equal_nan=True):
                raise BuildError(f'{topic} of the build differs from the JIT kernels '
                                 f'({integrator})')

