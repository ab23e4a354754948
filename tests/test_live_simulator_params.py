"""The simulator node's parameters, in process (paused: the stream thread publishes nothing).

What the node accepts is applied, what the stepper would refuse is refused in the parameter
callback itself (one validation: the stepper's own checks), and integers are accepted for the
double parameters, at start-up and at set time (issue 11: ``-p torque:=80`` and ``param set
torque 80`` were refused with "expected DOUBLE got INTEGER"; ``torque 1000.0001`` was answered
"successful" and then ignored). Ranges: ``gear_sim.params.OperatingParams`` (torque [0, 1000] N m,
speed [-2000, 2000] rad/s); rclpy's own range check lets 1000.0001 through (relative tolerance
1e-6 at the edge), the stepper does not.
"""
from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = pytest.mark.live

pytest.importorskip('gear_msgs.msg')
pytest.importorskip('gear_sim.dynamics.stepper')

REPO = Path(__file__).resolve().parents[1]
TORQUE = 'operating.output_torque_n_m'
SPEED = 'operating.input_speed_rad_s'


@pytest.fixture
def simulator(ros_domain_id, tmp_path, monkeypatch):
    import rclpy

    from gear_sim.ros.simulator_node import SimulatorNode

    # from a folder that is not the repository: the relative config must still be found
    monkeypatch.chdir(tmp_path)
    context = rclpy.Context()
    rclpy.init(context=context, args=['simulator', '--ros-args',
                                      '-p', 'config_file:=config/table1_rig.yaml',
                                      '-p', 'start_paused:=true',
                                      '-p', f'{TORQUE}:=80',        # an integer, at start-up
                                      '-p', 'real_time_factor:=2'])
    node = SimulatorNode(context=context)
    node.configure()
    yield node
    node.stop()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_integers_accepted_for_doubles_at_start_and_set(simulator):
    from rclpy.parameter import Parameter

    assert simulator.get_parameter(TORQUE).value == 80.0
    assert simulator.get_parameter('real_time_factor').value == 2.0
    assert simulator.stepper.output_torque_n_m == 80.0          # applied, not only stored
    res = simulator.set_parameters([Parameter(TORQUE, value=90)])[0]
    assert res.successful, res.reason
    assert simulator.get_parameter(TORQUE).type_ == Parameter.Type.DOUBLE
    assert simulator.stepper.output_torque_n_m == 90.0


@pytest.mark.parametrize('name, value, reason', [
    (TORQUE, 1000.0001, 'out of range [0, 1000]'),
    (SPEED, -2000.0001, 'out of range [-2000, 2000]'),
])
def test_a_value_the_stepper_refuses_is_refused_at_set_time(simulator, name, value, reason):
    from rclpy.parameter import Parameter

    before = simulator.get_parameter(name).value
    stepper_before = (simulator.stepper.output_torque_n_m, simulator.stepper.input_speed_rad_s)
    res = simulator.set_parameters([Parameter(name, value=value)])[0]
    assert not res.successful and reason in res.reason, res.reason
    assert simulator.get_parameter(name).value == before
    assert (simulator.stepper.output_torque_n_m,
            simulator.stepper.input_speed_rad_s) == stepper_before


def test_reversal_through_zero_speed_is_refused(simulator):
    from rclpy.parameter import Parameter

    assert simulator.get_parameter(SPEED).value < 0.0
    simulator.stepper.advance(16)   # mid-run (at sample 0 the stepper restarts instead)
    assert simulator.set_parameters([Parameter(SPEED, value=0.0)])[0].successful
    # from speed 0 the direction is still the one it ran in: +50 reverses it
    res = simulator.set_parameters([Parameter(SPEED, value=50.0)])[0]
    assert not res.successful and 'reversing' in res.reason
    assert simulator.get_parameter(SPEED).value == 0.0
    assert simulator.set_parameters([Parameter(SPEED, value=-50.0)])[0].successful
    assert simulator.stepper.input_speed_rad_s == -50.0


def test_config_not_found_is_a_start_up_error_naming_the_places(ros_domain_id, tmp_path,
                                                                monkeypatch):
    import rclpy

    from gear_sim.ros.simulator_node import SimulatorNode

    monkeypatch.chdir(tmp_path)
    context = rclpy.Context()
    rclpy.init(context=context, args=['simulator', '--ros-args',
                                      '-p', 'config_file:=config/nope.yaml'])
    node = SimulatorNode(context=context)
    try:
        with pytest.raises(FileNotFoundError, match='nope.yaml not found; looked in'):
            node.configure()
    finally:
        node.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
