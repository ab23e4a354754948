"""Run a sweep on Dask distributed: tasks of lane-batched cases, a manifest, resume, Ctrl-C.

* The cases are grouped into tasks of up to ``lane_width`` cases sharing a
  :func:`~gear_sim.dynamics.batched.lane_key` (one lane-batched kernel per task; width 1 is the
  single-run stepper). Tasks go to a ``distributed.LocalCluster`` of ``workers`` processes (one
  thread each), or to the scheduler at ``scheduler`` (``tcp://host:8786``): the same spec runs
  on a cluster unchanged, provided the workers can import ``gear_sim`` and write ``output``.
* Each bag is written to ``output/bags/.partial/<case_id>`` and renamed to
  ``output/bags/<case_id>`` when complete; the manifest is rewritten atomically after every
  finished task. A case that diverges or raises is recorded as ``failed`` with its reason and
  the others go on.
* Re-running the same command resumes: a case whose manifest row is ``done`` and whose bag is
  on disk with the recorded message count is skipped; ``failed`` cases are skipped too unless
  ``retry_failed``. A folder holding another sweep (different expanded cases) is refused.
* Ctrl-C (SIGINT) cancels the outstanding tasks, writes the manifest of what finished and
  returns 130; no half-written bag is ever listed.
"""
from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

from gear_sim.sweep.manifest import (FIXED_COLUMNS, TAIL_COLUMNS, cell, manifest_path,
                                     read_manifest, write_manifest)
from gear_sim.sweep.spec import Case, SweepSpec, case_labels

BAG_DIR = 'bags'
FINGERPRINT_FILE = 'sweep.json'

_TABLES: dict = {}      # per worker process: mesh tables by (gears, torque grid)


def _tables_for(cfg):
    """Mesh tables of a case: in memory per worker, else the stepper's on-disk cache."""
    from gear_sim.dynamics.stepper import table_torques
    from gear_sim.mesh.table_cache import cached_mesh_tables

    key = (cfg.gears, tuple(table_torques(cfg)))
    if key not in _TABLES:
        if len(_TABLES) > 16:
            _TABLES.clear()
        _TABLES[key] = cached_mesh_tables(cfg, table_torques(cfg))
    return _TABLES[key]


def _bag_size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob('*') if f.is_file())


def _error_text(exc: BaseException) -> str:
    return f'{type(exc).__name__}: {exc}'


def run_task(cases: list, output: str, duration_s: float, options) -> list[dict]:
    """Simulate the cases of one task into their bags (runs on a worker).

    Returns one result per case: ``case_id``, ``status``, ``error``, ``wall_s`` (of the task,
    shared by its lanes), ``n_messages``, ``bag_bytes``, ``sim_s``, ``cpu_s`` (the task's CPU
    time in its worker process [s], all its threads: the Dask worker's own included) and
    ``thread_cpu_s`` (the CPU time of the thread that ran the task [s]); both on the first case
    only, so that the sums over the cases are the sweep's.
    """
    from gear_sim.io.simulate_bag import simulate_to_bag

    wall0 = time.monotonic()
    cpu0 = time.process_time()
    thr0 = time.thread_time()
    bag_dir = Path(output) / BAG_DIR
    results = []
    for c in cases:            # a bag left at the final path by an interrupted run is redone
        final = bag_dir / c.case_id
        if final.exists():
            shutil.rmtree(final)
    try:
        tables = _tables_for(cases[0].cfg)
    except Exception as exc:    # noqa: BLE001 - recorded, the sweep goes on
        return [dict(case_id=c.case_id, status='failed', error=_error_text(exc),
                     wall_s=time.monotonic() - wall0, n_messages=0, bag_bytes=0, sim_s=0.0)
                for c in cases]
    if len(cases) == 1:
        c = cases[0]
        try:
            from gear_sim.dynamics.stepper import RigStepper

            stepper = RigStepper(c.cfg, mesh_tables=tables)
            stepper.scenario = c.case_id
            n_total = int(round(duration_s * stepper.sample_rate_hz))
            stats = simulate_to_bag(stepper, bag_dir / c.case_id, n_total, profile=c.profile,
                                    options=options)
            results.append(dict(case_id=c.case_id, status='done', error=None,
                                n_messages=stats['n_messages'], bag_bytes=stats['bytes'],
                                sim_s=duration_s))
        except Exception as exc:   # noqa: BLE001 - recorded, the sweep goes on
            results.append(dict(case_id=c.case_id, status='failed', error=_error_text(exc),
                                n_messages=0, bag_bytes=0, sim_s=0.0))
    else:
        from gear_sim.dynamics.batched import simulate_lanes_to_bags

        results = simulate_lanes_to_bags(cases, [bag_dir / c.case_id for c in cases],
                                         duration_s, options=options, mesh_tables=tables)
    wall = time.monotonic() - wall0
    for i, r in enumerate(results):
        r['wall_s'] = wall
        r['cpu_s'] = time.process_time() - cpu0 if i == 0 else 0.0
        r['thread_cpu_s'] = time.thread_time() - thr0 if i == 0 else 0.0
    return results


