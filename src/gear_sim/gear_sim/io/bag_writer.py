"""Rosbag2 (MCAP) output of the rig, through ``rosbags`` (no ROS installation needed).

* the typestore is the contract's (:func:`gear_rig.contract.typestore.rig_typestore`), shared with
  the recorder and the offline analysis.
* :class:`RigBagWriter`: streams :class:`~gear_sim.dynamics.stepper.RigBlock` s into a bag as
  ``gear_msgs/SignalBlock`` messages (sample-major data, header stamp = simulated time of the
  block's first sample), plus ``/clock`` and ``/gear_rig/ground_truth``. Log time of every record
  is its simulated time.
* :func:`ground_truth_ros_msg`: the live node's ``gear_msgs.msg.GroundTruth`` (rclpy type) of a
  stepper; imported lazily, so this module never pulls in rclpy.
* :func:`open_mcap_writer`: the rosbags MCAP writer that both the offline writer and the live
  recorder use. It closes a chunk every :data:`CHUNK_BYTES` or :data:`CHUNK_DURATION_S` of log
  time, whichever comes first, and flushes it to the file at once, so a process killed at any
  moment (SIGKILL, power cut of the process) loses at most the chunk it was filling; the rest
  is recovered by ``gear-analysis ... --recover`` (:mod:`gear_analysis.io.mcap_recovery`).
* compact bags (:class:`BagOptions`): a topic selection (preset ``cm``: measured encoders,
  accelerometers and the exact transmission error; :data:`TOPIC_PRESETS`), float32 signal
  blocks (``SignalBlock.data_f32``; exactly one of ``data`` / ``data_f32`` is filled) and MCAP
  chunk compression (zstd, rosbags' storage compression mode).
"""
from __future__ import annotations

import functools
import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gear_rig.contract import channels
from gear_rig.contract.stamps import split_time, time_msg
from gear_rig.contract.typestore import rig_typestore
from gear_sim.io.cdr import SignalBlockEncoder, TachPulsesEncoder, clock_cdr

#: Largest chunk kept open [B] (rosbags alone closes chunks at 1 MiB and flushes nothing).
CHUNK_BYTES = 256 * 1024
#: Longest log-time span of one chunk [s]: a slow stream loses at most this much on a kill.
CHUNK_DURATION_S = 1.0


#: zstd level of compressed chunks (rosbags uses zstd's default, 3). Level 1 on the CM float32
#: chunks: 4.38 vs 4.09 MB per simulated s, 0.6 of the CPU time (docs/datasets.md#measured).
ZSTD_LEVEL = 1
#: MCAP message record header: opcode, record length, channel id, sequence, log and publish time
_MESSAGE_RECORD = struct.Struct('<BQHIQQ')


