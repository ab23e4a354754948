"""Read rig recordings (rosbag2, MCAP or SQLite) into arrays, and write small ones.

Reading uses :class:`rosbags.highlevel.AnyReader`, which decodes ``gear_msgs`` types from the
definitions stored in the bag, so no compiled ``gear_msgs`` is needed. Every sampled topic is a
``gear_msgs/msg/SignalBlock``, read in recording order:

* a jump forward in ``first_sample_index`` is a gap (lost samples, reported and never averaged
  across);
* a block identical to the one before it (same first index, length and samples) is a re-sent
  copy and is counted and dropped;
* any other step back in ``first_sample_index`` is a stream restart (the simulator's
  ``~/reset`` starts again at sample 0): it begins a new *segment*. Segments are never merged:
  one is analysed (the last, unless asked) and all are reported in
  :attr:`BagContents.segments`.

A bag that cannot be read is an :class:`~gear_analysis.errors.AnalysisError` with one line
naming the reason. With ``recover=True`` an MCAP bag whose writer never closed it (killed
recorder, truncated copy: no summary, no ``metadata.yaml``) is read up to its last complete
chunk by :func:`gear_analysis.io.mcap_recovery.recover_mcap`, and
:attr:`BagContents.recovery` says what was kept and lost.

The tachometers (``gear_msgs/msg/TachPulses``, one topic per shaft) are read in both paths and
split the same way (a step back in ``first_pulse_index`` or in simulated time is a restart,
an identical re-sent message is dropped); the analysed pulses are those of the tachometer
segment recorded (log time) during the analysed encoder segment.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gear_analysis.errors import AnalysisError, GapError, MissingTopicError
from gear_analysis.diagnosis.pipeline import RigSignals
from gear_analysis.io.blocks import TopicSamples, rig_signals

from gear_rig.contract.channels import ACCELEROMETERS_TOPIC, BEARING_FORCES_TOPIC, ENCODERS_TOPIC
from gear_rig.contract.channels import GROUND_TRUTH_TOPIC, GROUND_TRUTH_TYPE, SIGNAL_BLOCK_TYPE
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
class StreamSegment:
    """One uninterrupted stream of a topic (between restarts of the sample index).

    Attributes
    ----------
    first_sample_index, end_sample_index : int
        First sample and one past the last [1].
    n_blocks : int
        Blocks kept [1].
    start_time_s : float
        Header stamp of its first block [s].
    """

    first_sample_index: int
    end_sample_index: int
    n_blocks: int
    start_time_s: float


@dataclass(frozen=True)
class BagContents:
    """SignalBlock topics and ground-truth messages of a bag.

    Attributes
    ----------
    path : str
        The bag.
    topics : dict
        ``{topic: TopicSamples}`` of the analysed segment.
    ground_truth : list
        GroundTruth messages recorded up to the end of the analysed segment.
    all_topics : tuple of str
        Every topic in the bag.
    segments : dict
        ``{topic: tuple of StreamSegment}``, every segment in recording order.
    segment : int
        Index of the analysed segment in each topic's segments (negative: from the end).
    duplicates : dict
        ``{topic: number of re-sent blocks dropped}`` (only topics with any).
    recovery : str or None
        When the bag was recovered (``recover=True`` and not readable as it is): what was kept
        and what was lost, in one line.
    """

    path: str
    topics: dict
    ground_truth: list
    all_topics: tuple[str, ...]
    #: ``{'input' | 'output': (pulse_times_s, pulse_index)}`` of the tachometer topics, the
    #: pulses of the stream segment that overlaps the analysed one
    tach: dict = field(default_factory=dict)
    segments: dict = field(default_factory=dict)
    segment: int = -1
    duplicates: dict = field(default_factory=dict)
    recovery: str | None = None

    @property
    def n_segments(self) -> int:
        """Most segments of any topic (1 for a bag without restarts) [1]."""
        return max((len(v) for v in self.segments.values()), default=0)


def _same_block(a, b) -> bool:
    """Whether ``b`` is a re-sent copy of ``a`` (same first index, length and samples)."""
    if int(a.first_sample_index) != int(b.first_sample_index) or \
            int(a.n_samples) != int(b.n_samples):
        return False
    da, db = _block_values(a), _block_values(b)
    return da.shape == db.shape and bool(np.array_equal(da, db))


def _block_values(b) -> np.ndarray:
    raw = b.data if len(b.data) else getattr(b, 'data_f32', b.data)
    return np.asarray(raw, dtype=float)


def split_segments(blocks: list) -> tuple[list[list], int]:
    """Blocks in recording order -> segments (a step back in the index starts one), duplicates.

    Returns
    -------
    segments : list of list
        Blocks of each segment, in order.
    n_duplicates : int
        Re-sent copies dropped (a block identical to the one kept before it).
    """
    segments: list[list] = [[]]
    n_dup = 0
    next_index = None
    for b in blocks:
        first = int(b.first_sample_index)
        if segments[-1] and _same_block(segments[-1][-1], b):
            n_dup += 1
            continue
        if next_index is not None and first < next_index:
            segments.append([])
        segments[-1].append(b)
        next_index = first + int(b.n_samples)
    return [s for s in segments if s], n_dup


def _assemble_segment(topic: str, blocks: list) -> TopicSamples:
    """Samples of one segment (blocks in increasing index order, gaps allowed)."""
    names = tuple(blocks[0].channel_names)
    units = tuple(blocks[0].units)
    fs = float(blocks[0].sample_rate_hz)
    if not (math.isfinite(fs) and fs > 0.0):
        raise AnalysisError(f'{topic}: sample_rate_hz = {fs!r} (must be finite and > 0)')
    if not names:
        raise AnalysisError(f'{topic}: blocks have no channel names')
    kept, next_index = [], None
    for b in blocks:
        if tuple(b.channel_names) != names or float(b.sample_rate_hz) != fs:
            raise AnalysisError(f'{topic}: channel layout or sample rate changes between blocks')
        first = int(b.first_sample_index)
        n = int(b.n_samples)
        if next_index is not None and first < next_index:
            raise GapError(f'{topic}: block at sample {first} overlaps the previous one '
                           f'(which ends before sample {next_index})')
        data = _block_values(b)
        if data.size != n * len(names):
            raise AnalysisError(f'{topic}: block at sample {first} has {data.size} values, '
                                f'expected {n} x {len(names)}')
        kept.append((first, data.reshape(n, len(names)), stamp_to_s(b.header.stamp)))
        next_index = first + n
    index = np.concatenate([np.arange(f, f + d.shape[0], dtype=np.int64) for f, d, _ in kept])
    data = np.concatenate([d for _, d, _ in kept], axis=0)
    return TopicSamples(topic=topic, fs_hz=fs, sample_index=index, data=data,
                        channel_names=names, units=units, start_time_s=kept[0][2])


def _assemble(topic: str, blocks: list) -> TopicSamples:
    """Samples of the last segment of a topic's blocks (in recording order)."""
    segments, _ = split_segments(blocks)
    return _assemble_segment(topic, segments[-1])


