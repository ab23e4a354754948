"""``simulator``: the live ROS 2 node of the virtual gearbox rig (node name ``gear_simulator``).

A thin node over :class:`gear_sim.dynamics.stepper.RigStepper`: a worker thread advances the
stepper one block at a time, paces it (:class:`gear_sim.ros.pacing.Pacer`) and publishes, on the
relative names of :mod:`gear_rig.contract.channels` (so a namespace moves the whole rig):

* every block topic of the stepper (``gear_msgs/SignalBlock``: measured encoders and
  accelerometers, the model truth: truth encoders, transmission error, bearing and mesh
  forces), the tachometer pulses of each shaft (``gear_msgs/TachPulses`` on
  ``channels.TACHOMETERS[shaft]``) and ``clock``, :func:`~gear_rig.contract.qos.block_qos`
  (RELIABLE, KEEP_ALL: a lossless reader, the recorder, can hold the stream back; a refused
  publish is retried until it goes out and the wait is reported as back-pressure, never
  dropped: :class:`gear_sim.ros.pacing.PublishLedger`);
* ``gear_rig/ground_truth`` latched, at start, after each change or reset, and every
  ``ground_truth_period_s`` of simulated time;
* ``/diagnostics`` once per wall second: state, real-time factor asked and achieved, overruns,
  messages published per topic, back-pressure time, compute time per block.

Parameters: ``config_file`` (rig YAML; relative paths are found from any working directory,
:func:`gear_rig.node_support.find_config`), ``overrides``, ``scenario``, ``start_paused``
(read-only); live: ``operating.output_torque_n_m`` [N m], ``operating.input_speed_rad_s``
[rad/s], ``simulation.block_size_samples`` [samples] (the rig file's names and ranges),
``real_time_factor`` [1], ``ground_truth_period_s`` [s], ``duration_s`` [s]. A value the node
accepts is applied: the operating point is handed to the stepper inside the parameter callback,
so the stepper's own checks (range, no reversal mid-run) decide, and a refusal comes back as
``successful=False`` with its reason. Integers are accepted for the double parameters.

Services (answer every call, queued in order; :func:`~gear_rig.contract.qos.service_qos`):
``~/reset`` (``std_srvs/Trigger``: stepper back to sample 0, ``clock`` continues) and
``~/set_paused`` (``gear_msgs/SetPaused``).
"""
from __future__ import annotations

import dataclasses
import math
import sys
import threading
import time

from gear_rig import node_support as ns
from gear_rig.contract import channels, qos
from gear_sim.params import SIM_NODE_NAME
from gear_sim.ros.pacing import Pacer, PublishLedger

from rclpy.node import Node


