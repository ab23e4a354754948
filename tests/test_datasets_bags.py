"""Compact bags: topic presets, float32 in SignalBlock.data_f32, MCAP zstd chunks, profiles."""
from __future__ import annotations

import numpy as np
import pytest

from gear_analysis.io.bag_reader import read_bag
from gear_rig.contract import channels
from gear_sim.cli.main import main
from gear_sim.dynamics.stepper import RigStepper
from gear_sim.io.bag_writer import BagOptions, resolve_topics
from gear_sim.io.simulate_bag import PROFILE_KEY, simulate_to_bag
from test_dyn_reference import TABLE1, config

N = 1500        # 20 ms at 75 kHz


@pytest.fixture(scope='module')
def pair(tmp_path_factory):
    """The same run written as a full float64 bag and a compact (cm, float32, zstd) one."""
    root = tmp_path_factory.mktemp('bags')
    cfg = config('faults.gear_1.index_error_amplitudes_m=[7e-6]')
    full, compact = root / 'full', root / 'compact'
    simulate_to_bag(RigStepper(cfg), full, N)
    opts = BagOptions(topics=resolve_topics('cm'), float32=True, compression='zstd')
    simulate_to_bag(RigStepper(cfg), compact, N, options=opts)
    return full, compact


def test_float32_zstd_bag_reads_back_within_float32_rounding(pair):
    full, compact = pair
    a, b = read_bag(full), read_bag(compact)
    assert sorted(b.topics) == sorted(resolve_topics('cm'))
    assert channels.MESH_FORCES_TOPIC in a.topics and channels.MESH_FORCES_TOPIC not in b.topics
    for topic, ts in b.topics.items():
        ref = a.topics[topic].data
        assert ts.data.shape == ref.shape == (N, len(ts.channel_names))
        if topic == channels.ENCODERS_TOPIC:        # kept float64: bit-exact
            np.testing.assert_array_equal(ts.data, ref)
            continue
        # round-to-nearest float32: the stored value is float32(x) exactly, so the error is
        # at most half an ulp, 2^-24 relative
        np.testing.assert_array_equal(ts.data, ref.astype(np.float32).astype(np.float64))
        assert np.all(np.abs(ts.data - ref) <= 2.0 ** -24 * np.abs(ref))
        assert np.any(ts.data != ref)              # really rounded


def test_compact_bag_is_mcap_with_zstd_chunks_and_smaller(pair):
    from mcap.reader import make_reader

    full, compact = pair
    size = {p: sum(f.stat().st_size for f in p.rglob('*') if f.is_file()) for p in pair}
    assert size[compact] < 0.5 * size[full]
    (mcap_file,) = compact.glob('*.mcap')
    assert mcap_file.name == 'compact.mcap'
    with open(mcap_file, 'rb') as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert {c.compression for c in summary.chunk_indexes} == {'zstd'}
        n = sum(1 for _ in reader.iter_messages())
    assert n == sum(summary.statistics.channel_message_counts.values()) > 0
    with open(next(full.glob('*.mcap')), 'rb') as fh:
        assert {c.compression for c in make_reader(fh).get_summary().chunk_indexes} == {''}


def test_data_and_data_f32_exactly_one_filled(pair):
    from rosbags.highlevel import AnyReader

    _, compact = pair
    with AnyReader([compact]) as reader:
        conns = [c for c in reader.connections if c.msgtype == channels.SIGNAL_BLOCK_TYPE]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            n = msg.n_samples * len(msg.channel_names)
            if conn.topic == channels.ENCODERS_TOPIC:
                assert len(msg.data) == n and len(msg.data_f32) == 0
            else:
                assert len(msg.data) == 0 and len(msg.data_f32) == n
                assert msg.data_f32.dtype == np.float32


