"""The simulator node across processes: live torque, rejected parameters, pause, resume, reset.

The node streams the healthy Table 1 rig; this test process subscribes like any other node and
changes parameters through the standard parameter services (``gear-rig set`` and the same
function in process). References:

* the node adds nothing to the physics, so its transmission-error blocks must equal, sample for
  sample, those of a :class:`gear_sim.dynamics.stepper.RigStepper` driven directly with the same
  block
  size and the torque change applied at the sample the ground truth reports;
* the change is applied at a block boundary no earlier than the last block received before the
  call (it is handed to the stepper inside the parameter callback; the answer's time cannot be
  told from a command-line call), and
  the mean LTE follows it (20 -> 80 N m: the mean |LTE| of the Table 1 rig grows by a factor of
  about 1.9, measured with the stepper; the test asks for more than 1.5);
* a rejected value must leave the parameter unchanged and the stream running without a gap;
* a burst of 50 service calls gets 50 answers (issue 11: 20 resets got 10, 50 pause/resume 11).
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from live_support import rig_env

pytestmark = pytest.mark.live

pytest.importorskip('gear_sim.dynamics.stepper')
pytest.importorskip('gear_msgs.msg')

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config/scenarios/healthy.yaml'
BLOCK = 750
TE_TOPIC = '/gear_rig/transmission_error'
TORQUE = 'operating.output_torque_n_m'
SPEED = 'operating.input_speed_rad_s'


class Probe:
    """A test-side node: transmission-error blocks, ground truth and /clock as they come."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from gear_msgs.msg import GroundTruth, SignalBlock
        from rosgraph_msgs.msg import Clock

        from gear_rig.contract.qos import block_qos, event_qos, latched_qos
        from gear_rig.contract.stamps import stamp_to_s

        import threading

        from rclpy.executors import SingleThreadedExecutor

        rclpy.init()
        self.node = rclpy.create_node('live_test_probe')
        self.client_node = rclpy.create_node('live_test_param_client')
        self.blocks: list[tuple[int, np.ndarray]] = []
        self.truths: list = []
        self.clock: list[float] = []
        self.te_sub = self.node.create_subscription(
            SignalBlock, TE_TOPIC,
            lambda m: self.blocks.append((int(m.first_sample_index),
                                          np.frombuffer(m.data).reshape(-1, 2).copy())),
            block_qos())
        self.node.create_subscription(GroundTruth, '/gear_rig/ground_truth',
                                      self.truths.append, latched_qos())
        self.node.create_subscription(Clock, '/clock',
                                      lambda m: self.clock.append(stamp_to_s(m.clock)),
                                      event_qos(100))
        # the simulator's own 'stream' status (1 Hz): its state and samples_published
        self.sim_statuses: list[dict] = []
        self.node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: self.sim_statuses.extend(
                {kv.key: kv.value for kv in st.values} for st in m.status
                if st.name == 'gear_simulator: stream'),
            event_qos(100))
        # spun all the time in the background, so the probe never lags behind the stream
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self._executor.spin_once(timeout_sec=0.05)

    def spin_until(self, predicate, timeout_s: float) -> bool:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if predicate():
                return True
            time.sleep(0.02)
        return predicate()

    def end_index(self) -> int:
        return self.blocks[-1][0] + self.blocks[-1][1].shape[0] if self.blocks else 0

    def close(self):
        import rclpy

        self._stop.set()
        self._thread.join(5)
        self._executor.shutdown()
        self.client_node.destroy_node()
        self.node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()


def _gear_rig(env, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'gear_rig.launcher', *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)


def _start_simulator(ros_processes, env, *params):
    args = [sys.executable, '-m', 'gear_sim.ros.simulator_node', '--ros-args',
            '-p', f'config_file:={CONFIG}',
            '-p', f'simulation.block_size_samples:={BLOCK}']
    for p in params:
        args += ['-p', p]
    return ros_processes.start(args, timeout_s=150, env=env)


def _stop_cleanly(proc):
    """SIGINT (forwarded by timeout(1)); the node must exit 0 within a few seconds."""
    import signal

    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err


def _assert_continuous(blocks):
    idx = [first for first, _ in blocks]
    sizes = [data.shape[0] for _, data in blocks]
    jumps = [(a, b) for a, n, b in zip(idx[:-1], sizes[:-1], idx[1:]) if a + n != b]
    assert not jumps, f'gaps or restarts in first_sample_index: {jumps[:5]}'