def open_mcap_writer(path: str | os.PathLike, *, chunk_bytes: int = CHUNK_BYTES,
                     chunk_duration_s: float = CHUNK_DURATION_S, configure=None,
                     zstd_level: int = ZSTD_LEVEL):
    """Open a rosbags rosbag2 MCAP writer whose complete chunks reach the file at once.

    Parameters
    ----------
    path : path-like
        Bag folder to create (must not exist).
    chunk_bytes : int
        Close the open chunk once it holds more than this many bytes [B].
    chunk_duration_s : float
        Close it once its messages span more than this log time [s].
    configure : callable, optional
        Called with the writer before it is opened (compression, custom data:
        :func:`configure_writer`).
    zstd_level : int
        zstd level of the chunks when the writer compresses them (storage compression mode).

    Returns
    -------
    rosbags.rosbag2.Writer
        Opened; use ``add_connection``, ``write`` and ``close`` as usual. ``write`` takes the
        serialized message (bytes); its records are byte for byte rosbags' own.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionMode
    from rosbags.rosbag2.storage_mcap import McapWriter, zstd

    limit_ns = int(chunk_duration_s * 1e9)
    limit_bytes = min(int(chunk_bytes), 2**20)     # rosbags' own limit stays in force
    pack_record = _MESSAGE_RECORD.pack

    class _FlushingMcapWriter(McapWriter):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            if self.compression == 'zstd':
                self.compressor = functools.partial(zstd.compress, level=int(zstd_level))

        def write(self, connection, timestamp: int, data) -> None:
            # McapWriter.write with the record packed at once (same bytes), then the flush rule
            cid = connection.id
            chunk = self.chunk
            if timestamp < self.message_start_time:
                self.message_start_time = timestamp
            if timestamp > self.message_end_time:
                self.message_end_time = timestamp
            self.channel_stats[cid] += 1
            if timestamp < chunk.message_start_time:
                chunk.message_start_time = timestamp
            if timestamp > chunk.message_end_time:
                chunk.message_end_time = timestamp
            bio = chunk.bio
            chunk.msgs[cid].append((timestamp, bio.tell()))
            bio.write(pack_record(0x05, 22 + len(data), cid, 0, timestamp, timestamp))
            bio.write(data)
            if bio.tell() > limit_bytes or \
                    chunk.message_end_time - chunk.message_start_time > limit_ns:
                self.close_chunk()

        def close_chunk(self) -> None:
            super().close_chunk()
            self.bio.flush()   # the chunk and its message indexes are in the file now

    class _RigWriter(Writer):
        STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _FlushingMcapWriter}

        def add_connection(self, *args, **kwargs):
            conn = super().add_connection(*args, **kwargs)
            self._by_id = {c.id: c for c in self.connections}
            return conn

        def write(self, connection, timestamp: int, data) -> None:
            # Writer.write without its list search of the connection (a dataclass comparison
            # per earlier connection and message); anything unusual goes to rosbags' own
            if not self.storage or self.compression_mode == CompressionMode.MESSAGE or \
                    getattr(self, '_by_id', {}).get(connection.id) is not connection:
                super().write(connection, timestamp, data)
                return
            self.storage.write(connection, timestamp, data)
            self.counts[connection.id] += 1
            if timestamp < self.min_timestamp:
                self.min_timestamp = timestamp
            if timestamp > self.max_timestamp:
                self.max_timestamp = timestamp

    writer = _RigWriter(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
    if configure is not None:
        configure(writer)
    writer.open()
    return writer


#: topic presets of :func:`resolve_topics` (the tachometers, the ground truth and ``/clock`` are
#: always written): ``all``; ``cm`` (condition monitoring: what a test rig measures, the
#: measured encoders and the housing accelerometers, plus the exact transmission error as a
#: label; no simulated forces: the bearing forces are the model's internal loads, which no rig
#: measures, the accelerometers carry their effect, and they were 42 % of a float32 bag);
#: ``sensors`` (the measured signals alone: encoders and accelerometers)
TOPIC_PRESETS = {
    'all': channels.BLOCK_TOPICS,
    'cm': (channels.ENCODERS_TOPIC, channels.TRANSMISSION_ERROR_TOPIC,
           channels.ACCELEROMETERS_TOPIC),
    'sensors': (channels.ENCODERS_TOPIC, channels.ACCELEROMETERS_TOPIC),
}
#: topics kept in float64 by ``float32=True``: unwrapped angles grow without bound (float32 has
#: a resolution of 3e-5 rad at 500 rad, coarser than the transmission error it must resolve)
FLOAT64_ALWAYS = (channels.ENCODERS_TOPIC, channels.TRUTH_ENCODERS_TOPIC)
COMPRESSIONS = ('none', 'zstd')


@dataclass(frozen=True)
class BagOptions:
    """What a rig bag holds and how it is stored (the same options for every writer).

    Attributes
    ----------
    topics : tuple of str
        Block topics to write (see :func:`resolve_topics`).
    float32 : bool
        Store signal blocks as float32 in ``SignalBlock.data_f32`` (``data`` left empty), except
        the topics of :data:`FLOAT64_ALWAYS`.
    compression : str
        ``none`` or ``zstd`` (MCAP chunk compression: every reader of MCAP decodes it).
    """

    topics: tuple = channels.BLOCK_TOPICS
    float32: bool = False
    compression: str = 'none'

    def __post_init__(self) -> None:
        if self.compression not in COMPRESSIONS:
            raise ValueError(f'compression must be one of {", ".join(COMPRESSIONS)}, got '
                             f'{self.compression!r}')
        unknown = [t for t in self.topics if t not in channels.BLOCK_TOPICS]
        if unknown or not self.topics:
            raise ValueError(f'unknown block topic {unknown[0] if unknown else "(none)"} '
                             f'(allowed: {", ".join(channels.BLOCK_TOPICS)})')

    def is_float32(self, topic: str) -> bool:
        """Whether ``topic`` is written as float32."""
        return self.float32 and topic not in FLOAT64_ALWAYS

    @classmethod
    def from_strings(cls, topics: str = 'all', float32: bool = False,
                     compression: str = 'none') -> BagOptions:
        """Options from command-line strings (``topics``: preset or comma-separated names)."""
        return cls(topics=resolve_topics(topics), float32=bool(float32),
                   compression=str(compression))


def resolve_topics(text) -> tuple[str, ...]:
    """Block topics of a preset name (``all``, ``cm``) or a comma-separated list of topics.

    Short names without the ``/gear_rig/`` prefix are accepted (``encoders,accelerometers``).
    """
    if isinstance(text, (list, tuple)):
        names = [str(t) for t in text]
    else:
        text = str(text).strip()
        if text in TOPIC_PRESETS:
            return tuple(TOPIC_PRESETS[text])
        names = [t.strip() for t in text.split(',') if t.strip()]
    out = []
    for name in names:
        full = name if name.startswith('/') else channels.resolve(f'gear_rig/{name}')
        if full not in channels.BLOCK_TOPICS:
            raise ValueError(f'unknown topic {name!r} (presets: {", ".join(TOPIC_PRESETS)}; '
                             f'topics: {", ".join(channels.BLOCK_TOPICS)})')
        if full not in out:
            out.append(full)
    if not out:
        raise ValueError('no topics selected')
    return tuple(out)


def _stamp(store, t_s: float):
    return time_msg(t_s, store.types['builtin_interfaces/msg/Time'])


def _header(store, t_s: float, frame_id: str):
    return store.types['std_msgs/msg/Header'](stamp=_stamp(store, t_s), frame_id=frame_id)


def signal_block_msg(store, block, topic: str, frame_id: str = 'gear_rig', *,
                     float32: bool = False):
    """``gear_msgs/SignalBlock`` (rosbags type) of one topic of a RigBlock.

    With ``float32`` the samples go to ``data_f32`` (rounded to nearest) and ``data`` is empty;
    otherwise the reverse.
    """
    sig = block.signals[topic]
    flat = np.ascontiguousarray(sig.data, dtype=np.float64).reshape(-1)
    empty64, empty32 = np.empty(0, dtype=np.float64), np.empty(0, dtype=np.float32)
    return store.types[channels.SIGNAL_BLOCK_TYPE](
        header=_header(store, block.start_time_s, frame_id),
        sample_rate_hz=float(block.sample_rate_hz),
        first_sample_index=int(block.first_sample_index),
        n_samples=int(sig.data.shape[0]),
        channel_names=list(sig.channel_names), units=list(sig.units),
        data=empty64 if float32 else flat,
        data_f32=flat.astype(np.float32) if float32 else empty32)


def tach_pulses_msg(store, tb, frame_id: str = 'gear_rig'):
    """``gear_msgs/TachPulses`` (rosbags type) of one shaft's pulses of a block (a TachBlock)."""
    return store.types[channels.TACH_PULSES_TYPE](
        header=_header(store, tb.interval_end_s, frame_id), shaft=str(tb.shaft),
        first_pulse_index=int(tb.first_pulse_index),
        interval_start_s=float(tb.interval_start_s), interval_end_s=float(tb.interval_end_s),
        timer_resolution_s=float(tb.timer_resolution_s),
        pulse_times_s=np.asarray(tb.pulse_times_s, dtype=np.float64))