class SimulatorNode(Node):
    """The ``gear_simulator`` node; see the module docstring. Call :meth:`configure` next."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__(SIM_NODE_NAME, **node_kwargs)
        self._step_lock = threading.Lock()   # the stepper: worker vs parameter/service callbacks
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.pacer = Pacer()
        self.ledger = PublishLedger()
        self.stepper = None
        self.state, self.state_message = 'starting', ''
        self._clock_offset_s = 0.0
        self._paused = False
        self._finished = False
        self._gt_dirty = True
        self._last_gt_sim_s = -math.inf
        self._rebase = True
        self._compute_s = (0.0, 0.0)   # last, max [s]
        self._matched = False
        d = ns.declare
        d(self, 'config_file', 'config/table1_rig.yaml', 'rig YAML (gear_simulator: '
          'ros__parameters: layout, extends: overlays); relative: from the working directory, '
          'else the gear_rig share', read_only=True)
        self._overrides = d(self, 'overrides', [], 'key=value overrides of the rig file '
                            '(dotted keys, YAML values), e.g. '
                            'faults.gear_1.runout_eccentricity_m=7e-6', read_only=True,
                            array_of=str)
        d(self, 'scenario', '', 'label copied into the ground truth', read_only=True)
        d(self, 'start_paused', False, 'start paused (resume with ~/set_paused)', read_only=True)
        d(self, 'start_when_matched', 0, '[1] hold the first block until the encoder writer has '
          'matched N readers and every other block and clock writer N - 1 (the analyser reads '
          'the encoders but not every topic): N = 2 with analyser and recorder, so a bag and '
          'the verdicts start at sample 0 when a launch file starts the nodes in any order; '
          '0 = stream at once', low=0, high=100, read_only=True)
        d(self, 'real_time_factor', 1.0, '[1] simulated seconds per wall second: 1 = wall '
          'clock, > 1 faster, 0 = as fast as possible', low=0.0, high=1000.0)
        d(self, 'ground_truth_period_s', 1.0, '[s] simulated time between repeats of the '
          'latched ground truth', low=0.01, high=3600.0)
        d(self, 'duration_s', 0.0, '[s] simulated time after which streaming stops (0 = never)',
          low=0.0, high=1e6)

    # -- start-up ------------------------------------------------------------------------------

    def configure(self) -> None:
        """Load the rig, build (and JIT-compile) the model, declare the live parameters, start."""
        from gear_sim.dynamics.stepper import RigStepper
        from gear_sim.params import OperatingParams, SimulationParams, load_config

        p = self.get_parameter
        path = ns.find_config(p('config_file').value)
        self.cfg = load_config(path, self._overrides)
        log = self.get_logger()
        log.info(f'rig {path}: building the model and compiling the dynamics kernels (Numba: '
                 'tens of seconds on the first start after an install, then from its cache)')
        from gear_sim.dynamics._jit_cache import build_compiled_elsewhere, warm_rig_argv

        def build():
            st = RigStepper(self.cfg)
            st.advance(16)       # loads the block kernel before streaming starts
            st.reset()
            return st
        t0 = time.perf_counter()
        # a compile here would stay in this process's memory (~600 MB): a child compiles
        stepper, how = build_compiled_elsewhere(build, warm_rig_argv(path, self._overrides),
                                                log.info)
        log.info(f'model ready in {time.perf_counter() - t0:.1f} s, kernels {how} '
                 f'({stepper.sample_rate_hz:g} Hz, {stepper.n_slots} mesh slots)')
        stepper.scenario = p('scenario').value or path.stem
        self.stepper = stepper
        self._paused = bool(p('start_paused').value)
        op = {f.name: f.metadata for f in dataclasses.fields(OperatingParams)}
        sim = {f.name: f.metadata for f in dataclasses.fields(SimulationParams)}
        for name, meta, value in (
                ('operating.output_torque_n_m', op['output_torque_n_m'],
                 self.cfg.operating.output_torque_n_m),
                ('operating.input_speed_rad_s', op['input_speed_rad_s'],
                 self.cfg.operating.input_speed_rad_s),
                ('simulation.block_size_samples', sim['block_size_samples'],
                 self.cfg.simulation.block_size_samples)):
            lo, hi = meta['range']
            kind = int if name.endswith('_samples') else float
            ns.declare(self, name, kind(value), f'[{meta["unit"]}] {meta["doc"]} (the rig file\'s '
                       f'{name}); live, from the next block', low=kind(lo), high=kind(hi))
        torque = p('operating.output_torque_n_m').value
        speed = p('operating.input_speed_rad_s').value
        stepper.set_operating_point(output_torque_n_m=torque, input_speed_rad_s=speed)
        ns.accept_integers_for_doubles(self)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        from diagnostic_msgs.msg import DiagnosticArray
        from gear_msgs.msg import GroundTruth, SignalBlock, TachPulses
        from gear_msgs.srv import SetPaused
        from rosgraph_msgs.msg import Clock
        from std_srvs.srv import Trigger

        self._block_pubs = {key: self.create_publisher(SignalBlock, name, qos.block_qos())
                            for key, name in zip(channels.BLOCK_TOPICS, channels.BLOCK_NAMES)}
        self._tach_pubs = {shaft: self.create_publisher(TachPulses, name, qos.block_qos())
                           for shaft, name in channels.TACHOMETERS.items()}
        self._gt_pub = self.create_publisher(GroundTruth, channels.GROUND_TRUTH,
                                             qos.latched_qos())
        self._clock_pub = self.create_publisher(Clock, channels.CLOCK, qos.block_qos())
        self._diag_pub = self.create_publisher(DiagnosticArray, channels.DIAGNOSTICS_TOPIC,
                                               qos.event_qos())
        self.create_service(Trigger, '~/reset', self._on_reset, qos_profile=qos.service_qos())
        self.create_service(SetPaused, '~/set_paused', self._on_set_paused,
                            qos_profile=qos.service_qos())
        self.create_timer(1.0, self._publish_diagnostics)
        self._worker = threading.Thread(target=self._run, name='gear_sim_stream', daemon=True)
        self._worker.start()
        log.info(f'streaming {"paused" if self._paused else "now"} in namespace '
                 f'{self.get_namespace()}; real_time_factor {p("real_time_factor").value:g}')

    # -- parameters and services (executor thread) ---------------------------------------------

    def _on_set_parameters(self, params):
        """One validation: finite values; the operating point goes to the stepper right here."""
        from rcl_interfaces.msg import SetParametersResult

        op = {}
        for prm in params:
            if isinstance(prm.value, float) and not math.isfinite(prm.value):
                return SetParametersResult(successful=False,
                                           reason=f'{prm.name} must be finite, got {prm.value}')
            if prm.name.startswith('operating.'):
                op[prm.name.split('.', 1)[1]] = float(prm.value)
        if op:
            with self._step_lock:
                try:
                    self.stepper.set_operating_point(**op)
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                self._gt_dirty = True
        if any(prm.name in ('real_time_factor', 'simulation.block_size_samples')
               for prm in params):
            self._rebase = True
        if any(prm.name == 'duration_s' for prm in params):
            self._finished = False
        self._wake.set()
        return SetParametersResult(successful=True)

    def _on_reset(self, request, response):
        with self._step_lock:
            self._clock_offset_s += self.stepper.time_s
            self.stepper.reset()   # back to the file's operating point: keep the live one
            self.stepper.set_operating_point(
                output_torque_n_m=self.get_parameter('operating.output_torque_n_m').value,
                input_speed_rad_s=self.get_parameter('operating.input_speed_rad_s').value)
            self._finished = False
            self._gt_dirty = self._rebase = True
            if self.state in ('diverged', 'error'):
                self.state, self.state_message = 'running', ''
        self._wake.set()
        response.success = True
        response.message = (f'reset: stepper restarted at sample 0, clock continues at '
                            f'{self._clock_offset_s:.6f} s')
        return response

    def _on_set_paused(self, request, response):
        was, self._paused = self._paused, bool(request.paused)
        self._rebase = True
        self._wake.set()
        response.success = True
        response.message = (f'{"paused" if request.paused else "running"} '
                            f'(was {"paused" if was else "running"})')
        return response

    def _publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus as S

        rtf = self.get_parameter('real_time_factor').value
        achieved = self.pacer.achieved_rtf if self.state == 'running' else 0.0
        level, message = S.OK, self.state
        if self.state in ('diverged', 'error'):
            level, message = S.ERROR, f'{self.state}: {self.state_message}'
        elif self.state == 'running' and rtf > 0 and achieved < 0.9 * rtf:
            level = S.WARN
            message = f'running behind: real-time factor {achieved:.3g} of {rtf:g} requested'
        ledger = self.ledger
        pubs = self._stream_pubs()
        kv = {'state': self.state, 'sim_time_s': f'{self._sim_clock_s():.6f}',
              'real_time_factor_target': f'{rtf:g}', 'real_time_factor_achieved':
              f'{achieved:.4g}', 'overruns': self.pacer.overruns,
              'schedule_restarts': self.pacer.restarts,
              'back_pressure_s': f'{ledger.blocked_s:.3f}', 'publish_retries': ledger.retries,
              'dropped_messages': ledger.unpublished_at_stop,
              'blocks_published': ledger.published[channels.CLOCK],
              'samples_published': self.stepper_samples,
              'compute_time_last_block_s': f'{self._compute_s[0]:.6f}',
              'compute_time_max_block_s': f'{self._compute_s[1]:.6f}',
              **{f'published:{pub.topic_name}': ledger.published[pub.topic_name]
                 for pub in pubs},
              **{f'matched:{pub.topic_name}': pub.get_subscription_count() for pub in pubs},
              'torque_n_m': f'{self.stepper.output_torque_n_m:g}',
              'speed_rad_s': f'{self.stepper.input_speed_rad_s:g}'}
        msg = ns.diagnostic_array(self._sim_clock_s(),
                                  [(level, ns.status_name(self, 'stream'), message, kv)])
        try:
            self._diag_pub.publish(msg)
        except Exception:  # noqa: BLE001 - shutting down
            pass

    # -- the stream (worker thread) ------------------------------------------------------------

    stepper_samples = 0

    def _sim_clock_s(self) -> float:
        return self._clock_offset_s + (self.stepper.time_s if self.stepper else 0.0)

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop after the current block; wait (up to ``timeout_s``) until every reader has it."""
        from rclpy.duration import Duration

        self._stop.set()
        self._wake.set()
        if self.stepper is None:
            return
        self._worker.join(timeout_s)
        t_end = time.monotonic() + timeout_s
        for pub in self._stream_pubs():
            left = t_end - time.monotonic()
            if left <= 0 or not pub.wait_for_all_acked(Duration(seconds=left)):
                self.get_logger().warning(f'{pub.topic_name}: not every reader acknowledged '
                                          'the last samples')
        counts = ', '.join(f'{t}={n}' for t, n in sorted(self.ledger.published.items()))
        self.get_logger().info(
            f'published: {counts}; back-pressure {self.ledger.blocked_s:.3f} s over '
            f'{self.ledger.retries} retries; unpublished at stop '
            f'{self.ledger.unpublished_at_stop}')

    def _stream_pubs(self) -> tuple:
        return (*self._block_pubs.values(), *self._tach_pubs.values(), self._clock_pub,
                self._gt_pub)

    def _publish(self, pub, msg) -> bool:
        return self.ledger.publish(pub.topic_name, lambda: pub.publish(msg),
                                   stopping=self._stop.is_set, wait=self._stop.wait)

    def _run(self) -> None:
        # An unexpected error halts the stream with the reason on /diagnostics; ~/reset resumes.
        while not self._stop.is_set():
            try:
                self._step()
            except Exception as exc:  # noqa: BLE001 - the node must stay up and say why
                if self._stop.is_set():
                    return
                self.get_logger().error(f'stream halted until ~/reset: {exc!r}')
                self.state, self.state_message = 'error', repr(exc)
                self._stop.wait(0.1)

    def _step(self) -> None:
        from gear_sim.dynamics.stepper import SimulationDiverged
        from gear_sim.io.bag_writer import ground_truth_ros_msg
        from gear_sim.ros.messages import clock_msg, signal_block_msg, tach_pulses_msg

        p = self.get_parameter
        duration = p('duration_s').value
        gt = None
        with self._step_lock:
            st = self.stepper
            if self._gt_dirty or st.time_s - self._last_gt_sim_s >= p(
                    'ground_truth_period_s').value:
                # the stepper's stamp restarts at 0 with a reset; the clock does not
                gt = ground_truth_ros_msg(st, stamp_s=self._clock_offset_s
                                          + st.ground_truth().stamp_s, scenario=st.scenario)
                self._last_gt_sim_s, self._gt_dirty = st.time_s, False
            fs = st.sample_rate_hz
            if duration > 0 and st.time_s >= duration - 0.5 / fs:
                self._finished = True
        if gt is not None:
            self._publish(self._gt_pub, gt)
        if self._paused or self._finished or self.state in ('diverged', 'error'):
            if self.state not in ('diverged', 'error'):
                self.state = 'finished' if self._finished else 'paused'
            self._wake.wait(0.1)
            self._wake.clear()
            self._rebase = True
            return
        if not self._matched:
            need = p('start_when_matched').value
            counts = [pub.get_subscription_count()
                      for pub in (*self._block_pubs.values(), *self._tach_pubs.values())]
            counts.append(self._clock_pub.get_subscription_count())
            if counts[0] < need or min(counts[1:]) < need - 1:   # counts[0]: the encoders
                self.state = 'waiting for subscribers'
                self._stop.wait(0.05)
                self._rebase = True
                return
            self._matched = True
        n = int(p('simulation.block_size_samples').value)
        rtf = float(p('real_time_factor').value)
        with self._step_lock:
            if duration > 0:
                n = max(1, min(n, int(round((duration - st.time_s) * fs))))
            if self._rebase:
                self.pacer.rebase(st.time_s)
                self._rebase = False
            stamp_s = self._sim_clock_s()
            offset_s = self._clock_offset_s
            t0 = time.perf_counter()
            try:
                block = st.advance(n)
            except SimulationDiverged as exc:
                self.state, self.state_message = 'diverged', str(exc)
                self.get_logger().error(f'simulation diverged: {exc}; ~/reset to continue')
                return
            compute_s = time.perf_counter() - t0
            end_sim, clock_s = st.time_s, self._sim_clock_s()
        self.state = 'running'
        self._compute_s = (compute_s, max(compute_s, self._compute_s[1]))
        msgs = [(pub, signal_block_msg(block, key, stamp_s=stamp_s, frame_id='gear_rig'))
                for key, pub in self._block_pubs.items()]
        msgs += [(self._tach_pubs[tb.shaft], tach_pulses_msg(tb, offset_s=offset_s,
                                                             frame_id='gear_rig'))
                 for tb in block.tach]
        self._stop.wait(self.pacer.wait_s(end_sim, n / fs, rtf))
        for pub, msg in msgs + [(self._clock_pub, clock_msg(clock_s))]:
            if not self._publish(pub, msg):
                return
        self.stepper_samples += n
        self.pacer.published(end_sim)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``simulator`` console script (``ros2 run gear_sim simulator``)."""
    from gear_sim.params import ConfigError

    return ns.run_node(SimulatorNode, argv, prog='simulator',
                       start=SimulatorNode.configure, stop=SimulatorNode.stop,
                       config_errors=(ConfigError,))


if __name__ == '__main__':
    sys.exit(main())