def test_live_torque_change_and_rejected_parameters(ros_processes, ros_env, probe):
    env = rig_env(ros_env)
    # paused until the probe has matched the stream: its first block must be sample 0
    sim = _start_simulator(ros_processes, env, 'real_time_factor:=1.0', 'start_paused:=true')
    assert probe.spin_until(lambda: probe.te_sub.get_publisher_count() >= 1, 120)
    res = _gear_rig(env, 'resume')
    assert res.returncode == 0 and 'running' in res.stdout, res.stderr
    assert probe.spin_until(lambda: probe.truths and len(probe.blocks) >= 20, 120), (
        'no stream: ' + (sim.poll() is not None and sim.communicate()[1] or 'still starting'))
    assert probe.blocks[0][0] == 0
    assert probe.truths[-1].output_torque_n_m == pytest.approx(20.0)

    rejected = {
        (TORQUE, '1000.0001'): 'out of range [0, 1000]',     # rclpy's own check lets it by
        (TORQUE, 'nan'): 'out of range',
        (TORQUE, '5000'): 'out of range',
        (TORQUE, 'abc'): 'Wrong parameter type',
        ('simulation.block_size_samples', '2.5'): 'Wrong parameter type',
        ('real_time_factor', '-1'): 'out of range',
        (SPEED, '-2000.0001'): 'out of range [-2000, 2000]',
        (SPEED, '100'): 'reversing the input speed',
        ('config_file', 'x.yaml'): 'read-only',
    }
    from gear_rig.launcher import parse_value, set_parameter

    for i, ((name, value), reason) in enumerate(rejected.items()):
        if i < 2:  # the command line, as a user types it
            res = _gear_rig(env, 'set', '/gear_simulator', name, value)
            assert res.returncode == 1, (name, value, res.stdout, res.stderr)
            assert 'Setting parameter failed' in res.stderr and reason in res.stderr, res.stderr
        else:  # the same call in process (each command start costs about a second)
            ok, why = set_parameter(probe.client_node, '/gear_simulator', name,
                                    parse_value(value))
            assert not ok and reason in why, (name, value, why)
        n_now = len(probe.blocks)
        assert probe.spin_until(lambda: len(probe.blocks) > n_now + 5, 120), \
            f'stream stopped after rejecting {name}={value}'
    res = _gear_rig(env, 'get', '/gear_simulator', TORQUE)
    assert res.returncode == 0 and f'{TORQUE} = 20.0' in res.stdout, res.stdout + res.stderr

    e0 = probe.end_index()   # received before the call was made
    res = _gear_rig(env, 'set', '/gear_simulator', TORQUE, '80')   # an integer, as typed
    assert res.returncode == 0 and 'Set parameter successful' in res.stdout, res.stderr
    assert probe.spin_until(lambda: probe.truths[-1].output_torque_n_m == 80.0, 60)
    x = int(probe.truths[-1].first_sample_index)
    assert x % BLOCK == 0
    # applied at a block boundary after the call (never in the past of what was received)
    assert x >= e0 - BLOCK, (e0, x)
    ramp = 3750  # simulation.ramp_duration_s = 0.05 s at 75 kHz (config/table1_rig.yaml)
    assert probe.spin_until(lambda: probe.end_index() >= x + ramp + 20 * BLOCK, 120)
    _assert_continuous(probe.blocks)

    before = [d[:, 0].mean() for first, d in probe.blocks if first + BLOCK <= x]
    after = [d[:, 0].mean() for first, d in probe.blocks if first >= x + ramp + BLOCK]
    assert abs(np.mean(after[:5])) > 1.5 * abs(np.mean(before[-5:]))

    # the same physics, driven directly: sample for sample the same LTE
    from gear_sim.params import load_config
    from gear_sim.dynamics.stepper import RigStepper

    stepper = RigStepper(load_config(CONFIG))
    live = dict(probe.blocks)
    n_blocks = (x + ramp + 10 * BLOCK) // BLOCK
    for k in range(n_blocks):
        if k * BLOCK == x:
            stepper.set_operating_point(output_torque_n_m=80.0)
        block = stepper.advance(BLOCK)
        if block.first_sample_index in live and (k % 7 == 0 or k == n_blocks - 1):
            np.testing.assert_allclose(live[block.first_sample_index],
                                       block.signals[TE_TOPIC].data, rtol=0, atol=1e-15)
    _stop_cleanly(sim)


