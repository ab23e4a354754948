"""The bag recorder: stopped by SIGINT or SIGTERM it leaves a bag that holds every message.

A publisher process sends K ``gear_msgs/SignalBlock`` messages (known, seeded contents, reliable,
waiting until the recorder has acknowledged them all); then the recorder gets the signal. The bag
must open with rosbags' AnyReader and with the independent ``mcap`` + ``mcap_ros2`` reader, and
hold exactly those K messages, in order, with bit-identical samples.
"""
from __future__ import annotations

import signal
import sys

import numpy as np
import pytest
from live_support import N_CHANNELS, N_SAMPLES, expected_blocks, read_bag_messages
from live_support import rig_env, start_block_publisher, start_block_recorder

pytestmark = pytest.mark.live

TOPIC = '/live_test/blocks'
SEED = 7
#: hang guards (each process ends at its event: the publisher once its blocks are acknowledged,
#: the recorder at the signal, a refused start at once), not speed goals; 90 / 60 / 30 s before
REC_LIFE_S, PUB_LIFE_S, STOP_S = 600, 300, 120

@pytest.mark.parametrize('stop_signal,k', [(signal.SIGINT, 400), (signal.SIGTERM, 60)])
def test_recorder_keeps_every_message(tmp_path, ros_processes, ros_env, stop_signal, k):
    env = rig_env(ros_env)
    bag = tmp_path / 'bag'
    recorder = start_block_recorder(ros_processes, env, bag, TOPIC, timeout_s=REC_LIFE_S)
    publisher = start_block_publisher(ros_processes, env, k, TOPIC, SEED, timeout_s=PUB_LIFE_S)
    out, err = publisher.communicate(timeout=PUB_LIFE_S + 10)
    assert publisher.returncode == 0, err
    assert 'acked' in out
    # timeout(1) forwards the signal to the recorder it wraps
    recorder.send_signal(stop_signal)
    rec_out, rec_err = recorder.communicate(timeout=STOP_S)
    assert recorder.returncode == 0, rec_err
    assert f'wrote {k} messages' in rec_out

    expected = expected_blocks(k, SEED)
    msgs = read_bag_messages(bag)[TOPIC]
    assert len(msgs) == k
    assert [m.first_sample_index for m in msgs] == [i * N_SAMPLES for i in range(k)]
    for i in (0, k // 2, k - 1):
        np.testing.assert_array_equal(np.asarray(msgs[i].data), expected[i])

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    mcap_files = list(bag.glob('*.mcap'))
    assert len(mcap_files) == 1
    with open(mcap_files[0], 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        decoded = [m for _, _, _, m in reader.iter_decoded_messages()]
    assert len(decoded) == k
    assert decoded[-1].first_sample_index == (k - 1) * N_SAMPLES
    np.testing.assert_array_equal(np.asarray(decoded[-1].data), expected[-1])
    assert (bag / 'metadata.yaml').is_file()


def test_recorder_refuses_existing_bag(tmp_path, ros_processes, ros_env):
    bag = tmp_path / 'exists'
    bag.mkdir()
    proc = ros_processes.start([sys.executable, '-m', 'gear_sim.ros.recorder_node',
                                '--output', bag],
                               timeout_s=STOP_S, env=rig_env(ros_env))
    _, err = proc.communicate(timeout=STOP_S + 10)
    assert proc.returncode == 2
    assert 'refusing to overwrite' in err


def test_split_recording_is_a_folder_of_complete_bags(tmp_path, ros_processes, ros_env):
    """``--split-size-mb``: every part opens on its own; together they hold every message once.

    400 blocks of 750 x 3 float64 (18 kB each, 7.2 MB) at 1 MB per part: at least 7 parts.
    """
    env = rig_env(ros_env)
    bag = tmp_path / 'bag'
    k = 400
    recorder = start_block_recorder(ros_processes, env, bag, TOPIC, '--split-size-mb', '1',
                                    timeout_s=REC_LIFE_S)
    publisher = start_block_publisher(ros_processes, env, k, TOPIC, SEED, timeout_s=PUB_LIFE_S)
    _, err = publisher.communicate(timeout=PUB_LIFE_S + 10)
    assert publisher.returncode == 0, err
    recorder.send_signal(signal.SIGINT)
    rec_out, rec_err = recorder.communicate(timeout=STOP_S)
    assert recorder.returncode == 0, rec_err
    parts = sorted(bag.glob('part_*'))
    assert len(parts) >= 7 and f'in {len(parts)} parts' in rec_out, rec_out

    firsts = []
    for part in parts:
        assert (part / 'metadata.yaml').is_file()
        firsts += [m.first_sample_index for m in read_bag_messages(part).get(TOPIC, [])]
    assert firsts == [i * N_SAMPLES for i in range(k)]


def test_float32_zstd_recording_reads_back_within_float32_rounding(tmp_path, ros_processes,
                                                                   ros_env):
    """``--float32 --compression zstd``: samples in ``data_f32``, rounded to nearest, zstd chunks.

    The publisher's float64 samples come back as exactly ``float32(x)`` (IEEE round to nearest),
    so within half an ulp of float32 (relative 2**-24) of the float64 values; ``data`` is empty.
    """
    env = rig_env(ros_env)
    bag = tmp_path / 'bag'
    k = 60
    recorder = start_block_recorder(ros_processes, env, bag, TOPIC, '--float32',
                                    '--compression', 'zstd', timeout_s=REC_LIFE_S)
    publisher = start_block_publisher(ros_processes, env, k, TOPIC, SEED, timeout_s=PUB_LIFE_S)
    out, err = publisher.communicate(timeout=PUB_LIFE_S + 10)
    assert publisher.returncode == 0 and 'acked' in out, err
    recorder.send_signal(signal.SIGINT)
    rec_out, rec_err = recorder.communicate(timeout=STOP_S)
    assert recorder.returncode == 0, rec_err
    assert f'wrote {k} messages' in rec_out

    expected = expected_blocks(k, SEED)
    msgs = read_bag_messages(bag)[TOPIC]
    assert [m.first_sample_index for m in msgs] == [i * N_SAMPLES for i in range(k)]
    for i, m in enumerate(msgs):
        assert len(m.data) == 0 and len(m.data_f32) == N_SAMPLES * N_CHANNELS
        got = np.asarray(m.data_f32)
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, expected[i].astype(np.float32))
        np.testing.assert_allclose(got.astype(np.float64), expected[i], rtol=2.0 ** -24, atol=0)
        assert list(m.channel_names) == ['a', 'b', 'c'] and m.n_samples == N_SAMPLES

    from mcap.reader import make_reader

    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as fh:
        summary = make_reader(fh).get_summary()
    compressions = {c.compression for c in summary.chunk_indexes}
    assert compressions == {'zstd'}, compressions


def test_recorder_options_are_checked(tmp_path, ros_processes, ros_env):
    env = rig_env(ros_env)
    for extra, reason in ((['--topics', 'nonsense'], 'unknown topic'),
                          (['--topics', 'cm', '--topic', TOPIC], 'not with --topic')):
        proc = ros_processes.start([sys.executable, '-m', 'gear_sim.ros.recorder_node',
                                    '--output', tmp_path / 'bag', *extra],
                                   timeout_s=STOP_S, env=env)
        _, err = proc.communicate(timeout=STOP_S + 10)
        assert proc.returncode == 2 and reason in err, err
        assert not (tmp_path / 'bag').exists()