def _one_line(exc: BaseException) -> str:
    text = ' '.join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 300 else text[:297] + '...'


def _read_indexed(path: Path, topics) -> tuple[tuple, list, list, list]:
    """Messages through rosbags (a closed bag): ``(all_topics, blocks, truth, pulses)``."""
    from rosbags.highlevel import AnyReader

    blocks, truth, pulses = [], [], []
    with AnyReader([path]) as reader:
        all_topics = tuple(sorted(c.topic for c in reader.connections))
        wanted = [c for c in reader.connections
                  if (c.msgtype == SIGNAL_BLOCK_TYPE and (topics is None or c.topic in topics))
                  or c.topic == GROUND_TRUTH_TOPIC or c.msgtype == TACH_PULSES_TYPE]
        for conn, t, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            _sort_message(conn.topic, conn.msgtype, t, msg, blocks, truth, pulses)
    return all_topics, blocks, truth, pulses


def _sort_message(topic: str, msgtype: str, t: int, msg, blocks: list, truth: list,
                  pulses: list) -> None:
    """Append ``(topic, log time, message)`` to the list of its kind."""
    if topic == GROUND_TRUTH_TOPIC:
        truth.append((topic, t, msg))
    elif msgtype == TACH_PULSES_TYPE:
        pulses.append((str(msg.shaft), t, msg))
    else:
        blocks.append((topic, t, msg))


def _mcap_file(path: Path) -> Path | None:
    if path.is_file():
        return path if path.suffix == '.mcap' else None
    found = sorted(path.glob('*.mcap'))
    return found[0] if len(found) == 1 else None


