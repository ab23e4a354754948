"""Rig signal blocks -> :class:`~gear_analysis.diagnosis.pipeline.RigSignals`: the one adapter.

Whatever carries the rig's samples, the analysis sees them through one conversion: a mapping
``{topic: TopicSamples}`` (channel names and units of :mod:`gear_rig.contract.channels`, samples,
stream sample indices) and the tachometer pulses go through :func:`rig_signals`, which aligns
every channel on the sample indices the topics have in common (a gap in one topic is a gap in
all) and fills the :class:`RigSignals` fields by the contract's channel names. Its three
callers:

* a bag: :func:`gear_analysis.io.bag_reader.rig_signals_from_bag` (topics as assembled from
  the recorded blocks);
* the live analyser's stream window: :func:`rig_signals_from_window`;
* a block of the simulator's stepper (``gear_sim.dynamics.stepper.RigBlock``, read by its
  public attributes only: this package never imports gear_sim): :func:`rig_signals_from_block`.

The accelerometer topic gives every channel but ``clipped`` as ``accelerometers`` (in the
topic's order, the order of the clip bits) and ``clipped`` as ``accelerometer_clip_flags``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gear_analysis.diagnosis.pipeline import RigSignals
from gear_analysis.errors import AnalysisError, MissingTopicError
from gear_rig.contract.channels import ACCELEROMETERS_TOPIC, ENCODERS_TOPIC

#: the accelerometer topic's clip bit-mask channel (gear_rig.contract.channels)
CLIP_CHANNEL = 'clipped'

__all__ = ['CLIP_CHANNEL', 'TopicSamples', 'block_topics', 'block_tach', 'rig_signals',
           'rig_signals_from_block', 'rig_signals_from_window']


@dataclass(frozen=True)
class TopicSamples:
    """All samples of one SignalBlock topic.

    Attributes
    ----------
    topic : str
        Topic name.
    fs_hz : float
        Sample rate [Hz].
    sample_index : ndarray of int64, shape (n,)
        Stream index of every sample [1].
    data : ndarray, shape (n, n_channels)
        Samples [units].
    channel_names, units : tuple of str
        Channel names and SI units (``units`` may be empty when not known).
    start_time_s : float
        Time stamp of ``sample_index[0]`` [s].
    """

    topic: str
    fs_hz: float
    sample_index: np.ndarray
    data: np.ndarray
    channel_names: tuple[str, ...]
    units: tuple[str, ...]
    start_time_s: float

    def channel(self, name: str) -> np.ndarray:
        """Samples of one channel; :class:`MissingTopicError` if absent."""
        if name not in self.channel_names:
            raise MissingTopicError(f'{self.topic} has no channel {name!r} '
                                    f'(channels: {", ".join(self.channel_names)})')
        return self.data[:, self.channel_names.index(name)]

    def unit(self, name: str) -> str:
        """SI unit of one channel ('' when the units are not known)."""
        i = self.channel_names.index(name)
        return self.units[i] if i < len(self.units) else ''


def _common(index: np.ndarray, other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions in ``index`` and in ``other`` of the sample indices both have (sorted)."""
    if index.size == other.size and np.array_equal(index, other):
        every = np.arange(index.size)
        return every, every
    _, ia, ib = np.intersect1d(index, other, assume_unique=True, return_indices=True)
    return ia, ib


def _split(spec: str) -> tuple[str, str]:
    topic, _, channel = spec.partition(':')
    return topic, channel


