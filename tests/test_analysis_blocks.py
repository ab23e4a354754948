"""The one block -> RigSignals adapter (:mod:`gear_analysis.io.blocks`), without ROS or a bag.

Inputs are small arrays whose every value is known (sample number, channel number), so each
expected value is the index arithmetic of the alignment: a sample is kept when every used topic
has it, and kept samples carry their own values.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gear_analysis.errors import AnalysisError, MissingTopicError
from gear_analysis.io.blocks import (TopicSamples, block_tach, block_topics, rig_signals,
                                     rig_signals_from_block)
from gear_rig.contract import channels

FS = 1000.0


def _topic(topic, index, names, units=None, start=0.0, fs=FS):
    """Samples ``100 * channel + sample index`` (float), so every value names its place."""
    index = np.asarray(index, dtype=np.int64)
    data = np.column_stack([100.0 * c + index for c in range(len(names))]) if names else \
        np.empty((index.size, 0))
    return TopicSamples(topic=topic, fs_hz=fs, sample_index=index, data=data,
                        channel_names=tuple(names),
                        units=tuple(units) if units is not None else ('1',) * len(names),
                        start_time_s=start)


def test_channels_are_aligned_on_the_samples_every_used_topic_has():
    enc = _topic(channels.ENCODERS_TOPIC, range(0, 10), channels.ENCODER_CHANNELS, start=2.0)
    te = _topic(channels.TRANSMISSION_ERROR_TOPIC, [1, 2, 3, 4, 5, 6, 7, 8, 9],
                channels.TRANSMISSION_ERROR_CHANNELS)
    # a gap at 5-6 in the bearing forces, the accelerometers start at 2
    bf = _topic(channels.BEARING_FORCES_TOPIC, [0, 1, 2, 3, 4, 7, 8, 9],
                channels.BEARING_FORCE_CHANNELS, units=channels.BEARING_FORCE_UNITS)
    acc = _topic(channels.ACCELEROMETERS_TOPIC, range(2, 10), channels.ACCELEROMETER_CHANNELS)
    topics = {t.topic: t for t in (enc, te, bf, acc)}
    sig = rig_signals(topics, lte=f'{channels.TRANSMISSION_ERROR_TOPIC}:lte',
                      vibration=f'{channels.BEARING_FORCES_TOPIC}:1b1_loa',
                      output_torque_n_m=20.0, input_speed_rad_s=-50.0)
    kept = [2, 3, 4, 7, 8, 9]
    assert sig.sample_index.tolist() == kept
    assert sig.theta_1_rad.tolist() == kept                       # channel 0 of the encoders
    assert sig.theta_2_rad.tolist() == [100.0 + k for k in kept]  # channel 1
    assert sig.lte_rad.tolist() == [float(k) for k in kept]       # 'lte' is channel 0
    assert sig.vibration.tolist() == [200.0 + k for k in kept]    # '1b1_loa' is channel 2
    assert sig.vibration_unit == 'N'
    assert sig.vibration_name == f'{channels.BEARING_FORCES_TOPIC}:1b1_loa'
    assert sig.lte_name == f'{channels.TRANSMISSION_ERROR_TOPIC}:lte'
    assert sig.accelerometer_names == channels.ACCELEROMETER_CHANNELS[:-1]
    assert sig.accelerometers.shape == (len(kept), 8)
    assert sig.accelerometers[:, 3].tolist() == [300.0 + k for k in kept]
    # 'clipped' is the 9th channel (index 8): its values, as integers
    assert sig.accelerometer_clip_flags.tolist() == [800 + k for k in kept]
    assert sig.accelerometer_clip_flags.dtype == np.int64
    # the first kept sample is 2 samples after the encoders' first: 2 ms later
    assert sig.start_time_s == pytest.approx(2.0 + 2 / FS, abs=1e-12)
    assert (sig.output_torque_n_m, sig.input_speed_rad_s) == (20.0, -50.0)


def test_topics_with_the_same_samples_are_taken_as_they_are():
    index = range(5, 12)
    enc = _topic(channels.ENCODERS_TOPIC, index, channels.ENCODER_CHANNELS)
    acc = _topic(channels.ACCELEROMETERS_TOPIC, index, ('1b1_x', '1b1_y'))   # no clip channel
    sig = rig_signals({enc.topic: enc, acc.topic: acc})
    assert sig.sample_index.tolist() == list(index)
    assert sig.accelerometer_names == ('1b1_x', '1b1_y')
    assert sig.accelerometer_clip_flags is None
    assert sig.lte_rad is None and sig.vibration is None and sig.vibration_name == ''
    assert math.isnan(sig.output_torque_n_m) and sig.tach == {}


def test_missing_or_mismatched_channels_are_named():
    enc = _topic(channels.ENCODERS_TOPIC, range(10), channels.ENCODER_CHANNELS)
    bf = _topic(channels.BEARING_FORCES_TOPIC, range(10), channels.BEARING_FORCE_CHANNELS,
                fs=2 * FS)
    slow_acc = _topic(channels.ACCELEROMETERS_TOPIC, range(10), ('1b1_x',), fs=2 * FS)
    topics = {t.topic: t for t in (enc, bf, slow_acc)}
    with pytest.raises(MissingTopicError, match='no channel'):
        rig_signals(topics, vibration=f'{channels.BEARING_FORCES_TOPIC}:nope')
    with pytest.raises(AnalysisError, match='sampled at 2000.0 Hz'):
        rig_signals(topics, vibration=f'{channels.BEARING_FORCES_TOPIC}:1b1_x')
    # accelerometers at another rate are left out (as offline), not an error
    assert rig_signals(topics).accelerometers is None
    with pytest.raises(MissingTopicError, match='no /gear_rig/encoders'):
        rig_signals({bf.topic: bf})
    no_theta = _topic(channels.ENCODERS_TOPIC, range(10), ('theta_1',))
    with pytest.raises(MissingTopicError, match="no channel 'theta_2'"):
        rig_signals({no_theta.topic: no_theta})


def test_a_simulator_block_through_its_public_attributes():
    from gear_sim.dynamics.measurement import TachBlock
    from gear_sim.dynamics.stepper import RigBlock, Signal

    n, first = 6, 300
    sig = {t: Signal(names, units, np.arange(n * len(names), dtype=float).reshape(n, len(names)))
           for t, (names, units) in channels.topic_channels(3).items()}
    tach = (TachBlock('input', 7, 0.3, 0.306, 1e-7, np.array([0.301, 0.305])),)
    block = RigBlock(first_sample_index=first, start_time_s=0.3, sample_rate_hz=FS,
                     signals=sig, tach=tach)
    topics = block_topics(block)
    assert set(topics) == set(channels.BLOCK_TOPICS)
    assert topics[channels.ENCODERS_TOPIC].sample_index.tolist() == list(range(300, 306))
    assert topics[channels.ENCODERS_TOPIC].units == channels.ENCODER_UNITS
    times, index = block_tach(block)['input']
    assert times.tolist() == [0.301, 0.305] and index.tolist() == [7, 8]
    out = rig_signals_from_block(block, output_torque_n_m=10.0, input_speed_rad_s=5.0)
    enc = sig[channels.ENCODERS_TOPIC].data
    np.testing.assert_array_equal(out.theta_1_rad, enc[:, 0])
    np.testing.assert_array_equal(out.theta_2_rad, enc[:, 1])
    acc = sig[channels.ACCELEROMETERS_TOPIC].data
    np.testing.assert_array_equal(out.accelerometers, acc[:, :8])
    np.testing.assert_array_equal(out.accelerometer_clip_flags, acc[:, 8].astype(np.int64))
    assert out.start_time_s == 0.3 and out.tach['input'][1].tolist() == [7, 8]
    assert out.encoder_name == channels.ENCODERS_TOPIC and out.output_torque_n_m == 10.0
