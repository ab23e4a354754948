"""The bag writer's direct CDR encoding is the typestore's serialisation, byte for byte.

Reference: ``rosbags``' own ``Typestore.serialize_cdr`` of the message objects that
:func:`gear_sim.io.bag_writer.signal_block_msg` / :func:`tach_pulses_msg` build (the path the
writer used before :mod:`gear_sim.io.cdr`). Bags are read back with both rosbags and the ``mcap``
package's reader.
"""
from __future__ import annotations

import numpy as np
import pytest

from gear_rig.contract import channels
from gear_rig.contract.stamps import time_msg
from gear_rig.contract.typestore import rig_typestore
from gear_sim.dynamics.profiles import CONSTANT, drive
from gear_sim.dynamics.stepper import RigStepper
from gear_sim.io.bag_writer import (BagOptions, RigBagWriter, ground_truth_msg, resolve_topics,
                                    signal_block_msg, tach_pulses_msg)
from gear_sim.io.cdr import SignalBlockEncoder, TachPulsesEncoder, clock_cdr
from test_dyn_reference import config

STORE = rig_typestore()
N = 2250            # 3 blocks of 750 at 75 kHz


def _header(t_s: float, frame_id: str):
    return STORE.types['std_msgs/msg/Header'](
        stamp=time_msg(t_s, STORE.types['builtin_interfaces/msg/Time']), frame_id=frame_id)


# frame ids and names of every length mod 4 (the CDR padding after them differs), empty arrays
@pytest.mark.parametrize('frame_id', ['', 'g', 'ab', 'gear_rig', 'rig_5'])
@pytest.mark.parametrize('names', [[], ['a'], ['theta_1', 'theta_22'],
                                   ['x' * k for k in range(1, 6)]])
@pytest.mark.parametrize('float32', [False, True])
@pytest.mark.parametrize('n', [0, 1, 3, 750])
def test_signal_block_encoder_matches_typestore(frame_id, names, float32, n):
    rng = np.random.default_rng(len(frame_id) * 1000 + len(names) * 10 + n)
    units = ['m/s^2' if i % 2 else 'rad' for i in range(len(names))]
    x = rng.standard_normal((n, len(names))) * 1e3
    t = float(rng.uniform(0.0, 1e4))
    flat = x.reshape(-1)
    msg = STORE.types[channels.SIGNAL_BLOCK_TYPE](
        header=_header(t, frame_id), sample_rate_hz=75000.0, first_sample_index=2**40 + 3,
        n_samples=n, channel_names=names, units=units,
        data=np.empty(0) if float32 else flat,
        data_f32=flat.astype(np.float32) if float32 else np.empty(0, np.float32))
    ref = bytes(STORE.serialize_cdr(msg, channels.SIGNAL_BLOCK_TYPE))
    got = SignalBlockEncoder(frame_id, names, units, float32=float32).encode(
        t, 75000.0, 2**40 + 3, x)
    assert got == ref


@pytest.mark.parametrize('frame_id', ['', 'g', 'ab', 'gear_rig'])
@pytest.mark.parametrize('shaft', ['input', 'output', 'abc'])
@pytest.mark.parametrize('k', [0, 1, 4])
def test_tach_and_clock_encoders_match_typestore(frame_id, shaft, k):
    rng = np.random.default_rng(k + 10 * len(shaft))
    pulses = np.sort(rng.uniform(5.0, 6.0, k))
    t = float(rng.uniform(0.0, 100.0))
    msg = STORE.types[channels.TACH_PULSES_TYPE](
        header=_header(t, frame_id), shaft=shaft, first_pulse_index=123456789,
        interval_start_s=5.0, interval_end_s=6.0, timer_resolution_s=1e-8, pulse_times_s=pulses)
    ref = bytes(STORE.serialize_cdr(msg, channels.TACH_PULSES_TYPE))
    assert TachPulsesEncoder(frame_id, shaft).encode(t, 123456789, 5.0, 6.0, 1e-8, pulses) == ref
    clock = STORE.types[channels.CLOCK_TYPE](
        clock=time_msg(t, STORE.types['builtin_interfaces/msg/Time']))
    assert clock_cdr(t) == bytes(STORE.serialize_cdr(clock, channels.CLOCK_TYPE))


