"""On-disk cache of the mesh tables: a warm start without the quasi-static mesh model.

:func:`gear_sim.mesh.quasistatic.build_mesh_tables` takes about 0.6 s for the Table 1 pair;
its result depends only on the gear-pair parameters (``cfg.gears``), the torque grid, the
number of roll angles and the code that computes it. :func:`cached_mesh_tables` stores the
tables in one ``.npz`` file per key::

    key = sha256(gear parameters (exact float hex), torques, n_roll, code version)

where the code version is the sha256 of the source of every module the tables come from
(:data:`SOURCE_FILES`: the ``gear_sim.mesh`` package, ``faults.py``, ``params.py`` and
``dynamics/mesh_forces.py``, the reader of the tables, whose packing may change with them).
Editing any of them, or changing a gear parameter or the torque grid, gives a new key: a stale
table is never read, nothing needs deleting by hand. A file that cannot be read or fails
:class:`~gear_sim.mesh.tables.MeshTables` validation is rebuilt and replaced; writes go to a
temporary file first and are renamed into place (safe with several processes).

Directory: ``$GEAR_SIM_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/gear_sim/mesh_tables`` (default
``~/.cache/gear_sim/mesh_tables``). Files are a few hundred kB each; deleting the directory only
costs a rebuild.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gear_sim.mesh.tables import MeshTables
from gear_sim.params import GearPairParams, RigConfig

_PKG = Path(__file__).resolve().parents[1]
#: sources whose content is part of every key
SOURCE_FILES = tuple(sorted((_PKG / 'mesh').glob('*.py'))) + (
    _PKG / 'faults.py', _PKG / 'params.py', _PKG / 'dynamics' / 'mesh_forces.py')
_ARRAYS = ('torque_n_m', 'pair_roll_rad', 'drive_stiffness_n_per_m', 'drive_gap_m',
           'drive_normal_angle_rad', 'back_stiffness_n_per_m', 'back_gap_m',
           'back_normal_angle_rad')
_SCALARS = ('base_radius_1_m', 'base_radius_2_m', 'centre_distance_m',
            'operating_pressure_angle_rad', 'pitch_angle_1_rad', 'contact_ratio', 'backlash_m')
_CODE_VERSION: list[str] = []


def cache_directory() -> Path:
    """Directory of the cached tables (see the module docstring)."""
    env = os.environ.get('GEAR_SIM_CACHE_DIR')
    if env:
        return Path(env)
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'gear_sim' / 'mesh_tables'


def code_version() -> str:
    """sha256 of the sources in :data:`SOURCE_FILES` (computed once per process)."""
    if not _CODE_VERSION:
        h = hashlib.sha256()
        for path in SOURCE_FILES:
            h.update(path.name.encode())
            h.update(path.read_bytes())
        _CODE_VERSION.append(h.hexdigest())
    return _CODE_VERSION[0]


def _exact(v):
    if isinstance(v, float):
        return v.hex()
    if isinstance(v, (tuple, list)):
        return [_exact(x) for x in v]
    return v


def table_key(gears: GearPairParams, torques_n_m: Sequence[float], n_roll: int) -> str:
    """Cache key of the tables of one gear pair, torque grid and roll resolution."""
    doc = {'gears': {k: _exact(v) for k, v in dataclasses.asdict(gears).items()},
           'torques': [float(t).hex() for t in sorted(float(t) for t in torques_n_m)],
           'n_roll': int(n_roll), 'code': code_version()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _load(path: Path) -> MeshTables | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            kw = {k: np.array(z[k], dtype=np.float64) for k in _ARRAYS}
            kw.update({k: float(z[k]) for k in _SCALARS})
        return MeshTables(**kw)
    except (OSError, KeyError, ValueError, TypeError):
        return None


def _save(path: Path, tables: MeshTables) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix='.tmp.npz')
    try:
        with os.fdopen(fd, 'wb') as f:
            np.savez(f, **{k: getattr(tables, k) for k in _ARRAYS + _SCALARS})
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def cached_mesh_tables(cfg: RigConfig, torques_n_m: Sequence[float], *, n_roll: int = 257,
                       directory: str | os.PathLike | None = None) -> MeshTables:
    """The mesh tables of ``cfg.gears`` at ``torques_n_m``, from the cache or built and stored.

    Parameters
    ----------
    cfg : RigConfig
        The rig (only ``cfg.gears`` enters the tables).
    torques_n_m : sequence of float
        Torque grid [N m] (as for ``build_mesh_tables``).
    n_roll : int
        Roll angles per engagement.
    directory : path, optional
        Cache directory instead of :func:`cache_directory`.

    Returns
    -------
    MeshTables
        Equal, array for array, to what ``build_mesh_tables`` returns for the same inputs.
    """
    folder = Path(directory) if directory is not None else cache_directory()
    path = folder / f'{table_key(cfg.gears, torques_n_m, n_roll)}.npz'
    if path.is_file():
        tables = _load(path)
        if tables is not None:
            return tables
    from gear_sim.mesh.quasistatic import build_mesh_tables

    tables = build_mesh_tables(cfg, torques_n_m, n_roll=n_roll)
    try:
        _save(path, tables)
    except OSError:
        pass                     # a read-only or full disk only costs the next start the build
    return tables
