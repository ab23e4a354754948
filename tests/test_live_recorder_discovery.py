"""A discovered topic whose type the bag cannot hold is skipped, and the recorder goes on.

In process: one node publishes two topics, the recorder resolves both types by discovery, but
its typestore knows only one of them. Before the fix the unknown type raised out of the
discovery timer and ended the recorder.
"""
from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.live

pytest.importorskip('rosbags')
pytest.importorskip('gear_sim.ros.recorder_node')

#: hang guard of each wait (discovery, then three messages recorded); each loop ends at its event
#: (20 s before, a guess), so only a broken recorder waits it out
HANG_GUARD_S = 120.0


def test_unrecordable_discovered_type_is_skipped(tmp_path, ros_domain_id):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from std_msgs.msg import Int32, String

    from gear_sim.ros.recorder_node import BagRecorder

    full = get_typestore(Stores.ROS2_JAZZY)
    store = get_typestore(Stores.EMPTY)
    store.register({'std_msgs/msg/String': full.fielddefs['std_msgs/msg/String']})

    rclpy.init()
    try:
        talker = rclpy.create_node('recorder_discovery_talker')
        pub_s = talker.create_publisher(String, '/chatter', 10)
        pub_i = talker.create_publisher(Int32, '/numbers', 10)
        rec = BagRecorder(tmp_path / 'bag', {'/chatter': None, '/numbers': None}, store)
        executor = SingleThreadedExecutor()
        executor.add_node(rec)
        t_end = time.monotonic() + HANG_GUARD_S
        while rec.missing_topics and time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.1)
        assert not rec.missing_topics
        assert list(rec.unrecordable) == ['/numbers']
        assert 'std_msgs/msg/Int32' in rec.unrecordable['/numbers']
        t_end = time.monotonic() + HANG_GUARD_S
        while rec.counts['/chatter'] < 3 and time.monotonic() < t_end:
            pub_s.publish(String(data='hello'))
            pub_i.publish(Int32(data=1))
            executor.spin_once(timeout_sec=0.1)
        assert rec.counts['/chatter'] >= 3
        rec.close()
        rec.destroy_node()
        talker.destroy_node()
    finally:
        rclpy.try_shutdown()
    with AnyReader([tmp_path / 'bag']) as reader:
        assert [c.topic for c in reader.connections] == ['/chatter']
