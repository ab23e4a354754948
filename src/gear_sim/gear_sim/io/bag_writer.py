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
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from gear_rig.contract import channels
from gear_rig.contract.stamps import split_time, time_msg
from gear_rig.contract.typestore import rig_typestore

#: Largest chunk kept open [B] (rosbags alone closes chunks at 1 MiB and flushes nothing).
CHUNK_BYTES = 256 * 1024
#: Longest log-time span of one chunk [s]: a slow stream loses at most this much on a kill.
CHUNK_DURATION_S = 1.0


def open_mcap_writer(path: str | os.PathLike, *, chunk_bytes: int = CHUNK_BYTES,
                     chunk_duration_s: float = CHUNK_DURATION_S):
    """Open a rosbags rosbag2 MCAP writer whose complete chunks reach the file at once.

    Parameters
    ----------
    path : path-like
        Bag folder to create (must not exist).
    chunk_bytes : int
        Close the open chunk once it holds more than this many bytes [B].
    chunk_duration_s : float
        Close it once its messages span more than this log time [s].

    Returns
    -------
    rosbags.rosbag2.Writer
        Opened; use ``add_connection``, ``write`` and ``close`` as usual.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.storage_mcap import McapWriter

    limit_ns = int(chunk_duration_s * 1e9)

    class _FlushingMcapWriter(McapWriter):
        def write(self, connection, timestamp: int, data) -> None:
            super().write(connection, timestamp, data)
            chunk = self.chunk
            if chunk.bio.tell() > chunk_bytes or \
                    chunk.message_end_time - chunk.message_start_time > limit_ns:
                self.close_chunk()

        def close_chunk(self) -> None:
            super().close_chunk()
            self.bio.flush()   # the chunk and its message indexes are in the file now

    class _RigWriter(Writer):
        STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _FlushingMcapWriter}

    writer = _RigWriter(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    return writer


def _stamp(store, t_s: float):
    return time_msg(t_s, store.types['builtin_interfaces/msg/Time'])


def _header(store, t_s: float, frame_id: str):
    return store.types['std_msgs/msg/Header'](stamp=_stamp(store, t_s), frame_id=frame_id)


def signal_block_msg(store, block, topic: str, frame_id: str = 'gear_rig'):
    """``gear_msgs/SignalBlock`` (rosbags type) of one topic of a RigBlock."""
    sig = block.signals[topic]
    return store.types[channels.SIGNAL_BLOCK_TYPE](
        header=_header(store, block.start_time_s, frame_id),
        sample_rate_hz=float(block.sample_rate_hz),
        first_sample_index=int(block.first_sample_index),
        n_samples=int(sig.data.shape[0]),
        channel_names=list(sig.channel_names), units=list(sig.units),
        data=np.ascontiguousarray(sig.data, dtype=np.float64).reshape(-1),
        data_f32=np.empty(0, dtype=np.float32))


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
    """

    def __init__(self, path: str | os.PathLike, *, frame_id: str = 'gear_rig',
                 topics=channels.BLOCK_TOPICS) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f'{self.path} exists; choose a new bag path')
        self.frame_id = frame_id
        self.topics = tuple(topics)
        self.store = rig_typestore()
        self._writer = None
        self._conns: dict[str, Any] = {}
        self.n_messages = 0

    def __enter__(self) -> RigBagWriter:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        """Create the bag and its connections."""
        self._writer = open_mcap_writer(self.path)
        for topic in self.topics:
            self._conns[topic] = self._writer.add_connection(
                topic, channels.SIGNAL_BLOCK_TYPE, typestore=self.store)
        self._conns[channels.GROUND_TRUTH_TOPIC] = self._writer.add_connection(
            channels.GROUND_TRUTH_TOPIC, channels.GROUND_TRUTH_TYPE, typestore=self.store)
        self._conns[channels.CLOCK_TOPIC] = self._writer.add_connection(
            channels.CLOCK_TOPIC, channels.CLOCK_TYPE, typestore=self.store)
        for topic in channels.TACHOMETER_TOPICS.values():          # measured sensor chain
            self._conns[topic] = self._writer.add_connection(
                topic, channels.TACH_PULSES_TYPE, typestore=self.store)

    def close(self) -> None:
        """Finish the bag (writes the metadata)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def _write(self, topic: str, msg, msgtype: str, t_s: float) -> None:
        data = self.store.serialize_cdr(msg, msgtype)
        self._writer.write(self._conns[topic], int(round(t_s * 1e9)), data)
        self.n_messages += 1

    def write_block(self, block) -> None:
        """Write ``/clock`` (block start) and one SignalBlock per block topic."""
        t = block.start_time_s
        clock = self.store.types[channels.CLOCK_TYPE](clock=_stamp(self.store, t))
        self._write(channels.CLOCK_TOPIC, clock, channels.CLOCK_TYPE, t)
        for topic in self.topics:
            sig = block.signals[topic]
            if not np.all(np.isfinite(sig.data)):   # never write non-finite data
                raise ValueError(f'{topic}: non-finite samples in block '
                                 f'{block.first_sample_index}')
            self._write(topic, signal_block_msg(self.store, block, topic, self.frame_id),
                        channels.SIGNAL_BLOCK_TYPE, t)
        for tb in getattr(block, 'tach', ()):                      # measured sensor chain
            self._write(channels.TACHOMETER_TOPICS[tb.shaft],
                        tach_pulses_msg(self.store, tb, self.frame_id),
                        channels.TACH_PULSES_TYPE, t)

    def write_ground_truth(self, gt) -> None:
        """Write one ``/gear_rig/ground_truth`` message, logged at its stamp."""
        self._write(channels.GROUND_TRUTH_TOPIC, ground_truth_msg(self.store, gt, self.frame_id),
                    channels.GROUND_TRUTH_TYPE, gt.stamp_s)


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
            chunks.append(np.asarray(msg.data).reshape(msg.n_samples, n_ch))
    if not chunks:
        raise ValueError(f'{topic}: no messages in {path}')
    return np.concatenate(chunks), names, fs, first
