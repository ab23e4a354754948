"""Tachometer pulses in the bag reader: stream segments, re-sent copies and MCAP recovery.

The bags are written with the rig's MCAP writer (:mod:`badinput_bags`), each SignalBlock
followed by the ``gear_msgs/TachPulses`` of the same interval at the same log time, as the
offline writer and the live recorder do. Each segment's pulses carry their own offset, so the
pulses read back identify the segment they came from exactly (float64 equality: the reader only
copies them).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

from badinput_bags import BLOCK, FS_HZ, SHAFT_HZ, BagFeeder, rig_signals  # noqa: E402

from gear_analysis.io.bag_reader import ENCODERS_TOPIC, read_bag  # noqa: E402
from gear_rig.contract.channels import TACH_PULSES_TYPE, TACHOMETER_TOPICS  # noqa: E402


def _pulses(n_samples: int, offset_s: float) -> np.ndarray:
    """Once-per-revolution pulse times of a segment of ``n_samples`` [s]."""
    end = n_samples / FS_HZ
    return np.arange(offset_s, end, 1.0 / SHAFT_HZ)


def _write(path: Path, offsets, *, resend_at: int | None = None, close: bool = True,
           chunk_bytes: int | None = None) -> list:
    from gear_sim.io.bag_writer import CHUNK_BYTES, open_mcap_writer

    writer = open_mcap_writer(path, chunk_bytes=chunk_bytes or CHUNK_BYTES)
    feed = BagFeeder(writer)
    types = feed.store.types
    expected = []
    for offset in offsets:
        topics = rig_signals(3.2)
        n = topics[ENCODERS_TOPIC][2].shape[0]
        pulses = _pulses(n, offset)
        expected.append(pulses)
        feed.ground_truth(feed.t0_ns)
        t0_ns = feed.t0_ns
        for k, first in enumerate(feed.blocks(topics)):
            t_ns = t0_ns + int(round(first / FS_HZ * 1e9))
            lo, hi = first / FS_HZ, min(first + BLOCK, n) / FS_HZ
            sel = np.flatnonzero((pulses >= lo) & (pulses < hi))
            msg = types[TACH_PULSES_TYPE](
                header=types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](sec=t_ns // 10**9,
                                                               nanosec=t_ns % 10**9),
                    frame_id='rig'),
                shaft='input', first_pulse_index=int(sel[0]) if sel.size else
                int(np.searchsorted(pulses, lo)),
                interval_start_s=lo, interval_end_s=hi, timer_resolution_s=1e-8,
                pulse_times_s=pulses[sel].astype(float))
            conn = feed._conn(TACHOMETER_TOPICS['input'], TACH_PULSES_TYPE)
            raw = feed.store.serialize_cdr(msg, TACH_PULSES_TYPE)
            writer.write(conn, t_ns, raw)
            if resend_at is not None and k == resend_at and offset == offsets[-1]:
                writer.write(conn, t_ns, raw)          # a re-sent copy
    if close:
        writer.close()
    else:
        # what a killed writer leaves: the bytes written so far, no summary or footer (the OS
        # closes a killed process's file; closing it here keeps the test free of a
        # ResourceWarning for the abandoned handle)
        writer.storage.bio.flush()
        writer.storage.bio.close()
    return expected


def test_tach_pulses_follow_the_analysed_segment(tmp_path):
    # pulses of two segments 1.0 ms and 2.5 ms after each revolution start; in the second
    # segment the message holding its pulse 1 is re-sent
    bag = tmp_path / 'two'
    offs = (1.0e-3, 2.5e-3)
    block_s = BLOCK / FS_HZ
    k_pulse = int((1.0 / SHAFT_HZ + offs[1]) // block_s)       # the block holding pulse 1
    expected = _write(bag, offs, resend_at=k_pulse)
    last = read_bag(bag)
    times, index = last.tach['input']
    np.testing.assert_array_equal(times, expected[1])
    np.testing.assert_array_equal(index, np.arange(expected[1].size))
    assert last.duplicates.get(TACHOMETER_TOPICS['input']) == 1
    first = read_bag(bag, segment=0)
    np.testing.assert_array_equal(first.tach['input'][0], expected[0])
    np.testing.assert_array_equal(first.tach['input'][1], np.arange(expected[0].size))


def test_tach_pulses_are_recovered_with_the_complete_chunks(tmp_path):
    bag = tmp_path / 'killed'
    expected = _write(bag, (1.0e-3,), close=False, chunk_bytes=64 * 1024)
    assert not (bag / 'metadata.yaml').exists()
    got = read_bag(bag, recover=True)
    assert got.recovery
    times, index = got.tach['input']
    # a prefix of what was written: every pulse before the last recovered encoder block
    # (whose TachPulses may sit in the lost chunk), none after the recovered samples
    enc = got.topics[ENCODERS_TOPIC]
    assert enc.sample_index.size < rig_signals(3.2)[ENCODERS_TOPIC][2].shape[0]
    end_s = (int(enc.sample_index[-1]) + 1) / FS_HZ
    np.testing.assert_array_equal(times, expected[0][:times.size])
    np.testing.assert_array_equal(index, np.arange(times.size))
    assert times.size >= np.count_nonzero(expected[0] < end_s - BLOCK / FS_HZ) > 0
    assert times[-1] < end_s
