"""The recorder's plain parts (no rclpy): command line, topic selection, types, QoS, summary.

:func:`build_parser` and :func:`parse_topics` read the command line of
:mod:`gear_sim.ros.recorder_node`; :func:`rig_topics` is what it records of a rig in a namespace
(the block topics of a :class:`~gear_sim.io.bag_writer.BagOptions` preset, every other rig
topic always); :func:`message_class` imports a message class by its type name; :func:`bag_qos`
turns a subscription's QoS into the record stored in the bag; :func:`drain` spins until the
middleware has nothing left; :func:`summary` is the exit report.
"""
from __future__ import annotations

import argparse
import importlib
import time

from gear_rig.contract import channels

RECORDER_NODE_NAME = 'gear_recorder'
#: the first line of ``recorder --help``
DESCRIPTION = ("``recorder``: record the rig's topics into a rosbag2 MCAP bag, without "
               're-serialising.')
#: the executor must stay idle this long after a stop signal before the bag is closed [s]
DRAIN_IDLE_S = 0.3
#: give up draining after this long (a publisher that never stops) [s]
DRAIN_MAX_S = 10.0


def message_class(type_name: str) -> type:
    """Import the Python class of a ROS 2 message type name (``'gear_msgs/msg/SignalBlock'``).

    Raises
    ------
    ValueError
        If the name is not ``package/msg/Name`` or the package is not installed.
    """
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise ValueError(f'message type must be package/msg/Name, got {type_name!r}')
    try:
        module = importlib.import_module(f'{parts[0]}.msg')
        return getattr(module, parts[2])
    except (ImportError, AttributeError) as exc:
        raise ValueError(f'message type {type_name} is not installed: {exc}') from exc


def bag_qos(qos):
    """The rosbags ``Qos`` record of an rclpy ``QoSProfile`` (stored as offered_qos_profiles).

    The policies are read by their names (``KEEP_LAST``, ``RELIABLE``, ``TRANSIENT_LOCAL``), so
    this module needs no rclpy.
    """
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    zero = QosTime(0, 0)
    return Qos(
        history=QosHistory.KEEP_LAST if qos.history.name == 'KEEP_LAST'
        else QosHistory.KEEP_ALL,
        depth=qos.depth,
        reliability=QosReliability.RELIABLE if qos.reliability.name == 'RELIABLE'
        else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL
        if qos.durability.name == 'TRANSIENT_LOCAL' else QosDurability.VOLATILE,
        deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero, avoid_ros_namespace_conventions=False)


def drain(executor, recorder, *, idle_s: float = DRAIN_IDLE_S,
          max_s: float = DRAIN_MAX_S) -> None:
    """Spin until the middleware has had nothing for us for ``idle_s`` (or ``max_s`` passed) [s].

    Idle means a whole ``spin_once`` wait of ``idle_s`` without a message: the wait returns as
    soon as anything is ready, so on a starved machine a slow recorder is not mistaken for an
    idle one (a wall-clock gap between two messages would be).
    """
    t_end = time.monotonic() + max_s
    while time.monotonic() < t_end:
        before = recorder.n_received
        t0 = time.monotonic()
        executor.spin_once(timeout_sec=idle_s)
        if recorder.n_received == before and time.monotonic() - t0 >= 0.9 * idle_s:
            return


def parse_topics(specs: list[str] | None) -> dict[str, str | None] | None:
    """``['/a:std_msgs/msg/String', 'b']`` -> ``{'/a': 'std_msgs/msg/String', 'b': None}``.

    None without specs: the rig's topics (resolved in the recorder's namespace).
    """
    if not specs:
        return None
    out: dict[str, str | None] = {}
    for spec in specs:
        topic, _, type_name = spec.partition(':')
        if not topic or topic.startswith('~'):
            raise ValueError(f'topic must be a name (absolute, or relative to the namespace), '
                             f'got {topic!r}')
        out[topic] = type_name or None
    return out


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``recorder``."""
    from gear_sim.cli.simulate import add_bag_options

    parser = argparse.ArgumentParser(prog='recorder', description=DESCRIPTION)
    parser.add_argument('--output', '-o', required=True, help='bag directory to create')
    parser.add_argument('--topic', action='append', metavar='NAME[:TYPE]',
                        help='topic to record (repeatable); default: the rig topics')
    parser.add_argument('--latched', action='append', metavar='NAME', default=[],
                        help='subscribe this topic TRANSIENT_LOCAL (default: the rig ground '
                             'truth when recording the rig topics)')
    parser.add_argument('--split-size-mb', type=float, default=0.0, metavar='N',
                        help='write a folder of complete bags BAG/part_NNNNN of about N MB '
                             'each (default: one bag)')
    add_bag_options(parser, topics_default=None)     # the offline commands' options
    parser.add_argument('--quiet', action='store_true', help='no summary line on exit')
    return parser


def rig_topics(namespace: str, block_topics) -> tuple[dict, set, dict]:
    """What the recorder records of the rig in ``namespace``.

    Returns ``({topic: type name}, latched topics, {resolved block topic: root-namespace
    name})``: every rig topic (:func:`gear_rig.contract.channels.rig_topic_types`), of the block
    topics only those whose root-namespace name is in ``block_topics`` (a
    :class:`~gear_sim.io.bag_writer.BagOptions` selection), the latched ones TRANSIENT_LOCAL.
    """
    block_root = {channels.resolve(n, namespace): channels.resolve(n)
                  for n in channels.BLOCK_NAMES}
    topics = {t: ty for t, ty in channels.rig_topic_types(namespace).items()
              if t not in block_root or block_root[t] in block_topics}
    latched = {channels.resolve(n, namespace) for n in channels.latched_names()}
    return topics, latched, block_root


def summary(output: str, counts: dict, *, parts: int | None, missing: list,
            unrecordable: dict) -> tuple[str, list[str]]:
    """The exit report: one line for stdout and the warnings for stderr.

    ``parts``: bags written when split (None: one bag); ``missing``: topics that never had a
    publisher; ``unrecordable``: ``{topic: why}``.
    """
    total = sum(counts.values())
    per_topic = ', '.join(f'{t}={n}' for t, n in sorted(counts.items()))
    where = f' in {parts} parts' if parts is not None else ''
    line = f'recorder: wrote {total} messages to {output}{where} ({per_topic})'
    warnings = [f'recorder: never saw a publisher on {missing}'] if missing else []
    warnings += [f'recorder: did not record {t}: {why}' for t, why in sorted(unrecordable.items())]
    return line, warnings
