"""The simulator's stop finishes the block in flight while a lossless reader is behind.

Issue 11 (10-min soak at real_time_factor 0, 2026-12-16): a recorder still draining its
backlog at the stop made the simulator give up the block's last ``/clock`` tick at once
("unpublished at stop 1", "not every reader acknowledged"). Set-up, all real processes in the
test's ROS domain: the simulator node at real_time_factor 0 and a reader with the recorder's
QoS (RELIABLE + KEEP_ALL, the rig's bounded middleware queues) on the encoders and ``/clock``
that takes nothing until told to. Its history fills, the writer's fills, and the simulator
retries (``publish_retries`` > 0 on /diagnostics). Then, in this order: SIGINT to the simulator;
its ``stopping`` log line on /rosout (it is inside ``stop``, blocked on a publish); only then
does the reader start taking. Expected (docs/live_rig.md, "Flow control" 1): the block in flight
is published whole, nothing is given up (``unpublished at stop 0``), no topic is reported
unacknowledged, the node exits 0, and the reader got exactly the encoder blocks the simulator
reports published (it matched before the first block: ``start_when_matched`` 1).
"""
from __future__ import annotations

import re
import signal
import sys
import textwrap
import time
from pathlib import Path

import pytest
from live_support import rig_env

pytestmark = pytest.mark.live

pytest.importorskip('gear_msgs.msg')

REPO = Path(__file__).resolve().parents[1]

READER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from gear_rig.node_support import bound_middleware_queues
    bound_middleware_queues([])
    import rclpy
    from gear_msgs.msg import SignalBlock
    from rosgraph_msgs.msg import Clock
    from gear_rig.contract import channels, qos
    go, quit_ = Path(sys.argv[1]), Path(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node('stop_test_reader')
    counts = {'enc': 0, 'clock': 0}
    def count(key):
        def cb(msg):
            counts[key] += 1
        return cb
    node.create_subscription(SignalBlock, channels.ENCODERS, count('enc'),
                             qos.lossless_reader_qos())
    node.create_subscription(Clock, channels.CLOCK, count('clock'), qos.lossless_reader_qos())
    while not go.exists():          # takes nothing: the histories fill
        time.sleep(0.05)
    while not quit_.exists():
        rclpy.spin_once(node, timeout_sec=0.05)
    for _ in range(20):             # what is still in the history
        rclpy.spin_once(node, timeout_sec=0.05)
    print(f"enc={counts['enc']} clock={counts['clock']}", flush=True)
""")


def test_the_stop_finishes_the_block_in_flight_for_a_reader_behind(ros_processes, ros_env,
                                                                   tmp_path):
    import rclpy
    from rcl_interfaces.msg import Log

    from gear_rig.contract.qos import event_qos
    from gear_rig.launcher import RigMonitor

    env = rig_env(ros_env)
    go, quit_ = tmp_path / 'go', tmp_path / 'quit'
    reader = ros_processes.start([sys.executable, '-c', READER, go, quit_], timeout_s=600,
                                 env=env)
    sim = ros_processes.start(
        [sys.executable, '-m', 'gear_sim.ros.simulator_node', '--ros-args',
         '-p', f"config_file:={REPO / 'config/scenarios/healthy.yaml'}",
         '-p', 'real_time_factor:=0.0', '-p', 'start_when_matched:=1'], timeout_s=600, env=env)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('stop_test_monitor', context=context)
    monitor = RigMonitor(node, print_diagnoses=False)
    logs: list[str] = []
    node.create_subscription(Log, '/rosout', lambda m: logs.append(f'{m.name}: {m.msg}'),
                             event_qos(200))
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def spin_until(predicate, what: str) -> None:
        t_end = time.monotonic() + 400        # hang guard: waits for an event, counts nothing
        while not predicate():
            assert time.monotonic() < t_end, f'never saw {what}: {monitor.statuses}'
            assert sim.poll() is None, sim.communicate()[1]
            executor.spin_once(timeout_sec=0.1)

    try:
        spin_until(lambda: int(monitor.status_of('gear_simulator').get('publish_retries', 0)) > 0,
                   'back-pressure')
        sim.send_signal(signal.SIGINT)
        spin_until(lambda: any(ln.startswith('gear_simulator: stopping') for ln in logs),
                   'the stopping log line')
        go.touch()                            # the reader takes from now on
        _, err = sim.communicate(timeout=120)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    quit_.touch()
    out, rerr = reader.communicate(timeout=120)
    assert sim.returncode == 0, err
    summary = [ln for ln in err.splitlines() if 'unpublished at stop' in ln]
    assert summary, err
    assert summary[-1].endswith('unpublished at stop 0'), summary[-1]
    assert 'not every reader acknowledged' not in err, err
    published = int(re.search(r'/gear_rig/encoders=(\d+)', summary[-1]).group(1))
    got = dict(kv.split('=') for kv in out.split())
    assert int(got['enc']) == published, (out, summary[-1])