def rig_signals(topics: Mapping[str, TopicSamples], *, encoders: str = ENCODERS_TOPIC,
                lte: str | None = None, vibration: str | None = None,
                accelerometers: str | None = ACCELEROMETERS_TOPIC, tach: dict | None = None,
                output_torque_n_m: float = math.nan, input_speed_rad_s: float = math.nan,
                lte_name: str | None = None) -> RigSignals:
    """Aligned :class:`RigSignals` of a set of topics.

    Parameters
    ----------
    topics : mapping
        ``{topic: TopicSamples}``.
    encoders : str
        The encoder topic (channels ``theta_1``, ``theta_2``) [rad].
    lte, vibration : str or None
        ``topic:channel`` of the LTE [rad] and of the vibration channel for the metrics; None:
        not used (the LTE is then derived from the encoders). A channel named must exist and be
        sampled at the encoders' rate.
    accelerometers : str or None
        The housing accelerometer topic; used when present with channels at the encoders' rate.
    tach : dict, optional
        ``{'input' | 'output': (pulse_times_s, pulse_index)}``.
    output_torque_n_m, input_speed_rad_s : float
        Operating point [N m], [rad/s] (NaN when unknown).
    lte_name : str, optional
        Reported as the LTE's source (default ``lte``).

    Raises
    ------
    MissingTopicError
        No encoder topic or channels, or a named LTE/vibration channel missing.
    AnalysisError
        A named channel sampled at another rate than the encoders.
    """
    if encoders not in topics:
        raise MissingTopicError(f'no {encoders} SignalBlock topic; topics: '
                                f'{", ".join(topics) or "none"}')
    enc = topics[encoders]
    theta_1, theta_2 = enc.channel('theta_1'), enc.channel('theta_2')
    index = enc.sample_index
    keep = np.arange(index.size)
    taken: dict[str, np.ndarray] = {}

    def take(ts: TopicSamples, columns: list[int], what: str) -> None:
        nonlocal keep
        ia, ib = _common(index[keep], ts.sample_index)
        for k in taken:
            taken[k] = taken[k][ia]
        keep = keep[ia]
        taken[what] = ts.data[ib][:, columns]

    def named(spec: str, what: str) -> TopicSamples:
        topic, channel = _split(spec)
        ts = topics.get(topic)
        if ts is None or channel not in ts.channel_names:
            raise MissingTopicError(f'no channel {spec!r}')
        if ts.fs_hz != enc.fs_hz:
            raise AnalysisError(f'{topic} is sampled at {ts.fs_hz} Hz, the encoders at '
                                f'{enc.fs_hz} Hz')
        take(ts, [ts.channel_names.index(channel)], what)
        return ts

    if lte:
        named(lte, 'lte')
    vib_unit = ''
    if vibration:
        vib_unit = named(vibration, 'vibration').unit(_split(vibration)[1])
    acc_names = ()
    ts = topics.get(accelerometers) if accelerometers else None
    if ts is not None and ts.fs_hz == enc.fs_hz:
        acc_names = tuple(c for c in ts.channel_names if c != CLIP_CHANNEL)
        if acc_names:
            take(ts, [ts.channel_names.index(c) for c in acc_names], 'accelerometers')
            if CLIP_CHANNEL in ts.channel_names:
                take(ts, [ts.channel_names.index(CLIP_CHANNEL)], 'clip')
    start = enc.start_time_s + ((int(index[keep[0]]) - int(index[0])) / enc.fs_hz
                                if keep.size else 0.0)
    clip = taken.get('clip')
    return RigSignals(
        fs_hz=enc.fs_hz, sample_index=index[keep], theta_1_rad=theta_1[keep],
        theta_2_rad=theta_2[keep],
        lte_rad=taken['lte'][:, 0] if 'lte' in taken else None,
        vibration=taken['vibration'][:, 0] if 'vibration' in taken else None,
        vibration_name=vibration or '', vibration_unit=vib_unit,
        lte_name=lte_name if lte_name is not None else (lte or 'lte'), encoder_name=encoders,
        start_time_s=start, output_torque_n_m=float(output_torque_n_m),
        input_speed_rad_s=float(input_speed_rad_s),
        accelerometers=taken.get('accelerometers'),
        accelerometer_names=acc_names if 'accelerometers' in taken else (),
        accelerometer_clip_flags=clip[:, 0].astype(np.int64) if clip is not None else None,
        tach=dict(tach or {}))


# -- the simulator's blocks (duck-typed gear_sim.dynamics.stepper.RigBlock) -------------------

def block_topics(block) -> dict[str, TopicSamples]:
    """``{topic: TopicSamples}`` of a ``RigBlock`` (``signals``, ``first_sample_index``, ...)."""
    first, fs = int(block.first_sample_index), float(block.sample_rate_hz)
    out = {}
    for topic, sig in block.signals.items():
        n = sig.data.shape[0]
        out[topic] = TopicSamples(topic=topic, fs_hz=fs,
                                  sample_index=np.arange(first, first + n, dtype=np.int64),
                                  data=sig.data, channel_names=tuple(sig.channel_names),
                                  units=tuple(sig.units), start_time_s=float(block.start_time_s))
    return out


def block_tach(block) -> dict:
    """``{shaft: (pulse_times_s, pulse_index)}`` of a ``RigBlock``'s tachometer pulses."""
    return {tb.shaft: (tb.pulse_times_s,
                       int(tb.first_pulse_index) + np.arange(tb.pulse_times_s.size))
            for tb in block.tach}


def rig_signals_from_block(block, *, output_torque_n_m: float = math.nan,
                           input_speed_rad_s: float = math.nan, **kwargs) -> RigSignals:
    """:func:`rig_signals` of a simulator ``RigBlock`` (its topics and tachometer pulses).

    ``kwargs`` go to :func:`rig_signals` (``lte``, ``vibration``, ``accelerometers``, ...).
    """
    return rig_signals(block_topics(block), tach=block_tach(block),
                       output_torque_n_m=output_torque_n_m, input_speed_rad_s=input_speed_rad_s,
                       **kwargs)


# -- the live analyser's stream window (gear_analysis.stream.Window) ---------------------------

def rig_signals_from_window(w, *, encoders: str, transmission_error: str, vibration: tuple,
                            accelerometers: str, tach: dict) -> RigSignals:
    """:func:`rig_signals` of a stream window (:class:`gear_analysis.stream.Window`).

    ``transmission_error``: the LTE topic (channel ``lte``), ``vibration``: ``(topic,
    channel)``, ``accelerometers``: the accelerometer topic; an empty topic name: not used.
    ``tach`` = ``{shaft: (pulse_times_s, pulse_index)}``.
    """
    by_topic: dict[str, dict[str, np.ndarray]] = {}
    for (topic, name), values in w.columns.items():
        by_topic.setdefault(topic, {})[name] = values
    index = np.arange(w.first, w.end, dtype=np.int64)
    topics = {topic: TopicSamples(topic=topic, fs_hz=w.fs_hz, sample_index=index,
                                  data=np.column_stack(list(cols.values())),
                                  channel_names=tuple(cols), units=(),
                                  start_time_s=w.start_stamp_s)
              for topic, cols in by_topic.items()}
    return rig_signals(topics, encoders=encoders,
                       lte=f'{transmission_error}:lte' if transmission_error else None,
                       vibration=':'.join(vibration) if vibration[0] else None,
                       accelerometers=accelerometers or None, tach=tach,
                       output_torque_n_m=w.output_torque_n_m,
                       input_speed_rad_s=w.input_speed_rad_s, lte_name=transmission_error)
