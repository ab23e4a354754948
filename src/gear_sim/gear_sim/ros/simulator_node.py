"""``simulator``: the live ROS 2 node of the virtual gearbox rig (node name ``gear_simulator``).

A thin node over :class:`gear_sim.dynamics.stepper.RigStepper`: a worker thread advances the
stepper one block at a time, paces it (:class:`gear_sim.ros.pacing.Pacer`) and publishes, on the
relative names of :mod:`gear_rig.contract.channels`, every block topic, the tachometer pulses and
``clock`` (:func:`~gear_rig.contract.qos.block_qos`; a refused publish is retried, never dropped:
:class:`~gear_sim.ros.pacing.PublishLedger`), the latched ground truth and, every wall second,
the ``stream`` status (:func:`gear_sim.ros.pacing.stream_status`). Parameters and their one
check: :mod:`gear_sim.ros.parameters` (the stepper decides on the operating point inside the
parameter callback; a refusal comes back with its reason). Services: ``~/reset`` (stepper back
to sample 0, ``clock`` continues), ``~/set_paused``. In full: docs/live_rig.md, "Simulator node".
"""
from __future__ import annotations

import math
import sys
import threading
import time

from gear_rig import node_support as ns
from gear_rig.contract import channels, qos
from gear_sim.params import SIM_NODE_NAME
from gear_sim.ros.pacing import (STOP_ACK_RESERVE_S, Pacer, PublishLedger, stream_status,
                                 unacknowledged)
from gear_sim.ros.parameters import SIMULATOR_PARAMETERS, live_rig_parameters, matched
from gear_sim.ros.parameters import parameter_changes

from rclpy.node import Node


class SimulatorNode(Node):
    """The ``gear_simulator`` node; see the module docstring. Call :meth:`configure` next."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__(SIM_NODE_NAME, **node_kwargs)
        self._step_lock = threading.Lock()   # the stepper: worker vs parameter/service callbacks
        self._wake = threading.Event()
        self._stop = threading.Event()
        #: set when the stop's time for the block in flight is up: its publishes give up
        self._abandon = threading.Event()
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
        for spec in SIMULATOR_PARAMETERS:
            value = ns.declare_spec(self, spec)
            if spec.name == 'overrides':
                self._overrides = value

    # -- start-up ------------------------------------------------------------------------------

    def configure(self) -> None:
        """Load the rig, build (and JIT-compile) the model, declare the live parameters, start."""
        from gear_sim.params import load_config
        from gear_sim.ros.startup import build_streaming_stepper

        p = self.get_parameter
        path = ns.find_config(p('config_file').value)
        self.cfg = load_config(path, self._overrides)
        log = self.get_logger()
        log.info(f'rig {path}: building the model and loading the dynamics kernels (Numba: '
                 'compiled in a child process on the first start after an install)')
        t0 = time.perf_counter()
        stepper, how = build_streaming_stepper(self.cfg, path, self._overrides, log.info)
        log.info(f'model ready in {time.perf_counter() - t0:.1f} s, kernels {how} '
                 f'({stepper.sample_rate_hz:g} Hz, {stepper.n_slots} mesh slots)')
        stepper.scenario = p('scenario').value or path.stem
        self.stepper = stepper
        self._paused = bool(p('start_paused').value)
        for spec in live_rig_parameters(self.cfg):
            ns.declare_spec(self, spec)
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

        op, refused = parameter_changes([(prm.name, prm.value) for prm in params])
        if refused:
            return SetParametersResult(successful=False, reason=refused)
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
        pubs = self._stream_pubs()
        level, message, kv = stream_status(
            self.state, self.state_message, rtf=self.get_parameter('real_time_factor').value,
            pacer=self.pacer, ledger=self.ledger, sim_time_s=self._sim_clock_s(),
            samples_published=self.stepper_samples, compute_s=self._compute_s,
            matched={pub.topic_name: pub.get_subscription_count() for pub in pubs},
            torque_n_m=self.stepper.output_torque_n_m,
            speed_rad_s=self.stepper.input_speed_rad_s, clock_topic=self._clock_pub.topic_name)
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
        """Stop after the block in flight, published whole; wait (``timeout_s`` in all) for acks.

        Its refused publishes are retried for ``timeout_s`` less
        :data:`gear_sim.ros.pacing.STOP_ACK_RESERVE_S`, then given up and counted.
        """
        from rclpy.duration import Duration

        t_end = time.monotonic() + timeout_s
        self._stop.set()
        self._wake.set()
        if self.stepper is None:
            return
        self.get_logger().info('stopping: no new block; finishing the one in flight')
        self._worker.join(max(0.0, timeout_s - STOP_ACK_RESERVE_S))
        if self._worker.is_alive():
            self._abandon.set()
            self._worker.join(1.0)
        pubs = {pub.topic_name: pub for pub in self._stream_pubs()}
        for topic in unacknowledged(pubs, lambda t, s: pubs[t].wait_for_all_acked(
                Duration(seconds=s)), max(0.0, t_end - time.monotonic())):
            self.get_logger().warning(f'{topic}: not every reader acknowledged the last samples')
        self.get_logger().info(self.ledger.summary())

    def _stream_pubs(self) -> tuple:
        return (*self._block_pubs.values(), *self._tach_pubs.values(), self._clock_pub,
                self._gt_pub)

    def _publish(self, pub, msg) -> bool:
        return self.ledger.publish(pub.topic_name, lambda: pub.publish(msg),
                                   stopping=self._abandon.is_set, wait=self._abandon.wait)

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
            counts = [pub.get_subscription_count() for pub in (    # [0]: the encoders
                *self._block_pubs.values(), *self._tach_pubs.values(), self._clock_pub)]
            if not matched(counts, need):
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