def test_float32_bag_keeps_both_encoder_topics_float64(tmp_path):
    """The truth encoders are unwrapped angles too: float32 would lose 3e-5 rad near 512 rad."""
    from gear_sim.io.bag_writer import FLOAT64_ALWAYS

    assert set(FLOAT64_ALWAYS) == {channels.ENCODERS_TOPIC, channels.TRUTH_ENCODERS_TOPIC}
    cfg = config('faults.gear_1.index_error_amplitudes_m=[7e-6]')
    full, f32 = tmp_path / 'full', tmp_path / 'f32'
    simulate_to_bag(RigStepper(cfg), full, 300)
    simulate_to_bag(RigStepper(cfg), f32, 300, options=BagOptions(float32=True))
    a, b = read_bag(full), read_bag(f32)
    assert sorted(b.topics) == sorted(channels.BLOCK_TOPICS)
    for topic in channels.BLOCK_TOPICS:
        if topic in FLOAT64_ALWAYS:
            np.testing.assert_array_equal(b.topics[topic].data, a.topics[topic].data,
                                          err_msg=topic)
        else:
            np.testing.assert_array_equal(
                b.topics[topic].data, a.topics[topic].data.astype(np.float32).astype(float),
                err_msg=topic)


def test_resolve_topics():
    assert resolve_topics('all') == channels.BLOCK_TOPICS
    assert resolve_topics('encoders,accelerometers') == (channels.ENCODERS_TOPIC,
                                                         channels.ACCELEROMETERS_TOPIC)
    with pytest.raises(ValueError, match='unknown topic'):
        resolve_topics('encoders,vibrations')


def test_simulate_cli_profile_and_compact_options(tmp_path):
    prof = tmp_path / 'steps.yaml'
    prof.write_text('kind: steps\nsteps:\n  - {time_s: 0.01, output_torque_n_m: 40.0, '
                    'ramp_s: 0.005}\n')
    out = tmp_path / 'bag'
    rc = main(['simulate', str(TABLE1), '--duration', '0.03', '--output', str(out), '--quiet',
               '--topics', 'cm', '--float32', '--compression', 'zstd', '--profile', str(prof)])
    assert rc == 0
    bag = read_bag(out)
    # ground truth at the start and at the step (sample 750), with the commanded target
    assert [(g.first_sample_index, g.output_torque_n_m) for g in bag.ground_truth] == \
        [(0, 20.0), (750, 40.0)]
    from gear_sim.params import yaml_load

    meta = yaml_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert yaml_load(meta['custom_data'][PROFILE_KEY])['kind'] == 'steps'
    assert not (tmp_path / '.partial').exists()
    assert main(['simulate', str(TABLE1), '--duration', '0.01', '--output', str(tmp_path / 'x'),
                 '--topics', 'vibration', '--quiet']) == 2


def test_recorder_helper_reencodes_raw_blocks_as_float32(pair):
    """What a recorder storing raw CDR does for --float32: same block, samples in data_f32."""
    from rosbags.rosbag2 import Reader

    from gear_rig.contract.typestore import rig_typestore
    from gear_sim.io.bag_writer import float32_signal_block_cdr

    full, _ = pair
    store = rig_typestore()
    with Reader(full) as reader:
        conn = next(c for c in reader.connections if c.topic == channels.BEARING_FORCES_TOPIC)
        _, _, raw = next(reader.messages(connections=[conn]))
    out = store.deserialize_cdr(float32_signal_block_cdr(store, raw), channels.SIGNAL_BLOCK_TYPE)
    ref = store.deserialize_cdr(raw, channels.SIGNAL_BLOCK_TYPE)
    assert len(out.data) == 0 and out.data_f32.dtype == np.float32
    np.testing.assert_array_equal(out.data_f32, ref.data.astype(np.float32))
    assert (out.first_sample_index, out.n_samples, out.channel_names) == \
        (ref.first_sample_index, ref.n_samples, ref.channel_names)
    again = float32_signal_block_cdr(store, float32_signal_block_cdr(store, raw))
    assert again == float32_signal_block_cdr(store, raw)


