"""Benchmark of the dynamic simulator (not a test).

Prints, in one run on this machine:

1. the speed of one 75 kHz run (Table 1 rig, 20 N m, 1000 rpm, the stepper with sensors) for
   each integrator setting, by wall clock and by this process's CPU time (less sensitive to
   other load on a shared machine), best of ``--repeats`` interleaved repetitions;
2. the accuracy table over the operating grid (torque 10-150 N m x 500-3000 rpm x healthy /
   index error / run-out, plus two light-load points with contact loss) against ODE3 with
   8 sub-steps per sample: mean-LTE error and the worst of the GMF 1-3 amplitude errors of the
   LTE and of the 1b1 line-of-action bearing force, with the criteria of the dynamics issue
   (mean 1 %, amplitudes 5 %); and a reference check (ODE3 x 16 against x 8). A second
   criterion is printed beside it, not instead of it: each harmonic's error relative to
   ``max(its own amplitude, FLOOR_FRACTION x the largest GMF 1-3 amplitude of that signal)``,
   for harmonics far below the others, whose relative error is ill-posed;
3. the warm start: a fresh process with the caches on disk (mesh tables, Numba, the
   ahead-of-time kernels of ``gear-sim build-kernels``), from the first import to the first
   sample of a ``RigStepper``, for both kernel paths in the same run: the ahead-of-time build
   (no Numba import; built first when missing, and that build timed) and the JIT kernels
   (``GEAR_SIM_AOT=0``); and the floor of any Numba program here;
4. optionally (``--jobs N``) the aggregate real-time factor of N parameter sets on all cores.

Usage: ``PYTHONPATH=src/gear_rig:src/gear_sim python benchmarks/bench_dynamics.py
[--seconds S] [--quick]``. Goals of issue 14: default >= 30x real time, warm start < 0.5 s.
The 30x was set on a machine where ``ode3`` x1 ran 15.9x, so on a machine of another speed (or
load) the goal is read as a ratio measured in the same run: the default's CPU-second speed
>= :data:`GOAL_RATIO` x that of ``ode3`` x1 (the ``vs ode3 x1 ... (CPU)`` figure of the speed
lines; the cost lines give the same ratio from the kernel + chain cost per sample, with each
part's cost, because a faster sensor chain speeds ``ode3`` too).
"""
from __future__ import annotations

import argparse
import datetime
import itertools
import math
import multiprocessing as mp
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config' / 'table1_rig.yaml'
FS = 75000.0
#: (integrator, sub-steps per sample[, simulation.mesh_antialias]) settings compared (the rig
#: file's default setting is added when it is not among them: ``ode3`` x1 ``step_average`` since
#: the ninth session)
SETTINGS = (('ode3', 1), ('verlet', 1), ('verlet_mm', 1), ('verlet', 2))
#: added by ``--antialias``: the step-averaged mesh reading (docs/dynamics.md, "Anti-aliased
#: reading"); the reference keeps the point reading
ANTIALIAS_SETTINGS = (('ode3', 1, 'step_average'), ('verlet_mm', 1, 'step_average'))
REFERENCE = ('ode3', 8)
#: issue 14's 30x over the 15.9x of ode3 x1 on the machine it was set on
GOAL_RATIO = 30.0 / 15.9
FAULTS = {
    'healthy': (),
    'index': ('faults.gear_1.index_error_amplitudes_m=[7e-6]',
              'faults.gear_2.index_error_amplitudes_m=[5e-6]',
              'faults.gear_2.index_error_phase_rad=3.141592653589793'),
    'runout': ('faults.gear_1.runout_eccentricity_m=7e-6', 'faults.gear_1.runout_angle_rad=4.712'),
}
GRID_TORQUES = (10.0, 40.0, 150.0)
GRID_RPM = (500.0, 1500.0, 3000.0)
#: light-load points near the mesh resonance where the drive flanks lose contact
CONTACT_LOSS_POINTS = ((10.0, 2750.0, 'runout'), (20.0, 2750.0, 'runout'))


def _load() -> str:
    """The 1-minute load average, printed with every figure."""
    return f'[load {os.getloadavg()[0]:.2f}]'


def _config(overrides=()):
    from gear_sim.params import load_config

    return load_config(CONFIG, list(overrides))


def _stepper(overrides=(), tables=None):
    from gear_sim.dynamics.stepper import RigStepper

    return RigStepper(_config(overrides), mesh_tables=tables)


