"""The analysis node rejects bad input with a reason instead of raising out of its callbacks.

An exception escaping a subscription callback ends ``spin_once`` and with it the node, so every
malformed block or ground truth must be counted and reported (``n_malformed``, ``last_error``)
and leave the node's state as it was. In-process: the callbacks are called directly.
"""
from __future__ import annotations

import array
import math

import pytest

pytestmark = pytest.mark.live

pytest.importorskip('gear_msgs.msg')
pytest.importorskip('gear_analysis.ros.analyzer_node')

ENCODERS = 'gear_rig/encoders'   # the analyser's default (relative) encoder topic


@pytest.fixture
def analyzer(ros_domain_id):
    import rclpy

    from gear_analysis.ros.analyzer_node import AnalyzerNode

    context = rclpy.Context()
    rclpy.init(context=context)
    node = AnalyzerNode(context=context)
    node.configure()
    yield node
    node.stop()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _block(*, fs=75000.0, n=10, names=('theta_1', 'theta_2', 'theta_out'), data=None, first=0):
    from gear_msgs.msg import SignalBlock

    msg = SignalBlock()
    msg.sample_rate_hz = fs
    msg.n_samples = n
    msg.first_sample_index = first
    msg.channel_names = list(names)
    msg.units = ['rad'] * len(names)
    msg.data = array.array('d', [0.0] * (n * len(names)) if data is None else data)
    return msg


@pytest.mark.parametrize('kwargs, reason', [
    ({'fs': 0.0}, 'sample_rate_hz'),
    ({'fs': math.nan}, 'sample_rate_hz'),
    ({'fs': -75000.0}, 'sample_rate_hz'),
    ({'n': 0, 'data': []}, '0 values for 0 samples'),
    ({'data': [0.0] * 27 + [math.nan, 0.0, 0.0]}, 'non-finite'),   # theta_1, last sample
    ({'data': [0.0] * 7}, '7 values for 10 samples'),
    ({'names': (), 'data': []}, '0 channels'),
    ({'names': ('theta_1',), 'data': [0.0] * 10}, 'missing'),
])
def test_malformed_block_is_rejected_with_a_reason(analyzer, kwargs, reason):
    analyzer._on_block(ENCODERS, _block(**kwargs))
    assert analyzer.n_malformed == 1
    assert reason in analyzer.last_error
    assert analyzer.windows.buffers[ENCODERS].end == -1      # nothing of it was buffered
    analyzer._on_block(ENCODERS, _block())                   # and the next good block is taken
    assert analyzer.windows.buffers[ENCODERS].end == 10


@pytest.mark.parametrize('config_yaml, reason', [
    ('gear_simulator: {ros__parameters: {gears: {n_teeth_1: abc, n_teeth_2: 28, '
     'module_m: 0.003175, pressure_angle_rad: 0.349}}}', 'not numeric'),
    ('gear_simulator: {ros__parameters: {gears: {n_teeth_1: -5, n_teeth_2: 28, '
     'module_m: 0.003175, pressure_angle_rad: 0.349}}}', 'must be positive integers'),
    ('gear_simulator: {ros__parameters: {gears: {n_teeth_1: 28, n_teeth_2: 28, '
     'module_m: .nan, pressure_angle_rad: 0.349}}}', 'must be finite and > 0'),
    ('x: {ros__parameters: {gears: [1, 2]}}', 'no gears section'),
    ('gear_simulator: {ros__parameters: {gears: {n_teeth_1: 28, n_teeth_2: 28}}}',
     'lacks gears.module_m'),
])
def test_malformed_ground_truth_is_rejected_with_a_reason(analyzer, config_yaml, reason):
    from gear_msgs.msg import GroundTruth

    msg = GroundTruth(config_yaml=config_yaml, output_torque_n_m=10.0)
    analyzer._on_ground_truth(msg)
    assert analyzer.n_malformed == 1
    assert reason in analyzer.last_error
    assert analyzer.geometry is None
    assert not analyzer.windows.known_operating_point


def test_float32_blocks_are_read_and_both_fields_filled_is_rejected(analyzer):
    block = _block(data=[0.0] * 30)
    block.data = array.array('d')
    block.data_f32 = array.array('f', [0.5] * 30)
    analyzer._on_block(ENCODERS, block)
    assert analyzer.n_malformed == 0
    assert analyzer.windows.buffers[ENCODERS].take(0, 10)[0, 0] == 0.5   # exact in float32
    both = _block(first=10)
    both.data_f32 = array.array('f', [0.5] * 30)
    analyzer._on_block(ENCODERS, both)
    assert analyzer.n_malformed == 1 and 'both data and data_f32' in analyzer.last_error
