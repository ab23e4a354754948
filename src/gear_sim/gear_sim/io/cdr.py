"""Direct CDR encoding of the rig's high-rate messages (the bag writer's fast path).

``rosbags``' typestore builds a message object per record and serialises it field by field; for
the offline writer that was most of the writing cost (about 0.6 ms per block of 3-7 messages).
Here the parts of a message that never change within a bag (frame id, channel names, units, the
CDR alignment padding they imply) are encoded once per topic, and each message is the
concatenation of that template, a few packed scalars and the sample array's ``tobytes()``.

The output is byte for byte what ``store.serialize_cdr(msg, msgtype)`` gives for the same message
(little-endian CDR, as rosbag2 stores it); ``tests/test_datasets_bags.py`` checks it against the
typestore for every topic, both sample types and odd string lengths.

CDR rules used (OMG CDR v1 / XCDR1, as ROS 2 and rosbags encode it): a 4-byte encapsulation
header ``00 01 00 00``; every primitive aligned to its size relative to the end of that header;
a string is a ``uint32`` length including the terminating NUL, the bytes and the NUL; a sequence
is a ``uint32`` element count followed by the elements.
"""
from __future__ import annotations

import struct

import numpy as np

from gear_rig.contract.stamps import split_time

_ENCAPSULATION = b'\x00\x01\x00\x00'   # CDR_LE


def _pad(n: int, align: int) -> int:
    return (-n) % align


def _string(buf: bytearray, text: str) -> None:
    """Append a CDR string (4-aligned length, bytes, NUL) to ``buf`` (body offsets)."""
    buf += bytes(_pad(len(buf), 4))
    raw = text.encode() + b'\x00'
    buf += struct.pack('<I', len(raw)) + raw


def _strings(buf: bytearray, texts) -> None:
    buf += bytes(_pad(len(buf), 4))
    buf += struct.pack('<I', len(texts))
    for t in texts:
        _string(buf, t)


class _Header:
    """``std_msgs/Header`` with a fixed frame id: ``stamp`` packed per message, the rest once."""

    def __init__(self, frame_id: str) -> None:
        tail = bytearray(8)                  # body offsets 0-7: sec, nanosec
        _string(tail, frame_id)
        self.tail = bytes(tail[8:])          # frame_id as encoded after the stamp
        self.size = len(tail)                # body bytes of the header


class SignalBlockEncoder:
    """``gear_msgs/SignalBlock`` of one topic (fixed frame id, channel names, units, dtype).

    Parameters
    ----------
    frame_id : str
        ``header.frame_id``.
    channel_names, units : sequence of str
        Per channel.
    float32 : bool
        Samples go to ``data_f32`` (``data`` empty) instead of ``data``.
    """

    def __init__(self, frame_id: str, channel_names, units, *, float32: bool) -> None:
        head = _Header(frame_id)
        self.n_channels = len(channel_names)
        self.float32 = bool(float32)
        self._stamp = struct.Struct('<iI')
        body = bytearray(head.size)
        self._pre = head.tail                            # after the stamp
        body += bytes(_pad(len(body), 8))                # sample_rate_hz float64
        self._pre += bytes(body[head.size:])
        self._scalars_at = len(body)
        body += bytes(8 + 8 + 4)                         # rate, first index, n_samples
        mid = bytearray(body)
        _strings(mid, channel_names)
        _strings(mid, units)
        self._names = bytes(mid[len(body):])
        # float64[] data: count (4-aligned), then the elements 8-aligned
        mid += bytes(_pad(len(mid), 4))
        count_at = len(mid)
        self._pad_count64 = bytes(count_at - len(body) - len(self._names))
        after_count = count_at + 4
        self._pad_data64 = bytes(_pad(after_count, 8))
        self._scalars = struct.Struct('<dQI')

    def encode(self, t_s: float, sample_rate_hz: float, first_sample_index: int,
               samples: np.ndarray) -> bytes:
        """The serialised message of ``samples`` (n_samples x n_channels, any float dtype).

        ``t_s`` [s] is the header stamp (rounded to ns as :func:`split_time` does). Float32
        samples are rounded to nearest from float64.
        """
        n = int(samples.shape[0])
        sec, nsec = split_time(t_s)
        count = n * self.n_channels
        if self.float32:
            data64 = b''
            arr = np.ascontiguousarray(samples, dtype=np.float64).astype('<f4').tobytes()
            # float64[] is empty: its count is followed directly by data_f32's count (the empty
            # float64 array has no alignment padding in rosbags' and rclpy's CDR)
            parts = (struct.pack('<I', 0), struct.pack('<I', count), arr)
        else:
            data64 = np.ascontiguousarray(samples, dtype='<f8').tobytes()
            # elements 8-aligned only when there are any (rosbags and rclpy pad no empty array);
            # after them data_f32's count is 4-aligned already
            parts = (struct.pack('<I', count), self._pad_data64 if count else b'', data64,
                     struct.pack('<I', 0))
        return b''.join((_ENCAPSULATION, self._stamp.pack(sec, nsec), self._pre,
                         self._scalars.pack(float(sample_rate_hz), int(first_sample_index), n),
                         self._names, self._pad_count64, *parts))


class TachPulsesEncoder:
    """``gear_msgs/TachPulses`` of one shaft (fixed frame id and shaft name)."""

    def __init__(self, frame_id: str, shaft: str) -> None:
        head = _Header(frame_id)
        body = bytearray(head.size)
        _string(body, shaft)
        self._pre = head.tail + bytes(body[head.size:])
        pad = _pad(len(body), 8)                         # first_pulse_index uint64
        self._pre += bytes(pad)
        end = len(body) + pad + 8 + 3 * 8                # index, start, end, resolution
        self._scalars = struct.Struct('<Qddd')
        self._pad_count = bytes(_pad(end, 4))
        after_count = end + len(self._pad_count) + 4
        self._pad_data = bytes(_pad(after_count, 8))
        self._stamp = struct.Struct('<iI')

    def encode(self, t_s: float, first_pulse_index: int, interval_start_s: float,
               interval_end_s: float, timer_resolution_s: float, pulse_times_s) -> bytes:
        """The serialised message (``t_s`` [s] the header stamp)."""
        sec, nsec = split_time(t_s)
        times = np.ascontiguousarray(pulse_times_s, dtype='<f8')
        return b''.join((_ENCAPSULATION, self._stamp.pack(sec, nsec), self._pre,
                         self._scalars.pack(int(first_pulse_index), float(interval_start_s),
                                            float(interval_end_s), float(timer_resolution_s)),
                         self._pad_count, struct.pack('<I', times.size),
                         self._pad_data if times.size else b'', times.tobytes()))


def clock_cdr(t_s: float) -> bytes:
    """``rosgraph_msgs/Clock`` of ``t_s`` [s], serialised."""
    sec, nsec = split_time(t_s)
    return _ENCAPSULATION + struct.pack('<iI', sec, nsec)