def _plain(s):
    """A setting without its mesh reading when that is the point reading (one key per setting)."""
    return tuple(s[:2]) if len(s) < 3 or s[2] == 'point' else tuple(s)


def _setting(integrator, substeps, antialias='point'):
    return (f'simulation.integrator={integrator}', f'simulation.substeps_per_sample={substeps}',
            f'simulation.mesh_antialias={antialias}')


def _name(s) -> str:
    """Label of a setting: ``verlet_mm x1`` or ``verlet_mm x1 step_average``."""
    return f'{s[0]} x{s[1]}' + (f' {s[2]}' if len(s) > 2 and s[2] != 'point' else '')


def single_runs(seconds: float, repeats: int) -> dict:
    """Best wall and CPU real-time factors of each setting (interleaved repetitions)."""
    steppers = {}
    for s in SETTINGS:
        st = _stepper(_setting(*s))
        st.advance(750)                     # load the kernels outside the timing
        steppers[s] = st
    n = int(seconds * FS)
    best = {s: (0.0, 0.0) for s in SETTINGS}
    for _ in range(repeats):
        for s, st in steppers.items():
            st.reset()
            t0 = time.perf_counter()
            c0 = time.process_time()
            done = 0
            while done < n:
                done += st.advance(min(750, n - done)).n_samples
            wall = seconds / (time.perf_counter() - t0)
            cpu = seconds / (time.process_time() - c0)
            best[s] = (max(best[s][0], wall), max(best[s][1], cpu))
    return best


def cost_split(seconds: float, repeats: int) -> dict:
    """Best CPU cost per sample [us] of the kernel (``integrator.advance``) and of the chain.

    The same blocks as :func:`single_runs` (750 samples), with the two halves of
    ``RigStepper.advance`` timed apart: the integration kernel and the measured sensor chain
    (accelerometer DAQ, encoders, tachometers, topic arrays).
    """
    from gear_sim.dynamics import integrator as it

    out = {}
    n = int(seconds * FS)
    for s in SETTINGS:
        st = _stepper(_setting(*s))
        st.advance(750)
        best_k = best_c = math.inf
        for _ in range(repeats):
            st.reset()
            t_k = t_c = 0.0
            u, sample = st._u, 0
            while sample < n:
                m = min(750, n - sample)
                c0 = time.process_time()
                res = it.advance(st.model, u, sample, m, st.profile,
                                 sample_rate_hz=FS, substeps=s[1], integrator=s[0])
                c1 = time.process_time()
                st._measured_block(sample, res.encoders, res.transmission_error,
                                   res.bearing_forces, res.mesh_forces)
                t_k += c1 - c0
                t_c += time.process_time() - c1
                u, sample = res.state, sample + m
            best_k, best_c = min(best_k, t_k), min(best_c, t_c)
        out[s] = (1e6 * best_k / n, 1e6 * best_c / n)
    return out


