"""The bag recorder: stopped by SIGINT or SIGTERM it leaves a bag that holds every message.

A publisher process sends K ``gear_msgs/SignalBlock`` messages (known, seeded contents, reliable,
waiting until the recorder has acknowledged them all); then the recorder gets the signal. The bag
must open with rosbags' AnyReader and with the independent ``mcap`` + ``mcap_ros2`` reader, and
hold exactly those K messages, in order, with bit-identical samples.
"""
from __future__ import annotations

import os
import signal
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.live

REPO = Path(__file__).resolve().parents[1]
TOPIC = '/live_test/blocks'
N_SAMPLES = 750
N_CHANNELS = 3

PUBLISHER = textwrap.dedent("""
    import array, sys, time
    import numpy as np
    import rclpy
    from rclpy.duration import Duration
    from gear_msgs.msg import SignalBlock
    from gear_rig.contract.qos import block_qos
    k, topic, n, c = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    rclpy.init()
    node = rclpy.create_node('live_test_publisher')
    pub = node.create_publisher(SignalBlock, topic, block_qos())
    t0 = time.monotonic()
    while pub.get_subscription_count() == 0:
        if time.monotonic() - t0 > 30:
            sys.exit('recorder never matched')
        time.sleep(0.02)
    rng = np.random.default_rng(7)
    for i in range(k):
        msg = SignalBlock(sample_rate_hz=75000.0, first_sample_index=i * n, n_samples=n,
                          channel_names=['a', 'b', 'c'][:c], units=['m'] * c)
        msg.header.stamp.sec = i
        msg.data = array.array('d', rng.standard_normal(n * c).tobytes())
        pub.publish(msg)
    ok = pub.wait_for_all_acked(Duration(seconds=30))
    print('acked' if ok else 'NOT ACKED', flush=True)
    node.destroy_node()
    rclpy.shutdown()
""")


def _env(ros_env):
    env = dict(ros_env)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO / 'src/gear_sim'),
                                         str(REPO / 'src/gear_analysis'),
                                         str(REPO / 'src/gear_rig'),
                                         env.get('PYTHONPATH', '')])
    return env


def _expected_blocks(k: int) -> np.ndarray:
    rng = np.random.default_rng(7)
    return np.stack([rng.standard_normal(N_SAMPLES * N_CHANNELS) for _ in range(k)])


@pytest.mark.parametrize('stop_signal,k', [(signal.SIGINT, 400), (signal.SIGTERM, 60)])
def test_recorder_keeps_every_message(tmp_path, ros_processes, ros_env, stop_signal, k):
    env = _env(ros_env)
    bag = tmp_path / 'bag'
    recorder = ros_processes.start(
        [sys.executable, '-m', 'gear_sim.ros.recorder_node', '--output', bag,
         '--topic', f'{TOPIC}:gear_msgs/msg/SignalBlock'], timeout_s=90, env=env)
    publisher = ros_processes.start([sys.executable, '-c', PUBLISHER, k, TOPIC, N_SAMPLES,
                                     N_CHANNELS], timeout_s=60, env=env)
    out, err = publisher.communicate(timeout=70)
    assert publisher.returncode == 0, err
    assert 'acked' in out
    # timeout(1) forwards the signal to the recorder it wraps
    recorder.send_signal(stop_signal)
    rec_out, rec_err = recorder.communicate(timeout=30)
    assert recorder.returncode == 0, rec_err
    assert f'wrote {k} messages' in rec_out

    from rosbags.highlevel import AnyReader

    expected = _expected_blocks(k)
    with AnyReader([bag]) as reader:
        msgs = [reader.deserialize(raw, conn.msgtype)
                for conn, _, raw in reader.messages()]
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
                               timeout_s=30, env=_env(ros_env))
    _, err = proc.communicate(timeout=40)
    assert proc.returncode == 2
    assert 'refusing to overwrite' in err


def test_split_recording_is_a_folder_of_complete_bags(tmp_path, ros_processes, ros_env):
    """``--split-size-mb``: every part opens on its own; together they hold every message once.

    400 blocks of 750 x 3 float64 (18 kB each, 7.2 MB) at 1 MB per part: at least 7 parts.
    """
    env = _env(ros_env)
    bag = tmp_path / 'bag'
    k = 400
    recorder = ros_processes.start(
        [sys.executable, '-m', 'gear_sim.ros.recorder_node', '--output', bag,
         '--split-size-mb', '1', '--topic', f'{TOPIC}:gear_msgs/msg/SignalBlock'],
        timeout_s=90, env=env)
    publisher = ros_processes.start([sys.executable, '-c', PUBLISHER, k, TOPIC, N_SAMPLES,
                                     N_CHANNELS], timeout_s=60, env=env)
    _, err = publisher.communicate(timeout=70)
    assert publisher.returncode == 0, err
    recorder.send_signal(signal.SIGINT)
    rec_out, rec_err = recorder.communicate(timeout=30)
    assert recorder.returncode == 0, rec_err
    parts = sorted(bag.glob('part_*'))
    assert len(parts) >= 7 and f'in {len(parts)} parts' in rec_out, rec_out

    from rosbags.highlevel import AnyReader

    firsts = []
    for part in parts:
        assert (part / 'metadata.yaml').is_file()
        with AnyReader([part]) as reader:
            firsts += [reader.deserialize(raw, conn.msgtype).first_sample_index
                       for conn, _, raw in reader.messages()]
    assert firsts == [i * N_SAMPLES for i in range(k)]


def test_float32_zstd_recording_reads_back_within_float32_rounding(tmp_path, ros_processes,
                                                                   ros_env):
    """``--float32 --compression zstd``: samples in ``data_f32``, rounded to nearest, zstd chunks.

    The publisher's float64 samples come back as exactly ``float32(x)`` (IEEE round to nearest),
    so within half an ulp of float32 (relative 2**-24) of the float64 values; ``data`` is empty.
    """
    env = _env(ros_env)
    bag = tmp_path / 'bag'
    k = 60
    recorder = ros_processes.start(
        [sys.executable, '-m', 'gear_sim.ros.recorder_node', '--output', bag, '--float32',
         '--compression', 'zstd', '--topic', f'{TOPIC}:gear_msgs/msg/SignalBlock'],
        timeout_s=90, env=env)
    publisher = ros_processes.start([sys.executable, '-c', PUBLISHER, k, TOPIC, N_SAMPLES,
                                     N_CHANNELS], timeout_s=60, env=env)
    out, err = publisher.communicate(timeout=70)
    assert publisher.returncode == 0 and 'acked' in out, err
    recorder.send_signal(signal.SIGINT)
    rec_out, rec_err = recorder.communicate(timeout=30)
    assert recorder.returncode == 0, rec_err
    assert f'wrote {k} messages' in rec_out

    from rosbags.highlevel import AnyReader

    expected = _expected_blocks(k)
    with AnyReader([bag]) as reader:
        msgs = [reader.deserialize(raw, conn.msgtype) for conn, _, raw in reader.messages()]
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
    env = _env(ros_env)
    for extra, reason in ((['--topics', 'nonsense'], 'unknown topic'),
                          (['--topics', 'cm', '--topic', TOPIC], 'not with --topic')):
        proc = ros_processes.start([sys.executable, '-m', 'gear_sim.ros.recorder_node',
                                    '--output', tmp_path / 'bag', *extra],
                                   timeout_s=30, env=env)
        _, err = proc.communicate(timeout=40)
        assert proc.returncode == 2 and reason in err, err
        assert not (tmp_path / 'bag').exists()
