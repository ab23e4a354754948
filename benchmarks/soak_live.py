"""Soak benchmark of the live rig: hours of streaming with nothing lost and memory flat.

Runs ``gear-rig run CONFIG --record BAG --split-size-mb N`` (simulator, analyser, recorder as
separate processes) for ``--minutes`` of wall time at ``--real-time-factor``, and prints:

* messages published (the simulator's own count, per topic) vs recorded (counted here, part by
  part, in the bag: an independent reader of the MCAP files) -- equal is the goal;
* gaps: jumps of ``first_sample_index`` in the recorded block topics (goal 0), and the analyser's
  own gap count; dropped: messages the simulator could not publish (goal 0), back-pressure time;
* RSS of each process (simulator, analyser, recorder) at start (first sample once streaming),
  at the end, and the maximum [MB] (goal: flat, each under 400 MB);
* diagnosis lag: the rig's clock when a diagnosis arrives here minus the end of its window
  (simulated s), and the wall time from the moment the clock reached the window's end to the
  diagnosis' arrival (wall s), p50 / p95 / max; windows due / analysed / skipped;
* achieved speed: simulated over wall time of the whole run, and the median of the simulator's
  2 s figures;
* CPU: each node's CPU time (user + system, all its threads, from ``/proc/PID/stat``) over the
  run, as cores (CPU s per wall s) and per simulated second, the bag checker's own CPU time, and
  the machine's busy cores (``/proc/stat``): whether the rig fits the machine at the target
  speed, and who takes what when the best-effort analyser loses blocks.

The bag checker reads each closed part at ``--checker-nice`` (default 19), so that it takes the
CPU the rig leaves idle and does not compete with the nodes it is measuring (before, it read
about 1 GB per part at normal priority beside them).

Closed bag parts are checked and then deleted (``--keep-bag`` keeps them): at real time the bag
grows by about 20 MB/s. Give each concurrent run its own ``--domain``.

Usage: ``python benchmarks/soak_live.py --minutes 30 --real-time-factor 1 --domain 71
--workdir /tmp/soak_rtf1``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PATHS = [str(REPO / 'src' / p) for p in ('gear_rig', 'gear_sim', 'gear_analysis')]
sys.path[:0] = PATHS
NODE_MODULES = {'simulator': 'gear_sim.ros.simulator_node',
                'analyzer': 'gear_analysis.ros.analyzer_node',
                'recorder': 'gear_sim.ros.recorder_node'}


def block_index(raw: bytes) -> tuple[int, int]:
    """``(first_sample_index, n_samples)`` of a CDR ``gear_msgs/SignalBlock``, read in place.

    Layout after the 4-byte encapsulation header (little endian, offsets aligned to the field
    size from the payload start): stamp sec int32, nanosec uint32, frame_id (uint32 length +
    bytes), sample_rate_hz float64, first_sample_index uint64, n_samples uint32.
    """
    p = raw[4:]
    n = struct.unpack_from('<I', p, 8)[0]
    off = 12 + n
    off += -off % 8
    first = struct.unpack_from('<Q', p, off + 8)[0]
    count = struct.unpack_from('<I', p, off + 16)[0]
    return first, count


def scan_part(part: str) -> dict:
    """Counts per topic and the block topics' index runs of one bag part (run in a subprocess).

    Returns ``{'counts': {topic: n}, 'runs': {topic: [first, next]}, 'gaps': {topic: n},
    'times': {topic: [ns]}}``: ``first`` the first block's ``first_sample_index``, ``next``
    one past the last sample, ``gaps`` the jumps inside the part, ``times`` the receive times of
    the ground-truth messages (their bytes repeat: a periodic ground truth is stamped with the
    time its operating point holds from, so only the arrival times tell where one is missing).
    """
    from rosbags.rosbag2 import Reader

    counts: dict[str, int] = {}
    runs: dict[str, list[int]] = {}
    gaps: dict[str, int] = {}
    times: dict[str, list[int]] = {}
    with Reader(Path(part)) as reader:
        for conn, t_ns, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.msgtype == 'gear_msgs/msg/GroundTruth':
                times.setdefault(conn.topic, []).append(int(t_ns))
            if conn.msgtype == 'gear_msgs/msg/SignalBlock':
                first, n = block_index(raw)
                run = runs.get(conn.topic)
                if run is None:
                    runs[conn.topic] = [first, first + n]
                    continue
                if first != run[1]:
                    gaps[conn.topic] = gaps.get(conn.topic, 0) + 1
                run[1] = first + n
    return {'counts': counts, 'runs': runs, 'gaps': gaps, 'times': times}


class BagChecker:
    """Counts messages per topic and gaps of the block topics over the parts of a split bag.

    Each part is read in its own process (``soak_live.py --scan-part``), so reading gigabytes
    does not starve this process's monitor of the interpreter.
    """

    def __init__(self, folder: Path, keep: bool, env: dict, nice: int = 19) -> None:
        self.folder, self.keep, self.env, self.nice = folder, keep, env, nice
        #: CPU time of the checker's own processes [s]
        self.cpu_s = 0.0
        self.counts: dict[str, int] = {}
        self.next_index: dict[str, int] = {}
        self.gaps: dict[str, int] = {}
        #: latched topics: receive times [ns] of every message
        self.times: dict[str, list[int]] = {}
        self.parts_checked = 0
        self.bytes_checked = 0
        self.errors: list[str] = []

    def check(self, part: Path) -> None:
        """Count and check one closed part, then delete it (unless kept)."""
        import resource

        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        res = subprocess.run(['nice', '-n', str(self.nice), sys.executable, __file__,
                              '--scan-part', str(part)],
                             capture_output=True, text=True, env=self.env, check=False)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        self.cpu_s += (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
        if res.returncode != 0:
            self.errors.append(f'{part.name}: {res.stderr.strip()[-300:]}')
            return
        scan = json.loads(res.stdout)
        for topic, n in scan['counts'].items():
            self.counts[topic] = self.counts.get(topic, 0) + n
        for topic, n in scan['gaps'].items():
            self.gaps[topic] = self.gaps.get(topic, 0) + n
        for topic, t_ns in scan['times'].items():
            self.times.setdefault(topic, []).extend(t_ns)
        for topic, (first, nxt) in scan['runs'].items():
            if topic in self.next_index and first != self.next_index[topic]:
                self.gaps[topic] = self.gaps.get(topic, 0) + 1   # across two parts
            self.next_index[topic] = nxt
        self.parts_checked += 1
        self.bytes_checked += sum(f.stat().st_size for f in part.iterdir())
        if not self.keep:
            shutil.rmtree(part)

    def closed_parts(self, final: bool) -> list[Path]:
        """Parts the recorder has closed (all of them once it has exited: ``final``)."""
        parts = sorted(p for p in self.folder.glob('part_*') if p.is_dir())
        return parts if final else parts[:-1]


def rss_mb(pid: int) -> float:
    import psutil

    try:
        return psutil.Process(pid).memory_info().rss / 1e6
    except psutil.Error:
        return float('nan')


def rss_parts_mb(pid: int) -> dict[str, float]:
    """``RssAnon``, ``RssFile``, ``RssShmem`` of ``/proc/PID/status`` [MB] (Linux; {} elsewhere).

    Tells heap growth (anonymous) from mapped shared memory touched (the middleware's
    shared-memory segments of the other processes count as ``RssShmem``).
    """
    out = {}
    try:
        with open(f'/proc/{pid}/status') as fh:
            for line in fh:
                key, _, value = line.partition(':')
                if key in ('RssAnon', 'RssFile', 'RssShmem'):
                    out[key] = int(value.split()[0]) * 1024 / 1e6
    except OSError:
        pass
    return out


def cpu_s(pid: int) -> float:
    """User + system CPU time of process ``pid`` and all its threads [s] (Linux; NaN elsewhere)."""
    try:
        with open(f'/proc/{pid}/stat') as fh:
            fields = fh.read().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    # fields after the command: state is [0]; utime, stime are stat fields 14, 15 (1-based)
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def machine_cpu_s() -> tuple[float, float]:
    """``(busy, total)`` CPU time of the whole machine since boot [s] (``/proc/stat``)."""
    try:
        with open('/proc/stat') as fh:
            vals = [int(v) for v in fh.readline().split()[1:]]
    except OSError:
        return float('nan'), float('nan')
    idle = vals[3] + (vals[4] if len(vals) > 4 else 0)           # idle + iowait
    total = sum(vals[:8])                                        # guest time is in user
    tick = os.sysconf('SC_CLK_TCK')
    return (total - idle) / tick, total / tick


def node_pids(root_pid: int) -> dict[str, int]:
    import psutil

    out = {}
    try:
        children = psutil.Process(root_pid).children(recursive=True)
    except psutil.Error:
        return out
    for child in children:
        try:
            cmd = ' '.join(child.cmdline())
        except psutil.Error:
            continue
        for name, module in NODE_MODULES.items():
            if module in cmd:
                out[name] = child.pid
    return out


class Monitor:
    """The benchmark's node: the rig's clock, diagnoses (lag) and the latest statuses."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from gear_msgs.msg import Diagnosis
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        from gear_rig.contract import channels, qos
        from gear_rig.contract.stamps import stamp_to_s

        rclpy.init()
        self.node = rclpy.create_node('gear_soak_monitor')
        self.clock_s = 0.0
        self.lags: list[float] = []          # clock at arrival - window end [simulated s]
        self.clock_track: list[tuple[float, float]] = []   # (wall, sim) per wall second
        self.diag_track: list[tuple[float, float]] = []    # (wall arrival, window end sim)
        self.statuses: dict[str, dict] = {}
        self.rtf: list[float] = []

        def on_clock(m):
            self.clock_s = max(self.clock_s, stamp_to_s(m.clock))
            now = time.monotonic()
            if not self.clock_track or now - self.clock_track[-1][0] >= 0.2:
                self.clock_track.append((now, self.clock_s))

        def on_diagnosis(m):
            end = stamp_to_s(m.header.stamp)
            self.lags.append(self.clock_s - end)
            self.diag_track.append((time.monotonic(), end))

        def on_status(m):
            for st in m.status:
                kv = {k.key: k.value for k in st.values}
                self.statuses[st.name] = kv
                if st.name == 'gear_simulator: stream' and kv.get('state') == 'running':
                    self.rtf.append(float(kv['real_time_factor_achieved']))

        self.node.create_subscription(Clock, channels.CLOCK_TOPIC, on_clock,
                                      qos.monitor_clock_qos())
        self.node.create_subscription(Diagnosis, channels.DIAGNOSIS_TOPIC, on_diagnosis,
                                      qos.event_qos())
        self.node.create_subscription(DiagnosticArray, channels.DIAGNOSTICS_TOPIC, on_status,
                                      qos.event_qos())
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self._executor.spin_once(timeout_sec=0.1)

    def close(self) -> None:
        """Stop spinning and shut rclpy down."""
        import rclpy

        self._stop.set()
        self._thread.join(5)
        self._executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