def _response(tables, torque, rpm, fault, integrator, substeps, antialias='point'):
    from gear_rig.contract import channels
    from gear_sim.dynamics.stepper import RigStepper

    cfg = _config((f'operating.output_torque_n_m={torque}',
                   f'operating.input_speed_rad_s={-rpm * 2.0 * math.pi / 60.0}',
                   *_setting(integrator, substeps, antialias), *FAULTS[fault]))
    st = RigStepper(cfg, mesh_tables=tables)
    rev = int(round(FS * 60.0 / rpm))
    n_rev = max(1, int(round(3000.0 / rpm)))          # at least 20 ms analysed
    st.advance(max(rev // 2, 2250))                   # settle from the static start
    blk = st.advance(rev * n_rev)
    lte = blk.signals[channels.TRANSMISSION_ERROR_TOPIC].data[:, 0]
    bear = blk.signals[channels.BEARING_FORCES_TOPIC]
    force = bear.data[:, bear.channel_names.index('1b1_loa')]
    drive = blk.signals[channels.MESH_FORCES_TOPIC].data[:, :st.n_slots].sum(axis=1)
    z = cfg.gears.n_teeth_1

    def gmf(x):
        a = 2.0 * np.abs(np.fft.rfft(x - np.mean(x))) / x.size
        return np.array([a[m * z * n_rev] for m in (1, 2, 3)])

    return np.mean(lte), gmf(lte), gmf(force), float(np.mean(drive <= 0.0)), st.mesh_tables


#: floor of the second criterion, as a fraction of the largest GMF 1-3 amplitude of the signal
FLOOR_FRACTION = 0.1


def _errors(res, ref):
    """Errors [%] of one setting against the reference, and whether each criterion is met.

    Returns ``(mean, lte, force, ok, lte_floored, force_floored, ok_floored, worst)``: the
    mean-LTE error, the worst GMF 1-3 amplitude error of the LTE and of the 1b1 force relative
    to each harmonic's own reference amplitude (the issue's criterion, ``ok``), the same with
    each harmonic's error taken relative to ``max(own amplitude, FLOOR_FRACTION x the largest
    GMF 1-3 amplitude of that signal)`` (``ok_floored``), and which harmonics were worst
    (e.g. ``'3/3'``, LTE / force, issue criterion).
    """
    mean = 100.0 * abs(res[0] / ref[0] - 1.0)
    rel_l = np.abs(res[1] / ref[1] - 1.0)
    rel_f = np.abs(res[2] / ref[2] - 1.0)
    lte = 100.0 * np.max(rel_l)
    force = 100.0 * np.max(rel_f)
    floor_l = np.maximum(ref[1], FLOOR_FRACTION * np.max(ref[1]))
    floor_f = np.maximum(ref[2], FLOOR_FRACTION * np.max(ref[2]))
    lte_fl = 100.0 * np.max(np.abs(res[1] - ref[1]) / floor_l)
    force_fl = 100.0 * np.max(np.abs(res[2] - ref[2]) / floor_f)
    worst = f'{1 + int(np.argmax(rel_l))}/{1 + int(np.argmax(rel_f))}'
    return (mean, lte, force, mean < 1.0 and lte < 5.0 and force < 5.0, lte_fl, force_fl,
            mean < 1.0 and lte_fl < 5.0 and force_fl < 5.0, worst)


def accuracy_grid(quick: bool):
    points = list(itertools.product(GRID_TORQUES, GRID_RPM, FAULTS)) + list(CONTACT_LOSS_POINTS)
    if quick:
        points = [(20.0, 1000.0, 'index'), (150.0, 3000.0, 'healthy'), CONTACT_LOSS_POINTS[0]]
    tables: dict[float, object] = {}
    passed = {s: 0 for s in SETTINGS}
    passed_fl = {s: 0 for s in SETTINGS}
    head = ' '.join(f'| {_name(s)}: mean/LTE/force % h  floored    ' for s in SETTINGS)
    print('accuracy against ode3 x8 (issue criterion: mean < 1 %, each GMF 1-3 amplitude of the '
          'LTE and of the 1b1 LOA force < 5 % of itself; "h" = worst harmonic LTE/force; '
          f'"floored": < 5 % of max(itself, {FLOOR_FRACTION:g} x the largest GMF 1-3 amplitude '
          'of that signal))')
    print(f'torque  rpm fault    loss  | ref x16 vs x8 % {head}')
    for torque, rpm, fault in points:
        ref = _response(tables.get(torque), torque, rpm, fault, *REFERENCE)
        tables[torque] = ref[4]
        fine = _response(tables[torque], torque, rpm, fault, 'ode3', 16)
        em, el, ef = _errors(fine, ref)[:3]
        line = (f'{torque:6.0f} {rpm:4.0f} {fault:8s} {ref[3]:5.3f} '
                f'| {em:5.3f}/{el:5.2f}/{ef:5.2f}  ')
        for s in SETTINGS:
            em, el, ef, ok, elf, eff, okf, worst = _errors(
                _response(tables[torque], torque, rpm, fault, *s), ref)
            passed[s] += ok
            passed_fl[s] += okf
            line += (f' | {em:6.3f}/{el:6.2f}/{ef:6.2f} {worst} {"ok" if ok else "NO"} '
                     f'{elf:5.2f}/{eff:5.2f} {"ok" if okf else "NO"}')
        print(line + ' ' + _load(), flush=True)
    print('points meeting the issue criterion: ' + ', '.join(
        f'{_name(s)} {passed[s]}/{len(points)}' for s in SETTINGS))
    print('points meeting the floored criterion: ' + ', '.join(
        f'{_name(s)} {passed_fl[s]}/{len(points)}' for s in SETTINGS))


_WARM = """
import time
t0 = time.perf_counter()
{pre}
from gear_sim.dynamics.stepper import RigStepper
from gear_sim.params import load_config
t1 = time.perf_counter()
st = RigStepper(load_config({cfg!r}))
t2 = time.perf_counter()
st.advance(1)
t3 = time.perf_counter()
import sys
print(f'{{t1 - t0:.4f}} {{t2 - t1:.4f}} {{t3 - t2:.4f}} {{int("scipy.linalg" in sys.modules)}} '
      f'{{int("numba" in sys.modules)}} {{int(st.kernels.name == "aot")}}')
"""


_FLOOR = """
import time
t0 = time.perf_counter()
import sys
sys.path.insert(0, {folder!r})
import numba_floor_kernel
numba_floor_kernel.add(1.0, 2.0)
print(f'{{time.perf_counter() - t0:.4f}}')
"""
_FLOOR_KERNEL = """
from numba import njit


@njit(cache=True)
def add(a, b):
    return a + b
"""


def numba_floor(repeats: int = 3) -> float:
    """Best time [s] of a fresh process that imports Numba and calls one cached kernel."""
    import tempfile

    env = dict(os.environ)
    env.pop('PYTHONDONTWRITEBYTECODE', None)
    with tempfile.TemporaryDirectory() as folder:
        Path(folder, 'numba_floor_kernel.py').write_text(_FLOOR_KERNEL)
        code = _FLOOR.format(folder=folder)
        subprocess.run([sys.executable, '-c', code], check=True, capture_output=True, env=env)
        return min(float(subprocess.run([sys.executable, '-c', code], check=True, env=env,
                                        capture_output=True, text=True).stdout)
                   for _ in range(repeats))


def warm_start(repeats: int = 5, pre: str = '', aot: bool = True) -> tuple[float, ...]:
    """Best (imports, construction, first sample, scipy.linalg, numba, on aot) of fresh processes.

    Times in seconds; the flags are 1 when the process had imported ``scipy.linalg`` /
    ``numba`` by the first sample, and when its stepper ran on the ahead-of-time kernels.
    ``pre`` is a statement run first (timed with the imports); ``aot`` false sets
    ``GEAR_SIM_AOT=0`` (the JIT kernels).
    """
    env = dict(os.environ)
    env['GEAR_SIM_AOT'] = '1' if aot else '0'
    # a warm start has the bytecode cache too: with PYTHONDONTWRITEBYTECODE set (as in some
    # shells here) every project module would be compiled from source in every process
    env.pop('PYTHONDONTWRITEBYTECODE', None)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO / 'src' / 'gear_rig'),
                                         str(REPO / 'src' / 'gear_sim'),
                                         env.get('PYTHONPATH', '')])
    code = _WARM.format(cfg=str(CONFIG), pre=pre)
    subprocess.run([sys.executable, '-c', code], env=env, check=True, capture_output=True)
    runs = []
    for _ in range(repeats):
        out = subprocess.run([sys.executable, '-c', code], env=env, check=True,
                             capture_output=True, text=True).stdout.split()
        runs.append(tuple(float(v) for v in out))
    return min(runs, key=sum)