def _reference_records(items, options: BagOptions, frame_id: str):
    """(topic, log time ns, bytes) of every record, through the message objects + typestore."""
    out = []
    for kind, item in items:
        if kind == 'truth':
            out.append((channels.GROUND_TRUTH_TOPIC, int(round(item.stamp_s * 1e9)),
                        bytes(STORE.serialize_cdr(ground_truth_msg(STORE, item, frame_id),
                                                  channels.GROUND_TRUTH_TYPE))))
            continue
        t = int(round(item.start_time_s * 1e9))
        clock = STORE.types[channels.CLOCK_TYPE](
            clock=time_msg(item.start_time_s, STORE.types['builtin_interfaces/msg/Time']))
        out.append((channels.CLOCK_TOPIC, t,
                    bytes(STORE.serialize_cdr(clock, channels.CLOCK_TYPE))))
        for topic in options.topics:
            out.append((topic, t, bytes(STORE.serialize_cdr(
                signal_block_msg(STORE, item, topic, frame_id,
                                 float32=options.is_float32(topic)),
                channels.SIGNAL_BLOCK_TYPE))))
        for tb in item.tach:
            out.append((channels.TACHOMETER_TOPICS[tb.shaft], t, bytes(STORE.serialize_cdr(
                tach_pulses_msg(STORE, tb, frame_id), channels.TACH_PULSES_TYPE))))
    return out


@pytest.mark.parametrize('topics, float32, compression', [
    ('all', False, 'none'), ('cm', True, 'zstd'), ('all', True, 'zstd')])
def test_bag_records_are_the_typestore_serialisation(tmp_path, topics, float32, compression):
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    cfg = config('faults.gear_1.index_error_amplitudes_m=[7e-6]')
    items = list(drive(RigStepper(cfg), CONSTANT, N, 750))
    assert sum(k == 'block' for k, _ in items) == 3 and any(k == 'truth' for k, _ in items)
    opts = BagOptions(topics=resolve_topics(topics), float32=float32, compression=compression)
    path = tmp_path / 'bag'
    with RigBagWriter(path, options=opts) as w:
        for kind, item in items:
            if kind == 'truth':
                w.write_ground_truth(item)
            else:
                w.write_block(item)
    ref = sorted(_reference_records(items, opts, 'gear_rig'))
    assert w.n_messages == len(ref)

    with Reader(path) as reader:
        got = sorted((c.topic, ts, bytes(raw)) for c, ts, raw in reader.messages())
        assert reader.message_count == len(ref)
    assert got == ref                                   # bit for bit, log times too
    for topic, _, raw in got:                           # and every record deserialises
        conn_type = {channels.CLOCK_TOPIC: channels.CLOCK_TYPE,
                     channels.GROUND_TRUTH_TOPIC: channels.GROUND_TRUTH_TYPE,
                     **{t: channels.TACH_PULSES_TYPE
                        for t in channels.TACHOMETER_TOPICS.values()}}.get(
                            topic, channels.SIGNAL_BLOCK_TYPE)
        STORE.deserialize_cdr(raw, conn_type)

    (mcap_file,) = path.glob('*.mcap')
    with open(mcap_file, 'rb') as fh:
        reader = make_reader(fh)
        chunk_kinds = {ci.compression for ci in reader.get_summary().chunk_indexes}
        via_mcap = sorted((ch.topic, m.log_time, bytes(m.data))
                          for _, ch, m in reader.iter_messages())
    assert chunk_kinds == {'zstd' if compression == 'zstd' else ''}
    assert via_mcap == ref


def test_zstd_level_changes_the_chunks_not_the_messages(tmp_path):
    from rosbags.rosbag2 import Reader

    cfg = config()
    items = [it for it in drive(RigStepper(cfg), CONSTANT, N, 750) if it[0] == 'block']
    opts = BagOptions(topics=resolve_topics('cm'), float32=True, compression='zstd')
    recs, sizes = [], []
    for level in (1, 3):
        path = tmp_path / f'l{level}'
        with RigBagWriter(path, options=opts, zstd_level=level) as w:
            for _, b in items:
                w.write_block(b)
        with Reader(path) as reader:
            recs.append([(c.topic, ts, bytes(raw)) for c, ts, raw in reader.messages()])
        sizes.append(next(path.glob('*.mcap')).stat().st_size)
    assert recs[0] == recs[1] and len(recs[0]) == 3 * (1 + 3 + 2)
    assert sizes[0] != sizes[1]
