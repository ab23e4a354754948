"""The sweep manifest: one row per case, written atomically as Parquet (pyarrow) or CSV.

Columns: ``case_id``, ``source``, every varied parameter under its dotted key (list values,
such as index-error amplitudes, as JSON text), ``profile`` (YAML), ``label_gear_1``,
``label_gear_2``, ``label``, ``duration_s``, ``bag`` (folder relative to the sweep folder),
``status`` (``done``, ``failed`` or ``pending``), ``error``, ``wall_s``, ``n_messages`` and
``bag_bytes``. Rewritten in full (temporary file + ``os.replace``) after every finished case,
so a reader never sees a half-written manifest.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

FIXED_COLUMNS = ('case_id', 'source')
TAIL_COLUMNS = ('profile', 'label_gear_1', 'label_gear_2', 'label', 'duration_s', 'bag',
                'status', 'error', 'wall_s', 'n_messages', 'bag_bytes')
STATUSES = ('pending', 'done', 'failed')
FORMATS = ('parquet', 'csv')


def manifest_path(folder: str | os.PathLike, fmt: str = 'parquet') -> Path:
    """``folder/manifest.parquet`` or ``folder/manifest.csv``."""
    return Path(folder) / f'manifest.{fmt}'


def cell(value):
    """A manifest cell of a parameter value: numbers as they are, lists as JSON text."""
    if isinstance(value, (list, tuple)):
        return json.dumps([float(v) for v in value])
    return value


def write_manifest(rows: list[dict], columns: list[str], path: str | os.PathLike) -> None:
    """Write ``rows`` (dicts keyed by ``columns``) atomically to a .parquet or .csv file."""
    path = Path(path)
    data = {c: [r.get(c) for r in rows] for c in columns}
    table = pa.table(data)
    tmp = path.with_name(f'.{path.name}.tmp')
    if path.suffix == '.csv':
        pacsv.write_csv(table, tmp)
    else:
        pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_manifest(path: str | os.PathLike) -> list[dict]:
    """Rows of a manifest file (empty list if there is none)."""
    path = Path(path)
    if not path.exists():
        return []
    table = pacsv.read_csv(path) if path.suffix == '.csv' else pq.read_table(path)
    return table.to_pylist()