def _ensure_build() -> str:
    """Build the ahead-of-time kernels in a child process when there is no current build."""
    from gear_sim.dynamics import _aot

    path = _aot.module_path()
    if path.is_file():
        return f'ahead-of-time kernels: {path} (built before)'
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO / 'src' / 'gear_rig'),
                                         str(REPO / 'src' / 'gear_sim'),
                                         env.get('PYTHONPATH', '')])
    t0, c0 = time.perf_counter(), os.times()
    res = subprocess.run([sys.executable, '-m', 'gear_sim.cli.main', 'build-kernels'],
                         env=env, capture_output=True, text=True, check=False)
    c1 = os.times()
    cpu = c1.children_user + c1.children_system - c0.children_user - c0.children_system
    return (f'ahead-of-time kernels built now: {time.perf_counter() - t0:.1f} s wall, '
            f'{cpu:.1f} s CPU (with the JIT compiles or cache loads of what it wraps): '
            f'{(res.stdout + res.stderr).strip()} {_load()}')


def _batch_job(args):
    torque, seconds = args
    st = _stepper([f'operating.output_torque_n_m={torque}'])
    n = int(seconds * st.sample_rate_hz)
    done = 0
    while done < n:
        done += st.advance(min(750, n - done)).n_samples
    return seconds


