"""``analyzer``: the live condition-monitoring node of the rig (node name ``gear_analyzer``).

A thin node over plain modules: :class:`gear_analysis.stream.LiveWindows` and
:class:`~gear_analysis.stream.TachBuffers` (buffers, the newest-window schedule),
:func:`gear_analysis.io.blocks.rig_signals_from_window` (window -> RigSignals),
:func:`gear_analysis.diagnosis.sources.diagnose` (the verdict from the ``source`` parameter:
``vibration``, ``lte`` or ``auto``) and :mod:`gear_analysis.ros.messages` (Diagnosis messages,
/diagnostics statuses). The subscription callbacks only check, convert and buffer a block; a
worker thread takes the newest complete window and analyses it, so the analysis never holds the
readers back. A lossy consumer by design (:func:`gear_rig.contract.qos.lossy_reader_qos`): the
windows it had no time for are counted (``windows_skipped``), never queued.

Publishes per window one ``gear_rig/diagnosis`` (``gear_msgs/Diagnosis``) per source that gave
a verdict and the /diagnostics statuses; every wall second the ``stream`` status. The gear
geometry comes from the ground truth (:func:`gear_rig.contract.truth.gearing_from_config_yaml`;
one it cannot read is rejected with the reason) unless the four ``gears.*`` parameters give it
(a real rig). It never imports gear_sim: topic names are parameters whose defaults are the
rig's relative names (:mod:`gear_rig.contract.channels`). Parameters, inputs and statuses in
full: docs/live_rig.md, "Analysis node".
"""
from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
from rclpy.node import Node

from gear_analysis.ros.messages import block_values, diagnosis_msg, stream_status_level
from gear_analysis.ros.messages import stream_status_values, verdict_statuses
from gear_analysis.ros.parameters import ANALYZER_NODE_NAME, ANALYZER_PARAMETERS, GEAR_KEYS
from gear_analysis.ros.parameters import WINDOW_KEYS, check_source, fixed_gearing
from gear_rig import node_support as ns
from gear_rig.contract import channels, qos
from gear_rig.contract.stamps import stamp_to_s
from gear_rig.memory import Trimmer