def _read_recovered(path: Path, topics) -> tuple[tuple, list, list, list, str]:
    """Messages of an unclosed MCAP file, up to its last complete chunk."""
    from gear_analysis.io.mcap_recovery import RecoveryError, recover_mcap

    mcap = _mcap_file(path)
    if mcap is None:
        raise AnalysisError(f'{path}: nothing to recover (no single .mcap file)')
    try:
        rec = recover_mcap(mcap)
    except RecoveryError as exc:
        raise AnalysisError(f'{path}: cannot recover: {exc}') from None
    store = rig_typestore()
    chans = rec.channels
    all_topics = tuple(sorted({c.topic for c in chans.values()}))
    blocks, truth, pulses = [], [], []
    for i, (cid, t, raw) in enumerate(rec.messages):
        ch = chans[cid]
        is_truth = ch.topic == GROUND_TRUTH_TOPIC and ch.msgtype == GROUND_TRUTH_TYPE
        if not is_truth and ch.msgtype != TACH_PULSES_TYPE and \
                not (ch.msgtype == SIGNAL_BLOCK_TYPE and (topics is None or ch.topic in topics)):
            continue
        try:
            msg = store.deserialize_cdr(raw, ch.msgtype)
        except Exception as exc:  # noqa: BLE001 - any decoding failure is bad input
            raise AnalysisError(f'{path}: recovered message {i} on {ch.topic} does not decode: '
                                f'{_one_line(exc)}') from None
        _sort_message(ch.topic, GROUND_TRUTH_TYPE if is_truth else ch.msgtype, t, msg, blocks,
                      truth, pulses)
    return all_topics, blocks, truth, pulses, rec.summary()


def read_bag(path, topics=None, *, recover: bool = False, segment: int = -1) -> BagContents:
    """Read the SignalBlock topics (all, or those named) and the ground truth of a bag.

    Parameters
    ----------
    path : path-like
        Bag folder (or, with ``recover``, the ``.mcap`` file itself).
    topics : collection of str, optional
        SignalBlock topics to read (default all).
    recover : bool
        If the bag does not open as it is, read its MCAP file up to the last complete chunk.
    segment : int
        Stream segment to analyse (0-based, negative from the end; default the last).

    Raises
    ------
    AnalysisError
        One line: no bag, not a bag, a broken bag (and whether ``recover`` could help), a
        segment that does not exist, inconsistent blocks.
    """
    path = Path(path)
    if not path.exists():
        raise MissingTopicError(f'no bag at {path}')
    recovery = None
    if path.is_dir() and not recover and not (path / 'metadata.yaml').exists():
        if _mcap_file(path) is not None:
            raise AnalysisError(f'{path}: no metadata.yaml, so its writer did not close it (a '
                                'killed recorder?); --recover reads its complete chunks')
        what = 'is empty' if not any(path.iterdir()) else 'has no metadata.yaml'
        raise AnalysisError(f'{path} {what}: not a rosbag2 bag folder')
    try:
        all_topics, blocks, truth, pulses = _read_indexed(path, topics)
    except AnalysisError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags raises many types for broken files
        if not recover:
            hint = ('; if its writer was killed, --recover reads its complete chunks'
                    if _mcap_file(path) is not None else '')
            raise AnalysisError(f'{path}: not a readable bag ({type(exc).__name__}: '
                                f'{_one_line(exc)}){hint}') from None
        all_topics, blocks, truth, pulses, recovery = _read_recovered(path, topics)
    by_topic: dict[str, list] = {}
    for topic, t, msg in blocks:
        by_topic.setdefault(topic, []).append((t, msg))
    out_topics, segs, dups = {}, {}, {}
    end_log_ns = None
    span_log_ns = None
    for topic, items in by_topic.items():
        segments, n_dup = split_segments([m for _, m in items])
        if n_dup:
            dups[topic] = n_dup
        segs[topic] = tuple(_segment_info(s) for s in segments)
        try:
            chosen = segments[segment]
        except IndexError:
            shown = segment + 1 if segment >= 0 else segment
            raise AnalysisError(f'{path}: {topic} has {len(segments)} stream segment(s); '
                                f'segment {shown} does not exist (1 = first, -1 = last)') from None
        out_topics[topic] = _assemble_segment(topic, chosen)
        last_ns = next(t for t, m in items if m is chosen[-1])
        if topic == ENCODERS_TOPIC or end_log_ns is None:
            end_log_ns = last_ns
            first_ns = next(t for t, m in items if m is chosen[0])
            span_log_ns = (first_ns, last_ns)
    if end_log_ns is not None and truth:
        # the ground truth in force during the analysed segment: the last one before its end
        truth_msgs = [m for _, t, m in truth if t <= end_log_ns] or [truth[0][2]]
    else:
        truth_msgs = [m for _, _, m in truth]
    tach = {}
    by_shaft: dict[str, list] = {}
    for shaft, t, msg in pulses:
        by_shaft.setdefault(shaft, []).append((t, msg))
    for shaft, items in by_shaft.items():
        t_segments, n_dup = split_tach_segments(items)
        topic = TACHOMETER_TOPICS.get(shaft, f'tachometer {shaft}')
        if n_dup:
            dups[topic] = n_dup
        chosen = _overlapping(t_segments, span_log_ns, segment)
        if chosen is not None:
            tach[shaft] = _tach_pulses([m for _, m in chosen])
    return BagContents(path=str(path), topics=out_topics, ground_truth=truth_msgs,
                       all_topics=all_topics, tach=tach, segments=segs, segment=segment,
                       duplicates=dups, recovery=recovery)


