"""Rig data -> ROS messages for the simulator node (rclpy message classes, no node logic)."""
from __future__ import annotations

import array

import numpy as np

from gear_rig.contract.stamps import time_msg


def signal_block_msg(block, topic: str, *, stamp_s: float, frame_id: str):
    """``gear_msgs/SignalBlock`` of one topic of a :class:`~gear_sim.dynamics.stepper.RigBlock`.

    ``topic`` is the key of ``block.signals`` (the root-namespace name of
    :mod:`gear_rig.contract.channels`); ``stamp_s`` the simulated time of the first sample on the
    node's monotonic clock [s]. ``data`` is filled from an ``array.array('d')`` (rclpy checks a
    list or a NumPy array element by element in Python, milliseconds per block; an
    ``array.array`` of the right typecode not); ``data_f32`` stays empty.
    """
    from gear_msgs.msg import SignalBlock

    sig = block.signals[topic]
    data = np.ascontiguousarray(sig.data, dtype=np.float64)
    msg = SignalBlock()
    msg.header.stamp = time_msg(stamp_s)
    msg.header.frame_id = frame_id
    msg.sample_rate_hz = float(block.sample_rate_hz)
    msg.first_sample_index = int(block.first_sample_index)
    msg.n_samples = int(data.shape[0])
    msg.channel_names = list(sig.channel_names)
    msg.units = list(sig.units)
    values = array.array('d')
    values.frombytes(data.tobytes())
    msg.data = values
    return msg


def tach_pulses_msg(tb, *, offset_s: float, frame_id: str):
    """``gear_msgs/TachPulses`` of one shaft's pulses of a block (a measurement ``TachBlock``).

    The stepper counts time from its own sample 0; ``offset_s`` [s] moves the interval, the
    pulse times and the stamp (= interval end) onto the node's monotonic clock, the clock of
    the SignalBlock stamps (it grows by the stepper time at each ``~/reset``). Field mapping as
    :func:`gear_sim.io.bag_writer.tach_pulses_msg`.
    """
    from gear_msgs.msg import TachPulses

    msg = TachPulses()
    msg.header.stamp = time_msg(offset_s + float(tb.interval_end_s))
    msg.header.frame_id = frame_id
    msg.shaft = str(tb.shaft)
    msg.first_pulse_index = int(tb.first_pulse_index)
    msg.interval_start_s = offset_s + float(tb.interval_start_s)
    msg.interval_end_s = offset_s + float(tb.interval_end_s)
    msg.timer_resolution_s = float(tb.timer_resolution_s)
    times = array.array('d')
    times.frombytes((np.asarray(tb.pulse_times_s, dtype=np.float64) + offset_s).tobytes())
    msg.pulse_times_s = times
    return msg


def clock_msg(t_s: float):
    """``rosgraph_msgs/Clock`` of simulated time ``t_s`` [s]."""
    from rosgraph_msgs.msg import Clock

    return Clock(clock=time_msg(t_s))

