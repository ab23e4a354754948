"""Shared helpers of the live tests (not a test module: no ``test_`` prefix).

Used by ``test_live_recorder.py``, ``test_badinput_recorder.py``, ``test_live_launch.py``,
``test_live_rig.py`` and ``test_live_simulator.py``:

* :func:`rig_env`: the ROS environment of the ``ros_env`` fixture with this checkout's three
  packages first on ``PYTHONPATH`` (the node processes run this tree's code);
* :data:`PUBLISHER`, :func:`start_block_publisher`, :func:`expected_blocks`: a publisher process
  that sends ``k`` ``gear_msgs/SignalBlock`` messages of seeded samples (reliable, waits until
  every reader acknowledged them) and the samples it sent;
* :func:`start_block_recorder`: the real ``gear_sim.ros.recorder_node`` on one block topic;
* :func:`read_bag_messages`: every message of a bag, by topic, as rosbags decodes it.
"""
from __future__ import annotations

import os
import sys
import textwrap
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
#: samples and channels per block of :data:`PUBLISHER`
N_SAMPLES = 750
N_CHANNELS = 3

# argv: k topic n_samples n_channels seed; waits for the recorder, sends, waits for the acks
PUBLISHER = textwrap.dedent("""
    import array, sys, time
    import numpy as np
    import rclpy
    from rclpy.duration import Duration
    from gear_msgs.msg import SignalBlock
    from gear_rig.contract.qos import block_qos
    k, topic, n, c, seed = (int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), int(sys.argv[4]),
                            int(sys.argv[5]))
    rclpy.init()
    node = rclpy.create_node('test_block_publisher')
    pub = node.create_publisher(SignalBlock, topic, block_qos())
    t0 = time.monotonic()
    while pub.get_subscription_count() == 0:
        if time.monotonic() - t0 > 240:     # a hang guard: the loop ends at the match
            sys.exit('recorder never matched')
        time.sleep(0.02)
    rng = np.random.default_rng(seed)
    for i in range(k):
        msg = SignalBlock(sample_rate_hz=75000.0, first_sample_index=i * n, n_samples=n,
                          channel_names=['a', 'b', 'c'][:c], units=['m'] * c)
        msg.header.stamp.sec = i
        msg.data = array.array('d', rng.standard_normal(n * c).tobytes())
        pub.publish(msg)
    ok = pub.wait_for_all_acked(Duration(seconds=240))   # returns at the last ack
    print('acked' if ok else 'NOT ACKED', flush=True)
    node.destroy_node()
    rclpy.shutdown()
""")


def rig_env(ros_env) -> dict:
    """``ros_env`` with src/gear_sim, src/gear_analysis, src/gear_rig first on PYTHONPATH."""
    env = dict(ros_env)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO / 'src/gear_sim'),
                                         str(REPO / 'src/gear_analysis'),
                                         str(REPO / 'src/gear_rig'),
                                         env.get('PYTHONPATH', '')])
    return env


def start_block_publisher(ros_processes, env, k: int, topic: str, seed: int, *,
                          timeout_s: float):
    """Start :data:`PUBLISHER` for ``k`` blocks of seed ``seed`` on ``topic``."""
    return ros_processes.start([sys.executable, '-c', PUBLISHER, k, topic, N_SAMPLES,
                                N_CHANNELS, seed], timeout_s=timeout_s, env=env)


def start_block_recorder(ros_processes, env, bag, topic: str, *extra, timeout_s: float):
    """Start the recorder node writing ``bag`` from the SignalBlock ``topic`` (+ ``extra``)."""
    return ros_processes.start(
        [sys.executable, '-m', 'gear_sim.ros.recorder_node', '--output', bag, *extra,
         '--topic', f'{topic}:gear_msgs/msg/SignalBlock'], timeout_s=timeout_s, env=env)


def expected_blocks(k: int, seed: int) -> np.ndarray:
    """The samples of the ``k`` blocks :data:`PUBLISHER` sends with ``seed``, one row each."""
    rng = np.random.default_rng(seed)
    return np.stack([rng.standard_normal(N_SAMPLES * N_CHANNELS) for _ in range(k)])


def read_bag_messages(bag: Path) -> dict[str, list]:
    """``{topic: [message, ...]}`` of a bag, in recording order (rosbags AnyReader)."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out