def batch(seconds: float, n_jobs: int) -> tuple[float, int]:
    n_proc = os.cpu_count() or 1
    jobs = [(float(t), seconds) for t in np.linspace(10.0, 200.0, n_jobs)]
    with mp.get_context('fork').Pool(n_proc) as pool:
        pool.map(_batch_job, jobs[:n_proc])          # warm the workers' kernels
        t0 = time.perf_counter()
        total = sum(pool.map(_batch_job, jobs))
        wall = time.perf_counter() - t0
    return total / wall, n_proc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=1.0, help='simulated s per speed run')
    parser.add_argument('--repeats', type=int, default=3, help='interleaved speed repetitions')
    parser.add_argument('--quick', action='store_true', help='three grid points only')
    parser.add_argument('--warm-only', action='store_true', help='only the warm start')
    parser.add_argument('--jobs', type=int, default=0, help='parameter sets in the batch (0: no)')
    parser.add_argument('--antialias', action='store_true',
                        help='add ode3 x1 and verlet_mm x1 with simulation.mesh_antialias '
                             'step_average to the speed, grid and cost figures')
    parser.add_argument('--no-warm', action='store_true',
                        help='stop before the warm-start (and batch) figures')
    args = parser.parse_args()
    global SETTINGS
    if args.antialias:
        SETTINGS = SETTINGS + ANTIALIAS_SETTINGS
    cfg = _config()
    default = _plain((cfg.simulation.integrator, cfg.simulation.substeps_per_sample,
                      cfg.simulation.mesh_antialias))
    if default not in {_plain(s) for s in SETTINGS}:
        SETTINGS = SETTINGS + (default,)        # the rig file's default is always measured
    print(f'{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, '
          f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}')
    print(f'default: {_name(default)} per sample at '
          f'{cfg.simulation.output_sample_rate_hz:g} Hz (the rig file)')
    if not args.warm_only:
        best = single_runs(args.seconds, args.repeats)
        base = best[('ode3', 1)]
        for s, (wall, cpu) in best.items():
            mark = ' (default)' if _plain(s) == default else ''
            print(f'one 75 kHz run, {_name(s)}{mark}: {wall:6.2f}x real time by wall '
                  f'clock, {cpu:6.2f}x per CPU second; vs ode3 x1: {wall / base[0]:.2f} '
                  f'(wall), {cpu / base[1]:.2f} (CPU; goal >= {GOAL_RATIO:.2f} for the '
                  f'default) {_load()}')
        accuracy_grid(args.quick)
    if not args.warm_only:
        split = cost_split(args.seconds, args.repeats)
        base = sum(split[('ode3', 1)])
        for s, (kern, chain) in split.items():
            print(f'per sample, {_name(s)}: kernel {kern:.3f} us + sensor chain '
                  f'{chain:.3f} us (CPU) = {kern + chain:.3f} us, speed vs ode3 x1 '
                  f'{base / (kern + chain):.2f} (goal >= {GOAL_RATIO:.2f} for the default); '
                  f'the kernel alone would run {1e6 / (FS * kern):.1f}x real time {_load()}')
    if args.no_warm:
        return
    print(_ensure_build())
    imp, build, first, linalg, numba, aot = warm_start()
    print(f'warm start on the ahead-of-time kernels (fresh process, mesh tables and '
          f'gear-sim build-kernels on disk), best of 5: imports {imp:.3f} s, RigStepper (tables, '
          f'equilibrium) {build:.3f} s, first sample {first:.3f} s, total '
          f'{imp + build + first:.3f} s (goal < 0.5 s); ran on the build: '
          f'{"yes" if aot else "NO"}, numba imported: {"yes" if numba else "no"}, scipy.linalg '
          f'imported: {"yes" if linalg else "no"} {_load()}')
    imp, build, first, linalg, numba, _ = warm_start(aot=False)
    print(f'warm start on the JIT kernels (GEAR_SIM_AOT=0, Numba and mesh-table caches on disk), '
          f'best of 5: imports {imp:.3f} s, RigStepper (tables from disk, equilibrium, kernel '
          f'loads) {build:.3f} s, first sample {first:.3f} s, total {imp + build + first:.3f} s '
          f'(goal < 0.5 s); scipy.linalg imported: {"yes" if linalg else "no"} {_load()}')
    imp, build, first, *_ = warm_start(pre='import coverage', aot=False)
    print("  the JIT start with `import coverage` first (what Numba's import did before "
          f'_jit_cache hid it): imports {imp:.3f} s, total {imp + build + first:.3f} s {_load()}')
    print(f'  a plain Numba program here (fresh process: import numba, load one cached '
          f'kernel, which also imports scipy.linalg for its BLAS probe): {numba_floor():.3f} s '
          f'{_load()}')
    if args.jobs:
        agg, n_proc = batch(args.seconds / 2, args.jobs)
        print(f'batch of {args.jobs} parameter sets on {n_proc} processes: {agg:.2f}x real '
              f'time aggregate')


if __name__ == '__main__':
    main()
