"""The C1 reading of the mesh tables (``gear_sim.mesh.tables.refine_tables``).

The kernels read the tables linearly; ``simulation.mesh_table_refinement`` (8 in the rig file)
hands them the monotone cubic (PCHIP) interpolant of the quasi-static tables sampled that many
times finer, so that the gap rate and the stiffness have no node-to-node jumps at the
tables' own resolution (docs/dynamics.md, "Mesh tables between their nodes"). References:
scipy's ``PchipInterpolator`` (an independent implementation of Fritsch & Carlson's scheme) and
the quasi-static solver itself at eight times the resolution.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from gear_sim.dynamics.stepper import TABLE_TORQUES_N_M
from gear_sim.mesh.quasistatic import build_mesh_tables
from gear_sim.mesh.tables import _pchip_refine, refine_tables
from gear_sim.params import load_config

TABLE1 = Path(__file__).resolve().parents[1] / 'config' / 'table1_rig.yaml'


def test_refinement_is_scipys_pchip():
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.normal(size=(4, 40)), axis=1)
    y[1, 12:20] = 0.0                              # a flat run (the involute zone's zero gap)
    y[2] = np.abs(y[2])                            # a local minimum at 0
    x = np.arange(40.0)
    for factor in (2, 8):
        fine = _pchip_refine(y, factor)
        ref = PchipInterpolator(x, y, axis=1)(np.arange(39 * factor + 1) / factor)
        # both evaluate the same cubic Hermite pieces: agreement to rounding
        assert np.max(np.abs(fine - ref)) <= 1e-12 * np.max(np.abs(y))


@pytest.fixture(scope='module')
def tables():
    cfg = load_config(TABLE1, ['gears.n_teeth_1=21', 'gears.n_teeth_2=37'])
    torques = np.array(sorted(TABLE_TORQUES_N_M))
    return build_mesh_tables(cfg, torques), build_mesh_tables(cfg, torques, n_roll=2049)


def test_refined_tables_keep_the_nodes_and_the_contact_path(tables):
    coarse, _ = tables
    fine = refine_tables(coarse, 8)
    assert refine_tables(coarse, 1) is coarse
    assert np.allclose(fine.pair_roll_rad[::8], coarse.pair_roll_rad, rtol=0.0, atol=1e-14)
    for side in ('drive', 'back'):
        gap_c, gap_f = getattr(coarse, f'{side}_gap_m'), getattr(fine, f'{side}_gap_m')
        assert np.array_equal(gap_f[::8], gap_c)
        # inf exactly where the shipped grid cannot touch (between two finite nodes: finite)
        fin = np.flatnonzero(np.isfinite(gap_c))
        assert np.array_equal(np.flatnonzero(np.isfinite(gap_f)),
                              np.arange(8 * fin[0], 8 * fin[-1] + 1))
        k_c, k_f = (getattr(t, f'{side}_stiffness_n_per_m') for t in (coarse, fine))
        assert np.array_equal(k_f[:, ::8], k_c)
        # monotone between the nodes: no overshoot, so no negative stiffness (sqrt in the damping)
        lo = np.minimum(k_c[:, :-1], k_c[:, 1:]).repeat(8, axis=1)
        hi = np.maximum(k_c[:, :-1], k_c[:, 1:]).repeat(8, axis=1)
        assert np.all(k_f[:, :-1] >= lo - 1e-9 * hi) and np.all(k_f[:, :-1] <= hi * (1 + 1e-12))
        # the normal angles keep their piecewise-linear function
        ang_c, ang_f = (getattr(t, f'{side}_normal_angle_rad') for t in (coarse, fine))
        assert np.allclose(ang_f, np.interp(fine.pair_roll_rad, coarse.pair_roll_rad, ang_c),
                           rtol=0.0, atol=1e-15, equal_nan=True)


def test_refined_gap_is_closer_to_the_solver_at_eight_times_the_resolution(tables):
    # the reference: the quasi-static solver on the 8x grid (same ends, so its nodes are the
    # refined ones). In the loaded zone (gap below 20 um) the C1 interpolant's rms error is
    # 3.6 nm against 21.6 nm for the linear reading (measured, 21/37; docs/measurements.md,
    # fold8); the bound asks for a factor 3
    coarse, solver = tables
    fine = refine_tables(coarse, 8)
    assert np.allclose(fine.pair_roll_rad, solver.pair_roll_rad, rtol=0.0, atol=1e-14)
    for side in ('drive', 'back'):
        ref = getattr(solver, f'{side}_gap_m')
        cubic = getattr(fine, f'{side}_gap_m')
        c = getattr(coarse, f'{side}_gap_m')
        linear = np.interp(fine.pair_roll_rad, coarse.pair_roll_rad, np.where(np.isfinite(c), c,
                                                                               1.0))
        zone = np.isfinite(ref) & np.isfinite(cubic) & (ref < 20e-6)
        if side == 'back' and not zone.any():
            continue
        rms = [float(np.sqrt(np.mean((x[zone] - ref[zone]) ** 2))) for x in (cubic, linear)]
        assert rms[0] * 3.0 < rms[1], (side, rms)
