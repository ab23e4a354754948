"""``analyzer``: the live condition-monitoring node of the rig (node name ``gear_analyzer``).

A thin node over two cores: :class:`gear_analysis.stream.LiveWindows` (buffers and the window
schedule; :class:`~gear_analysis.stream.TachBuffers` for the tachometer pulses) and
:func:`gear_analysis.diagnosis.sources.diagnose`, which gives the verdict from the source the
``source`` parameter names: ``vibration`` (order tracking on the tachometers, TSA of the housing
accelerometers, GMF-band demodulation), ``lte`` (transmission error from the measured encoders)
or ``auto`` (every source the inputs allow; the default). The subscription callbacks only
check, convert and buffer a block (microseconds); a worker thread takes the newest complete window
and analyses it, so the analysis never holds the readers back.

Flow control (:mod:`gear_rig.contract.qos`): the analyser is a lossy consumer by design. Its block
readers are RELIABLE + KEEP_LAST (:func:`~gear_rig.contract.qos.lossy_reader_qos`): they never
slow the simulator or cost the recorder anything. When the analysis is slower than the stream,
the windows it had no time for are counted (``windows_skipped``), never queued; a block the
reader itself replaced unread would show as a gap (``gaps``, ``samples_lost``).

Inputs: the measured encoders, the transmission error, the vibration channel for the metrics,
the housing accelerometers (every channel, ``clipped`` as the clip flags; not with
``source:=lte``) and the tachometer pulses of both shafts (``gear_msgs/TachPulses``), all with
the lossy reader policy. Publishes per window one ``gear_rig/diagnosis`` (``gear_msgs/Diagnosis``,
``source`` set, the condition metrics as ``metric_names``/``metric_values``) per source that
gave a verdict, and ``/diagnostics``: one status per source and gear or pair (``'<node>:
<source>/<target>'``: OK healthy, WARN a fault), one ``'<node>: <source>'`` per source (OK,
or WARN with the reason the source gave no verdict in this window), ERROR ``analysis`` when no
source could; and, every wall second, the ``stream``
status: samples received, gaps, restarts, windows due / analysed / skipped, ``backlog_s`` (stream
time received and not yet covered by a verdict, measured when the status is sent, also while the
worker is busy), analysis time, buffered bytes.

The gear geometry comes from the ground truth (:func:`gear_rig.contract.truth.
gearing_from_config_yaml`; a ground truth it cannot read is rejected with the reason) unless the
four ``gears.*`` parameters give it (a real rig). This package must run on recordings of a real
rig, so it never imports gear_sim: the topic names are parameters whose defaults are the rig's
relative names (``gear_rig.contract.channels``).
"""
from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
from rclpy.node import Node

from gear_analysis.ros.messages import block_values, diagnosis_msg, gear_status_values
from gear_rig import node_support as ns
from gear_rig.contract import channels, qos
from gear_rig.contract.stamps import stamp_to_s

ANALYZER_NODE_NAME = 'gear_analyzer'
GEAR_KEYS = ('n_teeth_1', 'n_teeth_2', 'module_m', 'pressure_angle_rad')


