"""Live-rig benchmark: streaming speed with the analyser and the recorder attached, and latency.

Prints, on this machine:

1. the bare stepper speed (no ROS; the ceiling) [simulated s per wall s];
2. for each block size, the streaming speed at ``real_time_factor`` 0 (as fast as possible)
   with the analysis node and the bag recorder attached, checking that no sample was lost
   (the bag holds every block of every topic, gap-free, and the analyser counted no gap);
3. at ``real_time_factor`` 1, the latency from a block's publication to the diagnosis that uses
   it (the block that holds the window's last sample): p50, p95 and max over the run.

The publication time of a block is taken as its arrival at this benchmark's own subscriber
(loopback DDS delivers a block in about 0.3 ms, /work/shared/ros2-jazzy-from-pypi.md).

Usage: ``python benchmarks/bench_live.py [--duration S] [--block-sizes 750,7500]``.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / 'src/gear_sim'), str(REPO / 'src/gear_analysis'),
                str(REPO / 'src/gear_rig')]
os.environ['PYTHONPATH'] = os.pathsep.join([str(REPO / 'src/gear_sim'),
                                            str(REPO / 'src/gear_analysis'),
                                            str(REPO / 'src/gear_rig'),
                                            os.environ.get('PYTHONPATH', '')])
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 232))
CONFIG = REPO / 'config/scenarios/index_error_gear1.yaml'


def bare_stepper_speed(duration_s: float, block: int) -> float:
    from gear_sim.params import load_config
    from gear_sim.dynamics.stepper import RigStepper

    stepper = RigStepper(load_config(CONFIG))
    stepper.advance(block)  # JIT / cache load out of the timing
    n = int(duration_s * stepper.sample_rate_hz) // block
    t0 = time.perf_counter()
    for _ in range(n):
        stepper.advance(block)
    return n * block / stepper.sample_rate_hz / (time.perf_counter() - t0)


class Watcher:
    """Subscribes to the encoders and the diagnoses; spun in a background thread."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from gear_msgs.msg import Diagnosis, SignalBlock

        from gear_rig.contract.qos import block_qos, event_qos
        from gear_rig.launcher import RigMonitor

        rclpy.init()
        self.node = rclpy.create_node('bench_live_watcher')
        self.cli = rclpy.create_node('bench_live_cli')
        self.monitor = RigMonitor(self.cli, print_diagnoses=False)
        self.arrivals: dict[int, float] = {}   # end index of a block -> arrival wall time
        self.latencies: list[float] = []
        self.node.create_subscription(SignalBlock, '/gear_rig/encoders', self._on_block,
                                      block_qos())
        self.node.create_subscription(Diagnosis, '/gear_rig/diagnosis', self._on_diagnosis,
                                      event_qos(50))
        self._ex = SingleThreadedExecutor()
        self._ex.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self._ex.spin_once(timeout_sec=0.05)

    def _on_block(self, msg):
        self.arrivals[int(msg.first_sample_index) + int(msg.n_samples)] = time.monotonic()

    def _on_diagnosis(self, msg):
        now = time.monotonic()
        last = int(msg.window_first_sample_index) + int(msg.window_n_samples)
        ends = [e for e in self.arrivals if e >= last]
        if ends:
            self.latencies.append(now - self.arrivals[min(ends)])

    def reset(self):
        """Forget the arrivals and latencies of the previous run."""
        self.arrivals.clear()
        self.latencies.clear()

    def close(self):
        """Stop spinning and shut rclpy down."""
        import rclpy

        self._stop.set()
        self._thread.join(5)
        self._ex.shutdown()
        self.node.destroy_node()
        self.cli.destroy_node()
        rclpy.try_shutdown()


def run_rig(watcher: Watcher, *, rtf: float, block: int, duration_s: float, workdir: Path):
    """One run of simulator + analyser + recorder; returns a dict of measurements."""
    import rclpy

    from gear_msgs.srv import SetPaused

    from gear_rig.launcher import ManagedProcess, call_service, write_node_params

    bag = workdir / f'bag_rtf{rtf:g}_b{block}'
    params = write_node_params(workdir / f'p_{rtf:g}_{block}.yaml', {
        'gear_simulator': {'config_file': str(CONFIG), 'real_time_factor': float(rtf),
                           'simulation': {'block_size_samples': int(block)},
                           'duration_s': float(duration_s),
                           'start_paused': True}})
    ros = ['--ros-args', '--params-file', str(params)]
    py = [sys.executable, '-m']
    procs = [ManagedProcess('recorder',
                            py + ['gear_sim.ros.recorder_node', '-o', str(bag), '--quiet']
                            + ros, log_path=workdir / f'rec_{rtf:g}_{block}.log'),
             ManagedProcess('analyzer', py + ['gear_analysis.ros.analyzer_node'] + ros,
                            log_path=workdir / f'ana_{rtf:g}_{block}.log'),
             ManagedProcess('simulator', py + ['gear_sim.ros.simulator_node'] + ros,
                            log_path=workdir / f'sim_{rtf:g}_{block}.log')]
    mon = watcher.monitor
    mon.statuses.clear()
    try:
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end:
            rclpy.spin_once(watcher.cli, timeout_sec=0.05)
            st = mon.status_of('gear_simulator')
            from gear_rig.contract.channels import BLOCK_TOPICS

            matched = [int(st.get(f'matched:{t}', -1)) for t in BLOCK_TOPICS]
            if (min(matched) >= 1 and max(matched) >= 3
                    and int(st.get('matched:/clock', -1)) >= 2
                    and int(st.get('matched:/gear_rig/ground_truth', -1)) >= 2):
                break
        else:
            raise RuntimeError(f'rig not ready: {mon.status_of("gear_simulator")}')
        watcher.reset()
        call_service(watcher.cli, SetPaused, '/gear_simulator/set_paused',
                     SetPaused.Request(paused=False))
        n_total = int(round(duration_s * 75000.0))
        sim_rtf = 'n/a'
        while time.monotonic() < t_end + 600:
            rclpy.spin_once(watcher.cli, timeout_sec=0.05)
            st = mon.status_of('gear_simulator')
            if st.get('state') == 'running':
                sim_rtf = st.get('real_time_factor_achieved', sim_rtf)
            if max(watcher.arrivals, default=0) >= n_total:
                break
        t_first = min(watcher.arrivals.values())
        t_last = max(watcher.arrivals.values())
        # wait for the analyser to finish the last windows (its stream status, once a second)
        t_drain = time.monotonic() + 30
        while time.monotonic() < t_drain:
            rclpy.spin_once(watcher.cli, timeout_sec=0.05)
            ana = mon.status_of('gear_analyzer')
            if int(ana.get('samples_received', -1)) >= n_total:
                break
        gaps = int(mon.status_of('gear_analyzer').get('gaps', -1))
        analysis_s = mon.status_of('gear_analyzer').get('analysis_time_s', 'n/a')
    finally:
        for p in reversed(procs):  # simulator first, recorder last (it drains)
            p.stop()
    n_blocks = n_total // block
    first_block_s = block / 75000.0
    speed = (duration_s - first_block_s) / (t_last - t_first)
    lost = _bag_losses(bag, n_total)
    return {'speed': speed, 'gaps': gaps, 'lost': lost, 'sim_rtf': sim_rtf,
            'analysis_s': analysis_s,
            'latency': list(watcher.latencies), 'n_blocks': n_blocks}


