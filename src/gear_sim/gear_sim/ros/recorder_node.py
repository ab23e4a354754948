"""``recorder``: record the rig's topics into a rosbag2 MCAP bag, without re-serialising.

What ``ros2 bag record -s mcap`` does on a full ROS 2 install, for a machine that has only the
rclpy wheels: every topic is subscribed with ``raw=True``, so the callback receives the CDR bytes
as they came off the wire and hands them straight to :class:`rosbags.rosbag2.Writer` (rosbag2
format version 9, MCAP storage). The message definitions stored in the bag come from
:func:`gear_rig.contract.typestore.rig_typestore` (the standard Jazzy types plus gear_msgs), so
the bag opens
with rosbags' ``AnyReader`` and with the independent ``mcap`` + ``mcap_ros2`` readers.

No message is silently lost:

* the subscriptions are RELIABLE + KEEP_ALL (:func:`gear_rig.contract.qos.lossless_reader_qos`):
  a reader that falls behind does not acknowledge what it has no room for, the simulator's
  keep-all writer holds it and the simulator waits (back-pressure) instead of anything being
  dropped (the flow-control policy of :mod:`gear_rig.contract.qos`);
* the ground truth is subscribed TRANSIENT_LOCAL, so the latched operating point and fault
  labels published before the recorder started are in the bag too;
* SIGINT and SIGTERM only set a flag: the main loop then drains every message already received
  (spinning until the executor stays idle for
  :data:`gear_sim.ros.recording.DRAIN_IDLE_S`), closes the bag (which writes the MCAP summary
  and ``metadata.yaml``) and exits with status 0.

Usage::

    recorder --output BAG [--topic NAME[:TYPE] ...] [--split-size-mb N]
             [--topics PRESET|LIST] [--float32] [--compression none|zstd] [--ros-args ...]

With no ``--topic`` the rig's topics are recorded (:func:`gear_rig.contract.channels.
rig_topic_types`), resolved in the recorder's namespace (``-r __ns:=/rig2`` records rig 2); a
topic given without a type is resolved by discovery (the recorder waits for a publisher); a
relative topic is resolved in the recorder's namespace. With ``--split-size-mb`` the output is a
folder of complete bags ``BAG/part_00000``, ``BAG/part_00001``, ... each closed once it holds
about N MB (for runs of hours; a closed part can be read, copied or deleted while recording
goes on).

Compact bags, with the options of the offline writer (:class:`gear_sim.io.bag_writer.
BagOptions`): ``--topics`` keeps only the block topics of a preset (``all``, ``cm``,
``sensors``) or a comma-separated list among the rig topics (every other rig topic, tachometers
and ground truth included, is still recorded); ``--float32`` re-encodes each SignalBlock with its
samples in ``data_f32`` (rounded to nearest; the measured encoders stay float64:
:data:`~gear_sim.io.bag_writer.FLOAT64_ALWAYS`); ``--compression zstd`` compresses the MCAP
chunks.
"""
from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions

from gear_rig.contract import channels
from gear_rig.contract.qos import lossless_reader_qos
from gear_sim.ros.recording import RECORDER_NODE_NAME, bag_qos, build_parser, drain
from gear_sim.ros.recording import message_class, parse_topics, rig_topics, summary

