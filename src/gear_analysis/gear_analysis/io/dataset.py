"""Labelled data sets written by ``gear-sim sweep``: open, filter, iterate as NumPy arrays.

A sweep folder holds ``manifest.parquet`` (or ``manifest.csv``), one row per case, and one bag
per case under ``bags/``. This reader needs neither the bag layout nor gear_sim::

    from gear_analysis.io.dataset import open_dataset

    ds = open_dataset('sweeps/demo')                     # finished cases only by default
    print(len(ds), ds.labels())                          # {'healthy': 4, 'runout': 6, ...}
    for rec in ds.filter(label='runout', **{'operating.output_torque_n_m': 20.0}):
        lte = rec.channel('/gear_rig/transmission_error', 'lte')   # ndarray [rad]
        print(rec.case_id, rec.label, rec.output_torque_n_m, lte.std())

Each :class:`Record` gives the manifest row (every varied parameter under its dotted key), the
labels (``label`` of the pair, ``label_gear_1``, ``label_gear_2``), the operating point of its
ground truth, and the signals: :meth:`Record.signals` (``{topic: TopicSamples}``, float64
whatever the bag stored), :meth:`Record.channel`, and :meth:`Record.rig_signals` for
:func:`gear_analysis.diagnosis.pipeline.analyze`. ``scripts/dataset_metric_table.py`` prints a
table of one metric per fault class.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from gear_analysis.errors import AnalysisError

MANIFEST_NAMES = ('manifest.parquet', 'manifest.csv')


def _read_manifest(path: Path) -> list[dict]:
    if path.suffix == '.csv':
        import pyarrow.csv as pacsv

        return pacsv.read_csv(path).to_pylist()
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


@dataclass
class Record:
    """One case of a data set (a manifest row and its bag, read lazily)."""

    folder: Path
    row: dict
    _bag: Any = field(default=None, repr=False)

    @property
    def case_id(self) -> str:
        """Case name (``case_00000`` ...)."""
        return str(self.row['case_id'])

    @property
    def label(self) -> str:
        """Fault label of the pair: healthy, index_error, runout or index_error+runout."""
        return str(self.row['label'])

    @property
    def labels(self) -> dict:
        """``label``, ``label_gear_1``, ``label_gear_2``."""
        return {k: self.row[k] for k in ('label', 'label_gear_1', 'label_gear_2')}

    @property
    def bag_path(self) -> Path:
        """The case's bag folder."""
        return self.folder / str(self.row['bag'])

    def params(self) -> dict:
        """The varied parameters of the sweep under their dotted keys."""
        return {k: v for k, v in self.row.items() if '.' in k}

    def bag(self, topics=None):
        """The bag's :class:`~gear_analysis.io.bag_reader.BagContents` (cached when complete)."""
        from gear_analysis.io.bag_reader import read_bag

        if topics is not None:
            return read_bag(self.bag_path, topics)
        if self._bag is None:
            self._bag = read_bag(self.bag_path)
        return self._bag

    def signals(self, topics=None) -> dict:
        """``{topic: TopicSamples}`` of the SignalBlock topics (all, or those named)."""
        return self.bag(topics).topics

    def channel(self, topic: str, name: str):
        """Samples of one channel as a float64 array [its SI unit]."""
        topics = self.signals([topic])
        if topic not in topics:
            from gear_analysis.errors import MissingTopicError

            raise MissingTopicError(f'{self.case_id}: no topic {topic}')
        return topics[topic].channel(name)

    def ground_truth(self):
        """The ground-truth messages of the bag (the first one holds from sample 0)."""
        return self.bag().ground_truth

    @property
    def output_torque_n_m(self) -> float:
        """Commanded load torque at the start [N m] (from the ground truth)."""
        gt = self.ground_truth()
        return float(gt[0].output_torque_n_m) if gt else math.nan

    @property
    def input_speed_rad_s(self) -> float:
        """Commanded input speed at the start [rad/s] (from the ground truth)."""
        gt = self.ground_truth()
        return float(gt[0].input_speed_rad_s) if gt else math.nan

    def rig_signals(self, **kwargs):
        """``(RigSignals, NominalGearing)`` for the pipeline (``rig_signals_from_bag``)."""
        from gear_analysis.io.bag_reader import rig_signals_from_bag

        return rig_signals_from_bag(self.bag(), **kwargs)


class Dataset:
    """The cases of a sweep folder (see the module doc).

    Parameters
    ----------
    folder : path-like
        Sweep folder (holds the manifest).
    rows : list of dict, optional
        Manifest rows (a filtered subset); read from the folder by default.
    """

    def __init__(self, folder, rows: list[dict] | None = None) -> None:
        self.folder = Path(folder)
        if rows is None:
            for name in MANIFEST_NAMES:
                if (self.folder / name).is_file():
                    rows = _read_manifest(self.folder / name)
                    break
            else:
                raise AnalysisError(f'{self.folder}: no {" or ".join(MANIFEST_NAMES)} (not a '
                                    'gear-sim sweep folder)')
        self.rows = list(rows)

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[Record]:
        for row in self.rows:
            yield Record(self.folder, row)

    @property
    def columns(self) -> tuple[str, ...]:
        """Manifest columns."""
        return tuple(self.rows[0]) if self.rows else ()

    def filter(self, where: Callable[[dict], bool] | None = None, **equals) -> Dataset:
        """The cases whose row matches every condition.

        ``where(row)`` must be true and ``row[key] == value`` for each keyword (dotted keys
        through ``**{'operating.output_torque_n_m': 20.0}``).
        """
        for key in equals:
            if self.rows and key not in self.rows[0]:
                raise AnalysisError(f'no manifest column {key!r} (columns: '
                                    f'{", ".join(self.columns)})')
        rows = [r for r in self.rows if all(r.get(k) == v for k, v in equals.items())
                and (where is None or where(r))]
        return Dataset(self.folder, rows)

    def labels(self) -> dict:
        """Cases per pair label."""
        out: dict = {}
        for r in self.rows:
            out[r['label']] = out.get(r['label'], 0) + 1
        return out


def open_dataset(folder, *, status: str | None = 'done') -> Dataset:
    """Open a sweep folder; by default only the finished cases (``status='done'``).

    ``status=None`` keeps every row (failed ones carry their ``error``).
    """
    ds = Dataset(folder)
    return ds if status is None else ds.filter(status=status)