def plan_tasks(cases: list, lane_width: int) -> list[list]:
    """Group cases into tasks of at most ``lane_width`` sharing a lane key, in case order."""
    from gear_sim.dynamics.batched import lane_key

    if lane_width <= 1:
        return [[c] for c in cases]
    groups: dict = {}
    for c in cases:
        groups.setdefault(lane_key(c.cfg), []).append(c)
    tasks = []
    for members in groups.values():
        for i in range(0, len(members), lane_width):
            tasks.append(members[i:i + lane_width])
    tasks.sort(key=lambda t: t[0].index)
    return tasks


def _dotted(cfg, key: str):
    v = cfg
    for part in key.split('.'):
        v = getattr(v, part)
    return v


def case_row(spec: SweepSpec, case: Case) -> dict:
    """The manifest row of a case before it runs (status ``pending``)."""
    row = {'case_id': case.case_id, 'source': case.source}
    for k in spec.varied_keys:
        row[k] = cell(_dotted(case.cfg, k))
    row.update(case_labels(case.cfg))
    row.update(profile=case.profile.to_yaml(), duration_s=spec.duration_s,
               bag=f'{BAG_DIR}/{case.case_id}', status='pending', error=None, wall_s=None,
               n_messages=None, bag_bytes=None)
    return row


def _columns(spec: SweepSpec) -> list[str]:
    return list(FIXED_COLUMNS) + list(spec.varied_keys) + list(TAIL_COLUMNS)


def _bag_complete(output: Path, row: dict) -> bool:
    """A done row's bag is on disk, complete (metadata written), with its message count."""
    from gear_sim.params import yaml_load

    meta = output / row['bag'] / 'metadata.yaml'
    if not meta.is_file():
        return False
    try:
        info = yaml_load(meta.read_text())['rosbag2_bagfile_information']
        return int(info['message_count']) == int(row['n_messages'])
    except Exception:           # noqa: BLE001 - unreadable metadata: not complete
        return False


#: modules the local workers' forkserver imports once (see :mod:`gear_sim.sweep.preload`)
FORKSERVER_PRELOAD = ('distributed', 'numpy', 'gear_sim.sweep.preload')


#: Dask settings of the local workers (measured in docs/datasets.md, "Where a sweep's CPU goes"):
#: no ``MALLOC_TRIM_THRESHOLD_=65536`` in their environment (Dask's default sets it: glibc then
#: gives every freed block above 64 KiB back to the system and maps the large buffers of every
#: block afresh, +7 % CPU per simulated s), and no statistical profiler (a thread that samples
#: the task's stack every 10 ms for the dashboard, which a local sweep does not start:
#: 0.01 CPU s per simulated s)
LOCAL_WORKER_CONFIG = {'distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_': None,
                       'distributed.worker.profile.enabled': False}


def _start_method() -> str:
    """``forkserver`` where the platform has it (workers start with the modules imported)."""
    import multiprocessing

    return 'forkserver' if 'forkserver' in multiprocessing.get_all_start_methods() else 'spawn'


