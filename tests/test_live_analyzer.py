"""The analysis node across processes: a gap restarts the window and is reported.

A malformed block does not stop it either.

This test process plays the simulator: it drives a real
:class:`gear_sim.dynamics.stepper.RigStepper` (Table 1 rig, 7 um index error on gear 1) and
publishes its blocks and tachometer pulses (the inputs of both diagnosis sources: encoders,
transmission error, bearing forces, accelerometers, ``gear_msgs/TachPulses`` of both shafts) to
the ``analyzer`` process (``source`` left at its default, ``auto``), dropping a stretch of
blocks (a gap) and sending a malformed block on the way. Expected, whatever the machine's
speed (nothing here counts what arrives by a deadline: the test publishes in batches of half
the analyser's reader depth and waits for the analyser to report each batch received, then
waits until its worker is idle):

* the analyser's stream status counts exactly one gap, of exactly the samples left out;
* no published window contains a sample of the gap or straddles it;
* the verdict of every window is ``index_error`` (the fault injected), and there is one after the
  gap (the newest complete window is always analysed once the worker is free);
* every window gets a Diagnosis from the LTE and one from vibration when it has the data
  (``source`` = ``lte`` / ``vibration``, counted by the analyser per source), the
  LTE one with its metrics
  (``metric_names``/``metric_values``, ``fm0`` finite); the analyser's per-source statuses agree;
* every tachometer pulse sent is received, and the dropped stretch is one counted gap per shaft
  of exactly its pulses; the vibration verdicts are tracked on the input tachometer. This
  process publishes with the rig's middleware profiles
  (:func:`gear_rig.node_support.bound_middleware_queues`, as the simulator does): with Fast
  DDS's default 3 s heartbeat a sample the shared-memory transport lost in a burst was repaired
  only seconds later, and the analyser's keep-last tachometer readers, stalled behind it, lost
  24-28 of 100 pulses in about a third of the runs;
* every window that came due was analysed or counted as skipped (the analyser's own account);
* after the malformed block (channel count not matching the data), the node goes on analysing.
"""
from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.live

pytest.importorskip('gear_sim.dynamics.stepper')
pytest.importorskip('gear_analysis.diagnosis.pipeline')
pytest.importorskip('gear_msgs.msg')

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config/scenarios/index_error_gear1.yaml'
BLOCK = 750
TOPICS = ('/gear_rig/encoders', '/gear_rig/transmission_error', '/gear_rig/bearing_forces',
          '/gear_rig/accelerometers')
TACH = {'input': '/gear_rig/tachometer/input', 'output': '/gear_rig/tachometer/output'}