def _bag_losses(bag: Path, n_total: int) -> int:
    """Samples missing from the bag, summed over the block topics."""
    from rosbags.highlevel import AnyReader

    seen: dict[str, int] = {}
    expected: dict[str, int] = {}
    holes: list[str] = []
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.msgtype == 'gear_msgs/msg/SignalBlock']
        for conn, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            if int(m.first_sample_index) != expected.get(conn.topic, 0):
                holes.append(f'{conn.topic}: {expected.get(conn.topic, 0)}..'
                             f'{m.first_sample_index}')
            expected[conn.topic] = int(m.first_sample_index) + int(m.n_samples)
            seen[conn.topic] = seen.get(conn.topic, 0) + int(m.n_samples)
    for t, e in expected.items():
        if e != n_total:
            holes.append(f'{t}: {e}..{n_total} (end)')
    if holes:
        print(f'  missing in the bag: {"; ".join(holes)}')
    return sum(n_total - seen.get(t, 0) for t in
               ('/gear_rig/encoders', '/gear_rig/transmission_error', '/gear_rig/bearing_forces',
                '/gear_rig/mesh_forces', '/gear_rig/accelerometers'))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=6.0, help='[s] simulated per run')
    parser.add_argument('--block-sizes', default='750,3750,7500')
    parser.add_argument('--latency-duration', type=float, default=8.0, help='[s] at rtf 1')
    args = parser.parse_args()
    blocks = [int(b) for b in args.block_sizes.split(',')]
    print(f'machine: {os.cpu_count()} CPUs; rig {CONFIG.relative_to(REPO)}; 75 kHz, 5 block '
          f'topics; simulator, analyser (8-revolution windows) and recorder as 3 processes')
    print(f'bare stepper (no ROS), block {blocks[0]}: '
          f'{bare_stepper_speed(2.0, blocks[0]):.2f} simulated s per wall s')
    watcher = Watcher()
    best = (0.0, None)
    try:
        with tempfile.TemporaryDirectory(prefix='bench_live_') as tmp:
            for block in blocks:
                r = run_rig(watcher, rtf=0.0, block=block, duration_s=args.duration,
                            workdir=Path(tmp))
                ok = r['lost'] == 0 and r['gaps'] == 0
                print(f'real_time_factor 0, block {block:5d} ({block / 75:.0f} ms): '
                      f'{r["speed"]:.2f} simulated s per wall s (simulator reports '
                      f'{r["sim_rtf"]}); samples lost in the bag {r["lost"]}, analyser gaps '
                      f'{r["gaps"]} -> {"no loss" if ok else "LOSS"}')
                if ok and r['speed'] > best[0]:
                    best = (r['speed'], block)
            print(f'highest streaming speed with analyser + recorder and no lost samples: '
                  f'{best[0]:.2f} simulated s per wall s (block {best[1]})')
            r = run_rig(watcher, rtf=1.0, block=blocks[0], duration_s=args.latency_duration,
                        workdir=Path(tmp))
            lat = np.array(r['latency']) * 1e3
            if lat.size:
                print(f'real_time_factor 1, block {blocks[0]}: latency block publication -> '
                      f'diagnosis over {lat.size} diagnoses: p50 {np.percentile(lat, 50):.1f} '
                      f'ms, p95 {np.percentile(lat, 95):.1f} ms, max {lat.max():.1f} ms '
                      f'(last window analysed in {float(r["analysis_s"]) * 1e3:.1f} ms; '
                      f'samples lost {r["lost"]}, analyser gaps {r["gaps"]}; load average '
                      f'{os.getloadavg()[0]:.1f})')
            else:
                print('real_time_factor 1: no diagnosis received')
    finally:
        watcher.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
