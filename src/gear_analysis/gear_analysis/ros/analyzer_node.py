"""``analyzer``: the live condition-monitoring node of the rig (node name ``gear_analyzer``).

A thin node over :func:`gear_analysis.diagnosis.pipeline.analyze`. It subscribes to the encoder,
the
transmission-error and one vibration block topic (``gear_msgs/SignalBlock``) and to the ground
truth, keeps a contiguous buffer per topic, and every ``hop_revolutions`` input-shaft revolutions
runs the pipeline over the latest ``window_revolutions`` complete revolutions. It publishes

* ``gear_msgs/Diagnosis`` on ``/gear_rig/diagnosis`` (one per window), and
* ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics``: one status per gear or pair (OK =
  healthy, WARN = a fault detected, ERROR = the analysis failed on bad input), with the scores,
  features and condition metrics as key-values, and a ``stream`` status (gaps, restarts, samples
  received, backlog; WARN after a gap until the next verdict).

Continuity: each topic's ``first_sample_index`` must continue where the previous block ended. A
forward jump is a gap (samples lost), a backward jump a restart of the stream (simulator reset):
both are counted and reported, and that topic's buffer starts afresh, so no revolution is ever
averaged across a discontinuity. The window is the intersection of the topics' buffers.

Operating point: when the ground truth reports a different torque or speed (or a restart), the
window restarts ``settle_s`` of simulated time after the sample the change holds from, and the
NA4/NB4 ensembles start over (their reference is per operating condition).

QoS: blocks RELIABLE + KEEP_ALL, VOLATILE. A keep-all reader does not acknowledge samples it
has no room for, so the reliable writer resends them rather than the reader silently dropping
the oldest, which a keep-last reader would do when the pipeline (tens of ms per window) holds
the executor longer than ``depth`` blocks take to arrive. The cost of falling behind is memory
and latency, reported as ``backlog_s`` on /diagnostics, never lost blocks. Ground truth:
RELIABLE + TRANSIENT_LOCAL, depth 1 (the latched operating point reaches a late joiner).

This package must run on recordings of a real rig, so it does not import gear_sim: topic names
are parameters whose defaults are the rig's (``gear_rig.contract.channels``).
"""
from __future__ import annotations

import math
import operator
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import rclpy
import rclpy.exceptions
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

ANALYZER_NODE_NAME = 'gear_analyzer'

#: KEEP_ALL ignores the depth; rmw uses it to size its initial allocation [messages]
BLOCK_QUEUE_DEPTH = 1000


