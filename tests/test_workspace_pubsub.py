"""gear_msgs/SignalBlock from one process to another over Fast DDS: nothing lost, nothing changed.

The test starts a subscriber and a publisher as two separate processes (this file run as a
script), each under ``timeout`` with LOCALHOST discovery and the test's own domain id. The
publisher sends 50 blocks of 750 samples x 3 channels (float64, seeded random data with NaN, +-inf,
-0.0, subnormals and extremes mixed in) with a continuous ``first_sample_index``; the subscriber
writes what it received to a file. The test regenerates the blocks from the seed and checks every
block arrived once, in order, with its index, stamp, layout, names and units, and the samples
bit-identical (bytes compared, so NaN payloads and the sign of zero count too).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.live

N_BLOCKS = 50
N_SAMPLES = 750
CHANNEL_NAMES = ['theta_1', 'bearing_1_force_x', 'accel_housing_1']
UNITS = ['rad', 'N', 'm/s^2']
SAMPLE_RATE_HZ = 75_000.0  # the paper's output sample rate
SEED = 20261214
FIRST_INDEX = 2**40 + 17  # well above 2^32: a uint32 on the way would truncate it


def make_blocks() -> list[np.ndarray]:
    """The test blocks, each (N_SAMPLES, n_channels) float64, regenerated from SEED."""
    rng = np.random.default_rng(SEED)
    blocks = [rng.standard_normal((N_SAMPLES, len(CHANNEL_NAMES))) * 10.0 ** rng.integers(-9, 6)
              for _ in range(N_BLOCKS)]
    special = np.array([np.nan, np.inf, -np.inf, -0.0, 5e-324, np.finfo(np.float64).max,
                        np.finfo(np.float64).tiny, -1.0 / 3.0, 1e-300])
    blocks[0].flat[:special.size] = special
    blocks[-1].flat[-special.size:] = special[::-1]
    return blocks


def block_stamp(first_sample_index: int) -> tuple[int, int]:
    """Header stamp (sec, nanosec) of a block: sim time of its first sample, index / fs."""
    total_ns = first_sample_index * 1_000_000_000 // int(SAMPLE_RATE_HZ)
    return total_ns // 1_000_000_000, total_ns % 1_000_000_000


def _qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=N_BLOCKS,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def run_publisher(topic: str, wait_s: float) -> int:
    """Publish the blocks once a subscriber matched; stay until it leaves (none left in flight)."""
    import array

    import rclpy
    from gear_msgs.msg import SignalBlock

    rclpy.init()
    node = rclpy.create_node('workspace_test_publisher')
    publisher = node.create_publisher(SignalBlock, topic, _qos())
    deadline = time.monotonic() + wait_s
    while publisher.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            print('publisher: no subscriber matched', file=sys.stderr)
            return 3
        rclpy.spin_once(node, timeout_sec=0.05)
    index = FIRST_INDEX
    for block in make_blocks():
        msg = SignalBlock()
        msg.header.stamp.sec, msg.header.stamp.nanosec = block_stamp(index)
        msg.header.frame_id = 'workspace_test'
        msg.sample_rate_hz = SAMPLE_RATE_HZ
        msg.first_sample_index = index
        msg.n_samples = block.shape[0]
        msg.channel_names = list(CHANNEL_NAMES)
        msg.units = list(UNITS)
        # array.array of typecode 'd' skips rosidl's per-element check (about 5 us, not 0.5 ms).
        msg.data = array.array('d', np.ascontiguousarray(block, dtype=np.float64).tobytes())
        publisher.publish(msg)
        index += block.shape[0]
        time.sleep(0.002)
    while publisher.get_subscription_count() > 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    print(f'publisher: sent {N_BLOCKS} blocks')
    return 0


def run_subscriber(topic: str, output: Path, wait_s: float) -> int:
    """Receive blocks until N_BLOCKS arrived (or ``wait_s`` passed); write them to ``output``."""
    import rclpy
    from gear_msgs.msg import SignalBlock

    received = []

    def on_block(msg):
        received.append({
            'stamp': [msg.header.stamp.sec, msg.header.stamp.nanosec],
            'frame_id': msg.header.frame_id,
            'sample_rate_hz': msg.sample_rate_hz,
            'first_sample_index': msg.first_sample_index,
            'n_samples': msg.n_samples,
            'channel_names': list(msg.channel_names),
            'units': list(msg.units),
            'data_hex': np.frombuffer(msg.data, dtype=np.float64).tobytes().hex(),
            'data_type': type(msg.data).__name__,
        })

    rclpy.init()
    node = rclpy.create_node('workspace_test_subscriber')
    node.create_subscription(SignalBlock, topic, on_block, _qos())
    deadline = time.monotonic() + wait_s
    while len(received) < N_BLOCKS and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    output.write_text(json.dumps(received))
    print(f'subscriber: received {len(received)} blocks')
    return 0


def test_signal_block_crosses_processes_bit_identical(ros_processes, ros_domain_id, tmp_path):
    topic = f'/workspace_test_{ros_domain_id}_{tmp_path.name}/signal_block'.replace('-', '_')
    output = tmp_path / 'received.json'
    script = Path(__file__).resolve()
    # Hang guards only: the subscriber stops when all blocks are in, the publisher when the
    # subscriber has left, so a healthy run takes seconds. Limits of 40 / 60 s were too tight
    # for a machine with two CPU-bound processes beside the suite (the subscriber was still
    # running at 60 s and was killed: fresh-clone CI, 2026-12-16).
    subscriber = ros_processes.start(
        [sys.executable, script, 'subscribe', '--topic', topic, '--output', output,
         '--wait-s', 240], timeout_s=300)
    publisher = ros_processes.start(
        [sys.executable, script, 'publish', '--topic', topic, '--wait-s', 240], timeout_s=300)
    sub_out, sub_err = subscriber.communicate(timeout=330)
    pub_out, pub_err = publisher.communicate(timeout=330)
    assert subscriber.returncode == 0, sub_out + sub_err
    assert publisher.returncode == 0, pub_out + pub_err

    received = json.loads(output.read_text())
    assert len(received) == N_BLOCKS, sub_out + sub_err + pub_out + pub_err
    expected_index = FIRST_INDEX
    for number, (msg, block) in enumerate(zip(received, make_blocks())):
        assert msg['first_sample_index'] == expected_index, f'gap before block {number}'
        assert msg['stamp'] == list(block_stamp(expected_index))
        assert msg['n_samples'] == N_SAMPLES
        assert msg['sample_rate_hz'] == SAMPLE_RATE_HZ
        assert msg['channel_names'] == CHANNEL_NAMES
        assert msg['units'] == UNITS
        assert msg['frame_id'] == 'workspace_test'
        assert msg['data_type'] == 'array'  # rclpy hands float64[] back as array.array('d')
        data = bytes.fromhex(msg['data_hex'])
        assert len(data) == N_SAMPLES * len(CHANNEL_NAMES) * 8
        assert data == block.tobytes(), f'samples of block {number} differ'
        # Sample-major layout: data[i * n_channels + c] is sample i of channel c.
        flat = np.frombuffer(data, dtype=np.float64)
        assert flat[5 * len(CHANNEL_NAMES) + 2].tobytes() == block[5, 2].tobytes()
        expected_index += N_SAMPLES


def main() -> int:
    """Run one side of the test: ``publish`` or ``subscribe``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('role', choices=('publish', 'subscribe'))
    parser.add_argument('--topic', required=True)
    parser.add_argument('--output', type=Path)
    parser.add_argument('--wait-s', type=float, default=30.0)
    args = parser.parse_args()
    if args.role == 'publish':
        return run_publisher(args.topic, args.wait_s)
    return run_subscriber(args.topic, args.output, args.wait_s)


if __name__ == '__main__':
    sys.exit(main())