class AnalyzerNode(Node):
    """The ``gear_analyzer`` node; see the module docstring. Call :meth:`configure` next."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__(ANALYZER_NODE_NAME, **node_kwargs)
        for spec in ANALYZER_PARAMETERS:
            ns.declare_spec(self, spec)
        ns.accept_integers_for_doubles(self)

    def configure(self) -> None:
        """Check the parameters, build the stream core, subscribe, start the worker."""
        from diagnostic_msgs.msg import DiagnosticArray
        from gear_msgs.msg import Diagnosis, GroundTruth, SignalBlock, TachPulses

        from gear_analysis.diagnosis.pipeline import AnalysisSettings
        from gear_analysis.diagnosis.sources import SOURCES
        from gear_analysis.stream import LiveWindows, TachBuffers, live_spans, needed_columns

        p = self._p
        self._fixed_gearing = fixed_gearing({k: p(f'gears.{k}') for k in GEAR_KEYS})
        self.source = check_source(p('source'), SOURCES)
        self.settings = AnalysisSettings(**{k: int(p(k)) for k in WINDOW_KEYS})
        due, span = live_spans(self.source, self.settings)
        self._vib = (p('vibration_topic'), p('vibration_channel'))
        self._enc, self._te = p('encoder_topic'), p('transmission_error_topic')
        self._acc = p('accelerometer_topic') if self.source != 'lte' else ''
        topics = needed_columns(self._enc, self._te, self._vib, self._acc,
                                channels.ACCELEROMETER_CHANNELS)
        self.windows = LiveWindows(topics, window_revolutions=due, span_revolutions=span,
                                   hop_revolutions=p('hop_revolutions'),
                                   settle_s=p('settle_s'), max_buffer_s=p('buffer_max_s'))
        shafts = tuple(s for s in ('input', 'output') if p(f'tachometer_{s}_topic'))
        self.tach = TachBuffers(shafts, max_buffer_s=p('buffer_max_s'))
        self._first_stamp_s = None
        self._lock = threading.Lock()        # the stream core: callbacks vs worker vs timer
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.geometry = self._fixed_gearing
        self._gt_key = None
        self._epoch = -1
        self._ensembles = None
        self.n_diagnoses = self.n_malformed = 0
        #: Diagnosis messages published, and windows without a verdict, per source
        self.n_by_source = {src: 0 for src in ('vibration', 'lte')}
        self.n_no_verdict = {src: 0 for src in ('vibration', 'lte')}
        self.last_source_error = ''
        self.last_error = self.last_event = ''
        self.last_analysis_s = 0.0
        self._busy_since = 0.0
        self._reported_counts = (0, 0, 0)
        self.trimmer = Trimmer()   # hands freed window buffers back (docs/live_rig.md, memory)
        self._subs = [self.create_subscription(
            SignalBlock, topic, lambda m, _t=topic: self._on_block(_t, m),
            qos.lossy_reader_qos()) for topic in topics]
        for shaft in self.tach.buffers:
            topic = p(f'tachometer_{shaft}_topic')
            if topic:
                self._subs.append(self.create_subscription(
                    TachPulses, topic, lambda m, _s=shaft: self._on_tach(_s, m),
                    qos.lossy_reader_qos()))
        self.create_subscription(GroundTruth, p('ground_truth_topic'), self._on_ground_truth,
                                 qos.latched_qos())
        self._diag_pub = self.create_publisher(Diagnosis, p('diagnosis_topic'), qos.event_qos())
        self._status_pub = self.create_publisher(DiagnosticArray, channels.DIAGNOSTICS_TOPIC,
                                                 qos.event_qos())
        self.create_timer(1.0, self._publish_stream_status)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._worker = threading.Thread(target=self._work, name='gear_analysis', daemon=True)
        self._worker.start()
        self.get_logger().info(f'analysing {list(topics)}, source {self.source}, windows (LTE, '
                               f'vibration) {[p(k) for k in WINDOW_KEYS]} revolutions, due {due}')

    def _p(self, name):
        return self.get_parameter(name).value

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult

        for prm in params:
            if isinstance(prm.value, float) and not math.isfinite(prm.value):
                return SetParametersResult(successful=False, reason=f'{prm.name} must be finite')
        with self._lock:
            for prm in params:
                if prm.name == 'hop_revolutions':
                    self.windows.hop_revolutions = (float(prm.value)
                                                    or float(self.windows.window_revolutions))
                elif prm.name == 'settle_s':
                    self.windows.settle_s = float(prm.value)
        return SetParametersResult(successful=True)

    def stop(self) -> None:
        """Stop the worker after the window it is on."""
        self._stop.set()
        self._wake.set()
        worker = getattr(self, '_worker', None)
        if worker is not None:
            worker.join(30.0)
            # a last stream status, so that even a run shorter than one status period records
            # the final window account (the recorder stops after the analyser)
            from rclpy.duration import Duration

            self._publish_stream_status()
            self._status_pub.wait_for_all_acked(Duration(seconds=2.0))

    # -- inputs (executor thread) --------------------------------------------------------------

    def _reject(self, what: str) -> None:
        self.last_error = what
        self.n_malformed += 1
        self.get_logger().error(what, throttle_duration_sec=5.0)

    def _on_ground_truth(self, msg) -> None:
        from gear_rig.contract.truth import GroundTruthError, cached_gearing_from_config_yaml

        try:
            geometry = self._fixed_gearing or cached_gearing_from_config_yaml(msg.config_yaml)
        except GroundTruthError as exc:
            self._reject(f'ground truth rejected: {exc}')
            return
        torque, speed = float(msg.output_torque_n_m), float(msg.input_speed_rad_s)
        if not (math.isfinite(torque) and math.isfinite(speed)):
            self._reject(f'ground truth rejected: operating point {torque!r} N m, {speed!r} rad/s')
            return
        self.geometry = geometry
        key = (torque, speed, int(msg.first_sample_index))
        if key != self._gt_key:
            self._gt_key = key
            with self._lock:
                self.windows.operating_point(stamp_to_s(msg.header.stamp), torque, speed,
                                             f'operating point {torque:g} N m, {speed:.6g} rad/s '
                                             f'from sample {key[2]}: averages restarted')
            self._wake.set()

    def _on_block(self, topic: str, msg) -> None:
        try:
            values = block_values(msg, self.windows.topics[topic])
        except ValueError as exc:
            self._reject(f'{topic}: malformed block: {exc}')
            return
        with self._lock:
            if self._first_stamp_s is None:
                self._first_stamp_s = stamp_to_s(msg.header.stamp)
            event = self.windows.push(topic, int(msg.first_sample_index),
                                      stamp_to_s(msg.header.stamp), float(msg.sample_rate_hz),
                                      values)
        if event:
            self.last_event = f'{topic}: {event}; window restarted'
            self.get_logger().info(self.last_event)
        self._wake.set()

    def _on_tach(self, shaft: str, msg) -> None:
        try:
            with self._lock:
                event = self.tach.push(shaft, int(msg.first_pulse_index),
                                       float(msg.interval_start_s), float(msg.interval_end_s),
                                       np.frombuffer(msg.pulse_times_s, dtype=np.float64))
        except ValueError as exc:
            self._reject(f'tachometer {shaft}: malformed pulses: {exc}')
            return
        if event:
            self.last_event = f'tachometer {shaft}: {event}'
            self.get_logger().info(self.last_event)
        self._wake.set()

    # -- analysis (worker thread) --------------------------------------------------------------

    def _work(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(0.5)
            self._wake.clear()
            while not self._stop.is_set():
                with self._lock:
                    ready = self.geometry is not None and not (
                        self._acc and self._first_stamp_s is not None
                        and self.tach.lagging(self.windows.latest_stamp_s, self._first_stamp_s))
                    limit = (self.tach.window_end_limit(self.windows.latest_stamp_s)
                             if self._acc else None)   # whole revolutions inside the pulses
                    window = self.windows.next_window(limit) if ready else None
                    if window is not None:
                        tach = self.tach.for_window(window.start_stamp_s, window.end_stamp_s)
                        self.tach.trim_before(window.start_stamp_s)
                if window is None:
                    self.trimmer.maybe()
                    break
                self._busy_since = time.monotonic()
                try:
                    self._analyse(window, tach)
                except Exception as exc:  # noqa: BLE001 - the node must stay up and say why
                    self.last_error = f'analysis raised {exc!r}'
                    self.get_logger().error(self.last_error, throttle_duration_sec=5.0)
                self._busy_since = 0.0

    def _analyse(self, w, tach: dict) -> None:
        from gear_analysis.diagnosis.metrics import VarianceEnsemble
        from gear_analysis.errors import AnalysisError
        from gear_analysis.io.blocks import rig_signals_from_window
        from gear_analysis.stream import diagnose_window

        if w.epoch != self._epoch:   # NA4/NB4 reference: per operating condition
            self._epoch = w.epoch
            self._ensembles = {'na4': VarianceEnsemble(), 'nb4': VarianceEnsemble()}
        signals = rig_signals_from_window(w, encoders=self._enc, transmission_error=self._te,
                                 vibration=self._vib, accelerometers=self._acc, tach=tach)
        t0 = time.perf_counter()
        try:   # the vibration verdict waits for its longer window after a start or a change
            result = diagnose_window(signals, self.geometry, source=self.source,
                                     revolutions=w.revolutions, settings=self.settings,
                                     ensembles=self._ensembles)
        except AnalysisError as exc:
            self.last_error = f'analysis failed: {exc}'
            self.get_logger().error(self.last_error, throttle_duration_sec=5.0)
            self._publish_statuses([('ERROR', ns.status_name(self, 'analysis'),
                                     self.last_error, {})])
            return
        self.last_analysis_s = time.perf_counter() - t0
        self.last_error = ''
        self.n_diagnoses += 1
        if self.n_diagnoses == 1:
            self.get_logger().info(f'first verdict after {self.last_analysis_s:.1f} s of '
                                   'analysis (includes the Numba compile or cache load)')
        for src, why in result.errors.items():
            self.n_no_verdict[src] += 1
            self.last_source_error = f'{src}: {why}'
        for src, d in result.by_source.items():
            self._diag_pub.publish(diagnosis_msg(d))
            self.n_by_source[src] += 1
        self._publish_statuses(verdict_statuses(result, lambda part: ns.status_name(self, part)))

    # -- /diagnostics --------------------------------------------------------------------------

    def _publish_statuses(self, statuses) -> None:
        msg = ns.diagnostic_array(self.windows.latest_stamp_s,
                                  list(statuses) + [self._stream_status()])
        try:
            self._status_pub.publish(msg)
        except Exception:  # noqa: BLE001 - shutting down
            pass

    def _stream_status(self):
        with self._lock:
            stats = self.windows.stats()
            event = self.windows.last_event or self.last_event
            tach_stats = self.tach.stats()
            gaps = {t: b.gaps for t, b in self.windows.buffers.items()}
        busy = time.monotonic() - self._busy_since if self._busy_since else 0.0
        level, message, self._reported_counts = stream_status_level(
            stats, geometry_known=self.geometry is not None,
            reported_counts=self._reported_counts, event=event)
        kv = stream_status_values(
            stats, tach_stats, source=self.source, n_by_source=self.n_by_source,
            n_no_verdict=self.n_no_verdict, last_source_error=self.last_source_error,
            n_diagnoses=self.n_diagnoses, n_malformed=self.n_malformed,
            last_analysis_s=self.last_analysis_s, busy_s=busy, gaps_per_topic=gaps,
            last_event=event, last_error=self.last_error) | self.trimmer.stats()
        return (level, ns.status_name(self, 'stream'), message, kv)

    def _publish_stream_status(self) -> None:
        self._publish_statuses([])


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``analyzer`` console script (``ros2 run gear_analysis analyzer``)."""
    from gear_rig.contract.truth import GroundTruthError

    return ns.run_node(AnalyzerNode, argv, prog='analyzer', start=AnalyzerNode.configure,
                       stop=AnalyzerNode.stop, config_errors=(GroundTruthError,))


if __name__ == '__main__':
    sys.exit(main())