def _local_cluster(workers: int):
    """A LocalCluster of worker processes that ignore SIGINT, forked from a preloaded server.

    A Ctrl-C in a terminal reaches the whole process group: the workers ignore it (the
    disposition is inherited by the processes the cluster starts: the forkserver, started here
    for the first local cluster of the process, and its children) and the driver alone handles
    it, cancelling the tasks and closing the cluster, so no worker prints a traceback.

    The workers get :data:`LOCAL_WORKER_CONFIG`. They start by ``forkserver``
    (:func:`_start_method`): the server imports
    :data:`FORKSERVER_PRELOAD` once and every worker is a fork of it, so a worker starts
    without importing Dask, NumPy, Numba, rosbags and the simulator again, and closes at once
    (measured in docs/datasets.md, "Behaviour", "Workers").
    """
    import signal
    import threading

    import dask
    from distributed import LocalCluster
    from distributed.utils import get_mp_context

    method = _start_method()
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        with dask.config.set({'distributed.worker.multiprocessing-method': method,
                              **LOCAL_WORKER_CONFIG}):
            if method == 'forkserver':
                # distributed sets its own preload list once; ours replaces it (no effect
                # once the server runs)
                get_mp_context().set_forkserver_preload(list(FORKSERVER_PRELOAD))
            return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                dashboard_address=None)
    finally:
        if main:
            signal.signal(signal.SIGINT, old)


