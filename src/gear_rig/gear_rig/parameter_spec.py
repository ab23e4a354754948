"""A node parameter as data (plain Python, no rclpy): what the nodes' parameter tables hold.

The tables (:data:`gear_analysis.ros.parameters.ANALYZER_PARAMETERS`,
:data:`gear_sim.ros.parameters.SIMULATOR_PARAMETERS`) are rows of :class:`ParameterSpec`;
:func:`gear_rig.node_support.declare_spec` declares one on a node.
"""
from __future__ import annotations

from typing import NamedTuple


class ParameterSpec(NamedTuple):
    """One parameter of a node.

    Name, default (its type fixes the ROS type; a list with ``array_of=str`` for a string
    array), description with the unit, inclusive range for numbers (None: none), and whether it
    is read-only (set at start only).
    """

    name: str
    default: object
    description: str
    low: float | int | None = None
    high: float | int | None = None
    read_only: bool = True
    array_of: type | None = None