def _fault_fields(f) -> dict[str, Any]:
    return dict(gear_index=int(f.gear_index), n_teeth=int(f.n_teeth),
                index_error_amplitudes_m=np.asarray(f.index_error_amplitudes_m, dtype=np.float64),
                index_error_reference_tooth=int(f.index_error_reference_tooth),
                index_error_phase_rad=float(f.index_error_phase_rad),
                index_error_left_m=np.asarray(f.index_error_left_m, dtype=np.float64),
                index_error_right_m=np.asarray(f.index_error_right_m, dtype=np.float64),
                runout_eccentricity_m=float(f.runout_eccentricity_m),
                runout_angle_rad=float(f.runout_angle_rad))


def _truth_fields(gt) -> dict[str, Any]:
    return dict(first_sample_index=int(gt.first_sample_index), scenario=str(gt.scenario),
                output_torque_n_m=float(gt.output_torque_n_m),
                input_speed_rad_s=float(gt.input_speed_rad_s),
                shaft_frequency_hz=float(gt.shaft_frequency_hz),
                gear_mesh_frequency_hz=float(gt.gear_mesh_frequency_hz),
                config_yaml=str(gt.config_yaml))


def ground_truth_msg(store, gt, frame_id: str = 'gear_rig'):
    """``gear_msgs/GroundTruth`` (rosbags type) of a stepper's ground truth."""
    fault_t = store.types['gear_msgs/msg/GearFault']
    return store.types[channels.GROUND_TRUTH_TYPE](
        header=_header(store, gt.stamp_s, frame_id),
        gear_faults=[fault_t(**_fault_fields(f)) for f in gt.gear_faults], **_truth_fields(gt))


