"""The QoS profiles of the rig, in one place: simulator, analyser and recorder all use these.

The flow-control policy of the live rig (docs: "Flow control") rests on them:

* **The recorder is the lossless consumer.** The simulator's block writers are RELIABLE +
  KEEP_ALL (:func:`block_qos`) and the recorder's readers are RELIABLE + KEEP_ALL
  (:func:`lossless_reader_qos`). A keep-all reader acknowledges only what it has room for, and a
  keep-all writer keeps every sample until each reliable keep-all reader has it, so a recorder
  that falls behind makes the writer's history fill; ``publish`` then fails after the
  middleware's blocking time, and the simulator *retries the same message* until it goes out,
  i.e. it slows down, and reports the time it spent blocked (``back_pressure_s`` on
  /diagnostics). Nothing is dropped.
* **The analyser is a lossy consumer by design.** Its block readers are RELIABLE + KEEP_LAST
  :data:`ANALYZER_DEPTH` (:func:`lossy_reader_qos`): a keep-last reader always has room (it
  replaces its oldest unread sample), so it acknowledges at once and never holds the writer
  back, whatever the analysis costs. The node takes every sample into a bounded buffer in its
  callback (microseconds) and analyses in a worker thread, always the newest complete window;
  the windows it had no time for are counted as skipped, never queued.
* The ground truth is latched (:func:`latched_qos`): TRANSIENT_LOCAL, so a late joiner gets the
  operating point and fault labels (the last :data:`LATCHED_DEPTH`, see there why not 1).
  Events (/diagnostics, the diagnosis) are RELIABLE keep-last (:func:`event_qos`); the
  simulator publishes /clock with :func:`block_qos` so that a recorder gets every tick, and a
  monitor reads /clock BEST_EFFORT (:func:`monitor_clock_qos`: a reliable monitor stalled the
  stream, see there).
* Services answer every call (:func:`service_qos`): the request and response queues are
  KEEP_ALL, so a burst of requests is queued, not overwritten (rclpy's default keeps 10).

The profiles are built by functions that import rclpy when called, so importing this module (like
the rest of :mod:`gear_rig.contract`) needs no ROS.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

#: depth of the block writers [messages]: KEEP_ALL ignores it for the history (rmw sizes its
#: initial allocation with it)
BLOCK_DEPTH = 100
#: initial history allocation of a keep-all (lossless) reader [messages]
LOSSLESS_DEPTH = 1000
#: blocks an analyser reader keeps unread before it replaces the oldest [messages]: 6 s of
#: stream at the default 30 ms blocks (2 s at 10 ms), far more than one window's analysis takes
ANALYZER_DEPTH = 200
#: ground truths a latched writer keeps [messages]: with depth 1 a sample the middleware has to
#: repair (a reader's shared-memory port overflowed under load; repaired after the writer's next
#: heartbeat, seconds later) is already replaced by the next periodic one and lost to a lossless
#: reader (measured: 2 of 4 missing in a bag at real_time_factor 0). A late joiner gets these
#: few, in order, each with the stamp it holds from.
LATCHED_DEPTH = 10
#: depth of event topics (/diagnostics, diagnosis) [messages]
EVENT_DEPTH = 50
#: depth of a monitor's best-effort /clock reader [messages]
MONITOR_CLOCK_DEPTH = 10


def block_qos(depth: int = BLOCK_DEPTH) -> 'QoSProfile':
    """Block (and clock) writers: RELIABLE, VOLATILE, KEEP_ALL (a lossless reader holds them)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def lossless_reader_qos(latched: bool = False) -> 'QoSProfile':
    """The recorder's readers: RELIABLE, KEEP_ALL (TRANSIENT_LOCAL for a latched topic)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=LOSSLESS_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def lossy_reader_qos(depth: int = ANALYZER_DEPTH) -> 'QoSProfile':
    """The analyser's block readers: RELIABLE, KEEP_LAST ``depth`` (never slow the writer)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> 'QoSProfile':
    """Ground truth: RELIABLE, TRANSIENT_LOCAL, keep-last :data:`LATCHED_DEPTH`.

    A late joiner gets the latest ones, in order.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LATCHED_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def event_qos(depth: int = EVENT_DEPTH) -> 'QoSProfile':
    """/diagnostics and the diagnosis: RELIABLE, VOLATILE, keep-last ``depth``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def monitor_clock_qos(depth: int = MONITOR_CLOCK_DEPTH) -> 'QoSProfile':
    """A monitor's ``/clock`` reader: BEST_EFFORT, VOLATILE, keep-last ``depth``.

    The ``/clock`` writer is a lossless (KEEP_ALL) writer for the recorder; every *reliable*
    reader of it takes part in its flow control. With the ``gear-rig run`` monitor reading
    ``/clock`` RELIABLE keep-last 10, the stream at real_time_factor 0 stalled for good in 3 runs
    of 3 (2026-12-16, after 1.3-3.5 min: the simulator blocked in the ``/clock`` publish,
    Fast DDS ``StatefulWriter::try_remove_change`` waiting for an acknowledgement, the
    recorder idle with everything published recorded); best effort, as rclpy's own
    ``TimeSource`` reads ``/clock``, ran 6.7 min without a stall and the 10-min soak after it.
    A monitor needs the newest tick, not every tick.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def service_qos() -> 'QoSProfile':
    """Services and their clients: RELIABLE, KEEP_ALL, VOLATILE (a burst is queued, not lost)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=LOSSLESS_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