def test_simulate_divergence_keeps_the_samples_before_it(tmp_path, capsys):
    """Exit status 3 with the reason; the bag is complete (renamed) and holds what came before.

    1000 N m on a 1 N m/rad coupling twists it by 1000 rad: the first sample's state fails
    the twist bound, so the bag holds the ground truth and no block.
    """
    out = tmp_path / 'bag'
    rc = main(['simulate', str(TABLE1), '--duration', '0.01', '--output', str(out), '--quiet',
               '--set', 'operating.output_torque_n_m=1000.0',
               '--set', 'dynamics.coupling_stiffness_n_m_per_rad=1.0'])
    assert rc == 3
    assert 'twist exceeds' in capsys.readouterr().err
    assert not (tmp_path / '.partial').exists()
    bag = read_bag(out)
    assert bag.topics == {} and len(bag.ground_truth) == 1


def test_float32_bags_keep_every_encoder_count_of_a_long_run(tmp_path):
    """Encoder angles grow without bound: the float32 option keeps them float64, count-exact.

    Source: the measured encoder reads the centre ``(k + 1/2) q`` of its x4 count interval,
    ``q = 2 pi / 40000 = 157 urad`` (table-1 rig, ``Encoders.measure``). After 600 s at
    157.08 rad/s the input angle is 9.4e4 rad, where the float32 spacing is ``2^(16-23) =
    7.8e-3`` rad, 50 counts: float32 would merge counts (asserted below, so the test fails if
    the encoders were stored as float32). The bag must give back every reading bit for bit and
    hence every count ``k = floor(reading / q)``; the transmission error beside it is float32.
    """
    from gear_sim.dynamics.measurement import Encoders
    from gear_sim.dynamics.stepper import RigBlock, Signal
    from gear_sim.io.bag_writer import RigBagWriter

    cfg = config()
    enc = Encoders(cfg.sensors, seed=3)
    fs, n, t0 = 75000.0, 750, 600.0
    t = t0 + np.arange(n) / fs
    theta = np.stack([157.08 * t, -157.08 * t / 2.0, 157.08 * t / 3.0], axis=1)
    reading = enc.measure(theta)
    counts = np.floor(reading / enc.count_rad)
    assert np.all(np.diff(counts[:, 0]) >= 0) and counts[-1, 0] - counts[0, 0] > 100
    f32_counts = np.floor(reading.astype(np.float32).astype(np.float64) / enc.count_rad)
    assert np.count_nonzero(f32_counts != counts) > n       # float32 would lose counts
    te = np.stack([np.sin(t), np.cos(t)], axis=1) * 1e-5
    block = RigBlock(first_sample_index=int(t0 * fs), start_time_s=t0, sample_rate_hz=fs,
                     signals={channels.ENCODERS_TOPIC: Signal(channels.ENCODER_CHANNELS,
                                                              channels.ENCODER_UNITS, reading),
                              channels.TRANSMISSION_ERROR_TOPIC: Signal(
                                  channels.TRANSMISSION_ERROR_CHANNELS,
                                  channels.TRANSMISSION_ERROR_UNITS, te)})
    opts = BagOptions(topics=resolve_topics('encoders,transmission_error'), float32=True,
                      compression='zstd')
    with RigBagWriter(tmp_path / 'long', options=opts) as w:
        w.write_block(block)
    back = read_bag(tmp_path / 'long')
    np.testing.assert_array_equal(back.topics[channels.ENCODERS_TOPIC].data, reading)
    np.testing.assert_array_equal(
        np.floor(back.topics[channels.ENCODERS_TOPIC].data / enc.count_rad), counts)
    np.testing.assert_array_equal(back.topics[channels.TRANSMISSION_ERROR_TOPIC].data,
                                  te.astype(np.float32).astype(np.float64))


def test_cm_preset_holds_the_measured_signals_and_the_lte_label():
    """The CM preset: measured encoders, accelerometers and the exact LTE; no model forces."""
    assert set(resolve_topics('cm')) == {channels.ENCODERS_TOPIC, channels.ACCELEROMETERS_TOPIC,
                                         channels.TRANSMISSION_ERROR_TOPIC}
    assert set(resolve_topics('sensors')) == {channels.ENCODERS_TOPIC,
                                              channels.ACCELEROMETERS_TOPIC}