def ground_truth_ros_msg(stepper, *, stamp_s: float, scenario: str = '',
                         frame_id: str = 'gear_rig'):
    """``gear_msgs.msg.GroundTruth`` (the compiled ROS type) of a stepper, for the live node."""
    from builtin_interfaces.msg import Time
    from gear_msgs.msg import GearFault, GroundTruth

    gt = stepper.ground_truth()
    msg = GroundTruth()
    sec, nsec = split_time(max(0.0, stamp_s))
    msg.header.stamp = Time(sec=sec, nanosec=nsec)
    msg.header.frame_id = frame_id
    fields = _truth_fields(gt)
    fields['scenario'] = scenario or gt.scenario
    for k, v in fields.items():
        setattr(msg, k, v)
    faults = []
    for f in gt.gear_faults:
        m = GearFault()
        for k, v in _fault_fields(f).items():
            setattr(m, k, v.tolist() if isinstance(v, np.ndarray) else v)
        faults.append(m)
    msg.gear_faults = faults
    return msg


@functools.lru_cache(maxsize=None)
def _msgdef(msgtype: str) -> tuple[str, str]:
    """``(msgdef, rihs01)`` of a rig type, as rosbags' ``add_connection(typestore=...)`` does.

    Generated once per process instead of once per connection and bag.
    """
    store = rig_typestore()
    return store.generate_msgdef(msgtype, ros_version=2)[0], store.hash_rihs01(msgtype)


