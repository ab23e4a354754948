"""Simulated time [s] <-> ``builtin_interfaces/Time`` (``sec``, ``nanosec``), for both sides.

Times are non-negative simulated seconds since the stream started; nanoseconds are rounded, so a
time written and read back differs by at most 0.5 ns.
"""
from __future__ import annotations


def split_time(t_s: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a time [s] (negative times clamp to 0, nanoseconds rounded)."""
    total = max(0, int(round(float(t_s) * 1e9)))
    return total // 1_000_000_000, total % 1_000_000_000


def stamp_to_s(stamp) -> float:
    """Seconds [s] of any object with ``sec`` and ``nanosec`` (rclpy or rosbags message)."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def time_msg(t_s: float, time_type=None):
    """A ``builtin_interfaces/Time`` of ``t_s`` [s].

    ``time_type`` is the class to build (a rosbags typestore's type); by default the rclpy
    message class, imported here so that this module itself never needs rclpy.
    """
    if time_type is None:
        from builtin_interfaces.msg import Time as time_type
    sec, nanosec = split_time(t_s)
    return time_type(sec=sec, nanosec=nanosec)
