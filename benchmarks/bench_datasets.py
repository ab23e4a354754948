"""Benchmark of labelled data sets at scale (issue 10; not a test).

Prints, in one run:

1. the baseline: one single-run ``gear-sim simulate`` (the stepper writing a full float64 bag,
   as the command does) and the bare single-run kernel, real-time factor (simulated s / wall s);
2. the lane-batched kernels' aggregate real-time factor for lane widths x process counts
   (each process one :class:`~gear_sim.dynamics.batched.BatchedStepper`, started together):
   the lane-major kernel (:mod:`gear_sim.dynamics.lanes`) and, right after in the same
   processes, the per-lane kernel it replaced for ``ode3`` (``kernel='per_lane'``); CPU per
   lane-sample of both, whole and inside the kernel calls alone; the ratio to the baseline and
   the CPU of a lane-sample over that of a single-run sample measured right after in the same
   processes (the machine's speed changes by up to 2x within minutes, so only figures of the
   same moment compare);
3. bag size per simulated second for the topic presets, float32 and zstd, and the CPU cost of
   writing a CM bag in one case (the stepper alone vs with the bag, medians);
4. a whole ``gear-sim sweep`` of ``--cases`` cases (CM preset, float32, zstd) on a local Dask
   cluster: aggregate real-time factor including the cluster's start, where its wall time went,
   the workers' CPU time per simulated second (and that of the threads that ran the tasks),
   and the same task run in this process alone just before and after the sweep; again with
   ``--long-sweep`` seconds per case, where the fixed costs are amortised.

Usage: ``PYTHONPATH=src/gear_rig:src/gear_sim:src/gear_analysis python
benchmarks/bench_datasets.py [--seconds S] [--widths 1,2,4,8,16] [--processes 1,2] [--cases 16]
[--long-sweep 10]``.
Goals: lane-batched aggregate >= 100x on 2 cores, sweep >= 40x aggregate, CM bag <= 6 MB/s.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config' / 'table1_rig.yaml'
FS = 75000.0

#: lanes sharing the tables: faults and noise seeds differ
LANE_OVERRIDES = (
    [],
    ['faults.gear_1.index_error_amplitudes_m=[7e-6]'],
    ['faults.gear_2.runout_eccentricity_m=5e-6'],
    ['faults.gear_1.runout_eccentricity_m=3e-6', 'simulation.seed=4'],
)


def _cfg(i: int, reading: str = 'rig'):
    """Lane ``i``'s configuration; ``reading``: its mesh reading (``rig``: the rig file's)."""
    from gear_sim.params import load_config

    o = list(LANE_OVERRIDES[i % len(LANE_OVERRIDES)])
    if reading != 'rig':
        o.append(f'simulation.mesh_antialias={reading}')
    if not any(x.startswith('simulation.seed') for x in o):
        o.append(f'simulation.seed={10 + i}')
    return load_config(CONFIG, o)


def _bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob('*') if f.is_file())


def baseline(seconds: float, tmp: Path) -> dict:
    """One simulate (stepper + full float64 bag) and the bare kernel, in this process."""
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.io.simulate_bag import simulate_to_bag

    st = RigStepper(_cfg(0))
    simulate_to_bag(st, tmp / 'warm', 750)   # JIT, typestore and writer warm
    st.reset()
    n = int(seconds * FS)
    w0, c0 = time.perf_counter(), time.process_time()
    simulate_to_bag(st, tmp / 'baseline', n)
    sim_wall, sim_cpu = time.perf_counter() - w0, time.process_time() - c0
    st.reset()
    w0, c0 = time.perf_counter(), time.process_time()
    done = 0
    while done < n:
        done += st.advance(min(750, n - done)).n_samples
    k_wall, k_cpu = time.perf_counter() - w0, time.process_time() - c0
    return {'simulate_rtf': seconds / sim_wall, 'simulate_cpu_rtf': seconds / sim_cpu,
            'kernel_rtf': seconds / k_wall, 'kernel_cpu_rtf': seconds / k_cpu,
            'full_mb_per_s': _bytes(tmp / 'baseline') / seconds / 1e6}


def _lane_worker(args):
    """One process: ``width`` lanes for ``seconds`` on both lane kernels, then one single run.

    In turn: the lane-major kernel (``BatchedStepper``), the per-lane kernel
    (``BatchedStepper(kernel='per_lane')``, the kernel before the lane-major one, still that of
    the Verlet methods) and one single run as long (``RigStepper.advance``, kernel and sensor
    chain as in the lanes), so that the three compare at the same moment of the machine.
    Returns the wall and CPU time of the lane-major lanes, the CPU time of the per-lane lanes
    and of the single run, and the CPU time spent inside each lane kernel's calls.
    """
    width, seconds, barrier, reading = args
    from gear_sim.dynamics import batched, lanes as lane_major
    from gear_sim.dynamics.stepper import RigStepper

    inside = {'lane-major': 0.0, 'per-lane': 0.0}

    def timed(fn, key):
        def run(*a):
            c = time.process_time()
            fn(*a)
            inside[key] += time.process_time() - c
        return run

    lane_major.advance_ode3 = timed(lane_major.advance_ode3, 'lane-major')
    batched._advance_lanes = timed(batched._advance_lanes, 'per-lane')
    b = batched.BatchedStepper([_cfg(i, reading) for i in range(width)], kernel='lane_major')
    b.advance(10)                          # JIT warm
    old = batched.BatchedStepper([_cfg(i, reading) for i in range(width)], kernel='per_lane')
    old.advance(10)
    single = RigStepper(_cfg(0, reading), mesh_tables=b.steppers[0].mesh_tables)
    single.advance(10)
    for key in inside:
        inside[key] = 0.0
    n = int(seconds * FS)
    barrier.wait()
    w0, c0 = time.perf_counter(), time.process_time()
    done = 0
    while done < n:
        k = min(750, n - done)
        b.advance(k)
        done += k
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    c0 = time.process_time()
    done = 0
    while done < n:
        k = min(750, n - done)
        old.advance(k)
        done += k
    cpu_old = time.process_time() - c0
    c0 = time.process_time()
    done = 0
    while done < n:
        done += single.advance(min(750, n - done)).n_samples
    return wall, cpu, cpu_old, time.process_time() - c0, inside['lane-major'], inside['per-lane']


def lanes(width: int, procs: int, seconds: float, reading: str = 'rig') -> dict:
    """Aggregate real-time factors and per-lane-sample CPU of ``procs`` processes x ``width``.

    ``rtf`` (wall) and ``cpu_rtf`` (simulated s per CPU s, times ``procs``) of the lane-major
    kernel; ``cpu_rtf_old`` of the per-lane kernel; CPU microseconds per lane-sample of each,
    whole (stepper with sensor chains) and inside the kernel alone; ``per_lane``: the
    lane-major lane-sample's CPU over a single-run sample's (:func:`_lane_worker`).
    """
    ctx = mp.get_context('spawn')
    with ctx.Manager() as mgr:
        barrier = mgr.Barrier(procs)
        with ctx.Pool(procs) as pool:
            res = pool.map(_lane_worker, [(width, seconds, barrier, reading)] * procs)
    total = procs * width * seconds
    samples = total * FS
    cpu, old, single, k_new, k_old = (sum(r[i] for r in res) for i in range(1, 6))
    return {'rtf': total / max(r[0] for r in res), 'cpu_rtf': total / cpu * procs,
            'cpu_rtf_old': total / old * procs, 'us': cpu / samples * 1e6,
            'us_old': old / samples * 1e6, 'kernel_us': k_new / samples * 1e6,
            'kernel_us_old': k_old / samples * 1e6, 'per_lane': cpu / (width * single)}


def bag_sizes(seconds: float, tmp: Path) -> list[tuple[str, float, float]]:
    """MB per simulated second and write real-time factor for the compact-bag options."""
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.io.bag_writer import BagOptions, resolve_topics
    from gear_sim.io.simulate_bag import simulate_to_bag

    out = []
    for name, topics, f32, comp in (('all, float64', 'all', False, 'none'),
                                    ('cm, float64', 'cm', False, 'none'),
                                    ('cm, float32', 'cm', True, 'none'),
                                    ('cm, float64, zstd', 'cm', False, 'zstd'),
                                    ('cm, float32, zstd', 'cm', True, 'zstd'),
                                    ('sensors, float32, zstd', 'sensors', True, 'zstd')):
        st = RigStepper(_cfg(1))
        path = tmp / f'size_{topics}_{int(f32)}_{comp}'
        c0 = time.process_time()
        simulate_to_bag(st, path, int(seconds * FS),
                        options=BagOptions(resolve_topics(topics), f32, comp))
        out.append((name, _bytes(path) / seconds / 1e6, (time.process_time() - c0) / seconds))
    return out


def topic_bytes(seconds: float, tmp: Path) -> list[tuple[str, int, float]]:
    """What a CM float32 bag holds: per topic, messages and serialized bytes per simulated s.

    Bytes are the CDR payloads before zstd (the chunk compression acts on all topics together).
    """
    from rosbags.rosbag2 import Reader

    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.io.bag_writer import BagOptions
    from gear_sim.io.simulate_bag import simulate_to_bag

    path = tmp / 'topics_cm'
    simulate_to_bag(RigStepper(_cfg(1)), path, int(seconds * FS),
                    options=BagOptions.from_strings('cm', True, 'zstd'))
    count: dict = {}
    size: dict = {}
    with Reader(path) as reader:
        for conn, _, raw in reader.messages():
            count[conn.topic] = count.get(conn.topic, 0) + 1
            size[conn.topic] = size.get(conn.topic, 0) + len(raw)
    return [(t, count[t], size[t] / seconds / 1e6) for t in sorted(size, key=size.get,
                                                                   reverse=True)]


def writing_cost(seconds: float, reps: int, tmp: Path) -> dict[str, tuple[float, float]]:
    """Median / min CPU s per simulated s of one case, with and without its bag.

    The stepper alone, with a CM float32 bag, and with zstd chunks too: interleaved, ``reps``
    of each, in this process.
    """
    import statistics

    from gear_sim.dynamics.profiles import CONSTANT, drive
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.io.bag_writer import BagOptions, RigBagWriter

    st = RigStepper(_cfg(1))
    n = int(seconds * FS)
    runs: dict[str, list[float]] = {'stepper alone': [], 'CM float32 bag': [],
                                    'CM float32 + zstd bag': []}
    comps = {'stepper alone': None, 'CM float32 bag': 'none', 'CM float32 + zstd bag': 'zstd'}
    for rep in range(reps + 1):                       # the first round warms up
        for name, comp in comps.items():
            st.reset()
            w = None if comp is None else RigBagWriter(
                tmp / f'cost_{rep}_{comp}', options=BagOptions.from_strings('cm', True, comp))
            c0 = time.process_time()
            if w is not None:
                w.open()
            for kind, item in drive(st, CONSTANT, n, 750):
                if w is not None:
                    (w.write_ground_truth if kind == 'truth' else w.write_block)(item)
            if w is not None:
                w.close()
            if rep:
                runs[name].append((time.process_time() - c0) / seconds)
    return {k: (statistics.median(v), min(v)) for k, v in runs.items()}


def _sweep_spec(n_cases: int, seconds: float, width: int, tmp: Path):
    """The benchmark's sweep: a grid of run-out x index-error cases, CM float32 zstd bags."""
    from gear_sim.sweep.spec import load_spec

    amps = [0.0, 3e-6, 6e-6, 9e-6]
    n_ecc = max(1, n_cases // len(amps))
    ecc = [1e-6 * k for k in range(n_ecc)]
    spec = tmp / f'sweep_{n_cases}_{seconds}_{width}.yaml'
    spec.write_text(
        f'base: {CONFIG}\nduration_s: {seconds}\nseed: 1\nlane_width: {width}\n'
        f'grid:\n  faults.gear_1.runout_eccentricity_m: {ecc}\n'
        f'  faults.gear_2.index_error_amplitudes_m: {[[a] if a else [] for a in amps]}\n'
        'bag: {topics: cm, float32: true, compression: zstd}\n')
    return load_spec(spec)


def sweep(n_cases: int, seconds: float, width: int, workers: int, tmp: Path,
          timings: dict) -> float:
    """Aggregate real-time factor of a whole sweep (cluster start included)."""
    from gear_sim.sweep.runner import run_sweep

    s = _sweep_spec(n_cases, seconds, width, tmp)
    w0 = time.perf_counter()
    rc = run_sweep(s, str(tmp / f'sweep_{n_cases}_{seconds}'), workers=workers, progress=False,
                   timings=timings)
    wall = time.perf_counter() - w0
    if rc != 0:
        print(f'  sweep exit status {rc}', file=sys.stderr)
    return len(s.cases) * seconds / wall


def task_reference(n_cases: int, seconds: float, width: int, tmp: Path) -> float:
    """CPU s per simulated s of the sweep's first task run in this process alone (no Dask).

    The very function a worker runs (``gear_sim.sweep.runner.run_task``: the lanes' kernel,
    sensor chains and bags), for up to 2 simulated s per case, warm: the sweep's workers'
    CPU per simulated s over this, measured just before and after the sweep, is what the sweep
    pays beyond the task itself (Dask, two processes at once on a shared machine).
    """
    from gear_sim.sweep.runner import BAG_DIR, plan_tasks, run_task

    s = _sweep_spec(n_cases, seconds, width, tmp)
    task = plan_tasks(s.cases, width)[0]
    out = Path(tempfile.mkdtemp(prefix='ref_', dir=tmp))
    (out / BAG_DIR).mkdir()
    run_task(task, str(out), 0.02, s.bag)                 # Numba code and tables loaded
    secs = min(seconds, 2.0)
    c0 = time.process_time()
    run_task(task, str(out), secs, s.bag)
    cpu = time.process_time() - c0
    shutil.rmtree(out, ignore_errors=True)
    return cpu / (len(task) * secs)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seconds', type=float, default=1.0, help='simulated s per run or lane')
    p.add_argument('--widths', default='1,2,4,8,16', help='lane widths')
    p.add_argument('--processes', default='1,2', help='process counts')
    p.add_argument('--lane-readings', default='rig',
                   help="mesh readings of the lane cells: rig (the rig file's), point, "
                        'step_average, comma-separated')
    p.add_argument('--lanes-only', action='store_true', help='stop after the lane cells')
    p.add_argument('--cases', type=int, default=16, help='sweep cases')
    p.add_argument('--sweep-seconds', type=float, default=1.0, help='simulated s per case')
    p.add_argument('--sweep-width', type=int, default=4, help='lane width of the sweep')
    p.add_argument('--long-sweep', type=float, nargs='*', default=[10.0],
                   help='further simulated s per case of the same sweep (fixed costs amortised)')
    p.add_argument('--writing-reps', type=int, default=4,
                   help='runs of each variant of the one-case writing cost')
    args = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix='bench_datasets_'))
    try:
        print(f'bench_datasets: {time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}, '
              f'{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}')
        b = baseline(args.seconds, tmp)
        print(f'1. baseline, one single-run simulate (full float64 bag): '
              f'{b["simulate_rtf"]:.1f}x real time (CPU time: {b["simulate_cpu_rtf"]:.1f}x); '
              f'the bare kernel {b["kernel_rtf"]:.1f}x (CPU {b["kernel_cpu_rtf"]:.1f}x); '
              f'bag {b["full_mb_per_s"]:.1f} MB/s')
        print('2. lane-batched kernels, aggregate real-time factor (goal >= 100x on 2 cores)')
        print('   (lane-major kernel: wall and CPU x real time, CPU x of the per-lane kernel '
              'before it, CPU us per lane-sample of both, whole stepper / kernel alone; '
              'lane / single: CPU per lane-sample over CPU per sample of a single run, '
              'all measured in the same processes)')
        print(f'   {"lanes":>5} {"procs":>5} {"wall":>8} {"CPU":>8} {"CPU old":>8} '
              f'{"us new":>7} {"us old":>7} {"kern new":>9} {"kern old":>9} '
              f'{"/ simulate":>11} {"lane / single":>14}')
        best = (0.0, 0, 0, '')
        for reading in args.lane_readings.split(','):
            print(f'   mesh reading: {reading}')
            for procs in (int(x) for x in args.processes.split(',')):
                for width in (int(x) for x in args.widths.split(',')):
                    r = lanes(width, procs, args.seconds, reading)
                    best = max(best, (r['cpu_rtf'], width, procs, reading))
                    print(f'   {width:>5} {procs:>5} {r["rtf"]:>7.1f}x {r["cpu_rtf"]:>7.1f}x '
                          f'{r["cpu_rtf_old"]:>7.1f}x {r["us"]:>7.3f} {r["us_old"]:>7.3f} '
                          f'{r["kernel_us"]:>9.3f} {r["kernel_us_old"]:>9.3f} '
                          f'{r["rtf"] / b["simulate_rtf"]:>10.2f}x {r["per_lane"]:>13.2f}',
                          flush=True)
        print(f'   best (CPU): {best[0]:.1f}x with {best[1]} lanes x {best[2]} processes, '
              f'{best[3]} reading (load average {os.getloadavg()[0]:.2f})')
        if args.lanes_only:
            return 0
        print('3. bag size per simulated second (goal <= 6 MB/s for the CM preset)')
        print(f'   (CPU s per simulated s: simulating and writing; the bare kernel takes '
              f'{1.0 / b["kernel_cpu_rtf"]:.3f})')
        for name, mb, cpu in bag_sizes(min(args.seconds, 1.0), tmp):
            print(f'   {name:<24} {mb:6.2f} MB/s   {cpu:.3f} CPU s/s')
        print('   CM float32 bag per topic (serialized, before zstd):')
        for topic, n, mb in topic_bytes(min(args.seconds, 1.0), tmp):
            print(f'     {topic:<34} {n / min(args.seconds, 1.0):6.0f} msg/s {mb:6.3f} MB/s')
        cost = writing_cost(min(args.seconds, 1.0), args.writing_reps, tmp)
        base = cost['stepper alone'][0]
        print(f'   one case, CPU s per simulated s (median / min of {args.writing_reps}):')
        for name, (med, low) in cost.items():
            extra = '' if name == 'stepper alone' else f'   writing {med - base:.3f}'
            print(f'     {name:<24} {med:.3f} / {low:.3f}{extra}')
        for secs in sorted({args.sweep_seconds, *args.long_sweep}):
            tm: dict = {}
            ref0 = task_reference(args.cases, secs, args.sweep_width, tmp)
            rtf = sweep(args.cases, secs, args.sweep_width, 2, tmp, tm)
            ref1 = task_reference(args.cases, secs, args.sweep_width, tmp)
            sim = args.cases * secs
            per_s = tm['worker_cpu_s'] / sim
            print(f'4. sweep of {args.cases} cases x {secs:g} s, CM float32 zstd, '
                  f'lane width {args.sweep_width}, 2 workers: {rtf:.1f}x aggregate real time '
                  f'(cluster start included; goal >= 40x), {rtf / b["simulate_rtf"]:.2f}x the '
                  'single-run simulate')
            print(f'   wall: cluster start {tm["cluster_start_s"]:.1f} s, cases '
                  f'{tm["tasks_s"]:.1f} s, close {tm["close_s"]:.1f} s, total '
                  f'{tm["total_s"]:.1f} s; worker CPU {tm["worker_cpu_s"]:.2f} s = '
                  f'{per_s:.3f} CPU s per simulated s (2 cores at that '
                  f'cost: {2 * sim / tm["worker_cpu_s"]:.1f}x), of which the task threads '
                  f'{tm["task_thread_cpu_s"] / sim:.3f}')
            print(f'   the same task in this process alone (run_task, no Dask), just before / '
                  f'after: {ref0:.3f} / {ref1:.3f} CPU s per simulated s; the workers '
                  f'{per_s / (0.5 * (ref0 + ref1)):.2f}x that')
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
