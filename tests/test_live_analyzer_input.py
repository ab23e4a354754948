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


def _gears_yaml(z1, z2):
    return ('gear_simulator: {ros__parameters: {gears: {n_teeth_1: %d, n_teeth_2: %d, '
            'module_m: 0.003175, pressure_angle_rad: 0.349}}}' % (z1, z2))


def test_repeated_ground_truth_reuses_its_gearing_and_a_new_text_is_read(analyzer):
    """The gearing parsed from a ground truth's text is kept while the text repeats.

    The simulator sends the same text every second; another text is parsed again, and a bad
    one after a good one is still rejected (the kept gearing stays the one in force).
    """
    from gear_msgs.msg import GroundTruth

    analyzer._on_ground_truth(GroundTruth(config_yaml=_gears_yaml(28, 28), output_torque_n_m=10.0))
    first = analyzer.geometry
    assert (first.n_teeth_1, first.n_teeth_2) == (28, 28)
    analyzer._on_ground_truth(GroundTruth(config_yaml=_gears_yaml(28, 28), output_torque_n_m=20.0))
    assert analyzer.geometry is first and analyzer.n_malformed == 0
    analyzer._on_ground_truth(GroundTruth(config_yaml=_gears_yaml(25, 31), output_torque_n_m=20.0))
    assert (analyzer.geometry.n_teeth_1, analyzer.geometry.n_teeth_2) == (25, 31)
    bad = _gears_yaml(25, 31).replace('module_m: 0.003175', 'module_m: .nan')
    analyzer._on_ground_truth(GroundTruth(config_yaml=bad, output_torque_n_m=20.0))
    assert analyzer.n_malformed == 1 and 'must be finite and > 0' in analyzer.last_error
    assert (analyzer.geometry.n_teeth_1, analyzer.geometry.n_teeth_2) == (25, 31)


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


def _tach(*, first=0, start=0.0, end=0.01, times=(0.004,)):
    from gear_msgs.msg import TachPulses

    return TachPulses(shaft='input', first_pulse_index=first, interval_start_s=start,
                      interval_end_s=end, timer_resolution_s=1e-7,
                      pulse_times_s=array.array('d', times))


@pytest.mark.parametrize('kwargs, reason', [
    ({'times': (0.004, 0.004)}, 'strictly increasing'),
    ({'times': (math.nan,)}, 'finite'),
    ({'start': 0.01, 'end': 0.0}, 'empty'),
])
def test_malformed_tach_pulses_are_rejected_with_a_reason(analyzer, kwargs, reason):
    analyzer._on_tach('input', _tach(**kwargs))
    assert analyzer.n_malformed == 1
    assert 'tachometer input' in analyzer.last_error and reason in analyzer.last_error
    assert len(analyzer.tach.buffers['input']) == 0
    analyzer._on_tach('input', _tach())                     # the next good message is taken
    analyzer._on_tach('input', _tach(first=1, start=0.01, end=0.02, times=(0.014,)))
    times, index = analyzer.tach.buffers['input'].pulses(0.0, 0.02)
    assert times.tolist() == [0.004, 0.014] and index.tolist() == [0, 1]


def test_default_source_is_auto_and_inputs_cover_both_sources(analyzer):
    assert analyzer.source == 'auto'
    assert analyzer.windows.topics['gear_rig/accelerometers'] == (
        '1b1_x', '1b1_y', '1b2_x', '1b2_y', '2b1_x', '2b1_y', '2b2_x', '2b2_y', 'clipped')
    assert set(analyzer.tach.buffers) == {'input', 'output'}


def _node_with(params, ros_domain_id):
    import rclpy
    from rclpy.parameter import Parameter

    from gear_analysis.ros.analyzer_node import AnalyzerNode

    context = rclpy.Context()
    rclpy.init(context=context)
    node = AnalyzerNode(context=context, parameter_overrides=[Parameter(k, value=v)
                                                              for k, v in params.items()])
    return context, node


def test_source_lte_skips_the_accelerometers_and_a_bad_source_is_refused(ros_domain_id):
    import rclpy

    context, node = _node_with({'source': 'lte'}, ros_domain_id)
    try:
        node.configure()
        assert node.source == 'lte'
        assert 'gear_rig/accelerometers' not in node.windows.topics
    finally:
        node.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    context, node = _node_with({'source': 'vibes'}, ros_domain_id)
    try:
        with pytest.raises(ValueError, match='source must be one of vibration, lte, auto'):
            node.configure()
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_window_signals_split_the_clip_flags_and_pass_the_tach_pulses():
    import numpy as np

    from gear_analysis.io.blocks import rig_signals_from_window as window_signals
    from gear_analysis.stream import Window
    from gear_rig.contract.channels import ACCELEROMETER_CHANNELS

    n = 6
    cols = {('enc', 'theta_1'): np.arange(n) * 0.1, ('enc', 'theta_2'): -np.arange(n) * 0.1,
            ('te', 'lte'): np.full(n, 1e-5)}
    for j, name in enumerate(ACCELEROMETER_CHANNELS):
        cols[('acc', name)] = np.full(n, float(j))
    cols[('acc', 'clipped')] = np.array([0, 0, 4, 0, 0, 1], dtype=float)
    w = Window(first=100, end=100 + n, fs_hz=1000.0, start_stamp_s=0.1, columns=cols, epoch=0,
               output_torque_n_m=20.0, input_speed_rad_s=-104.7, skipped_before=0)
    tach = {'input': (np.array([0.1, 0.2]), np.array([3, 4]))}
    sig = window_signals(w, encoders='enc', transmission_error='te', vibration=('', ''),
                         accelerometers='acc', tach=tach)
    assert sig.sample_index.tolist() == list(range(100, 106))
    assert sig.accelerometer_names == ACCELEROMETER_CHANNELS[:-1]
    assert sig.accelerometers.shape == (n, 8)
    assert sig.accelerometers[0].tolist() == [float(j) for j in range(8)]
    assert sig.accelerometer_clip_flags.tolist() == [0, 0, 4, 0, 0, 1]
    assert sig.accelerometer_clip_flags.dtype == np.int64
    assert sig.tach['input'][1].tolist() == [3, 4]
    assert sig.lte_rad.tolist() == [1e-5] * n and sig.vibration is None
    assert sig.start_time_s == 0.1
