"""The simulator node's parameter validation, in process (no streaming thread started).

A set that the stepper would refuse afterwards must be refused by the parameter service itself:
otherwise the call reports success, the parameter shows the new value and the stream ignores it.
"""
from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = pytest.mark.live

pytest.importorskip('gear_msgs.msg')
pytest.importorskip('gear_sim.dynamics.stepper')

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config/table1_rig.yaml'


@pytest.fixture
def simulator(ros_domain_id):
    import rclpy

    from gear_sim.ros.simulator_node import SimulatorNode

    context = rclpy.Context()
    rclpy.init(context=context, args=['simulator', '--ros-args', '-p',
                                      f'config_file:={CONFIG}', '-p', 'start_paused:=true'])
    node = SimulatorNode(context=context)
    yield node
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_reversal_through_zero_speed_is_rejected(simulator):
    from rclpy.parameter import Parameter

    assert simulator.get_parameter('speed').value < 0.0      # Table 1: clockwise
    assert simulator.set_parameters([Parameter('speed', value=0.0)])[0].successful
    res = simulator.set_parameters([Parameter('speed', value=50.0)])[0]
    assert not res.successful and 'reverses the rotation' in res.reason
    assert simulator.get_parameter('speed').value == 0.0
    assert simulator.set_parameters([Parameter('speed', value=-50.0)])[0].successful