def test_analyzer_gap_and_malformed_block(ros_processes, ros_env, tmp_path, monkeypatch):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from gear_msgs.msg import Diagnosis, GroundTruth, SignalBlock, TachPulses
    from rclpy.executors import SingleThreadedExecutor

    from gear_rig.contract.qos import block_qos, event_qos, latched_qos
    from gear_sim.ros.messages import signal_block_msg, tach_pulses_msg
    from gear_sim.params import load_config
    from gear_sim.io.bag_writer import ground_truth_ros_msg
    from gear_sim.dynamics.stepper import RigStepper

    env = dict(ros_env)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO / 'src/gear_sim'),
                                         str(REPO / 'src/gear_analysis'),
                                         str(REPO / 'src/gear_rig'),
                                         env.get('PYTHONPATH', '')])
    # the vibration window as short as the LTE's (8 revolutions): this test's subject is the
    # tracking around a gap in 1.5-s stretches (25 revolutions), shorter than the default 40
    analyzer = ros_processes.start([sys.executable, '-m', 'gear_analysis.ros.analyzer_node',
                                    '--ros-args', '-p', 'vibration_window_revolutions:=8'],
                                   timeout_s=600,
                                   env=env)

    stepper = RigStepper(load_config(CONFIG))
    from gear_rig.node_support import middleware_profiles_xml

    profiles = tmp_path / 'fastdds_profiles.xml'      # what the simulator's run_node sets up
    profiles.write_text(middleware_profiles_xml('/'))
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(profiles))
    rclpy.init()
    node = rclpy.create_node('live_test_fake_rig')
    pubs = {t: node.create_publisher(SignalBlock, t, block_qos()) for t in TOPICS}
    tach_pubs = {s: node.create_publisher(TachPulses, t, block_qos()) for s, t in TACH.items()}
    gt_pub = node.create_publisher(GroundTruth, '/gear_rig/ground_truth', latched_qos())
    diagnoses, streams, statuses = [], [], {}
    node.create_subscription(Diagnosis, '/gear_rig/diagnosis', diagnoses.append, event_qos(50))
    node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: (streams.extend({kv.key: kv.value for kv in s.values}
                                  for s in m.status if s.name == 'gear_analyzer: stream'),
                   statuses.update({s.name: {kv.key: kv.value for kv in s.values}
                                    for s in m.status})),
        event_qos(50))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [executor.spin_once(timeout_sec=0.05)
                                               for _ in iter(stop.is_set, True)], daemon=True)
    spinner.start()

    def wait_for(predicate, what: str, hang_guard_s: float = 300.0) -> None:
        """Wait for an event; the limit only keeps a broken node from hanging the run."""
        t_end = time.monotonic() + hang_guard_s
        while not predicate():
            assert time.monotonic() < t_end and analyzer.poll() is None, what
            time.sleep(0.05)

    try:
        wait_for(lambda: all(p.get_subscription_count()
                             for p in (*pubs.values(), *tach_pubs.values())),
                 'analyzer never subscribed')
        gt_pub.publish(ground_truth_ros_msg(stepper, stamp_s=0.0))
        # 1.5 s, a gap of 0.1 s, then 1.5 s; a malformed block right after the gap
        n_before, n_gap, n_after = 150, 10, 150
        gap_start, gap_end = n_before * BLOCK, (n_before + n_gap) * BLOCK
        sent = pulses_sent = pulses_made = 0
        pulses_s: dict[str, list[float]] = {'input': [], 'output': []}

        def received() -> int:
            return int(streams[-1]['samples_received']) if streams else -1

        for k in range(n_before + n_gap + n_after):
            block = stepper.advance(BLOCK)
            pulses_made += sum(len(tb.pulse_times_s) for tb in block.tach)
            if n_before <= k < n_before + n_gap:
                continue
            for topic, pub in pubs.items():
                pub.publish(signal_block_msg(block, topic, stamp_s=block.start_time_s,
                                             frame_id='gear_rig'))
            for tb in block.tach:
                tach_pubs[tb.shaft].publish(tach_pulses_msg(tb, offset_s=0.0,
                                                            frame_id='gear_rig'))
                pulses_sent += len(tb.pulse_times_s)
                pulses_s[tb.shaft].extend(float(t) for t in tb.pulse_times_s)
            sent += BLOCK
            if k == n_before + n_gap:
                bad = signal_block_msg(block, TOPICS[0], stamp_s=block.start_time_s,
                                       frame_id='gear_rig')
                bad.channel_names = ['theta_1']  # 3 values per sample, 1 channel named
                pubs[TOPICS[0]].publish(bad)
            if k % 100 == 99:   # half the analyser's reader depth (qos.ANALYZER_DEPTH = 200)
                wait_for(lambda: received() >= sent, 'a batch was never received')
            if k == n_before - 1:
                # before the gap, the analyser's worker catches up, so that the newest window
                # before the gap is analysed whatever the machine's speed (its first window
                # compiles its Numba kernels on a cold cache: 13-24 s of analysis in the live
                # rig runs here, 2026-12-17, while the windows due meanwhile are superseded)
                wait_for(lambda: received() >= sent and streams[-1]['worker_idle'] == 'true'
                         and int(streams[-1]['windows_due'])
                         == int(streams[-1]['windows_analysed'])
                         + int(streams[-1]['windows_skipped'])
                         and int(streams[-1]['windows_analysed']) >= 1,
                         'the analyser never analysed a window before the gap')
        wait_for(lambda: received() >= sent and streams[-1]['worker_idle'] == 'true'
                 and int(streams[-1]['tach_pulses_received'])
                 + int(streams[-1]['tach_pulses_lost']) >= pulses_made
                 and int(streams[-1]['diagnoses_vibration'])
                 + int(streams[-1]['diagnoses_lte']) == len(diagnoses) > 0,
                 'the analyser never finished')
    finally:
        stop.set()
        spinner.join(5)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()

    import signal

    analyzer.send_signal(signal.SIGINT)  # timeout(1) forwards it; a clean exit is 0
    _, err = analyzer.communicate(timeout=30)
    assert analyzer.returncode == 0, err
    assert streams, 'no stream status from the analyser'
    last = streams[-1]
    assert int(last['gaps']) == 1, last
    assert int(last['samples_lost']) == n_gap * BLOCK, last
    assert int(last['malformed_blocks']) == 1, last
    assert int(last['windows_due']) == int(last['windows_analysed']) + int(last['windows_skipped'])
    # every pulse sent received; the dropped stretch one gap per shaft, of exactly its pulses
    assert int(last['tach_pulses_received']) == pulses_sent, last
    assert int(last['tach_pulses_lost']) == pulses_made - pulses_sent > 0, last
    assert int(last['tach_gaps']) == 2, last
    assert last['source'] == 'auto'
    sources = [d.source for d in diagnoses]
    # the LTE gives a verdict in every window; vibration in every window it has data for
    assert sources.count('lte') == int(last['diagnoses']) == int(last['diagnoses_lte']), last
    assert sources.count('vibration') == int(last['diagnoses_vibration']) > 0, last
    assert int(last['diagnoses_vibration']) + int(last['no_verdict_vibration']) == \
        int(last['diagnoses']), last
    # the vibration source tracks the input tachometer before the dropped stretch, and the
    # encoder wherever the pulses bracketing a window span the dropped pulses (windows never
    # straddle a tachometer gap: gear_analysis.stream.TachBuffers.for_window); after the gap
    # either (the tachometer when its pulses there have arrived in time)
    fs = stepper.sample_rate_hz
    edges = []
    for times in pulses_s.values():
        t = np.asarray(times)
        edges.append((t[t < gap_start / fs].max(), t[t >= gap_end / fs].min()))
    assert any(d.source == 'vibration' and (d.window_first_sample_index + d.window_n_samples
                                             - 1) / fs <= min(e[0] for e in edges)
               for d in diagnoses), 'no vibration window before the gap'
    for d in diagnoses:
        if d.source != 'vibration':
            continue
        t0 = d.window_first_sample_index / fs
        t1 = (d.window_first_sample_index + d.window_n_samples - 1) / fs
        before = all(t1 <= last_before for last_before, _ in edges)
        after = all(t0 >= first_after for _, first_after in edges)
        if before:
            tracked = 'tachometer/input'
        elif after:
            tracked = ''
        else:
            tracked = 'encoders:theta_1'
        assert tracked in d.source_topic, (t0, t1, edges, d.source_topic)
    for d in diagnoses:
        if d.source == 'lte':
            metrics = dict(zip(d.metric_names, d.metric_values))
            assert 'fm0' in metrics and np.isfinite(metrics['fm0']), metrics
    assert statuses['gear_analyzer: lte/pair']['fault'] == 'index_error'
    for src in sorted(set(sources)):
        st = statuses[f'gear_analyzer: {src}/pair']
        assert st['source'] == src and st['fault'] == 'index_error', st
        last_src = statuses[f'gear_analyzer: {src}']
        if 'agree' in last_src:          # OK status of a verdict ('none': one source only)
            assert last_src['agree'] in ('true', 'none'), last_src
    for d in diagnoses:
        first, end = d.window_first_sample_index, d.window_first_sample_index + d.window_n_samples
        assert end <= gap_start or first >= gap_end, (first, end, gap_start, gap_end)
        assert [g.fault for g in d.gears] == ['index_error']
    assert any(d.window_first_sample_index >= gap_end for d in diagnoses), \
        'no verdict after the gap and the malformed block'