def run_sweep(spec: SweepSpec, output: str, *, workers: int = 2, scheduler: str | None = None,
              manifest_format: str = 'parquet', retry_failed: bool = False,
              progress: bool = True, lane_width: int | None = None,
              timings: dict | None = None) -> int:
    """Run (or resume) a sweep; returns the exit status (0 all done, 1 some failed, 130 Ctrl-C).

    Parameters
    ----------
    spec : SweepSpec
        From :func:`gear_sim.sweep.spec.load_spec`.
    output : str
        Sweep folder (created if needed).
    workers : int
        Processes of the local cluster (ignored with ``scheduler``).
    scheduler : str, optional
        Address of a running Dask scheduler.
    manifest_format : str
        ``parquet`` or ``csv``.
    retry_failed : bool
        Run the cases recorded as failed again.
    progress : bool
        Show the tqdm bar on stderr.
    lane_width : int, optional
        Overrides the spec's ``lane_width``.
    timings : dict, optional
        Filled with where the wall time went [s]: ``cluster_start_s`` (cluster and client up),
        ``tasks_s`` (first submit to last result), ``close_s`` (client and cluster closed),
        ``total_s`` (the whole call), ``worker_cpu_s`` (CPU time of the worker processes while
        they ran the tasks, summed) and ``task_thread_cpu_s`` (CPU time of the threads that ran
        the tasks, summed: the difference is the Dask worker's own threads).
    """
    from distributed import Client, as_completed
    from tqdm import tqdm

    out = Path(output).resolve()
    (out / BAG_DIR).mkdir(parents=True, exist_ok=True)
    mpath = manifest_path(out, manifest_format)
    fp_file = out / FINGERPRINT_FILE
    fingerprint = spec.fingerprint
    if fp_file.exists():
        old = json.loads(fp_file.read_text()).get('fingerprint')
        if old != fingerprint:
            print(f'gear-sim sweep: {out} holds another sweep (its cases or settings differ '
                  'from this spec); choose a new --output', file=sys.stderr)
            return 2
    else:
        fp_file.write_text(json.dumps({'fingerprint': fingerprint, 'spec': str(spec.path),
                                       'spec_text': spec.text}, indent=1))
    columns = _columns(spec)
    rows = {c.case_id: case_row(spec, c) for c in spec.cases}
    for old in read_manifest(mpath):
        cid = old.get('case_id')
        if cid not in rows:
            continue
        if old.get('status') == 'done' and _bag_complete(out, old):
            rows[cid] = {k: old.get(k) for k in columns}
        elif old.get('status') == 'failed' and not retry_failed:
            rows[cid] = {k: old.get(k) for k in columns}
    shutil.rmtree(out / BAG_DIR / '.partial', ignore_errors=True)
    todo = [c for c in spec.cases if rows[c.case_id]['status'] == 'pending']
    ordered = [rows[c.case_id] for c in spec.cases]
    write_manifest(ordered, columns, mpath)
    n_done = sum(r['status'] == 'done' for r in ordered)
    n_failed = sum(r['status'] == 'failed' for r in ordered)
    tasks = plan_tasks(todo, spec.lane_width if lane_width is None else lane_width)
    if not tasks:
        print(f'gear-sim sweep: nothing to do ({n_done} done, {n_failed} failed) in {out}',
              file=sys.stderr)
        return 1 if n_failed else 0

    bar = tqdm(total=len(spec.cases), initial=n_done + n_failed, unit='case',
               disable=not progress, file=sys.stderr, dynamic_ncols=True)
    sim_s = 0.0
    wall0 = time.monotonic()

    def postfix() -> None:
        rtf = sim_s / max(time.monotonic() - wall0, 1e-9)
        bar.set_postfix_str(f'done {n_done}, failed {n_failed}, {rtf:.1f}x real time')

    postfix()
    cluster = client = None
    interrupted = False
    tm = timings if timings is not None else {}
    tm.update(cluster_start_s=0.0, tasks_s=0.0, close_s=0.0, worker_cpu_s=0.0,
              task_thread_cpu_s=0.0)
    try:
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = _local_cluster(max(1, int(workers)))
            client = Client(cluster)
        t_up = time.monotonic()
        tm['cluster_start_s'] = t_up - wall0
        futures = [client.submit(run_task, t, str(out), spec.duration_s, spec.bag,
                                 pure=False, key=f'sweep-{t[0].case_id}-{len(t)}')
                   for t in tasks]
        members = {f.key: t for f, t in zip(futures, tasks)}
        for fut in as_completed(futures):
            try:
                results = fut.result()
            except Exception as exc:   # noqa: BLE001 - a lost worker: its cases fail
                results = [dict(case_id=c.case_id, status='failed', error=_error_text(exc),
                                wall_s=None, n_messages=0, bag_bytes=0, sim_s=0.0)
                           for c in members[fut.key]]
            for r in results:
                tm['worker_cpu_s'] += r.get('cpu_s') or 0.0
                tm['task_thread_cpu_s'] += r.get('thread_cpu_s') or 0.0
                row = rows[r['case_id']]
                for k in ('status', 'error', 'wall_s', 'n_messages', 'bag_bytes'):
                    row[k] = r[k]
                if r['status'] == 'done':
                    n_done += 1
                    sim_s += r['sim_s']
                else:
                    n_failed += 1
            write_manifest([rows[c.case_id] for c in spec.cases], columns, mpath)
            bar.update(len(results))
            postfix()
        tm['tasks_s'] = time.monotonic() - t_up
    except KeyboardInterrupt:
        interrupted = True
    finally:
        t_close = time.monotonic()
        write_manifest([rows[c.case_id] for c in spec.cases], columns, mpath)
        bar.close()
        for obj in (client, cluster):
            if obj is not None:
                try:
                    obj.close()
                except Exception:   # noqa: BLE001 - shutting down anyway
                    pass
        shutil.rmtree(out / BAG_DIR / '.partial', ignore_errors=True)
        tm['close_s'] = time.monotonic() - t_close
    wall = time.monotonic() - wall0
    tm['total_s'] = wall
    rtf = sim_s / max(wall, 1e-9)
    msg = (f'gear-sim sweep: {n_done} done, {n_failed} failed of {len(spec.cases)} cases; '
           f'{sim_s:g} s simulated in {wall:.1f} s ({rtf:.1f}x real time: cluster start '
           f'{tm["cluster_start_s"]:.1f} s, cases {tm["tasks_s"]:.1f} s using '
           f'{tm["worker_cpu_s"]:.1f} worker CPU s, close {tm["close_s"]:.1f} s); '
           f'manifest {mpath}')
    if interrupted:
        print(f'{msg}\ngear-sim sweep: interrupted; run the same command to resume',
              file=sys.stderr)
        return 130
    print(msg, file=sys.stderr)
    return 1 if n_failed else 0


__all__ = ['run_sweep', 'run_task', 'plan_tasks', 'case_row']