def _segment_info(blocks: list) -> StreamSegment:
    last = blocks[-1]
    return StreamSegment(int(blocks[0].first_sample_index),
                         int(last.first_sample_index) + int(last.n_samples), len(blocks),
                         stamp_to_s(blocks[0].header.stamp))


def split_tach_segments(items: list) -> tuple[list[list], int]:
    """``(log time, TachPulses)`` in recording order -> segments, re-sent copies dropped.

    A stream restart shows as a step back in ``first_pulse_index`` or in the simulated time
    (``interval_start_s`` before the previous message's ``interval_end_s``).
    """
    segments: list[list] = [[]]
    n_dup = 0
    prev = None
    for t, m in items:
        first = int(m.first_pulse_index)
        times = np.asarray(m.pulse_times_s, dtype=float)
        if prev is not None:
            p_first, p_times, p_end, p_start = prev
            if first == p_first and times.size == p_times.size and times.size and \
                    np.array_equal(times, p_times) and float(m.interval_start_s) == p_start:
                n_dup += 1
                continue
            if first < p_first + p_times.size or float(m.interval_start_s) < p_end - 1e-9:
                segments.append([])
        segments[-1].append((t, m))
        prev = (first, times, float(m.interval_end_s), float(m.interval_start_s))
    return [s for s in segments if s], n_dup


def _overlapping(segments: list[list], span_log_ns, segment: int):
    """The tachometer segment recorded during the analysed signal segment (log times).

    Without a signal segment, the one at the same position; ``None`` when nothing matches.
    """
    if not segments:
        return None
    if span_log_ns is None:
        try:
            return segments[segment]
        except IndexError:
            return None
    t0, t1 = span_log_ns
    overlap = [sum(1 for t, _ in s if t0 <= t <= t1) for s in segments]
    best = int(np.argmax(overlap))
    return segments[best] if overlap[best] else None


def _tach_pulses(msgs: list) -> tuple[np.ndarray, np.ndarray]:
    """Pulse times and revolution numbers of one shaft's TachPulses messages (duplicates once)."""
    times = {}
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
    except (RecursionError, ValueError, TypeError) as exc:   # deep nesting, 5000-digit ints
        raise MissingTopicError(f'the configuration cannot be read: {_one_line(exc)}') from None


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
    for name in ('theta_1', 'theta_2'):       # checked before the geometry
        bag.topics[ENCODERS_TOPIC].channel(name)
    gt = bag.ground_truth[-1] if bag.ground_truth else None
    text = config_yaml if config_yaml is not None else (gt.config_yaml if gt is not None else '')
    if not text:
        raise MissingTopicError(f'{bag.path}: no {GROUND_TRUTH_TOPIC} with a configuration and '
                                'no --config given: the tooth counts are unknown')
    geometry = geometry_from_config_yaml(text)

    lte = None
    if truth_lte and TRANSMISSION_ERROR_TOPIC in bag.topics and \
            'lte' in bag.topics[TRANSMISSION_ERROR_TOPIC].channel_names:
        lte = f'{TRANSMISSION_ERROR_TOPIC}:lte'
    candidates = [vibration] if vibration not in (None, DEFAULT_VIBRATION) else \
        ([DEFAULT_VIBRATION, FALLBACK_VIBRATION] if vibration else [])
    vib = None
    for spec in candidates:
        topic, _, channel = spec.partition(':')
        ts = bag.topics.get(topic)
        if ts is None or channel not in ts.channel_names:
            if spec == vibration and vibration != DEFAULT_VIBRATION:
                raise MissingTopicError(f'{bag.path}: no channel {spec!r}')
            continue
        vib = spec
        break
    signals = rig_signals(
        bag.topics, encoders=ENCODERS_TOPIC, lte=lte, vibration=vib,
        accelerometers=ACCELEROMETERS_TOPIC, tach=bag.tach,
        output_torque_n_m=float(gt.output_torque_n_m) if gt is not None else math.nan,
        input_speed_rad_s=float(gt.input_speed_rad_s) if gt is not None else math.nan,
        lte_name=f'{TRANSMISSION_ERROR_TOPIC}:lte')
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
