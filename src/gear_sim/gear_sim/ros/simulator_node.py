"""``simulator``: the live ROS 2 node of the virtual gearbox rig (node name ``gear_simulator``).

A thin node over :class:`gear_sim.dynamics.stepper.RigStepper`: a worker thread advances the
stepper by one
block of ``block_size`` samples at a time, paces the blocks on simulated time
(``real_time_factor``), and publishes

* the block topics of :mod:`gear_rig.contract.channels` (``gear_msgs/SignalBlock``: encoders,
  transmission error, bearing forces, mesh forces, accelerometers), RELIABLE, KEEP_ALL
  (:func:`block_qos`: a lagging reliable reader slows the stream instead of losing blocks);
* ``/gear_rig/ground_truth`` (``gear_msgs/GroundTruth``), RELIABLE + TRANSIENT_LOCAL depth 1
  (latched): at start, whenever the operating point changes or the rig is reset, and every
  ``ground_truth_period_s`` of simulated time;
* ``/clock`` (``rosgraph_msgs/Clock``): simulated time after each block; monotonic across resets
  (a reset restarts the stepper at sample 0, and the clock continues from where it was);
* ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``): achieved real-time factor, overruns,
  compute time per block, state, once per wall second.

Parameters (declared with descriptors: description with units and range; rejected values leave
the node streaming and return ``successful=False`` with the reason):

=====================  =======  ==============================================================
``config_file``        string   rig YAML (``gear_simulator: ros__parameters:`` layout, read with
                                :func:`gear_sim.params.load_config`); read-only
``overrides``          string[] ``key=value`` overrides of the rig file; read-only
``torque``             double   [N m] load torque on the output inertia; live
``speed``              double   [rad/s] input shaft speed; live
``real_time_factor``   double   [1] 1 = wall clock, > 1 faster, 0 = as fast as possible; live
``block_size``         int      [samples] per block and topic; live
``ground_truth_period_s`` double [s] simulated time between ground-truth repeats; live
``duration_s``         double   [s] simulated time after which streaming stops (0 = never); live
``start_paused``       bool     start in the paused state; read-only
``scenario``           string   label copied into the ground truth; read-only
=====================  =======  ==============================================================

Services: ``~/reset`` (``std_srvs/Trigger``) and ``~/set_paused`` (``gear_msgs/SetPaused``).
The parameter services are rclpy's standard ones (``/gear_simulator/set_parameters`` ...).
"""
from __future__ import annotations

import array
import dataclasses
import collections
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass

import rclpy
import rclpy.exceptions
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

# one name: the rig files' section (gear_sim.params) is the node's name
from gear_sim.params import SIM_NODE_NAME

#: depth of the block QoS [messages]: KEEP_ALL ignores it for the history (rmw sizes its
#: initial allocation with it); a keep-last user of :func:`block_qos` gets this many
BLOCK_DEPTH = 50
#: initial history allocation of the recorder's KEEP_ALL subscriptions [messages]
RECORDER_DEPTH = 1000

DIAGNOSIS_TYPE = 'gear_msgs/msg/Diagnosis'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
DIAGNOSTICS_TOPIC = '/diagnostics'
DIAGNOSIS_TOPIC = '/gear_rig/diagnosis'


# ----------------------------------------------------------------------------------------------
# The topic and QoS contract of the rig (simulator, analyser and recorder share it)
# ----------------------------------------------------------------------------------------------

