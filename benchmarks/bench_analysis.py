"""Analysis throughput: signal seconds analysed per wall second, 10-revolution window at 75 kHz.

One call of :func:`gear_analysis.diagnosis.pipeline.analyze` (TSA of LTE + bearing force with
anti-alias
filtering and spline resampling, features, classifier, all metrics, AM/PM demodulation) on a
10-revolution window of the Table 1 rig at 1000 rpm (45,000 samples per channel), after one
warm-up call (Numba JIT). Goal: at least 50x real time.

Then the vibration diagnosis (:func:`gear_analysis.diagnosis.sources.analyze_vibration`:
tachometer order tracking, TSA of the eight housing accelerometers, synchronous power of the GMF
bands, Hilbert AM/PM, the rule) on the same 10-revolution window (the goal's figure; the
vibration source's default window is 40 revolutions, ``AnalysisSettings.
vibration_window_revolutions``, whose figure follows it), eight accelerometer channels
(the synthetic force through eight different gains, plus independent noise; the sideband
features of a 1:1 pair use the biaxial accelerometer on bearing 1b1, the mesh-wide AM/PM tests
all eight channels) and the once-per-revolution pulse times. Goal: at least 50x real time.
Wall times on a shared machine swing with its load: the CPU time of the process
(``time.process_time``) is printed beside them. Run::

    PYTHONPATH=src/gear_analysis .venv/bin/python benchmarks/bench_analysis.py

``--against TREE [--calls N]``: instead, the vibration call of this tree and of another checkout
``TREE`` (e.g. ``git worktree add /tmp/main_ref <commit>``), each in its own worker process,
alternated call by call ``N`` times (default 200); prints the CPU time per call of both and
their ratio (what a shared machine's drift does to separate runs cancels out).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

#: the checkout whose packages are imported: this one, or a worker's (``--worker TREE``)
ROOT = (Path(sys.argv[sys.argv.index('--worker') + 1]) if '--worker' in sys.argv
        else Path(__file__).resolve().parents[1])
sys.path[:0] = [str(ROOT / 'src' / p) for p in ('gear_analysis', 'gear_rig')]

from gear_analysis.diagnosis.pipeline import AnalysisSettings, RigSignals, analyze  # noqa: E402
from gear_rig.contract.truth import NominalGearing  # noqa
from gear_analysis.synthetic import eq3_index_error, quasi_static_signals  # noqa: E402

FS_HZ = 75_000.0
REVOLUTIONS = 10
SHAFT_HZ = 1000.0 / 60.0


def main() -> int:
    # Revolutions are counted from encoder zero and kept clear of the record ends: 11.6 turns
    # of record hold 10 complete ones.
    n = int(FS_HZ * (REVOLUTIONS + 1.6) / SHAFT_HZ)
    t = np.arange(n) / FS_HZ
    phi = 2 * np.pi * SHAFT_HZ * t + 0.01
    s = quasi_static_signals(phi, torque_n_m=20.0, modulation=0.05, force_noise_n=5.0,
                             index_error_1_m=eq3_index_error(28, [7e-6], reference_tooth=10))
    signals = RigSignals(fs_hz=FS_HZ, sample_index=np.arange(n), theta_1_rad=-phi,
                         theta_2_rad=s['theta_2_rad'], lte_rad=-s['lte_rad'],
                         vibration=s['force_n'], vibration_name='synthetic:force',
                         output_torque_n_m=20.0, input_speed_rad_s=-2 * np.pi * SHAFT_HZ)
    geometry = NominalGearing(28, 28, 3.175e-3, np.deg2rad(20.0))
    settings = AnalysisSettings(window_revolutions=REVOLUTIONS)
    t0 = time.perf_counter()
    analyze(signals, geometry, settings=settings)          # warm-up (JIT from cache)
    first_s = time.perf_counter() - t0
    wall = []
    for _ in range(20):
        t0 = time.perf_counter()
        d = analyze(signals, geometry, settings=settings)
        wall.append(time.perf_counter() - t0)
    signal_s = d.window.revolutions / SHAFT_HZ
    best, median = min(wall), float(np.median(wall))
    lte_median = median
    print(f'window: {d.window.revolutions:g} revolutions = {signal_s:.3f} s of signal at '
          f'{FS_HZ:g} Hz ({d.window.n_samples} samples x 2 channels)')
    print(f'first call (incl. JIT cache load): {first_s * 1e3:.1f} ms')
    print(f'analyze(): median {median * 1e3:.2f} ms, best {best * 1e3:.2f} ms over 20 calls')
    print(f'throughput: {signal_s / median:.1f}x real time (median), '
          f'{signal_s / best:.1f}x (best); goal 50x')

    # --- vibration source: tachometer + 8 accelerometers; 10 revolutions (the goal), then the
    # source's default window (40)
    vibration_figure(REVOLUTIONS, lte_median)
    vibration_figure(AnalysisSettings().vibration_window_revolutions, lte_median)
    quantisation_fit()
    return 0


def vibration_figure(revolutions: int, lte_median: float) -> None:
    """Time ``analyze_vibration`` on a window of ``revolutions``; print its throughput."""
    from gear_analysis.diagnosis.sources import analyze_vibration
    from gear_analysis.diagnosis.vibration import SHAFT_ACCELEROMETERS

    geometry = GEOMETRY
    settings = AnalysisSettings(window_revolutions=REVOLUTIONS,
                                vibration_window_revolutions=revolutions)
    vib, names = vibration_window(revolutions)
    t0 = time.perf_counter()
    d = analyze_vibration(vib, geometry, settings=settings)
    first_s = time.perf_counter() - t0
    wall, cpu = [], []
    for _ in range(20):
        t0, c0 = time.perf_counter(), time.process_time()
        d = analyze_vibration(vib, geometry, settings=settings)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    signal_s = d.window.revolutions / SHAFT_HZ
    best, median = min(wall), float(np.median(wall))
    cpu_median = float(np.median(cpu))
    feats = dict(zip(d.gears[0].feature_names, d.gears[0].feature_values))
    print(f'\nvibration source: {d.window.revolutions:g} revolutions = {signal_s:.3f} s of '
          f'signal; {len(names)} accelerometer channels recorded: sideband features from '
          f'{", ".join(SHAFT_ACCELEROMETERS[1])}, mesh-wide AM/PM tests from '
          f'{int(feats["n_channels"])} channels, + the input tachometer; verdict '
          f'{d.gears[0].fault}')
    print(f'first call: {first_s * 1e3:.1f} ms; analyze_vibration(): median {median * 1e3:.2f} '
          f'ms, best {best * 1e3:.2f} ms over 20 calls; CPU time median {cpu_median * 1e3:.2f} '
          f'ms')
    print(f'vibration throughput ({revolutions} revolutions): {signal_s / median:.1f}x real '
          f'time (median), {signal_s / best:.1f}x (best), {signal_s / cpu_median:.1f}x per CPU '
          f'second (median)' + ('; goal 50x' if revolutions == REVOLUTIONS else ''))
    print(f'vibration source / LTE analyze() ({REVOLUTIONS} revolutions) of this run, median '
          f'wall time: {median / lte_median:.2f}')


def vibration_window(revolutions: int = REVOLUTIONS) -> tuple[RigSignals, tuple]:
    """The vibration source's benchmark window: 8 accelerometers and the input tachometer."""
    # The pulses bound the usable record (angle interpolated between them) and the TSA's
    # zero-phase filter keeps clear of the ends: 12.6 turns with pulses 0..12 hold 10 complete.
    n = int(FS_HZ * (revolutions + 2.6) / SHAFT_HZ)
    phi = 2 * np.pi * SHAFT_HZ * np.arange(n) / FS_HZ + 0.01
    s = quasi_static_signals(phi, torque_n_m=20.0, modulation=0.05, force_noise_n=5.0,
                             index_error_1_m=eq3_index_error(28, [7e-6], reference_tooth=10))
    rng = np.random.default_rng(7)
    names = tuple(f'{b}_{c}' for b in ('1b1', '1b2', '2b1', '2b2') for c in ('x', 'y'))
    gains = np.linspace(0.5, 1.5, len(names))
    acc = s['force_n'][:, None] * gains * 0.01 + 0.05 * rng.standard_normal((n, len(names)))
    k = np.arange(revolutions + 3)
    pulses = (2 * np.pi * k - 0.01) / (2 * np.pi * SHAFT_HZ)
    vib = RigSignals(fs_hz=FS_HZ, sample_index=np.arange(n), theta_1_rad=-phi,
                     theta_2_rad=s['theta_2_rad'], accelerometers=acc, accelerometer_names=names,
                     tach={'input': (pulses, k)},
                     output_torque_n_m=20.0, input_speed_rad_s=-2 * np.pi * SHAFT_HZ)
    return vib, names