class BagRecorder(Node):
    """Node that writes raw messages of a set of topics into an MCAP bag.

    Parameters
    ----------
    output : path-like
        Bag directory to create (must not exist).
    topics : dict
        ``{topic: type name or None}``; ``None`` means: resolve the type by discovery.
    typestore : rosbags Typestore
        Holds the definitions of every recorded type (for the bag's schemas).
    latched : set of str
        Topics to subscribe TRANSIENT_LOCAL (their publishers latch the last sample).
    """

    def __init__(self, output: str | Path, topics: dict[str, str | None] | None, typestore, *,
                 latched: set[str] = frozenset(), split_bytes: int = 0,
                 options=None) -> None:
        super().__init__(RECORDER_NODE_NAME)
        from gear_sim.io.bag_writer import BagOptions

        #: compact-bag options (topic selection applies to the rig topics only)
        self.options = options if options is not None else BagOptions()
        self._typestore = typestore
        self._output = Path(output)
        self._split_bytes = int(split_bytes)
        self._part = -1
        self._writer = None
        self._lock = threading.Lock()
        self._closed = False
        namespace = self.get_namespace()
        #: resolved name -> root-namespace name of the rig's block topics (BagOptions' names)
        rig, rig_latched, self._block_root = rig_topics(namespace, self.options.topics)
        if topics is None:
            topics, latched = rig, set(latched) | rig_latched
        topics = {channels.resolve(t, namespace): ty for t, ty in topics.items()}
        self._latched = {channels.resolve(t, namespace) for t in latched}
        self._topic_types: dict[str, tuple[str, object]] = {}
        self._connections: dict[str, object] = {}
        self._open_part()
        self._pending = dict(topics)
        self.counts: dict[str, int] = {}
        #: discovered topics whose type cannot be recorded, with the reason
        self.unrecordable: dict[str, str] = {}
        self._subscriptions_by_topic: dict[str, object] = {}
        self.n_received = 0
        self.parts_closed = 0
        for topic, type_name in topics.items():
            if type_name is not None:
                self._subscribe(topic, type_name)
        if any(t is None for t in self._pending.values()):
            self._discovery_timer = self.create_timer(0.2, self._discover)

    def _open_part(self) -> None:
        """Open the bag (or the next part of a split recording) with every known connection."""
        from gear_sim.io.bag_writer import configure_writer, open_mcap_writer

        self._part += 1
        if self._split_bytes:
            self._output.mkdir(parents=True, exist_ok=True)
            path = self._output / f'part_{self._part:05d}'
        else:
            path = self._output
        # a kill loses at most the open chunk
        self._writer = open_mcap_writer(path, configure=lambda w: configure_writer(w,
                                                                                   self.options))
        self._part_path = path
        self._connections = {topic: self._add_connection(topic, full_type, q)
                             for topic, (full_type, q) in self._topic_types.items()}

    def _add_connection(self, topic: str, full_type: str, qos: QoSProfile):
        from rosbags.typesys.base import TypesysError

        try:
            return self._writer.add_connection(topic, full_type, typestore=self._typestore,
                                               offered_qos_profiles=[bag_qos(qos)])
        except TypesysError as exc:
            raise ValueError(f'no message definition of {full_type} for the bag: {exc}') \
                from exc

    def _bag_bytes(self) -> int:
        storage = getattr(self._writer, 'storage', None)
        bio = getattr(storage, 'bio', None)
        try:
            return int(bio.tell())
        except (AttributeError, OSError, ValueError):
            return 0

    @property
    def missing_topics(self) -> list[str]:
        """Topics still waiting for a publisher to tell their type."""
        return sorted(self._pending)

    def _discover(self) -> None:
        found = dict(self.get_topic_names_and_types())
        for topic in list(self._pending):
            types = found.get(topic)
            if types:
                try:
                    self._subscribe(topic, types[0])
                except ValueError as exc:
                    # a type this recorder cannot store must not stop it recording the rest
                    self._pending.pop(topic, None)
                    self.unrecordable[topic] = str(exc)
                    self.get_logger().error(f'not recording {topic}: {exc}')
        if not self._pending:
            self._discovery_timer.cancel()

    def _subscribe(self, topic: str, type_name: str) -> None:
        qos = lossless_reader_qos(topic in self._latched)
        msg_cls = message_class(type_name)
        full_type = type_name if '/msg/' in type_name else type_name.replace('/', '/msg/')
        self._connections[topic] = self._add_connection(topic, full_type, qos)
        self._topic_types[topic] = (full_type, qos)
        self.counts[topic] = 0
        to_f32 = (full_type == channels.SIGNAL_BLOCK_TYPE
                  and self.options.is_float32(self._block_root.get(topic, topic)))
        if to_f32:
            from gear_sim.io.bag_writer import float32_signal_block_cdr

        def on_message(data: bytes, _topic: str = topic) -> None:
            # receive time on this node's clock (sim time with use_sim_time:=true), as rosbag2
            stamp_ns = self.get_clock().now().nanoseconds
            if to_f32:
                data = float32_signal_block_cdr(self._typestore, data)
            with self._lock:
                if self._closed:
                    return
                self._writer.write(self._connections[_topic], stamp_ns, data)
                self.counts[_topic] += 1
                self.n_received += 1
                if self._split_bytes and self._bag_bytes() >= self._split_bytes:
                    self._writer.close()
                    self.parts_closed += 1
                    self.get_logger().info(f'closed {self._part_path}')
                    self._open_part()

        self._subscriptions_by_topic[topic] = self.create_subscription(
            msg_cls, topic, on_message, qos, raw=True)
        self._pending.pop(topic, None)
        self.get_logger().info(f'recording {topic} [{full_type}]')

    def close(self) -> None:
        """Close the bag (idempotent): writes the MCAP summary and metadata.yaml."""
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.close()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``recorder`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    from rclpy.utilities import remove_ros_args

    args = build_parser().parse_args(remove_ros_args(['recorder'] + argv)[1:])
    from gear_sim.io.bag_writer import BagOptions

    try:
        topics = parse_topics(args.topic)
        if args.topics is not None and topics is not None:
            raise ValueError('--topics selects among the rig topics: not with --topic')
        options = BagOptions.from_strings(args.topics or 'all', args.float32,
                                          args.compression)
    except ValueError as exc:
        print(f'recorder: {exc}', file=sys.stderr)
        return 2
    if Path(args.output).exists():
        print(f'recorder: {args.output} exists; refusing to overwrite a bag', file=sys.stderr)
        return 2
    from gear_rig.contract.typestore import rig_typestore

    stop = threading.Event()
    # Own handlers instead of rclpy's: rclpy's SIGINT handler shuts the context down at once,
    # which would lose the messages already received but not yet written.
    from gear_rig.node_support import bound_middleware_queues

    profiles = bound_middleware_queues(['recorder'] + argv)   # bounded KEEP_ALL histories
    rclpy.init(args=['recorder'] + argv, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    recorder = None
    try:
        recorder = BagRecorder(args.output, topics, rig_typestore(), latched=set(args.latched),
                               split_bytes=int(args.split_size_mb * 1e6), options=options)
        executor = SingleThreadedExecutor()
        executor.add_node(recorder)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        drain(executor, recorder)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(f'recorder: {exc}', file=sys.stderr)
        return 2
    finally:
        if recorder is not None:
            recorder.close()
            if not args.quiet:
                line, warnings = summary(
                    args.output, recorder.counts, missing=recorder.missing_topics,
                    parts=recorder.parts_closed + 1 if args.split_size_mb else None,
                    unrecordable=recorder.unrecordable)
                print(line, flush=True)
                for warning in warnings:
                    print(warning, file=sys.stderr)
            recorder.destroy_node()
        rclpy.try_shutdown()
        if profiles:
            Path(profiles).unlink(missing_ok=True)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


if __name__ == '__main__':
    sys.exit(main())
