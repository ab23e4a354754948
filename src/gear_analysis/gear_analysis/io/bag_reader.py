"""Read rig recordings (rosbag2, MCAP or SQLite) into arrays, and write small ones.

Reading uses :class:`rosbags.highlevel.AnyReader`, which decodes ``gear_msgs`` types from the
definitions stored in the bag, so no compiled ``gear_msgs`` is needed. Every sampled topic is a
``gear_msgs/msg/SignalBlock``: blocks are ordered by ``first_sample_index``; a jump in it is a gap
(lost samples, reported and never averaged across); an overlap is an error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gear_analysis.errors import AnalysisError, GapError, MissingTopicError
from gear_analysis.diagnosis.pipeline import RigSignals

from gear_rig.contract.channels import ACCELEROMETERS_TOPIC, BEARING_FORCES_TOPIC, ENCODERS_TOPIC
from gear_rig.contract.channels import GROUND_TRUTH_TOPIC, SIGNAL_BLOCK_TYPE
from gear_rig.contract.channels import TACH_PULSES_TYPE, TACHOMETER_TOPICS
from gear_rig.contract.channels import TRANSMISSION_ERROR_TOPIC
from gear_rig.contract.stamps import stamp_to_s
from gear_rig.contract.truth import GroundTruthError, NominalGearing, fault_flags
from gear_rig.contract.truth import gearing_from_config_yaml
from gear_rig.contract.typestore import rig_typestore

__all__ = ['ACCELEROMETERS_TOPIC', 'BEARING_FORCES_TOPIC', 'ENCODERS_TOPIC', 'GROUND_TRUTH_TOPIC',
           'TACHOMETER_TOPICS', 'TRANSMISSION_ERROR_TOPIC', 'BagContents', 'TopicSamples',
           'geometry_from_config_yaml', 'read_bag', 'rig_signals_from_bag', 'rig_typestore',
           'truth_fault', 'write_block_bag']
# the metrics come from a measured channel (the housing accelerometer on bearing 1b1, vertical
# axis); a bag without accelerometers falls back to the model's bearing force
DEFAULT_VIBRATION = f'{ACCELEROMETERS_TOPIC}:1b1_y'
FALLBACK_VIBRATION = f'{BEARING_FORCES_TOPIC}:1b1_loa'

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
        Channel names and SI units.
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


@dataclass(frozen=True)
class BagContents:
    """SignalBlock topics and ground-truth messages of a bag."""

    path: str
    topics: dict
    ground_truth: list
    all_topics: tuple[str, ...]
    #: ``{'input' | 'output': (pulse_times_s, pulse_index)}`` of the tachometer topics
    tach: dict = None


def _assemble(topic: str, blocks: list) -> TopicSamples:
    blocks.sort(key=lambda b: int(b.first_sample_index))
    names = tuple(blocks[0].channel_names)
    units = tuple(blocks[0].units)
    fs = float(blocks[0].sample_rate_hz)
    if not (math.isfinite(fs) and fs > 0.0):
        raise AnalysisError(f'{topic}: sample_rate_hz = {fs!r} (must be finite and > 0)')
    kept, next_index = [], None
    for b in blocks:
        if tuple(b.channel_names) != names or float(b.sample_rate_hz) != fs:
            raise AnalysisError(f'{topic}: channel layout or sample rate changes between blocks')
        first = int(b.first_sample_index)
        n = int(b.n_samples)
        if next_index is not None and first < next_index:
            if first == kept[-1][0] and n == kept[-1][1].shape[0]:
                continue                      # a duplicated block (re-sent): keep one copy
            raise GapError(f'{topic}: block at sample {first} overlaps the previous one '
                           f'(which ends before sample {next_index})')
        raw = b.data if len(b.data) else getattr(b, 'data_f32', b.data)
        data = np.asarray(raw, dtype=float)
        if data.size != n * len(names):
            raise AnalysisError(f'{topic}: block at sample {first} has {data.size} values, '
                                f'expected {n} x {len(names)}')
        kept.append((first, data.reshape(n, len(names)), stamp_to_s(b.header.stamp)))
        next_index = first + n
    index = np.concatenate([np.arange(f, f + d.shape[0], dtype=np.int64) for f, d, _ in kept])
    data = np.concatenate([d for _, d, _ in kept], axis=0)
    return TopicSamples(topic=topic, fs_hz=fs, sample_index=index, data=data,
                        channel_names=names, units=units, start_time_s=kept[0][2])


def read_bag(path, topics=None) -> BagContents:
    """Read the SignalBlock topics (all, or those named) and the ground truth of a bag."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not path.exists():
        raise MissingTopicError(f'no bag at {path}')
    blocks: dict[str, list] = {}
    truth = []
    pulses: dict[str, list] = {}
    with AnyReader([path]) as reader:
        all_topics = tuple(sorted(c.topic for c in reader.connections))
        wanted = [c for c in reader.connections
                  if (c.msgtype == SIGNAL_BLOCK_TYPE and (topics is None or c.topic in topics))
                  or c.topic == GROUND_TRUTH_TOPIC or c.msgtype == TACH_PULSES_TYPE]
        for conn, _t, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == GROUND_TRUTH_TOPIC:
                truth.append(msg)
            elif conn.msgtype == TACH_PULSES_TYPE:
                pulses.setdefault(str(msg.shaft), []).append(msg)
            else:
                blocks.setdefault(conn.topic, []).append(msg)
    return BagContents(path=str(path),
                       topics={t: _assemble(t, b) for t, b in blocks.items()},
                       ground_truth=truth, all_topics=all_topics,
                       tach={s: _tach_pulses(m) for s, m in pulses.items()})