def block_qos(depth: int = BLOCK_DEPTH) -> QoSProfile:
    """QoS of the block publishers: RELIABLE, VOLATILE, KEEP_ALL.

    A keep-last writer discards its oldest sample when its history is full even if a reliable
    reader has not acknowledged it yet (measured: at real_time_factor 0 a recorder lost a third of
    the blocks with a keep-last 50 writer). A keep-all writer keeps every sample until all
    reliable readers have it, so a subscriber that falls behind slows the stream down
    (back-pressure, visible as a lower achieved real-time factor) instead of losing blocks.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def event_qos(depth: int = 10) -> QoSProfile:
    """QoS of /clock, /diagnostics and the diagnosis: RELIABLE, VOLATILE, keep-last ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    """QoS of the ground truth: RELIABLE, TRANSIENT_LOCAL, depth 1 (late joiners get it)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def rig_topic_types() -> dict[str, str]:
    """Every topic of the rig and its message type (what the recorder records by default)."""
    from gear_rig.contract import channels

    topics = {topic: channels.SIGNAL_BLOCK_TYPE for topic in channels.BLOCK_TOPICS}
    topics[channels.GROUND_TRUTH_TOPIC] = channels.GROUND_TRUTH_TYPE
    topics[channels.CLOCK_TOPIC] = channels.CLOCK_TYPE
    topics[DIAGNOSIS_TOPIC] = DIAGNOSIS_TYPE
    topics[DIAGNOSTICS_TOPIC] = DIAGNOSTICS_TYPE
    return topics


def latched_topics() -> set[str]:
    """Topics of the rig published TRANSIENT_LOCAL (subscribe them TRANSIENT_LOCAL too)."""
    from gear_rig.contract import channels

    return {channels.GROUND_TRUTH_TOPIC}


def recorder_qos(latched: bool) -> QoSProfile:
    """The subscription QoS the recorder uses for a topic.

    RELIABLE + KEEP_ALL: a reader that keeps everything does not acknowledge what it has no room
    for, so a reliable writer holds and resends it (flow control) instead of the reader dropping
    the oldest sample, as a keep-last reader would when the recorder falls behind. The ground
    truth is TRANSIENT_LOCAL so that the latched sample published before the recorder started
    is recorded too.
    """
    durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=RECORDER_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def time_msg(t_s: float):
    """``builtin_interfaces/Time`` of a time in seconds (non-negative) [s]."""
    from builtin_interfaces.msg import Time

    ns = int(round(t_s * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_to_s(stamp) -> float:
    """Seconds of a ``builtin_interfaces/Time`` [s]."""
    return stamp.sec + 1e-9 * stamp.nanosec


def install_stop_handlers(stop: threading.Event) -> dict:
    """SIGINT/SIGTERM set ``stop`` (instead of rclpy's immediate context shutdown).

    The nodes then finish what they are doing (publish or write the current block) and shut down
    in order. Returns the previous handlers.
    """
    return {sig: signal.signal(sig, lambda *_: stop.set())
            for sig in (signal.SIGINT, signal.SIGTERM)}


# ----------------------------------------------------------------------------------------------
# Message conversion
# ----------------------------------------------------------------------------------------------

def signal_block_msg(block, topic: str, *, stamp_s: float, frame_id: str):
    """``gear_msgs/SignalBlock`` of one topic of a :class:`~gear_sim.dynamics.stepper.RigBlock`.

    ``stamp_s`` is the simulated time of the first sample on the node's monotonic clock [s].
    ``data`` is filled from an ``array.array('d')``: rclpy checks a list or a NumPy array element
    by element in Python (milliseconds per block), an ``array.array`` of the right typecode not.
    """
    import numpy as np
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


# ----------------------------------------------------------------------------------------------
# The simulator node
# ----------------------------------------------------------------------------------------------

@dataclass
class StreamStats:
    """What the worker measured, read by the diagnostics timer (under the node's lock)."""

    blocks_published: int = 0
    samples_published: int = 0
    overruns: int = 0
    dropped_messages: int = 0
    last_compute_s: float = 0.0
    max_compute_s: float = 0.0
    achieved_rtf: float = 0.0
    state: str = 'starting'
    message: str = ''


class SimulatorNode(Node):
    """The ``gear_simulator`` node; see the module docstring."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__(SIM_NODE_NAME, **node_kwargs)
        from gear_sim.params import OperatingParams, load_config

        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.stats = StreamStats()

        self._declare_static()
        config_file = self.get_parameter('config_file').value
        if not config_file:
            raise ValueError('parameter config_file is required (the rig YAML file)')
        try:
            overrides = list(self.get_parameter('overrides').value or [])
        except rclpy.exceptions.ParameterUninitializedException:
            overrides = []
        self.cfg = load_config(config_file, overrides)
        op_fields = {f.name: f for f in dataclasses.fields(OperatingParams)}
        self._declare_live(op_fields)

        from gear_sim.dynamics.stepper import RigStepper

        self.stepper = RigStepper(self.cfg)
        self.stepper.scenario = self.get_parameter('scenario').value
        self.sample_rate_hz = float(self.stepper.sample_rate_hz)
        self._clock_offset_s = 0.0
        self._pending_op: dict[str, float] = {}
        self._pending_reset: list[threading.Event] = []
        self._paused = bool(self.get_parameter('start_paused').value)
        self._finished = False
        self._diverged = ''
        self._gt_dirty = True
        self._last_gt_sim_s = -math.inf
        self._rebase = True
        initial_torque = self.get_parameter('torque').value
        initial_speed = self.get_parameter('speed').value
        if (initial_torque != self.cfg.operating.output_torque_n_m
                or initial_speed != self.cfg.operating.input_speed_rad_s):
            self.stepper.set_operating_point(output_torque_n_m=initial_torque,
                                             input_speed_rad_s=initial_speed)

        from diagnostic_msgs.msg import DiagnosticArray
        from gear_msgs.msg import GroundTruth, SignalBlock
        from gear_msgs.srv import SetPaused
        from rosgraph_msgs.msg import Clock
        from std_srvs.srv import Trigger

        from gear_rig.contract import channels

        self._block_topics = tuple(channels.BLOCK_TOPICS)

        self._block_pubs = {topic: self.create_publisher(SignalBlock, topic, block_qos())
                            for topic in self._block_topics}
        self._gt_pub = self.create_publisher(GroundTruth, channels.GROUND_TRUTH_TOPIC,
                                             latched_qos())
        # keep-all like the blocks: a recorder gets every tick even at real_time_factor 0
        self._clock_pub = self.create_publisher(Clock, channels.CLOCK_TOPIC, block_qos())
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, event_qos())
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetPaused, '~/set_paused', self._on_set_paused)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.create_timer(1.0, self._publish_diagnostics)
        self._worker = threading.Thread(target=self._run, name='gear_sim_stream', daemon=True)

    # -- parameters ----------------------------------------------------------------------------

    def _declare_static(self) -> None:
        from rcl_interfaces.msg import ParameterDescriptor, ParameterType

        self.declare_parameter('config_file', '', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, read_only=True,
            description='rig YAML file (gear_simulator: ros__parameters: layout, extends: '
                        'overlays), read with gear_sim.params.load_config'))
        self.declare_parameter('overrides', rclpy.Parameter.Type.STRING_ARRAY,
                               ParameterDescriptor(
                                   type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
                                   description='key=value overrides of the rig file (dotted '
                                               'keys, YAML values), e.g. '
                                               'faults.gear_1.runout_eccentricity_m=7e-6'))
        self.declare_parameter('scenario', '', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, read_only=True,
            description='free-form label copied into the ground truth'))
        self.declare_parameter('start_paused', False, ParameterDescriptor(
            type=ParameterType.PARAMETER_BOOL, read_only=True,
            description='start paused (resume with ~/set_paused)'))

    def _declare_live(self, op_fields: dict) -> None:
        from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                        ParameterType)

        def double(name, default, lo, hi, text):
            self.declare_parameter(name, float(default), ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE, description=text,
                floating_point_range=[FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]))

        for name, field_name in (('torque', 'output_torque_n_m'),
                                 ('speed', 'input_speed_rad_s')):
            f = op_fields[field_name]
            lo, hi = f.metadata['range']
            double(name, getattr(self.cfg.operating, field_name), lo, hi,
                   f'[{f.metadata["unit"]}] {f.metadata["doc"]} (operating.{field_name}); '
                   f'live: takes effect smoothly from the next block')
        double('real_time_factor', 1.0, 0.0, 1000.0,
               '[1] simulated seconds per wall second: 1 = wall clock, > 1 faster, '
               '0 = as fast as possible')
        self.declare_parameter('block_size', int(self.cfg.simulation.block_size_samples),
                               ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER,
            description="[samples] samples per block and topic (default: the rig file's "
                        'simulation.block_size_samples; 750 = 10 ms at 75 kHz)',
            integer_range=[IntegerRange(from_value=16, to_value=150000, step=1)]))
        double('ground_truth_period_s', 1.0, 0.01, 3600.0,
               '[s] simulated time between repeats of the latched ground truth')
        double('duration_s', 0.0, 0.0, 1e6,
               '[s] simulated time after which streaming stops (0 = never)')

    def _validate_parameters(self, params):
        """Reject what the descriptors let through: non-finite values, a reversed rotation."""
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            if isinstance(p.value, float) and not math.isfinite(p.value):
                return SetParametersResult(successful=False,
                                           reason=f'{p.name} must be finite, got {p.value}')
            if p.name == 'speed':
                from gear_sim.dynamics.model import speed_sign

                current = self.get_parameter('speed').value
                # against the direction the stepper runs in, not the present value: from
                # speed 0 (direction +1) a negative speed reverses too, and the stepper
                # would refuse it after this call had reported success
                if p.value != 0.0 and speed_sign(p.value) != self.stepper.model.sign:
                    return SetParametersResult(
                        successful=False,
                        reason=f'speed {p.value:g} rad/s reverses the rotation ({current:g} '
                               f'now): not possible mid-run; restart the node with the new '
                               f'speed')
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        with self._lock:
            for p in params:
                if p.name == 'torque':
                    self._pending_op['output_torque_n_m'] = float(p.value)
                elif p.name == 'speed':
                    self._pending_op['input_speed_rad_s'] = float(p.value)
                elif p.name in ('real_time_factor', 'block_size'):
                    self._rebase = True
                elif p.name == 'duration_s':
                    self._finished = False
        self._wake.set()

    # -- services ------------------------------------------------------------------------------

    def _on_reset(self, request, response):
        done = threading.Event()
        with self._lock:
            self._pending_reset.append(done)
        self._wake.set()
        if done.wait(10.0):
            response.success = True
            response.message = (f'reset: stepper restarted at sample 0, /clock continues at '
                                f'{self._clock_offset_s:.6f} s')
        else:
            response.success = False
            response.message = 'reset not applied within 10 s (is the stream stuck?)'
        return response

    def _on_set_paused(self, request, response):
        with self._lock:
            was = self._paused
            self._paused = bool(request.paused)
            self._rebase = True
        self._wake.set()
        response.success = True
        state = 'paused' if request.paused else 'running'
        response.message = f'{state} (was {"paused" if was else "running"})'
        return response

    # -- diagnostics ---------------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        with self._lock:
            s = StreamStats(**vars(self.stats))
            target = self.get_parameter('real_time_factor').value
            block_size = self.get_parameter('block_size').value
        status = DiagnosticStatus(name=f'{SIM_NODE_NAME}: stream', hardware_id='gear_rig')
        status.level = DiagnosticStatus.OK
        status.message = s.state
        if s.state == 'diverged':
            status.level = DiagnosticStatus.ERROR
            status.message = f'diverged: {s.message}'
        elif s.dropped_messages:
            status.level = DiagnosticStatus.WARN
            status.message = f'{s.state}; {s.dropped_messages} messages dropped (publish failed)'
        elif s.state == 'running' and target > 0 and s.achieved_rtf < 0.9 * target:
            status.level = DiagnosticStatus.WARN
            status.message = (f'running behind: real-time factor {s.achieved_rtf:.3g} of '
                              f'{target:g} requested')
        values = {
            'state': s.state,
            'sim_time_s': f'{self._sim_clock_s():.6f}',
            'real_time_factor_target': f'{target:g}',
            'real_time_factor_achieved': f'{s.achieved_rtf:.4g}',
            'overruns': str(s.overruns),
            'dropped_messages': str(s.dropped_messages),
            'blocks_published': str(s.blocks_published),
            'samples_published': str(s.samples_published),
            'block_size': str(block_size),
            'compute_time_last_block_s': f'{s.last_compute_s:.6f}',
            'compute_time_max_block_s': f'{s.max_compute_s:.6f}',
            # readers matched by the block writers (what gear-rig run waits for before it
            # un-pauses: a graph listing can show a reader before this writer has matched it)
            'matched_subscribers_min': str(min(p.get_subscription_count()
                                               for p in self._block_pubs.values())),
            'matched_subscribers_max': str(max(p.get_subscription_count()
                                               for p in self._block_pubs.values())),
            **{f'matched:{pub.topic_name}': str(pub.get_subscription_count())
               for pub in (*self._block_pubs.values(), self._gt_pub, self._clock_pub)},
            'torque_n_m': f'{self.get_parameter("torque").value:g}',
            'speed_rad_s': f'{self.get_parameter("speed").value:g}',
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = time_msg(self._sim_clock_s())
        try:
            self._diag_pub.publish(msg)
        except Exception:  # noqa: BLE001 - shutting down
            pass

    # -- the stream ----------------------------------------------------------------------------

    def _sim_clock_s(self) -> float:
        return self._clock_offset_s + self.stepper.time_s

    def start(self) -> None:
        """Start the streaming thread."""
        self._worker.start()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop the streaming thread after the block it is on, then flush the writers [s].

        A sample still in this process's writer history when it exits is lost to a reader that
        had not acknowledged it yet (a recorder that lags behind): wait, up to ``timeout_s`` in
        total, until every reliable reader has acknowledged everything published.
        """
        from rclpy.duration import Duration

        self._stop.set()
        self._wake.set()
        if self._worker.is_alive():
            self._worker.join(timeout_s)
        t_end = time.monotonic() + timeout_s
        for pub in (*self._block_pubs.values(), self._clock_pub, self._gt_pub):
            left = t_end - time.monotonic()
            if left <= 0:
                break
            try:
                if not pub.wait_for_all_acked(Duration(seconds=left)):
                    self.get_logger().warning(f'{pub.topic_name}: not every reader '
                                              f'acknowledged the last samples')
            except Exception:  # noqa: BLE001 - context already gone
                break

    def _set_state(self, state: str, message: str = '') -> None:
        with self._lock:
            self.stats.state = state
            self.stats.message = message

    def _apply_commands(self) -> None:
        with self._lock:
            resets, self._pending_reset = self._pending_reset, []
            op, self._pending_op = self._pending_op, {}
        if resets:
            self._clock_offset_s += self.stepper.time_s
            self.stepper.reset()
            self._diverged = ''
            self._finished = False
            # the reset stepper starts from the file's operating point; keep the live one
            op = {'output_torque_n_m': self.get_parameter('torque').value,
                  'input_speed_rad_s': self.get_parameter('speed').value}
            self._rebase = True
        if op:
            try:
                self.stepper.set_operating_point(**op)
            except ValueError as exc:  # validated already; the stepper has the last word
                self.get_logger().error(f'operating point not applied: {exc}')
            self._gt_dirty = True
        for done in resets:
            done.set()

    def _publish_ground_truth(self) -> None:
        from gear_sim.io.bag_writer import ground_truth_ros_msg

        # the stepper's stamp restarts at 0 with a reset; /clock and the stamps do not
        stamp_s = self._clock_offset_s + self.stepper.ground_truth().stamp_s
        gt = ground_truth_ros_msg(self.stepper, stamp_s=stamp_s,
                                  scenario=self.get_parameter('scenario').value)
        self._gt_pub.publish(gt)
        self._last_gt_sim_s = self.stepper.time_s
        self._gt_dirty = False

    def _run(self) -> None:
        # An unexpected error is treated like a divergence: the stream halts with the reason on
        # /diagnostics and the ~/reset service brings it back (the loop idles until then).
        while True:
            try:
                self._stream()
                return
            except Exception as exc:  # noqa: BLE001 - the node must stay up and say why
                if self._stop.is_set() or not rclpy.ok(context=self.context):
                    return
                self.get_logger().error(f'stream halted until ~/reset: {exc!r}')
                self._diverged = f'internal error: {exc!r}'
                self._set_state('error', self._diverged)
                self._stop.wait(0.1)  # no hot loop should the error recur at once

    def _publish_checked(self, pub, msg) -> bool:
        """Publish; on a middleware error retry once, then drop the message and count it.

        The error to expect: a keep-all history full of samples that a vanished reader never
        acknowledged (until its liveliness lease expires). The stream goes on either way.
        """
        for attempt in range(2):
            try:
                pub.publish(msg)
                return True
            except Exception as exc:  # noqa: BLE001 - rclpy raises RCLError, not exported
                if self._stop.is_set() or not rclpy.ok(context=self.context):
                    raise
                if attempt == 1:
                    self.get_logger().error(f'dropped a message on {pub.topic_name}: {exc}',
                                            throttle_duration_sec=5.0)
                    return False
                self._stop.wait(0.05)
        return False

    def _stream(self) -> None:
        from rosgraph_msgs.msg import Clock

        from gear_sim.dynamics.stepper import SimulationDiverged

        rate_window: collections.deque = collections.deque()
        wall0 = sim0 = 0.0
        while not self._stop.is_set():
            self._apply_commands()
            with self._lock:
                paused = self._paused
                rebase = self._rebase
                self._rebase = False
            rtf = float(self.get_parameter('real_time_factor').value)
            n = int(self.get_parameter('block_size').value)
            duration = float(self.get_parameter('duration_s').value)
            if self._gt_dirty or (self.stepper.time_s - self._last_gt_sim_s
                                  >= self.get_parameter('ground_truth_period_s').value):
                self._publish_ground_truth()
            if duration > 0 and self.stepper.time_s >= duration - 0.5 / self.sample_rate_hz:
                self._finished = True
            if paused or self._finished or self._diverged:
                state = ('diverged' if self._diverged else 'finished' if self._finished
                         else 'paused')
                self._set_state(state, self._diverged)
                with self._lock:
                    self.stats.achieved_rtf = 0.0
                rate_window.clear()
                self._wake.wait(0.1)
                self._wake.clear()
                self._rebase = True
                continue
            if duration > 0:
                n = max(1, min(n, int(round((duration - self.stepper.time_s)
                                            * self.sample_rate_hz))))
            if rebase:
                wall0, sim0 = time.monotonic(), self.stepper.time_s
            stamp_s = self._sim_clock_s()
            t_compute = time.perf_counter()
            try:
                block = self.stepper.advance(n)
            except SimulationDiverged as exc:
                self._diverged = str(exc)
                self.get_logger().error(f'simulation diverged: {exc}; reset to continue')
                continue
            compute_s = time.perf_counter() - t_compute
            msgs = [(self._block_pubs[topic],
                     signal_block_msg(block, topic, stamp_s=stamp_s, frame_id='gear_rig'))
                    for topic in self._block_topics]
            end_sim = self.stepper.time_s
            overrun = False
            if rtf > 0:
                due = wall0 + (end_sim - sim0) / rtf
                now = time.monotonic()
                if now < due:
                    self._stop.wait(due - now)
                elif now - due > n / self.sample_rate_hz / rtf:
                    overrun = True
                    if now - due > 0.5:  # do not burst to catch up: restart the schedule
                        wall0, sim0 = now, end_sim
            dropped = 0
            for pub, msg in msgs + [(self._clock_pub,
                                     Clock(clock=time_msg(self._sim_clock_s())))]:
                dropped += not self._publish_checked(pub, msg)
            wall_now = time.monotonic()
            rate_window.append((wall_now, end_sim))
            while len(rate_window) > 2 and wall_now - rate_window[0][0] > 2.0:
                rate_window.popleft()
            with self._lock:
                st = self.stats
                st.state = 'running'
                st.message = ''
                st.blocks_published += 1
                st.samples_published += n
                st.overruns += int(overrun)
                st.dropped_messages += dropped
                st.last_compute_s = compute_s
                st.max_compute_s = max(st.max_compute_s, compute_s)
                if len(rate_window) >= 2 and wall_now > rate_window[0][0]:
                    st.achieved_rtf = ((rate_window[-1][1] - rate_window[0][1])
                                       / (wall_now - rate_window[0][0]))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``simulator`` console script (``ros2 run gear_sim simulator``)."""
    from gear_sim.params import ConfigError

    argv = list(sys.argv if argv is None else ['simulator'] + list(argv))
    stop = threading.Event()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    previous = install_stop_handlers(stop)
    node = None
    status = 0
    try:
        node = SimulatorNode()
        node.start()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        node.get_logger().info('streaming')
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, ValueError, rclpy.exceptions.ParameterException) as exc:
        # a bad rig file or a start-up parameter out of range / of the wrong type
        print(f'simulator: {exc}', file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status


if __name__ == '__main__':
    sys.exit(main())