class AnalyzerNode(Node):
    """The ``gear_analyzer`` node; see the module docstring. Call :meth:`configure` next."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__(ANALYZER_NODE_NAME, **node_kwargs)
        d = ns.declare
        for name, default, text in (
                ('encoder_topic', channels.ENCODERS, 'SignalBlock topic with theta_1, theta_2 '
                 '[rad, unwrapped]'),
                ('transmission_error_topic', channels.TRANSMISSION_ERROR,
                 'SignalBlock topic with lte [rad] (eq. 5)'),
                ('vibration_topic', channels.BEARING_FORCES, 'SignalBlock topic of the vibration '
                 'channel for the metrics (empty: none)'),
                ('vibration_channel', '1b1_loa', 'channel of vibration_topic (default: line-of-'
                 'action force of bearing 1b1 [N])'),
                ('accelerometer_topic', channels.ACCELEROMETERS, 'SignalBlock topic of the '
                 'housing accelerometers for the vibration source (empty: none)'),
                ('tachometer_input_topic', channels.TACHOMETERS['input'], 'TachPulses topic of '
                 'the input shaft (empty: none; the vibration source then tracks theta_1)'),
                ('tachometer_output_topic', channels.TACHOMETERS['output'], 'TachPulses topic '
                 'of the output shaft (empty: none)'),
                ('ground_truth_topic', channels.GROUND_TRUTH, 'GroundTruth topic (operating '
                 'point; geometry in config_yaml)'),
                ('diagnosis_topic', channels.DIAGNOSIS, 'where the Diagnosis goes')):
            d(self, name, default, text, read_only=True)
        d(self, 'source', 'auto', "what the verdict rests on: 'vibration' (tachometers + "
          "accelerometers), 'lte' (transmission error from the measured encoders) or 'auto' "
          '(every source the inputs allow, one Diagnosis each)', read_only=True)
        d(self, 'window_revolutions', 8, '[1] complete input-shaft revolutions per verdict',
          low=1, high=1000, read_only=True)
        d(self, 'hop_revolutions', 0.0, '[1] input-shaft revolutions between verdicts (0 = '
          'window_revolutions); live', low=0.0, high=1000.0)
        d(self, 'settle_s', 0.1, '[s] stream time skipped after an operating-point change or '
          'restart (the simulator ramps over simulation.ramp_duration_s); live', low=0.0,
          high=100.0)
        d(self, 'buffer_max_s', 20.0, '[s] most stream time buffered per topic (memory bound '
          'at low speed)', low=0.1, high=600.0, read_only=True)
        d(self, 'gears.n_teeth_1', 0, '[1] teeth of gear 1 (0: all four gears.* from the '
          'ground truth)', low=0, high=400, read_only=True)
        d(self, 'gears.n_teeth_2', 0, '[1] teeth of gear 2', low=0, high=400, read_only=True)
        d(self, 'gears.module_m', 0.0, '[m] module', low=0.0, high=0.1, read_only=True)
        d(self, 'gears.pressure_angle_rad', 0.0, '[rad] rack pressure angle', low=0.0,
          high=0.62, read_only=True)
        ns.accept_integers_for_doubles(self)

    def configure(self) -> None:
        """Check the parameters, build the stream core, subscribe, start the worker."""
        from diagnostic_msgs.msg import DiagnosticArray
        from gear_msgs.msg import Diagnosis, GroundTruth, SignalBlock, TachPulses

        from gear_analysis.diagnosis.pipeline import AnalysisSettings
        from gear_analysis.diagnosis.sources import SOURCES
        from gear_analysis.stream import LiveWindows, TachBuffers
        from gear_rig.contract.truth import nominal_gearing

        p = self._p
        given = [p(f'gears.{k}') for k in GEAR_KEYS]
        self._fixed_gearing = None
        if any(given):
            if not all(given):
                raise ValueError('give all four gears.* parameters or none (then the ground '
                                 f'truth supplies them): got {dict(zip(GEAR_KEYS, given))}')
            self._fixed_gearing = nominal_gearing(*given)
        self.source = p('source')
        if self.source not in SOURCES:
            raise ValueError(f'source must be one of {", ".join(SOURCES)}, got '
                             f'{self.source!r}')
        self.settings = AnalysisSettings(window_revolutions=int(p('window_revolutions')))
        self._vib = (p('vibration_topic'), p('vibration_channel'))
        self._enc, self._te = p('encoder_topic'), p('transmission_error_topic')
        self._acc = p('accelerometer_topic') if self.source != 'lte' else ''
        topics = {self._enc: ('theta_1', 'theta_2')}

        def need(topic, *columns):
            topics[topic] = topics.get(topic, ()) + tuple(c for c in columns
                                                          if c not in topics.get(topic, ()))
        if self._te:
            need(self._te, 'lte')
        if self._vib[0]:
            need(*self._vib)
        if self._acc:
            need(self._acc, *channels.ACCELEROMETER_CHANNELS)
        self.windows = LiveWindows(topics, window_revolutions=self.settings.window_revolutions,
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
        self.get_logger().info(f'analysing {list(topics)} in windows of '
                               f'{self.settings.window_revolutions} revolutions, source '
                               f'{self.source}')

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

    # -- inputs (executor thread) --------------------------------------------------------------

    def _reject(self, what: str) -> None:
        self.last_error = what
        self.n_malformed += 1
        self.get_logger().error(what, throttle_duration_sec=5.0)

    def _on_ground_truth(self, msg) -> None:
        from gear_rig.contract.truth import GroundTruthError, gearing_from_config_yaml

        try:
            geometry = self._fixed_gearing or gearing_from_config_yaml(msg.config_yaml)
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
                    window = self.windows.next_window() if ready else None
                    if window is not None:
                        tach = self.tach.for_window(window.start_stamp_s, window.end_stamp_s)
                        self.tach.trim_before(window.start_stamp_s)
                if window is None:
                    break
                self._busy_since = time.monotonic()
                try:
                    self._analyse(window, tach)
                except Exception as exc:  # noqa: BLE001 - the node must stay up and say why
                    self.last_error = f'analysis raised {exc!r}'
                    self.get_logger().error(self.last_error, throttle_duration_sec=5.0)
                self._busy_since = 0.0

    def _analyse(self, w, tach: dict) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus as S

        from gear_analysis.diagnosis.metrics import VarianceEnsemble
        from gear_analysis.diagnosis.sources import diagnose
        from gear_analysis.errors import AnalysisError

        if w.epoch != self._epoch:   # NA4/NB4 reference: per operating condition
            self._epoch = w.epoch
            self._ensembles = {'na4': VarianceEnsemble(), 'nb4': VarianceEnsemble()}
        signals = window_signals(w, encoders=self._enc, transmission_error=self._te,
                                 vibration=self._vib, accelerometers=self._acc, tach=tach)
        t0 = time.perf_counter()
        try:
            result = diagnose(signals, self.geometry, source=self.source,
                              settings=self.settings, ensembles=self._ensembles)
        except AnalysisError as exc:
            self.last_error = f'analysis failed: {exc}'
            self.get_logger().error(self.last_error, throttle_duration_sec=5.0)
            self._publish_statuses([(S.ERROR, ns.status_name(self, 'analysis'),
                                     self.last_error, {})])
            return
        self.last_analysis_s = time.perf_counter() - t0
        self.last_error = ''
        self.n_diagnoses += 1
        if self.n_diagnoses == 1:
            self.get_logger().info(f'first verdict after {self.last_analysis_s:.1f} s of '
                                   'analysis (includes the Numba compile or cache load)')
        statuses = []
        for src, why in result.errors.items():
            self.n_no_verdict[src] += 1
            self.last_source_error = f'{src}: {why}'
        for src, d in result.by_source.items():
            self._diag_pub.publish(diagnosis_msg(d))
            self.n_by_source[src] += 1
            statuses.append((S.OK, ns.status_name(self, src),
                             ', '.join(f'{g.target}: {g.fault}' for g in d.gears),
                             {'source': src, 'source_topic': d.source_topic,
                              'window_first_sample_index': d.window.first_sample_index,
                              'agree': str(result.agree).lower()}))
            statuses += [(S.WARN if g.index_error_detected or g.runout_detected else S.OK,
                          ns.status_name(self, f'{src}/{g.target}'), g.fault,
                          {'source': src, **gear_status_values(d, g)}) for g in d.gears]
        statuses += [(S.WARN, ns.status_name(self, src), f'no verdict: {why}',
                      {'source': src, 'error': why}) for src, why in result.errors.items()]
        self._publish_statuses(statuses)

    # -- /diagnostics --------------------------------------------------------------------------

    def _publish_statuses(self, statuses) -> None:
        msg = ns.diagnostic_array(self.windows.latest_stamp_s,
                                  list(statuses) + [self._stream_status()])
        try:
            self._status_pub.publish(msg)
        except Exception:  # noqa: BLE001 - shutting down
            pass

    def _stream_status(self):
        from diagnostic_msgs.msg import DiagnosticStatus as S

        with self._lock:
            stats = self.windows.stats()
            event = self.windows.last_event or self.last_event
            tach_stats = self.tach.stats()
        busy = time.monotonic() - self._busy_since if self._busy_since else 0.0
        level, message = S.OK, 'ok'
        if self.geometry is None and stats['samples_received'] > 0:
            level, message = S.WARN, 'no usable ground truth yet (gear geometry unknown)'
        counts = (stats['windows_skipped'], stats['gaps'], stats['restarts'])
        if counts != self._reported_counts:   # WARN for one status after each new event
            self._reported_counts = counts
            if self.geometry is not None:
                level, message = S.WARN, (f'{counts[0]} windows skipped, {counts[1]} gaps, '
                                          f'{counts[2]} restarts so far; last event: {event}')
        kv = {**{k: (f'{v:.6f}' if isinstance(v, float) else v) for k, v in stats.items()},
              **tach_stats, 'source': self.source,
              **{f'diagnoses_{k}': v for k, v in self.n_by_source.items()},
              **{f'no_verdict_{k}': v for k, v in self.n_no_verdict.items()},
              'last_source_error': self.last_source_error,
              'diagnoses': self.n_diagnoses, 'malformed_blocks': self.n_malformed,
              'analysis_time_s': f'{self.last_analysis_s:.6f}',
              'analysis_busy_s': f'{busy:.3f}', 'worker_idle': str(not busy).lower(),
              'gaps_per_topic': ', '.join(f'{t}={b.gaps}'
                                          for t, b in self.windows.buffers.items()),
              'last_event': event, 'last_error': self.last_error}
        return (level, ns.status_name(self, 'stream'), message, kv)

    def _publish_stream_status(self) -> None:
        self._publish_statuses([])


def window_signals(w, *, encoders: str, transmission_error: str, vibration: tuple,
                   accelerometers: str, tach: dict):
    """:class:`~gear_analysis.diagnosis.pipeline.RigSignals` of a stream window.

    As the offline reader builds them from a bag: measured encoders, the accelerometers but
    ``clipped`` as ``accelerometers`` with ``clipped`` as ``accelerometer_clip_flags``,
    ``tach`` = ``{shaft: (pulse_times_s, pulse_index)}``. An empty topic name: not used.
    """
    from gear_analysis.diagnosis.pipeline import RigSignals

    c = w.columns
    vib = c.get(tuple(vibration)) if vibration[0] else None
    acc = names = clip = None
    if accelerometers:
        names = tuple(n for n in channels.ACCELEROMETER_CHANNELS if n != 'clipped')
        acc = np.column_stack([c[(accelerometers, n)] for n in names])
        clip = c[(accelerometers, 'clipped')].astype(np.int64)
    return RigSignals(
        fs_hz=w.fs_hz, sample_index=np.arange(w.first, w.end, dtype=np.int64),
        theta_1_rad=c[(encoders, 'theta_1')], theta_2_rad=c[(encoders, 'theta_2')],
        lte_rad=c[(transmission_error, 'lte')] if transmission_error else None,
        vibration=vib,
        vibration_name=f'{vibration[0]}:{vibration[1]}' if vib is not None else '',
        lte_name=transmission_error, encoder_name=encoders, start_time_s=w.start_stamp_s,
        output_torque_n_m=w.output_torque_n_m, input_speed_rad_s=w.input_speed_rad_s,
        accelerometers=acc, accelerometer_names=names or (), accelerometer_clip_flags=clip,
        tach=dict(tach))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``analyzer`` console script (``ros2 run gear_analysis analyzer``)."""
    from gear_rig.contract.truth import GroundTruthError

    return ns.run_node(AnalyzerNode, argv, prog='analyzer', start=AnalyzerNode.configure,
                       stop=AnalyzerNode.stop, config_errors=(GroundTruthError,))


if __name__ == '__main__':
    sys.exit(main())