def _tach_pulses(msgs: list) -> tuple[np.ndarray, np.ndarray]:
    """Pulse times and revolution numbers of one shaft's TachPulses messages (duplicates once)."""
    times, index = {}, []
    for m in msgs:
        t = np.asarray(m.pulse_times_s, dtype=float)
        for k, tk in enumerate(t):
            times[int(m.first_pulse_index) + k] = float(tk)
    index = np.array(sorted(times), dtype=np.int64)
    return np.array([times[k] for k in index], dtype=float), index


def geometry_from_config_yaml(text: str) -> NominalGearing:
    """Nominal gearing of a parameter file's text (the contract's reader, analysis errors)."""
    try:
        return gearing_from_config_yaml(text)
    except GroundTruthError as exc:
        raise MissingTopicError(str(exc)) from exc


def truth_fault(gt) -> str:
    """The label of a GroundTruth message: healthy, index_error, runout or index_error+runout."""
    from gear_analysis.diagnosis.classifier import fault_label

    return fault_label(*fault_flags(gt))


def rig_signals_from_bag(bag: BagContents, *, vibration: str | None = DEFAULT_VIBRATION,
                         config_yaml: str | None = None, truth_lte: bool = False
                         ) -> tuple[RigSignals, NominalGearing]:
    """Aligned :class:`RigSignals` and the gear geometry of a bag.

    Parameters
    ----------
    bag : BagContents
        From :func:`read_bag`.
    vibration : str or None
        ``topic:channel`` for the metrics; with the default (the 1b1 accelerometer), a bag
        without accelerometers falls back to the 1b1 line-of-action bearing force, then to none.
        A channel named explicitly must exist.
    config_yaml : str, optional
        Parameter file text for the geometry when the bag has no ground truth.
    truth_lte : bool
        Use the model's exact LTE (``/gear_rig/transmission_error``, model truth) instead of
        deriving it from the measured encoders (the default: what a real rig can do).

    The housing accelerometers (all channels but ``clipped``) and the tachometer pulses are
    passed on for the vibration source.

    Raises
    ------
    MissingTopicError
        No encoder topic, no encoder channels, or no geometry.
    """
    if ENCODERS_TOPIC not in bag.topics:
        raise MissingTopicError(f'{bag.path}: no {ENCODERS_TOPIC} SignalBlock topic; the bag has '
                                f'{", ".join(bag.all_topics) or "no topics"}')
    enc = bag.topics[ENCODERS_TOPIC]
    theta_1, theta_2 = enc.channel('theta_1'), enc.channel('theta_2')
    index = enc.sample_index
    gt = bag.ground_truth[-1] if bag.ground_truth else None
    text = config_yaml if config_yaml is not None else (gt.config_yaml if gt is not None else '')
    if not text:
        raise MissingTopicError(f'{bag.path}: no {GROUND_TRUTH_TOPIC} with a configuration and '
                                'no --config given: the tooth counts are unknown')
    geometry = geometry_from_config_yaml(text)

    def aligned(topic: str, channel: str):
        ts = bag.topics[topic]
        values = ts.channel(channel)
        if ts.fs_hz != enc.fs_hz:
            raise AnalysisError(f'{topic} is sampled at {ts.fs_hz} Hz, the encoders at '
                                f'{enc.fs_hz} Hz')
        common, ia, ib = np.intersect1d(index, ts.sample_index, assume_unique=True,
                                        return_indices=True)
        return common, ia, values[ib]

    keep = np.arange(index.size)
    lte = vib = None
    vib_name, vib_unit = '', ''
    if truth_lte and TRANSMISSION_ERROR_TOPIC in bag.topics and \
            'lte' in bag.topics[TRANSMISSION_ERROR_TOPIC].channel_names:
        common, ia, lte_v = aligned(TRANSMISSION_ERROR_TOPIC, 'lte')
        keep, lte = ia, lte_v
    candidates = [vibration] if vibration not in (None, DEFAULT_VIBRATION) else \
        ([DEFAULT_VIBRATION, FALLBACK_VIBRATION] if vibration else [])
    for spec in candidates:
        topic, _, channel = spec.partition(':')
        ts = bag.topics.get(topic)
        if ts is None or channel not in ts.channel_names:
            if spec == vibration and vibration != DEFAULT_VIBRATION:
                raise MissingTopicError(f'{bag.path}: no channel {spec!r}')
            continue
        common, ia, v = aligned(topic, channel)
        common_all, ka, kb = np.intersect1d(index[keep], common, assume_unique=True,
                                            return_indices=True)
        if lte is not None:
            lte = lte[ka]
        keep = keep[ka]
        vib = v[kb]
        vib_name, vib_unit = spec, ts.units[ts.channel_names.index(channel)]
        break
    acc = acc_names = clip = None
    if ACCELEROMETERS_TOPIC in bag.topics:
        ts = bag.topics[ACCELEROMETERS_TOPIC]
        acc_names = tuple(c for c in ts.channel_names if c != 'clipped')
        if acc_names and ts.fs_hz == enc.fs_hz:
            common, ia, ib = np.intersect1d(index[keep], ts.sample_index, assume_unique=True,
                                            return_indices=True)
            if lte is not None:
                lte = lte[ia]
            if vib is not None:
                vib = vib[ia]
            keep = keep[ia]
            acc = ts.data[ib][:, [ts.channel_names.index(c) for c in acc_names]]
            if 'clipped' in ts.channel_names:
                clip = ts.data[ib, ts.channel_names.index('clipped')].astype(np.int64)
    start = enc.start_time_s + (int(index[keep[0]]) - int(index[0])) / enc.fs_hz
    signals = RigSignals(
        fs_hz=enc.fs_hz, sample_index=index[keep], theta_1_rad=theta_1[keep],
        theta_2_rad=theta_2[keep], lte_rad=lte, vibration=vib, vibration_name=vib_name,
        vibration_unit=vib_unit, lte_name=f'{TRANSMISSION_ERROR_TOPIC}:lte',
        encoder_name=ENCODERS_TOPIC, start_time_s=start,
        output_torque_n_m=float(gt.output_torque_n_m) if gt is not None else math.nan,
        input_speed_rad_s=float(gt.input_speed_rad_s) if gt is not None else math.nan,
        accelerometers=acc, accelerometer_names=acc_names if acc is not None else (),
        accelerometer_clip_flags=clip,
        tach=dict(bag.tach or {}))
    return signals, geometry