class RigBagWriter:
    """Streaming rosbag2 MCAP writer of rig blocks (a context manager).

    Parameters
    ----------
    path : path-like
        Bag folder to create (must not exist).
    frame_id : str
        ``header.frame_id`` of every message.
    topics : sequence of str, optional
        Block topics to write (default: all of :data:`gear_rig.contract.channels.BLOCK_TOPICS`).
    options : BagOptions, optional
        Compact-bag options; its ``topics`` replace ``topics`` when given.
    custom_data : dict of str, optional
        Key/value strings stored in the bag's ``metadata.yaml`` (``custom_data``), e.g. the
        operating profile.
    zstd_level : int
        zstd level of the chunks with ``compression='zstd'`` (:data:`ZSTD_LEVEL`).
    """

    def __init__(self, path: str | os.PathLike, *, frame_id: str = 'gear_rig',
                 topics=channels.BLOCK_TOPICS, options: BagOptions | None = None,
                 custom_data: dict | None = None, zstd_level: int = ZSTD_LEVEL) -> None:
        self.path = Path(path)
        self.zstd_level = int(zstd_level)
        if self.path.exists():
            raise FileExistsError(f'{self.path} exists; choose a new bag path')
        self.frame_id = frame_id
        self.options = options if options is not None else BagOptions(topics=tuple(topics))
        self.topics = tuple(self.options.topics)
        self.custom_data = dict(custom_data or {})
        self.store = rig_typestore()
        self._writer = None
        self._conns: dict[str, Any] = {}
        self._encoders: dict = {}
        self.n_messages = 0

    def __enter__(self) -> RigBagWriter:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        """Create the bag and its connections."""
        self._writer = open_mcap_writer(
            self.path, configure=lambda w: _configure_compact(w, self.options, self.custom_data),
            zstd_level=self.zstd_level)
        def add(topic: str, msgtype: str) -> None:
            msgdef, rihs01 = _msgdef(msgtype)
            self._conns[topic] = self._writer.add_connection(topic, msgtype, msgdef=msgdef,
                                                             rihs01=rihs01)

        for topic in self.topics:
            add(topic, channels.SIGNAL_BLOCK_TYPE)
        add(channels.GROUND_TRUTH_TOPIC, channels.GROUND_TRUTH_TYPE)
        add(channels.CLOCK_TOPIC, channels.CLOCK_TYPE)
        for topic in channels.TACHOMETER_TOPICS.values():          # measured sensor chain
            add(topic, channels.TACH_PULSES_TYPE)

    def close(self) -> None:
        """Finish the bag (writes the metadata)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def _write(self, topic: str, msg, msgtype: str, t_s: float) -> None:
        self._write_raw(topic, self.store.serialize_cdr(msg, msgtype), t_s)

    def _write_raw(self, topic: str, data: bytes, t_s: float) -> None:
        self._writer.write(self._conns[topic], int(round(t_s * 1e9)), data)
        self.n_messages += 1

    def _block_encoder(self, topic: str, sig) -> SignalBlockEncoder:
        key = (topic, tuple(sig.channel_names), tuple(sig.units))
        enc = self._encoders.get(key)
        if enc is None:
            enc = self._encoders[key] = SignalBlockEncoder(
                self.frame_id, key[1], key[2], float32=self.options.is_float32(topic))
        return enc

    def _tach_encoder(self, shaft: str) -> TachPulsesEncoder:
        enc = self._encoders.get(shaft)
        if enc is None:
            enc = self._encoders[shaft] = TachPulsesEncoder(self.frame_id, str(shaft))
        return enc

    def write_block(self, block) -> None:
        """Write ``/clock`` (block start) and one SignalBlock per block topic.

        Messages are encoded by :mod:`gear_sim.io.cdr` (the same bytes as the typestore's
        serialiser of :func:`signal_block_msg`, :func:`tach_pulses_msg` and the clock).
        """
        t = block.start_time_s
        self._write_raw(channels.CLOCK_TOPIC, clock_cdr(t), t)
        fs, first = float(block.sample_rate_hz), int(block.first_sample_index)
        for topic in self.topics:
            sig = block.signals[topic]
            if not np.isfinite(sig.data).all():     # never write non-finite data
                raise ValueError(f'{topic}: non-finite samples in block '
                                 f'{block.first_sample_index}')
            self._write_raw(topic, self._block_encoder(topic, sig).encode(t, fs, first,
                                                                          sig.data), t)
        for tb in getattr(block, 'tach', ()):                      # measured sensor chain
            self._write_raw(channels.TACHOMETER_TOPICS[tb.shaft], self._tach_encoder(
                tb.shaft).encode(tb.interval_end_s, tb.first_pulse_index, tb.interval_start_s,
                                 tb.interval_end_s, tb.timer_resolution_s, tb.pulse_times_s), t)

    def write_ground_truth(self, gt) -> None:
        """Write one ``/gear_rig/ground_truth`` message, logged at its stamp."""
        self._write(channels.GROUND_TRUTH_TOPIC, ground_truth_msg(self.store, gt, self.frame_id),
                    channels.GROUND_TRUTH_TYPE, gt.stamp_s)


def float32_signal_block_cdr(store, raw: bytes | memoryview) -> bytes:
    """A serialized ``SignalBlock`` re-encoded with its samples in ``data_f32``.

    For recorders that store raw messages off the wire (``--float32``): the float64 ``data`` is
    rounded to float32 (nearest) into ``data_f32`` and emptied; a block already in float32 is
    returned unchanged. Everything else (header, names, units, indices) is kept.
    """
    msg = store.deserialize_cdr(bytes(raw), channels.SIGNAL_BLOCK_TYPE)
    if len(msg.data) == 0:
        return bytes(raw)
    msg.data_f32 = np.asarray(msg.data, dtype=np.float64).astype(np.float32)
    msg.data = np.empty(0, dtype=np.float64)
    return bytes(store.serialize_cdr(msg, channels.SIGNAL_BLOCK_TYPE))


def configure_writer(writer, options: BagOptions, custom_data: dict | None = None) -> None:
    """Apply the compact-bag compression (and custom data) to a not yet opened rosbags Writer.

    The recorder's entry point: ``Writer(...)``, ``configure_writer(writer, options)``, then
    ``writer.open()``.
    """
    _configure_compact(writer, options, custom_data or {})


def _configure_compact(writer, options: BagOptions, custom_data: dict) -> None:
    """Compression and custom data of a not yet opened rosbags ``Writer``."""
    if options.compression == 'zstd':
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    for key, value in custom_data.items():
        writer.set_custom_data(str(key), str(value))


def read_block_topic(path: str | os.PathLike,
                     topic: str) -> tuple[np.ndarray, tuple, float, int]:
    """All samples of one block topic of a bag: ``(data, channel_names, fs, first_index)``.

    Checks that the blocks are contiguous (``first_sample_index`` continuous).
    """
    from rosbags.rosbag2 import Reader

    store = rig_typestore()
    chunks = []
    names: tuple = ()
    fs = math.nan
    first = -1
    expect = None
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            n_ch = len(msg.channel_names)
            if expect is not None and msg.first_sample_index != expect:
                raise ValueError(f'{topic}: gap at sample {expect}')
            if first < 0:
                first = int(msg.first_sample_index)
            expect = msg.first_sample_index + msg.n_samples
            names = tuple(msg.channel_names)
            fs = float(msg.sample_rate_hz)
            raw = msg.data if len(msg.data) else msg.data_f32
            chunks.append(np.asarray(raw, dtype=np.float64).reshape(msg.n_samples, n_ch))
    if not chunks:
        raise ValueError(f'{topic}: no messages in {path}')
    return np.concatenate(chunks), names, fs, first
