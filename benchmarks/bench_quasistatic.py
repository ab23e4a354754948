"""Benchmark: full-revolution quasi-static sweep and start-up mesh tables (Table 1 rig).

Run: ``PYTHONPATH=src/gear_sim .venv/bin/python benchmarks/bench_quasistatic.py``
Goal (issue 3): a full revolution at >= 64 positions per mesh cycle at one torque in < 2 s.
The first call compiles the Numba kernels (or loads them from the cache); it is timed apart.
"""
from __future__ import annotations

import pathlib
import time

from gear_sim.params import load_config
from gear_sim.mesh.quasistatic import build_mesh_tables, solve_quasistatic

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main() -> None:
    cfg = load_config(ROOT / 'config' / 'scenarios' / 'index_error_gear1.yaml')
    t0 = time.perf_counter()
    solve_quasistatic(cfg, 20.0, n_mesh_cycles=1)
    print(f'first call (JIT compile or cache load, geometry): {time.perf_counter() - t0:.2f} s')
    for ppm in (64, 128):
        best = float('inf')
        for _ in range(3):
            t0 = time.perf_counter()
            r = solve_quasistatic(cfg, 20.0, positions_per_mesh_cycle=ppm)
            best = min(best, time.perf_counter() - t0)
        n = r.lte_rad.size
        print(f'full revolution, {ppm} positions/mesh cycle ({n} positions), 20 N m: '
              f'{best:.3f} s ({1e6 * best / n:.1f} us/position)  [goal < 2 s]')
    torques = [0.0, 10.0, 20.0, 50.0, 100.0, 200.0]
    t0 = time.perf_counter()
    mt = build_mesh_tables(cfg, torques)
    print(f'build_mesh_tables, {len(torques)} torques x {mt.pair_roll_rad.size} roll angles: '
          f'{time.perf_counter() - t0:.3f} s')


if __name__ == '__main__':
    main()