# ---------------------------------------------------------------------------------------------
# Writing (tests, synthetic recordings)
# ---------------------------------------------------------------------------------------------

def write_block_bag(path, fs_hz: float, topics: dict, *, block_size: int = 750,
                    drop_blocks=(), ground_truth: dict | None = None) -> None:
    """Write a small MCAP bag of SignalBlock topics (and optionally one GroundTruth).

    Parameters
    ----------
    path : path-like
        Output bag folder (must not exist).
    fs_hz : float
        Sample rate [Hz].
    topics : dict
        ``{topic: (channel_names, units, data (n, n_channels))}``.
    block_size : int
        Samples per block.
    drop_blocks : iterable of int
        Block numbers to leave out (to make gaps).
    ground_truth : dict, optional
        Fields of a GroundTruth message (``config_yaml``, ``output_torque_n_m``, ...).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = rig_typestore()
    types = store.types
    block_t = types[SIGNAL_BLOCK_TYPE]
    header_t, time_t = types['std_msgs/msg/Header'], types['builtin_interfaces/msg/Time']
    drop = set(drop_blocks)
    with Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        if ground_truth is not None:
            conn = writer.add_connection(GROUND_TRUTH_TOPIC, 'gear_msgs/msg/GroundTruth',
                                         typestore=store)
            gt = dict(first_sample_index=0, scenario='', output_torque_n_m=math.nan,
                      input_speed_rad_s=math.nan, shaft_frequency_hz=math.nan,
                      gear_mesh_frequency_hz=math.nan, gear_faults=[], config_yaml='')
            gt.update(ground_truth)
            msg = types['gear_msgs/msg/GroundTruth'](
                header=header_t(stamp=time_t(sec=0, nanosec=0), frame_id='rig'), **gt)
            writer.write(conn, 0, store.serialize_cdr(msg, 'gear_msgs/msg/GroundTruth'))
        for topic, (names, units, data) in topics.items():
            conn = writer.add_connection(topic, SIGNAL_BLOCK_TYPE, typestore=store)
            data = np.asarray(data, dtype=float).reshape(len(data), len(names))
            for k, first in enumerate(range(0, data.shape[0], block_size)):
                if k in drop:
                    continue
                chunk = data[first:first + block_size]
                t_ns = int(round(first / fs_hz * 1e9))
                msg = block_t(
                    header=header_t(stamp=time_t(sec=t_ns // 10**9, nanosec=t_ns % 10**9),
                                    frame_id='rig'),
                    sample_rate_hz=float(fs_hz), first_sample_index=first,
                    n_samples=chunk.shape[0], channel_names=list(names), units=list(units),
                    data=np.ascontiguousarray(chunk).ravel(),
                    data_f32=np.empty(0, dtype=np.float32))
                writer.write(conn, t_ns, store.serialize_cdr(msg, SIGNAL_BLOCK_TYPE))
