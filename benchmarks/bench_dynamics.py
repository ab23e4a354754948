"""Benchmark of the dynamic simulator (not a test).

Prints, in one run on this machine:

1. the real-time factor (simulated s per wall s) of one 75 kHz run at default accuracy,
2. the same right-hand side driven by scipy ``solve_ivp(RK23, max_step=1/75000)`` (short span)
   as the baseline, and the ratio of the two,
3. the aggregate real-time factor of a batch of parameter sets on all cores
   (``multiprocessing``, one process per core),
4. the JIT warm start with the on-disk cache (a fresh process: import + first kernel calls).

Usage: ``PYTHONPATH=src/gear_sim python benchmarks/bench_dynamics.py [--seconds S]``.
Goals of issue 4: 20x real time for one run, 40x aggregate, warm start under 1 s.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config' / 'table1_rig.yaml'


def _stepper(overrides=(), tables=None):
    from gear_sim.params import load_config
    from gear_sim.dynamics.stepper import RigStepper

    return RigStepper(load_config(CONFIG, list(overrides)), mesh_tables=tables)


def single_run(seconds: float, tables) -> tuple[float, float]:
    """Real-time factor by wall clock and by this process's CPU time (load-independent)."""
    st = _stepper(tables=tables)
    st.advance(750)                      # compile/load outside the timing
    n = int(seconds * st.sample_rate_hz)
    t0 = time.perf_counter()
    c0 = time.process_time()
    done = 0
    while done < n:
        done += st.advance(min(750, n - done)).n_samples
    return (seconds / (time.perf_counter() - t0), seconds / (time.process_time() - c0))


def scipy_baseline(span_s: float, tables) -> float:
    from scipy.integrate import solve_ivp

    from gear_sim.dynamics import integrator as it

    st = _stepper(tables=tables)
    model, prof = st.model, st._prof
    u0 = st.state
    it.rhs(model, 0.0, u0, prof)
    t0 = time.perf_counter()
    sol = solve_ivp(lambda t, u: it.rhs(model, t, u, prof), (0.0, span_s), u0, method='RK23',
                    max_step=1.0 / 75000.0, t_eval=np.arange(int(span_s * 75000)) / 75000.0)
    wall = time.perf_counter() - t0
    assert sol.success, sol.message
    return span_s / wall


def _batch_job(args):
    torque, seconds, tables = args
    st = _stepper([f'operating.output_torque_n_m={torque}'], tables=tables)
    n = int(seconds * st.sample_rate_hz)
    done = 0
    while done < n:
        done += st.advance(min(750, n - done)).n_samples
    return seconds


def batch(seconds: float, n_jobs: int, tables) -> tuple[float, int]:
    n_proc = os.cpu_count() or 1
    jobs = [(float(t), seconds, tables) for t in np.linspace(10.0, 200.0, n_jobs)]
    ctx = mp.get_context('fork')
    with ctx.Pool(n_proc) as pool:
        pool.map(_batch_job, jobs[:n_proc])          # warm the workers' kernels
        t0 = time.perf_counter()
        total = sum(pool.map(_batch_job, jobs))
        wall = time.perf_counter() - t0
    return total / wall, n_proc


_WARM = """
import time
t0 = time.perf_counter()
import numpy as np
from gear_sim.dynamics import integrator as it
from gear_sim.dynamics import model as md
from gear_sim.dynamics import stepper
from gear_sim.params import load_config
t1 = time.perf_counter()
cfg = load_config({cfg!r})
tables = stepper._default_tables(cfg, stepper.table_torques(cfg))
t2 = time.perf_counter()
st = stepper.RigStepper(cfg, mesh_tables=tables)
st.advance(1)
t3 = time.perf_counter()
print(f'{{t1 - t0:.3f}} {{t2 - t1:.3f}} {{t3 - t2:.3f}}')
"""


def warm_start() -> tuple[float, float, float]:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO / 'src' / 'gear_sim'),
                                         env.get('PYTHONPATH', '')])
    code = _WARM.format(cfg=str(CONFIG))
    subprocess.run([sys.executable, '-c', code], env=env, check=True, capture_output=True)
    out = subprocess.run([sys.executable, '-c', code], env=env, check=True, capture_output=True,
                         text=True).stdout.split()
    return tuple(float(v) for v in out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=2.0, help='simulated s per run')
    parser.add_argument('--scipy-span', type=float, default=0.005, help='scipy span [s]')
    parser.add_argument('--jobs', type=int, default=4, help='parameter sets in the batch')
    args = parser.parse_args()
    from gear_sim.params import load_config
    from gear_sim.dynamics.stepper import _default_tables, table_torques

    cfg = load_config(CONFIG)
    tables = _default_tables(cfg, table_torques(cfg))
    print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}')
    print(f'default accuracy: {cfg.simulation.substeps_per_sample} ODE3 step(s) per sample '
          f'at {cfg.simulation.output_sample_rate_hz:g} Hz')
    rtf, rtf_cpu = single_run(args.seconds, tables)
    print(f'single run ({args.seconds:g} s simulated): {rtf:.2f}x real time by wall clock, '
          f'{rtf_cpu:.2f}x per CPU second of this process (goal 20x)')
    base = scipy_baseline(args.scipy_span, tables)
    print(f'scipy solve_ivp RK23 max_step 1/75000 ({args.scipy_span * 1e3:g} ms): '
          f'{base:.4f}x real time; Numba ODE3 / scipy = {rtf / base:.0f}')
    agg, n_proc = batch(args.seconds / 2, args.jobs, tables)
    print(f'batch of {args.jobs} parameter sets on {n_proc} processes: {agg:.2f}x real time '
          f'aggregate (goal 40x)')
    imp, tab, first = warm_start()
    print(f'warm start (fresh process, JIT cache on disk): imports {imp:.2f} s, first kernel '
          f'calls + equilibrium {first:.2f} s, total {imp + first:.2f} s (goal < 1 s); '
          f'mesh tables (mesh model) {tab:.2f} s more')


if __name__ == '__main__':
    main()
