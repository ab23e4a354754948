"""Flow control of the lossless path: a reader that takes nothing holds the writer back, boundedly.

Two processes in the test's ROS domain, both with the rig's middleware profiles
(:func:`gear_rig.node_support.bound_middleware_queues`): a publisher on the rig's encoder topic
with the block QoS (RELIABLE, KEEP_ALL) and a subscriber with the recorder's QoS (RELIABLE,
KEEP_ALL) that never spins, i.e. never takes a sample. Expected (DDS semantics, see
:mod:`gear_rig.contract.qos`): the reader acknowledges while its history has room
(:data:`STREAM_QUEUE_SAMPLES`), the writer then keeps the unacknowledged ones up to the same limit,
and the next publish fails ("cannot publish data") instead of the histories growing: exactly
``2 * STREAM_QUEUE_SAMPLES`` publishes succeed. Without the profiles Fast DDS would queue up to
5000 samples per side (its default ``max_samples``), over 1 GB per process for the rig's blocks.
"""
from __future__ import annotations

import os
import sys
import textwrap
from pathlib import Path


REPO = Path(__file__).resolve().parents[1]

SIDE = textwrap.dedent("""
    import sys, time
    from gear_rig.node_support import bound_middleware_queues
    bound_middleware_queues([])
    import rclpy
    from std_msgs.msg import ByteMultiArray
    from gear_rig.contract import channels, qos
    rclpy.init()
    node = rclpy.create_node('flow_' + sys.argv[1])
    if sys.argv[1] == 'reader':
        node.create_subscription(ByteMultiArray, channels.ENCODERS, lambda m: None,
                                 qos.lossless_reader_qos())
        print('ready', flush=True)
        time.sleep(float(sys.argv[2]))      # never spins: never takes a sample
    else:
        pub = node.create_publisher(ByteMultiArray, channels.ENCODERS, qos.block_qos())
        while pub.get_subscription_count() < 1:
            time.sleep(0.05)
        msg = ByteMultiArray(data=[b'x'] * 100)
        n = 0
        while n < 10000:
            try:
                pub.publish(msg)
            except Exception:
                break
            n += 1
        print(n, flush=True)
""")


def test_a_reader_that_takes_nothing_stops_the_writer_after_bounded_queues(ros_processes,
                                                                           ros_env):
    from gear_rig.node_support import STREAM_QUEUE_SAMPLES

    env = dict(ros_env)
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO / 'src/gear_rig'),
                                         env.get('PYTHONPATH', '')])
    # hang guards: the reader must outlive the writer's start and its blocked publish (it is
    # terminated as soon as the writer is done; was 120 s), so only a hung writer waits it out
    reader = ros_processes.start([sys.executable, '-c', SIDE, 'reader', '600'], timeout_s=630,
                                 env=env)
    assert reader.stdout.readline().strip() == 'ready'
    writer = ros_processes.start([sys.executable, '-c', SIDE, 'writer'], timeout_s=540, env=env)
    out, err = writer.communicate(timeout=550)
    reader.terminate()      # timeout(1) forwards it
    reader.communicate(timeout=30)
    assert writer.returncode == 0, err
    assert int(out.split()[-1]) == 2 * STREAM_QUEUE_SAMPLES


def test_profiles_name_the_stream_topics_of_the_namespace():
    from gear_rig.node_support import middleware_profiles_xml, namespace_from_args

    assert namespace_from_args(['x', '--ros-args', '-r', '__ns:=/rig2']) == '/rig2'
    xml = middleware_profiles_xml('/rig2', samples=7)
    for name in ('/rig2/gear_rig/encoders', '/rig2/gear_rig/accelerometers', '/rig2/clock'):
        assert f'<data_writer profile_name="{name}">' in xml
        assert f'<data_reader profile_name="{name}">' in xml
    assert '<max_samples>7</max_samples>' in xml
    # writers heartbeat every 50 ms (Fast DDS: 3 s), so a lost sample is repaired within blocks
    hb = ('<times><heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>'
          '</times>')
    assert xml.count(hb) == xml.count('<data_writer ') > 0
    # the latched ground truth: the heartbeat, no resource limits (it keeps its own depth)
    gt = '<data_writer profile_name="/rig2/gear_rig/ground_truth">'
    assert gt + hb + '</data_writer>' in xml
    assert '<data_reader profile_name="/rig2/gear_rig/ground_truth">' not in xml
    assert xml.count('<data_reader ') == xml.count('<data_writer ') - 2


def test_profiles_files_of_ended_processes_are_removed_and_live_ones_kept(tmp_path):
    """A node killed by SIGKILL leaves its profiles file; the next node start removes it."""
    import subprocess

    from gear_rig.node_support import PROFILES_PREFIX, remove_stale_profiles

    ended = subprocess.Popen([sys.executable, '-c', 'pass'])
    ended.wait()                       # its pid is free now (not reused within this test)
    stale = tmp_path / f'{PROFILES_PREFIX}{ended.pid}_abc.xml'
    live = tmp_path / f'{PROFILES_PREFIX}{os.getpid()}_def.xml'
    other = tmp_path / f'{PROFILES_PREFIX}old.xml'          # no pid in the name: not ours to judge
    for path in (stale, live, other):
        path.write_text('<dds/>')
    assert remove_stale_profiles(tmp_path) == [stale]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, other.name])