def test_pause_resume_reset_keep_clock_monotonic(ros_processes, ros_env, probe):
    env = rig_env(ros_env)
    sim = _start_simulator(ros_processes, env, 'real_time_factor:=2.0')
    assert probe.spin_until(lambda: len(probe.blocks) >= 20, 90)

    res = _gear_rig(env, 'pause')
    assert res.returncode == 0 and 'paused' in res.stdout, res.stderr
    # Read from the simulator's own account, never from a quiet spell on the wall clock (a
    # starved reader may get a block in flight late): the block in flight is finished and
    # published, then the node says 'paused' with its final samples_published; every block up
    # to there arrives, and later 'paused' statuses (one a second) count no sample more.
    # The waits are hang guards on events.
    k0 = len(probe.sim_statuses)
    assert probe.spin_until(lambda: any(st['state'] == 'paused'
                                        for st in probe.sim_statuses[k0:]), 120)
    k1 = next(k for k in range(k0, len(probe.sim_statuses))
              if probe.sim_statuses[k]['state'] == 'paused')
    n_samples = int(probe.sim_statuses[k1]['samples_published'])
    assert probe.spin_until(lambda: probe.end_index() >= n_samples, 120), (probe.end_index(),
                                                                           n_samples)
    assert probe.spin_until(lambda: len(probe.sim_statuses) >= k1 + 3, 120)
    n_paused = len(probe.blocks)
    later = probe.sim_statuses[k1:]
    assert all(st['state'] == 'paused' for st in later), later
    assert {int(st['samples_published']) for st in later} == {n_samples}, later
    assert probe.end_index() == n_samples, 'blocks published while paused'

    res = _gear_rig(env, 'resume')
    assert res.returncode == 0 and 'running' in res.stdout
    assert probe.spin_until(lambda: len(probe.blocks) >= n_paused + 10, 120)
    _assert_continuous(probe.blocks)

    t_before = probe.clock[-1]
    n_reset = len(probe.blocks)
    res = _gear_rig(env, 'reset')
    assert res.returncode == 0 and 'reset' in res.stdout, res.stderr
    assert probe.spin_until(lambda: any(f == 0 for f, _ in probe.blocks[n_reset:]), 120)
    restart = next(i for i in range(n_reset, len(probe.blocks)) if probe.blocks[i][0] == 0)
    _assert_continuous(probe.blocks[:restart])
    assert probe.spin_until(lambda: len(probe.blocks) >= restart + 10, 120)
    _assert_continuous(probe.blocks[restart:])
    # simulated time keeps going forward across the reset
    assert np.all(np.diff(probe.clock) > 0)
    assert probe.clock[-1] > t_before
    # the ground truth after the reset holds from sample 0 again
    assert probe.spin_until(lambda: probe.truths[-1].first_sample_index == 0, 120)
    _stop_cleanly(sim)


def test_a_burst_of_service_calls_is_answered_in_full(ros_processes, ros_env, probe):
    """50 pause/resume and 20 reset calls sent at once: every one is answered."""
    import rclpy
    from gear_msgs.srv import SetPaused
    from std_srvs.srv import Trigger

    from gear_rig.contract.qos import service_qos

    env = rig_env(ros_env)
    sim = _start_simulator(ros_processes, env, 'real_time_factor:=1.0')
    assert probe.spin_until(lambda: len(probe.blocks) >= 5, 120)
    node = probe.client_node
    pause = node.create_client(SetPaused, '/gear_simulator/set_paused', qos_profile=service_qos())
    reset = node.create_client(Trigger, '/gear_simulator/reset', qos_profile=service_qos())
    assert pause.wait_for_service(timeout_sec=60) and reset.wait_for_service(timeout_sec=60)
    futures = [pause.call_async(SetPaused.Request(paused=i % 2 == 0)) for i in range(50)]
    futures += [reset.call_async(Trigger.Request()) for _ in range(20)]
    t_end = time.monotonic() + 300   # hang guard only: the count is what is asserted
    while not all(f.done() for f in futures) and time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.05)
    answers = [f.result() for f in futures if f.done()]
    assert len(answers) == 70
    assert all(a.success for a in answers)
    assert [a.message.split()[0] for a in answers[:50]] == ['paused', 'running'] * 25
    _stop_cleanly(sim)