def parse_published(log: Path) -> tuple[dict[str, int], str]:
    """The simulator's final ``published: topic=N, ...; ...`` line."""
    text = log.read_text(errors='replace') if log.exists() else ''
    lines = [ln for ln in text.splitlines() if ']: published: ' in ln]
    if not lines:
        return {}, ''
    line = lines[-1].split(']: published: ', 1)[1]
    counts_text, _, rest = line.partition('; ')
    counts = {m.group(1): int(m.group(2)) for m in re.finditer(r'(\S+?)=(\d+)', counts_text)}
    return counts, rest


def wall_lags(clock_track, diag_track) -> np.ndarray:
    """Wall seconds from the moment the rig's clock reached a window's end to its diagnosis."""
    if len(clock_track) < 2 or not diag_track:
        return np.empty(0)
    walls, sims = np.array(clock_track).T
    out = []
    for arrival, end in diag_track:
        if end <= sims[-1]:
            out.append(arrival - float(np.interp(end, sims, walls)))
    return np.asarray(out)


#: steady when the last third of an RSS series rises by less than this [MB/h]
STEADY_SLOPE_MB_H = 10.0
#: the hours of streaming the projection is made for (a shift)
PROJECT_H = 8.0


def steady_state(series: list[tuple[float, float]], limit_mb: float = 400.0) -> dict:
    """Whether an RSS series ``[(t_s, MB)]`` is flat, from its slopes.

    Theil-Sen slopes (the median of the pairwise slopes: a sample at a garbage-collection peak
    or a one-off step does not decide) over the first and the last third of the samples [MB/h].
    ``steady``: the last third rises by less than :data:`STEADY_SLOPE_MB_H` and the end value
    plus that slope over :data:`PROJECT_H` hours stays under ``limit_mb``. ``saturating``: the
    last third rises faster than that but less than a quarter as fast as the first third (a
    curve levelling off, not yet flat over this run). Otherwise ``GROWING``. Also the earlier
    figure, median of the last quarter minus median of the second quarter [MB].
    """
    from scipy.stats import theilslopes

    t = np.asarray([ts for ts, _ in series], dtype=float)
    v = np.asarray([mb for _, mb in series], dtype=float)
    ok = np.isfinite(v)
    t, v = t[ok], v[ok]
    n = v.size
    if n < 9:
        return {'growth_second_half_mb': float('nan'), 'slope_first_third_mb_h': float('nan'),
                'slope_last_third_mb_h': float('nan'), 'projected_mb': float('nan'),
                'verdict': 'too few samples'}
    k = n // 3
    first = float(theilslopes(v[:k], t[:k])[0]) * 3600.0
    last = float(theilslopes(v[-k:], t[-k:])[0]) * 3600.0
    projected = float(v[-1] + max(0.0, last) * max(0.0, PROJECT_H - t[-1] / 3600.0))
    if last < STEADY_SLOPE_MB_H and projected < limit_mb:
        verdict = 'steady'
    elif last < 0.25 * first:
        verdict = 'saturating'
    else:
        verdict = 'GROWING'
    verdict += f', under {limit_mb:g} MB' if v.max() < limit_mb else f', OVER {limit_mb:g} MB'
    growth = float(np.median(v[3 * n // 4:]) - np.median(v[n // 4:n // 2]))
    return {'growth_second_half_mb': growth, 'slope_first_third_mb_h': first,
            'slope_last_third_mb_h': last, 'projected_mb': projected, 'verdict': verdict}


def arrival_gaps(t_ns: list[int]) -> dict:
    """Median interval of the arrival times [s] and the intervals over 1.5x it."""
    t = np.sort(np.asarray(t_ns, dtype=np.int64)) / 1e9
    if t.size < 3:
        return {'median_s': float('nan'), 'long': [], 'first_s': float('nan'),
                'last_s': float('nan')}
    d = np.diff(t)
    med = float(np.median(d))
    long_ = [(round(float(t[i] - t[0]), 3), round(float(d[i]), 3))
             for i in np.flatnonzero(d > 1.5 * med)]
    return {'median_s': med, 'long': long_, 'first_s': 0.0, 'last_s': float(t[-1] - t[0])}


def fmt_load(load) -> str:
    return '/'.join(f'{x:.2f}' for x in load)


def main() -> int:
    if len(sys.argv) == 3 and sys.argv[1] == '--scan-part':
        print(json.dumps(scan_part(sys.argv[2])))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=30.0, help='wall time [min]')
    parser.add_argument('--real-time-factor', type=float, default=1.0)
    parser.add_argument('--config', default=str(REPO / 'config/scenarios/index_error_gear1.yaml'))
    parser.add_argument('--domain', type=int, default=1 + os.getpid() % 232)
    parser.add_argument('--workdir', default='', help='bag parts and logs (default: a temp dir)')
    parser.add_argument('--split-size-mb', type=float, default=1000.0)
    parser.add_argument('--sample-s', type=float, default=10.0, help='RSS sampling period [s]')
    parser.add_argument('--keep-bag', action='store_true')
    parser.add_argument('--block-size', type=int, default=0,
                        help="samples per block, passed to gear-rig run (default: the config's "
                             'simulation.block_size_samples)')
    parser.add_argument('--checker-nice', type=int, default=19,
                        help='niceness of the bag checker (0-19; default %(default)s: it takes '
                             'only the CPU the rig leaves idle)')
    args = parser.parse_args()
    if not 0 <= args.domain <= 232:
        parser.error(f'--domain {args.domain}: allowed 0-232 (the RTPS port mapping)')

    import tempfile

    load_start = os.getloadavg()
    workdir = Path(args.workdir or tempfile.mkdtemp(prefix='gear_soak_'))
    workdir.mkdir(parents=True, exist_ok=True)
    bag, logs = workdir / 'bag', workdir / 'logs'
    if bag.exists():
        shutil.rmtree(bag)
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1',
               PYTHONPATH=os.pathsep.join(PATHS + [os.environ.get('PYTHONPATH', '')]))
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    wall_s = 60.0 * args.minutes
    cmd = [sys.executable, '-m', 'gear_rig.launcher', 'run', args.config, '--quiet',
           '--real-time-factor', str(args.real_time_factor), '--record', str(bag),
           '--split-size-mb', str(args.split_size_mb), '--log-dir', str(logs),
           '--wall-timeout', str(wall_s), '--startup-timeout', '300']
    if args.block_size:
        cmd += ['--block-size', str(args.block_size)]
    print(f'soak: {" ".join(cmd)}  (ROS_DOMAIN_ID={args.domain}, started '
          f'{time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())})', flush=True)
    monitor = Monitor()
    rig = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    output: list[str] = []
    reader = threading.Thread(target=lambda: output.extend(rig.stdout), daemon=True)
    reader.start()
    checker = BagChecker(bag, args.keep_bag, env, args.checker_nice)
    cpu_first: dict[str, tuple[float, float, float]] = {}   # node: (wall, sim, cpu) at start
    cpu_last: dict[str, tuple[float, float, float]] = {}    # the latest reading
    machine_first = machine_last = None
    rss: dict[str, list[tuple[float, float]]] = {}
    rss_parts: dict[str, list[tuple[float, dict]]] = {}
    t_running = None
    sim_at_start = 0.0
    next_sample = 0.0
    while rig.poll() is None:
        time.sleep(1.0)
        now = time.monotonic()
        if t_running is None and any('rig running' in ln for ln in output):
            t_running, sim_at_start = now, monitor.clock_s
        if t_running is not None:
            # every second: the last reading before a node exits is at most 1 s old
            for name, pid in node_pids(rig.pid).items():
                reading = (now, monitor.clock_s, cpu_s(pid))
                if math.isfinite(reading[2]):   # NaN: the process had gone
                    cpu_first.setdefault(name, reading)
                    cpu_last[name] = reading
            machine_last = (now, machine_cpu_s())
            if machine_first is None:
                machine_first = machine_last
        if t_running is not None and now >= next_sample:
            next_sample = now + args.sample_s
            for name, pid in node_pids(rig.pid).items():
                rss.setdefault(name, []).append((now - t_running, rss_mb(pid)))
                rss_parts.setdefault(name, []).append((now - t_running, rss_parts_mb(pid)))
        for part in checker.closed_parts(final=False):
            checker.check(part)
    t_end = time.monotonic()
    reader.join(10)
    sim_end = monitor.clock_s
    time.sleep(2.0)
    monitor.close()
    for part in checker.closed_parts(final=True):
        checker.check(part)

    published, pub_rest = parse_published(logs / 'simulator.log')
    sim_status = monitor.statuses.get('gear_simulator: stream', {})
    ana = monitor.statuses.get('gear_analyzer: stream', {})
    run_wall = (t_end - t_running) if t_running else float('nan')
    lags = np.asarray(monitor.lags)
    wlags = wall_lags(monitor.clock_track, monitor.diag_track)
    report = {
        'started_utc': time.strftime('%Y-%m-%d %H:%M:%S', time.gmtime(time.time() - run_wall)),
        'real_time_factor_target': args.real_time_factor, 'wall_s': run_wall,
        'sim_s': sim_end - sim_at_start,
        'achieved_speed': (sim_end - sim_at_start) / run_wall if t_running else float('nan'),
        'achieved_rtf_median_2s': float(np.median(monitor.rtf)) if monitor.rtf else float('nan'),
        'published': published, 'recorded': checker.counts,
        'bag_gaps': checker.gaps, 'bag_parts_checked': checker.parts_checked,
        'bag_bytes_checked': checker.bytes_checked, 'bag_errors': checker.errors,
        'simulator_publish_summary': pub_rest,
        'dropped_messages': sim_status.get('dropped_messages'),
        'back_pressure_s': sim_status.get('back_pressure_s'),
        'overruns': sim_status.get('overruns'),
        'analyzer': {k: ana.get(k) for k in ('samples_received', 'gaps', 'samples_lost',
                                             'restarts', 'windows_due', 'windows_analysed',
                                             'windows_skipped', 'diagnoses', 'malformed_blocks',
                                             'tach_pulses_received', 'tach_gaps',
                                             'tach_pulses_lost', 'buffered_bytes',
                                             'analysis_time_s', 'no_verdict_vibration',
                                             'no_verdict_lte', 'malloc_trims',
                                             'malloc_trim_s')},
        'ground_truth_arrival': {t: arrival_gaps(v) for t, v in checker.times.items()},
        'load_average': {'start': load_start, 'end': os.getloadavg()},
        'diagnoses_seen': int(lags.size),
        'lag_wall_s': ({'p50': float(np.percentile(wlags, 50)),
                        'p95': float(np.percentile(wlags, 95)), 'max': float(wlags.max())}
                       if wlags.size else {}),
        'lag_s': ({'p50': float(np.percentile(lags, 50)), 'p95': float(np.percentile(lags, 95)),
                   'max': float(lags.max())} if lags.size else {}),
        'rss_mb': {name: {'start': s[0][1], 'end': s[-1][1], 'max': max(v for _, v in s),
                          'quartiles': [s[min(len(s) - 1, len(s) * q // 4)][1]
                                        for q in (1, 2, 3)],
                          **steady_state(s)}
                   for name, s in rss.items() if s},
        'cpu': {name: {'cpu_s': cpu_last[name][2] - c0,
                       'cores': (cpu_last[name][2] - c0) / max(1e-9, cpu_last[name][0] - w0),
                       'cpu_s_per_sim_s': ((cpu_last[name][2] - c0)
                                           / max(1e-9, cpu_last[name][1] - s0))}
                for name, (w0, s0, c0) in cpu_first.items()},
        'checker_cpu_s': checker.cpu_s,
        'machine_busy_cores': ((machine_last[1][0] - machine_first[1][0])
                               / max(1e-9, machine_last[0] - machine_first[0])
                               if machine_first and machine_last[0] > machine_first[0]
                               else float('nan')),
        'cores': os.cpu_count(),
        'rss_series_mb': rss,
        'rss_parts_series_mb': rss_parts,
        'gear_rig_exit': rig.returncode, 'gear_rig_tail': output[-6:],
    }
    (workdir / 'soak_report.json').write_text(json.dumps(report, indent=1))
    print(f'soak report ({workdir / "soak_report.json"}):')
    print(f'  wall {run_wall:.0f} s, simulated {report["sim_s"]:.1f} s: achieved speed '
          f'{report["achieved_speed"]:.3f} (target {args.real_time_factor:g}; median of the '
          f'simulator\'s 2 s figures {report["achieved_rtf_median_2s"]:.3f})')
    print(f'  load average (1/5/15 min) at start {fmt_load(load_start)}, at end '
          f'{fmt_load(os.getloadavg())}')
    print('  topic                              published   recorded   gaps')
    for topic in sorted(set(published) | set(checker.counts)):
        pub = published.get(topic, '-')
        rec = checker.counts.get(topic, 0)
        flag = '' if pub == '-' or pub == rec else '   <-- UNEQUAL'
        print(f'  {topic:34s} {pub!s:>9}  {rec:>9}  {checker.gaps.get(topic, 0):>5}{flag}')
    for topic, g in report['ground_truth_arrival'].items():
        print(f'  {topic}: arrivals every {g["median_s"]:.3f} s (median, recorder clock); '
              f'{len(g["long"])} intervals over 1.5x that (a missing message, or the '
              f'stream held back): {g["long"][:10]}; first {g["first_s"]:.3f} s, last '
              f'{g["last_s"]:.3f} s after the first')
    print(f'  bag: {checker.parts_checked} parts, {checker.bytes_checked / 1e9:.2f} GB checked; '
          f'errors: {checker.errors or "none"}')
    print(f'  simulator (last status seen): dropped {report["dropped_messages"]}, '
          f'back-pressure {report["back_pressure_s"]} s, overruns {report["overruns"]}; '
          f'its final log line: {pub_rest}')
    print(f'  analyser: {report["analyzer"]}')
    if lags.size:
        lag = report['lag_s']
        print(f'  diagnosis lag, rig clock at arrival - window end [simulated s]: p50 '
              f'{lag["p50"]:.3f}, p95 {lag["p95"]:.3f}, max {lag["max"]:.3f} over {lags.size} '
              'diagnoses')
    if wlags.size:
        lag = report['lag_wall_s']
        print(f'  diagnosis lag, arrival - when the clock reached the window end [wall s]: p50 '
              f'{lag["p50"]:.3f}, p95 {lag["p95"]:.3f}, max {lag["max"]:.3f} over {wlags.size} '
              'diagnoses')
    for name, c in report['cpu'].items():
        print(f'  CPU {name:9s}: {c["cpu_s"]:8.1f} s, {c["cores"]:.3f} cores, '
              f'{c["cpu_s_per_sim_s"]:.3f} CPU s per simulated s')
    print(f'  CPU bag checker (nice {args.checker_nice}): {checker.cpu_s:.1f} s; machine busy '
          f'{report["machine_busy_cores"]:.2f} of {report["cores"]} cores over the run')
    for name, r in report['rss_mb'].items():
        flag = '   <-- over 400 MB' if r['max'] > 400 else ''
        q1, q2, q3 = r['quartiles']
        print(f'  RSS {name:9s}: start {r["start"]:7.1f} MB, at 1/4 {q1:7.1f}, 1/2 {q2:7.1f}, '
              f'3/4 {q3:7.1f}, end {r["end"]:7.1f} MB, max {r["max"]:7.1f} MB; second half '
              f'{r["growth_second_half_mb"]:+.1f} MB; slope first/last third '
              f'{r["slope_first_third_mb_h"]:+.1f}/{r["slope_last_third_mb_h"]:+.1f} MB/h, '
              f'at {PROJECT_H:g} h {r["projected_mb"]:.0f} MB: {r["verdict"]}{flag}')
    for name, series in rss_parts.items():
        if series and series[0][1] and series[-1][1]:
            first, last = series[0][1], series[-1][1]
            print(f'  RSS {name:9s} by kind, start -> end [MB]: '
                  + ', '.join(f'{k[3:]} {first[k]:.1f} -> {last[k]:.1f}' for k in first))
    print(f'  gear-rig exit status {rig.returncode}; last lines: {output[-3:]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