GEOMETRY = NominalGearing(28, 28, 3.175e-3, np.deg2rad(20.0))


def worker() -> int:
    """One ``analyze_vibration`` of the window per line on stdin; prints its CPU time [s]."""
    from gear_analysis.diagnosis.sources import analyze_vibration
    vib, _ = vibration_window()
    try:
        settings = AnalysisSettings(window_revolutions=REVOLUTIONS,
                                    vibration_window_revolutions=REVOLUTIONS)
    except TypeError:              # a tree before the vibration source's own window (vib12)
        settings = AnalysisSettings(window_revolutions=REVOLUTIONS)
    for _ in range(3):                                      # JIT from cache, warm caches
        analyze_vibration(vib, GEOMETRY, settings=settings)
    import gear_analysis
    print('ready', Path(gear_analysis.__file__).parents[2], flush=True)
    for _ in sys.stdin:
        c0 = time.process_time()
        analyze_vibration(vib, GEOMETRY, settings=settings)
        print(f'{time.process_time() - c0:.9f}', flush=True)
    return 0


def against(other: str, calls: int) -> int:
    """The vibration call of this tree against that of ``other``, alternated call by call."""
    import subprocess
    here = str(Path(__file__).resolve().parents[1])
    procs = {name: subprocess.Popen([sys.executable, __file__, '--worker', tree],
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
             for name, tree in (('other', other), ('this', here))}
    for name, p in procs.items():
        ready = p.stdout.readline().split()
        assert ready[0] == 'ready', ready
        print(f'{name}: {ready[1]}')                    # where its gear_analysis came from
    cpu = {name: [] for name in procs}
    for i in range(calls):
        for name in (('other', 'this') if i % 2 == 0 else ('this', 'other')):
            procs[name].stdin.write('go\n')
            procs[name].stdin.flush()
            cpu[name].append(float(procs[name].stdout.readline()))
    for p in procs.values():
        p.stdin.close()
        p.wait()
    o, t = np.array(cpu['other']), np.array(cpu['this'])
    signal_s = REVOLUTIONS / SHAFT_HZ
    print(f'{calls} calls of each, alternated: CPU time per call median {other} '
          f'{np.median(o) * 1e3:.2f} ms ({signal_s / np.median(o):.1f}x per CPU second), this '
          f'tree {np.median(t) * 1e3:.2f} ms ({signal_s / np.median(t):.1f}x); this tree '
          f'{np.median(o) / np.median(t):.3f}x faster (ratio of medians; per-pair ratios median '
          f'{np.median(o / t):.3f}, quartiles {np.quantile(o / t, 0.25):.3f}-'
          f'{np.quantile(o / t, 0.75):.3f})')
    return 0


def _explicit_basis_fit(x, thetas, fs_hz, segments):
    """The quantisation-beat fit as it was before vibspeed9: a full-length basis (reference)."""
    from gear_analysis.diagnosis.pipeline import quantisation_beat_basis, quantisation_beats_hz
    n = x.size
    freqs = []
    for theta in thetas:
        a, b = segments[0]
        freqs.extend(float(v) for v in quantisation_beats_hz(np.asarray(theta)[a:b], fs_hz)[1])
    freqs = sorted({round(f, 6) for f in freqs if f * n / fs_hz > 1.0 and f < 0.5 * fs_hz})
    basis = quantisation_beat_basis(freqs, n, segments, fs_hz)
    coef, *_ = np.linalg.lstsq(basis.T @ basis, basis.T @ x, rcond=None)
    k = 2 * len(freqs)
    return x - basis[:, :k] @ coef[:k]


def quantisation_fit() -> None:
    """CPU time of ``pipeline.remove_quantisation_beats`` on a 10-revolution LTE window.

    Two x4 encoders of 40000 lines (shaft 1 at 1237.7 rpm: 11.0019 counts per sample, a
    140 Hz beat; shaft 2 of a 25/31 pair), 75 kHz, one segment; alternated with the
    explicit-basis fit it replaced (``_explicit_basis_fit``, the same least squares).
    """
    from gear_analysis.diagnosis.pipeline import remove_quantisation_beats
    step = 2 * np.pi / 160_000
    rpm = 1237.7
    n = int(FS_HZ * 10 * 60 / rpm)
    t = np.arange(n) / FS_HZ
    theta1 = 2 * np.pi * rpm / 60 * t + 0.3 * step
    theta2 = theta1 * 25 / 31 + 0.7 * step
    readings = [np.floor(th / step) * step for th in (theta1, theta2)]
    lte = (readings[0] - theta1) + 20e-6 * np.cos(2 * np.pi * 7 * rpm / 60 * t)
    args = (lte, readings, FS_HZ, [(0, n)])
    new, ref = remove_quantisation_beats(*args), _explicit_basis_fit(*args)
    cpu = {'closed-form normal equations (shipped)': [], 'explicit basis (before)': []}
    for _ in range(15):
        for name, f in zip(cpu, (remove_quantisation_beats, _explicit_basis_fit)):
            c0 = time.process_time()
            f(*args)
            cpu[name].append(time.process_time() - c0)
    print(f'\nLTE quantisation-beat fit (pipeline.remove_quantisation_beats), {n} samples, '
          f'2 encoders: CPU time median ' + ', '.join(
              f'{k} {np.median(v) * 1e3:.2f} ms' for k, v in cpu.items())
          + f'; max |difference| / max |output| '
            f'{np.max(np.abs(new - ref)) / np.max(np.abs(ref)):.1e}')


if __name__ == '__main__':
    if '--worker' in sys.argv:
        sys.exit(worker())
    if '--against' in sys.argv:
        sys.exit(against(sys.argv[sys.argv.index('--against') + 1],
                         int(sys.argv[sys.argv.index('--calls') + 1]) if '--calls' in sys.argv
                         else 200))
    sys.exit(main())