def block_subscription_qos() -> QoSProfile:
    """RELIABLE, KEEP_ALL, VOLATILE: no block is silently dropped (see the module docstring)."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=BLOCK_QUEUE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    """RELIABLE, TRANSIENT_LOCAL, depth 1 (the ground truth)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def output_qos(depth: int = 50) -> QoSProfile:
    """RELIABLE, VOLATILE, keep-last ``depth`` (diagnosis and /diagnostics)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _stamp_s(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def _time_msg(t_s: float):
    from builtin_interfaces.msg import Time

    ns = max(0, int(round(t_s * 1e9)))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# ----------------------------------------------------------------------------------------------
# Per-topic contiguous buffers
# ----------------------------------------------------------------------------------------------

@dataclass
class TopicBuffer:
    """Contiguous samples of the needed channels of one topic.

    ``start`` is the stream index of the first buffered sample and ``end`` one past the last;
    ``start_stamp_s`` the time of sample ``start`` [s].
    """

    columns: tuple[str, ...]
    chunks: list = field(default_factory=list)
    start: int = -1
    end: int = -1
    start_stamp_s: float = 0.0
    fs_hz: float = 0.0
    gaps: int = 0
    restarts: int = 0
    samples_received: int = 0

    def push(self, first: int, stamp_s: float, fs_hz: float, values: np.ndarray) -> str:
        """Append a block; returns '' or a description of the discontinuity it revealed."""
        n = values.shape[0]
        self.samples_received += n
        event = ''
        if self.end >= 0 and first != self.end:
            if first > self.end:
                self.gaps += 1
                event = f'gap: {first - self.end} samples lost before index {first}'
            else:
                self.restarts += 1
                event = f'restart: index {first} after {self.end}'
            self.chunks.clear()
        elif self.end >= 0 and fs_hz != self.fs_hz:
            event = f'sample rate changed from {self.fs_hz:g} to {fs_hz:g} Hz'
            self.chunks.clear()
        if not self.chunks:
            self.start = first
            self.start_stamp_s = stamp_s
            self.fs_hz = fs_hz
        self.chunks.append(values)
        self.end = first + n
        return event

    def trim_before(self, index: int) -> None:
        """Drop whole chunks that end at or before stream index ``index``."""
        while self.chunks and self.start + self.chunks[0].shape[0] <= index:
            n0 = self.chunks.pop(0).shape[0]
            self.start += n0
            self.start_stamp_s += n0 / self.fs_hz
        if not self.chunks:
            self.start = self.end

    def take(self, a: int, b: int) -> np.ndarray:
        """Samples of stream indices ``[a, b)`` (must lie inside the buffer)."""
        data = np.concatenate(self.chunks, axis=0) if len(self.chunks) > 1 else self.chunks[0]
        if len(self.chunks) > 1:
            self.chunks = [data]
        return data[a - self.start:b - self.start]


# ----------------------------------------------------------------------------------------------
# The node
# ----------------------------------------------------------------------------------------------

class AnalyzerNode(Node):
    """The ``gear_analyzer`` node; see the module docstring."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__(ANALYZER_NODE_NAME, **node_kwargs)
        from diagnostic_msgs.msg import DiagnosticArray
        from gear_msgs.msg import Diagnosis, GroundTruth, SignalBlock

        from gear_analysis.diagnosis.pipeline import AnalysisSettings

        self._declare()
        p = self._p
        self.settings = AnalysisSettings(window_revolutions=int(p('window_revolutions')))
        self._vib_topic = p('vibration_topic')
        self._vib_channel = p('vibration_channel')
        self._topics = {p('encoder_topic'): ('theta_1', 'theta_2'),
                        p('transmission_error_topic'): ('lte',)}
        if self._vib_topic:
            cols = self._topics.get(self._vib_topic, ())
            self._topics[self._vib_topic] = tuple(cols) + (self._vib_channel,)
        self.buffers = {t: TopicBuffer(columns=c) for t, c in self._topics.items()}
        self._geometry = None
        self._gt_key = None
        self._pending_gt: list = []
        self._torque = math.nan
        self._speed = math.nan
        self._valid_from = 0
        self._last_end = -1
        self._ensembles = self._new_ensembles()
        self.n_diagnoses = 0
        self.n_malformed = 0
        self.last_error = ''
        self.last_event = ''
        self._event_pending = False
        self.latest_stamp_s = 0.0
        self.last_window_end_s = 0.0
        self.last_analysis_s = 0.0
        self._last_statuses: list = []

        for topic in self._topics:
            self.create_subscription(SignalBlock, topic,
                                     lambda msg, _t=topic: self._on_block(_t, msg),
                                     block_subscription_qos())
        self.create_subscription(GroundTruth, p('ground_truth_topic'), self._on_ground_truth,
                                 latched_qos())
        self._diag_pub = self.create_publisher(Diagnosis, p('diagnosis_topic'), output_qos())
        self._status_pub = self.create_publisher(DiagnosticArray, '/diagnostics', output_qos())
        self.create_timer(1.0, self._publish_stream_status)
        self.add_on_set_parameters_callback(self._validate)

    # -- parameters ----------------------------------------------------------------------------

    def _p(self, name):
        return self.get_parameter(name).value

    def _declare(self) -> None:
        from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                        ParameterType)

        def string(name, default, text):
            self.declare_parameter(name, default, ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING, description=text, read_only=True))

        string('encoder_topic', '/gear_rig/encoders',
               'SignalBlock topic with theta_1 and theta_2 [rad, unwrapped]')
        string('transmission_error_topic', '/gear_rig/transmission_error',
               'SignalBlock topic with lte [rad] (eq. 5)')
        string('vibration_topic', '/gear_rig/bearing_forces',
               'SignalBlock topic of the vibration channel for the metrics (empty: none)')
        string('vibration_channel', '1b1_loa',
               'channel of vibration_topic (default: line-of-action force of bearing 1b1 [N])')
        string('ground_truth_topic', '/gear_rig/ground_truth',
               'GroundTruth topic (operating point, geometry in config_yaml)')
        string('diagnosis_topic', '/gear_rig/diagnosis', 'where the Diagnosis goes')
        self.declare_parameter('window_revolutions', 8, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER, read_only=True,
            description='[1] complete input-shaft revolutions averaged per verdict',
            integer_range=[IntegerRange(from_value=1, to_value=1000, step=1)]))

        def double(name, default, lo, hi, text):
            self.declare_parameter(name, float(default), ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE, description=text,
                floating_point_range=[FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]))

        double('hop_revolutions', 0.0, 0.0, 1000.0,
               '[1] input-shaft revolutions between verdicts (0 = window_revolutions, '
               'non-overlapping windows)')
        double('settle_s', 0.1, 0.0, 100.0,
               '[s] simulated time skipped after an operating-point change or restart '
               '(the simulator ramps a change over simulation.ramp_duration_s)')
        double('buffer_revolutions', 0.0, 0.0, 10000.0,
               '[1] revolutions kept per topic (0 = window + hop + 4)')
        for name, text in (('n_teeth_1', 'teeth of gear 1'), ('n_teeth_2', 'teeth of gear 2')):
            self.declare_parameter(name, 0, ParameterDescriptor(
                type=ParameterType.PARAMETER_INTEGER, read_only=True,
                description=f'[1] {text} (0 = from the ground truth config_yaml)',
                integer_range=[IntegerRange(from_value=0, to_value=400, step=1)]))
        double('module_m', 0.0, 0.0, 0.1, '[m] module (0 = from the ground truth)')
        double('pressure_angle_rad', 0.0, 0.0, 0.62,
               '[rad] rack pressure angle (0 = from the ground truth)')

    def _validate(self, params):
        from rcl_interfaces.msg import SetParametersResult

        for prm in params:
            if isinstance(prm.value, float) and not math.isfinite(prm.value):
                return SetParametersResult(successful=False,
                                           reason=f'{prm.name} must be finite')
        return SetParametersResult(successful=True)

    # -- inputs --------------------------------------------------------------------------------

    @staticmethod
    def _new_ensembles() -> dict:
        from gear_analysis.diagnosis.metrics import VarianceEnsemble

        return {'na4': VarianceEnsemble(), 'nb4': VarianceEnsemble()}

    def _geometry_from(self, config_yaml: str):
        import yaml

        from gear_rig.contract.truth import NominalGearing

        gears = {}
        if config_yaml:
            try:
                doc = yaml.safe_load(config_yaml) or {}
                section = next(iter(doc.values()))['ros__parameters']
                gears = section.get('gears', {})
            except Exception:  # noqa: BLE001 - fall back to the parameters below
                gears = {}
        if not isinstance(gears, dict):
            gears = {}
        values = {}
        for name in ('n_teeth_1', 'n_teeth_2', 'module_m', 'pressure_angle_rad'):
            v = self._p(name)
            values[name] = v if v else gears.get(name)
        if any(values[k] in (None, 0) for k in values):
            return None
        # a ground truth from another source may hold anything: reject what is not a gear
        try:
            z1, z2 = (operator.index(values[k]) for k in ('n_teeth_1', 'n_teeth_2'))
            module_m = float(values['module_m'])
            alpha = float(values['pressure_angle_rad'])
        except (TypeError, ValueError) as exc:
            raise ValueError(f'gear geometry of the ground truth is not numeric: {exc}') from exc
        if (z1 < 1 or z2 < 1 or not math.isfinite(module_m) or module_m <= 0.0
                or not math.isfinite(alpha) or not 0.0 < alpha < 0.5 * math.pi):
            raise ValueError(f'gear geometry of the ground truth is not physical: n_teeth '
                             f'{z1}, {z2}, module_m {module_m:g}, pressure_angle_rad '
                             f'{alpha:g}')
        return NominalGearing(n_teeth_1=z1, n_teeth_2=z2, module_m=module_m,
                              pressure_angle_rad=alpha)

    def _on_ground_truth(self, msg) -> None:
        try:
            geometry = self._geometry_from(msg.config_yaml)
        except ValueError as exc:
            self.last_error = f'ground truth rejected: {exc}'
            self.n_malformed += 1
            self.get_logger().error(self.last_error, throttle_duration_sec=5.0)
            return
        if not (math.isfinite(msg.output_torque_n_m) and math.isfinite(msg.input_speed_rad_s)):
            self.last_error = (f'ground truth rejected: operating point not finite '
                               f'({msg.output_torque_n_m}, {msg.input_speed_rad_s})')
            self.n_malformed += 1
            self.get_logger().error(self.last_error, throttle_duration_sec=5.0)
            return
        if geometry is not None:
            self._geometry = geometry
        key = (round(msg.output_torque_n_m, 9), round(msg.input_speed_rad_s, 9))
        last_key = self._pending_gt[-1][1] if self._pending_gt else self._gt_key
        if key == last_key:
            return
        if self._gt_key is None:  # the first one: holds from the start of the stream
            self._gt_key = key
            self._torque = float(msg.output_torque_n_m)
            self._speed = float(msg.input_speed_rad_s)
            self._restart_window(int(msg.first_sample_index))
            return
        # Applied in stream order, when the block data reach its stamp: the ground truth comes
        # on its own topic and may overtake blocks still queued for this node.
        self._pending_gt.append((_stamp_s(msg.header.stamp), key, float(msg.output_torque_n_m),
                                 float(msg.input_speed_rad_s), int(msg.first_sample_index)))

    def _apply_pending_ground_truth(self, b: int) -> int:
        """Apply the changes the data have reached; returns the end of the usable data."""
        enc = self.buffers[next(iter(self._topics))]
        while self._pending_gt and enc.fs_hz > 0:
            stamp, key, torque, speed, first = self._pending_gt[0]
            idx = enc.start + int(round((stamp - enc.start_stamp_s) * enc.fs_hz))
            if idx > b:
                return b
            self._analyse_due(min(b, idx))  # a window due before the change comes first
            self._pending_gt.pop(0)
            self._gt_key = key
            self._torque, self._speed = torque, speed
            self._note_event(f'operating point changed to {torque:g} N m, {speed:.6g} rad/s '
                             f'from sample {first}: averages restarted')
            self._restart_window(idx)
        return b

    def _restart_window(self, from_index: int) -> None:
        fs = next((b.fs_hz for b in self.buffers.values() if b.fs_hz > 0), 0.0)
        settle = int(round(self._p('settle_s') * fs)) if fs else 0
        self._valid_from = from_index + settle
        self._last_end = -1
        self._ensembles = self._new_ensembles()

    def _note_event(self, text: str) -> None:
        self.last_event = text
        self._event_pending = True
        self.get_logger().info(text)

    def _on_block(self, topic: str, msg) -> None:
        buf = self.buffers[topic]
        try:
            n_ch = len(msg.channel_names)
            flat = np.frombuffer(msg.data, dtype=np.float64)
            if n_ch == 0 or msg.n_samples == 0 or flat.size != int(msg.n_samples) * n_ch:
                raise ValueError(f'{flat.size} values for {msg.n_samples} samples x {n_ch} '
                                 f'channels')
            fs_hz = float(msg.sample_rate_hz)
            if not (math.isfinite(fs_hz) and fs_hz > 0.0):
                raise ValueError(f'sample_rate_hz = {fs_hz!r} (must be finite and > 0)')
            names = list(msg.channel_names)
            missing = [c for c in buf.columns if c not in names]
            if missing:
                raise ValueError(f'channels {missing} missing (has {names})')
            values = flat.reshape(int(msg.n_samples), n_ch)[:, [names.index(c)
                                                                for c in buf.columns]]
            if not np.all(np.isfinite(values)):
                # rejected whole: the next block then shows as a gap, so no revolution is
                # averaged across the bad samples
                raise ValueError('non-finite samples')
        except ValueError as exc:
            self.last_error = f'{topic}: malformed block: {exc}'
            self.n_malformed += 1
            self.get_logger().error(self.last_error, throttle_duration_sec=5.0)
            return
        first = int(msg.first_sample_index)
        stamp = _stamp_s(msg.header.stamp)
        self.latest_stamp_s = max(self.latest_stamp_s, stamp + msg.n_samples / fs_hz)
        event = buf.push(first, stamp, fs_hz, values)
        if event:
            self._note_event(f'{topic}: {event}; window restarted')
            if event.startswith('restart'):
                self._restart_window(first)
            else:
                self._last_end = -1
        self._maybe_analyse()

    # -- analysis ------------------------------------------------------------------------------

    def _common_range(self) -> tuple[int, int]:
        a = max([b.start for b in self.buffers.values()] + [self._valid_from])
        b = min(b.end for b in self.buffers.values())
        return a, b

    def _maybe_analyse(self) -> None:
        if any(b.end < 0 for b in self.buffers.values()):
            return
        if self._geometry is None:  # no ground truth yet: keep the last 10 s only
            buf = next(iter(self.buffers.values()))
            self._trim(buf.end - int(10.0 * buf.fs_hz))
            return
        _, b = self._common_range()
        b = self._apply_pending_ground_truth(b)
        self._analyse_due(b)

    def _analyse_due(self, b: int) -> None:
        """Run the pipeline if the data up to stream index ``b`` complete a window."""
        a = self._common_range()[0]
        if b - a < 16:
            return
        enc = self.buffers[next(iter(self._topics))]
        theta = enc.take(a, b)[:, 0]
        revs = abs(theta[-1] - theta[0]) / (2 * math.pi)
        w = self.settings.window_revolutions
        hop = self._p('hop_revolutions') or w
        guard = 2.0  # the pipeline keeps 1.5 revolutions of margin for the anti-alias filter
        if revs < w + guard:
            self._trim(a)
            return
        if self._last_end >= a:
            idx_last = self._last_end - a
            revs_new = abs(theta[-1] - theta[min(idx_last, theta.size - 1)]) / (2 * math.pi)
            if revs_new < hop:
                return
        rev_samples = (b - a) / revs
        start = max(a, b - int(math.ceil((w + guard + 0.5) * rev_samples)))
        self._analyse(start, b)
        self._last_end = b
        keep = self._p('buffer_revolutions') or (w + hop + 4)
        self._trim(max(a, b - int(keep * rev_samples)))

    def _trim(self, index: int) -> None:
        for buf in self.buffers.values():
            buf.trim_before(index)

    def _analyse(self, a: int, b: int) -> None:
        from gear_analysis.errors import AnalysisError
        from gear_analysis.diagnosis.pipeline import RigSignals, analyze

        enc_topic, te_topic = list(self._topics)[:2]
        enc = self.buffers[enc_topic]
        rates = {t: buf.fs_hz for t, buf in self.buffers.items()}
        if any(fs != enc.fs_hz for fs in rates.values()):
            # the window is cut by sample index: topics at different rates do not line up
            error = 'topics disagree on the sample rate: ' + ', '.join(
                f'{t}={fs:g} Hz' for t, fs in rates.items())
            self.last_error = error
            self.get_logger().error(f'analysis skipped: {error}', throttle_duration_sec=5.0)
            self._publish_statuses(None, error=error)
            return
        cols = {}
        for topic, buf in self.buffers.items():
            block = buf.take(a, b)
            for j, name in enumerate(buf.columns):
                cols[(topic, name)] = block[:, j]
        vib = cols.get((self._vib_topic, self._vib_channel)) if self._vib_topic else None
        start_stamp = enc.start_stamp_s + (a - enc.start) / enc.fs_hz
        signals = RigSignals(
            fs_hz=enc.fs_hz, sample_index=np.arange(a, b, dtype=np.int64),
            theta_1_rad=np.ascontiguousarray(cols[(enc_topic, 'theta_1')]),
            theta_2_rad=np.ascontiguousarray(cols[(enc_topic, 'theta_2')]),
            lte_rad=np.ascontiguousarray(cols[(te_topic, 'lte')]),
            vibration=None if vib is None else np.ascontiguousarray(vib),
            vibration_name=f'{self._vib_topic}:{self._vib_channel}' if vib is not None else '',
            vibration_unit='', start_time_s=start_stamp,
            output_torque_n_m=self._torque, input_speed_rad_s=self._speed)
        t0 = time.perf_counter()
        try:
            result = analyze(signals, self._geometry, settings=self.settings,
                             ensembles=self._ensembles)
        except AnalysisError as exc:
            self.last_error = str(exc)
            self.get_logger().error(f'analysis failed: {exc}', throttle_duration_sec=5.0)
            self._publish_statuses(None, error=str(exc))
            return
        self.last_analysis_s = time.perf_counter() - t0
        self.last_error = ''
        self.n_diagnoses += 1
        self.last_window_end_s = result.window.end_time_s
        self._diag_pub.publish(self.diagnosis_msg(result, te_topic))
        self._event_pending = False
        self._publish_statuses(result)

    @staticmethod
    def diagnosis_msg(result, source_topic: str):
        """``gear_msgs/Diagnosis`` of a :class:`gear_analysis.diagnosis.pipeline.Diagnosis`."""
        import array

        from gear_msgs.msg import Diagnosis, GearDiagnosis

        w = result.window
        msg = Diagnosis()
        msg.header.stamp = _time_msg(w.end_time_s)
        msg.header.frame_id = 'gear_rig'
        msg.window_start = _time_msg(w.start_time_s)
        msg.window_first_sample_index = int(w.first_sample_index)
        msg.window_n_samples = int(w.n_samples)
        msg.window_revolutions = float(w.revolutions)
        msg.output_torque_n_m = float(result.output_torque_n_m)
        msg.input_speed_rad_s = float(result.input_speed_rad_s)
        msg.source_topic = source_topic if result.source_topic == 'lte' else result.source_topic
        gears = []
        for g in result.gears:
            out = GearDiagnosis(target=g.target, per_pair=bool(g.per_pair), fault=g.fault,
                                index_error_detected=bool(g.index_error_detected),
                                index_error_score=float(g.index_error_score),
                                runout_detected=bool(g.runout_detected),
                                runout_score=float(g.runout_score))
            out.feature_names = list(g.feature_names)
            out.feature_values = array.array('d', [float(v) for v in g.feature_values])
            gears.append(out)
        msg.gears = gears
        return msg

    # -- /diagnostics --------------------------------------------------------------------------

    def _publish_statuses(self, result, error: str = '') -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        statuses = []
        if result is None:
            statuses.append(DiagnosticStatus(level=DiagnosticStatus.ERROR,
                                             name=f'{ANALYZER_NODE_NAME}: analysis',
                                             hardware_id='gear_rig',
                                             message=f'analysis failed: {error}'))
        else:
            for g in result.gears:
                level = (DiagnosticStatus.WARN if g.index_error_detected or g.runout_detected
                         else DiagnosticStatus.OK)
                kv = {'fault': g.fault,
                      'index_error_detected': str(g.index_error_detected).lower(),
                      'index_error_score': f'{g.index_error_score:.6g}',
                      'runout_detected': str(g.runout_detected).lower(),
                      'runout_score': f'{g.runout_score:.6g}',
                      'window_first_sample_index': str(result.window.first_sample_index),
                      'window_revolutions': f'{result.window.revolutions:g}',
                      'output_torque_n_m': f'{result.output_torque_n_m:g}',
                      'input_speed_rad_s': f'{result.input_speed_rad_s:.6g}'}
                kv.update({f'feature.{k}': f'{v:.6g}' for k, v in g.features().items()})
                kv.update({f'metric.{k}': f'{v:.6g}' for k, v in result.metrics.items()})
                statuses.append(DiagnosticStatus(
                    level=level, name=f'{ANALYZER_NODE_NAME}: {g.target}',
                    hardware_id='gear_rig', message=g.fault,
                    values=[KeyValue(key=k, value=v) for k, v in kv.items()]))
        self._last_statuses = statuses
        msg = DiagnosticArray(status=statuses + [self._stream_status()])
        msg.header.stamp = _time_msg(self.latest_stamp_s)
        self._status_pub.publish(msg)

    def _stream_status(self):
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        # a lost stretch shows on every topic: count the topic that saw the most
        gaps = max(b.gaps for b in self.buffers.values())
        restarts = max(b.restarts for b in self.buffers.values())
        received = min(b.samples_received for b in self.buffers.values())
        level = DiagnosticStatus.WARN if self._event_pending else DiagnosticStatus.OK
        if self._geometry is None and received > 0:
            level = DiagnosticStatus.WARN
        message = (self.last_event if self._event_pending else
                   'no ground truth yet (gear geometry unknown)' if self._geometry is None
                   else 'ok')
        kv = {'samples_received': str(received), 'gaps': str(gaps), 'restarts': str(restarts),
              'gaps_per_topic': ', '.join(f'{t}={b.gaps}' for t, b in self.buffers.items()),
              'diagnoses': str(self.n_diagnoses), 'malformed_blocks': str(self.n_malformed),
              'latest_sample_time_s': f'{self.latest_stamp_s:.6f}',
              'backlog_s': f'{max(0.0, self.latest_stamp_s - self.last_window_end_s):.6f}',
              'analysis_time_s': f'{self.last_analysis_s:.6f}',
              'last_event': self.last_event, 'last_error': self.last_error}
        return DiagnosticStatus(level=level, name=f'{ANALYZER_NODE_NAME}: stream',
                                hardware_id='gear_rig', message=message,
                                values=[KeyValue(key=k, value=v) for k, v in kv.items()])

    def _publish_stream_status(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        msg = DiagnosticArray(status=[self._stream_status()])
        msg.header.stamp = _time_msg(self.latest_stamp_s)
        try:
            self._status_pub.publish(msg)
        except Exception:  # noqa: BLE001 - shutting down
            pass


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``analyzer`` console script (``ros2 run gear_analysis analyzer``)."""
    argv = list(sys.argv if argv is None else ['analyzer'] + list(argv))
    stop = threading.Event()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    status = 0
    try:
        node = AnalyzerNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, rclpy.exceptions.ParameterException) as exc:
        print(f'analyzer: {exc}', file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status


if __name__ == '__main__':
    sys.exit(main())
