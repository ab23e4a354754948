"""The step-averaged (anti-aliased) reading of the mesh forces (``simulation.mesh_antialias``).

Definition (``gear_sim.dynamics.mesh_forces``, "Anti-aliased reading"; first-order
antiderivative anti-aliasing, Parker, Zavalishin & Le Bivic, DAFx-16, 2016; Bilbao, Esqueda,
Parker & Valimaki, IEEE SPL 24 (2017) 1049): each pair's elastic contact force is averaged over
the mesh angle ``W = h |d psi / dt|`` the step sweeps, centred on the pair's progress, at the
state's approach ``A``; the damping on the window's contact part. References:

* identities of a box average: a constant table gives the point value; a force linear in the
  mesh angle gives its value at the window's midpoint (the point) exactly; the product of two
  linear readings gives the point value minus ``dk dg W^2 / 12`` (per cell units); a contact
  that begins at the window's centre on a gap ramp of slope ``g'`` gives ``k g' W / 8``;
* the closed form's two paths (running integrals of the whole cells, cell by cell) agree;
* the swept-angle fallback: a window under ``AA_MIN_CELLS`` of a cell, a standing gear, and
  the option off, read the point values bit for bit;
* the right-hand side against the NumPy reference of eq. 1 with the same definition evaluated
  by Gauss-Legendre quadrature on the pieces between table nodes and the overlap's zero
  (``test_dyn_reference.reference_mesh(step_s=...)``), the tolerance of the point reading's test;
* the difference from the point reading is of second order in the step on a contact in the
  middle of its path (the integrator keeps its order there);
* the lane-batched kernel equals single runs with the option on (1e-12 of each channel).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gear_rig.contract import channels
from gear_sim.dynamics import integrator as it
from gear_sim.dynamics import mesh_forces as mf
from gear_sim.dynamics import model as md
from gear_sim.dynamics.batched import BatchedStepper
from gear_sim.dynamics.stepper import RigStepper
from gear_sim.params import ConfigError
from test_datasets_lanes import LANES, _assert_same, _assert_same_chain
from gear_sim.mesh.tables import refine_tables
from test_dyn_reference import (CASES, config, perturbed_state, rectangular_tables,
                                reference_rhs, reference_stepper, zero_errors)

FS_HZ = 75000.0
H_S = 1.0 / FS_HZ
AA = 'simulation.mesh_antialias=step_average'
#: the point reading, named: the rig file's default is step_average since issue 9's vib11
POINT = 'simulation.mesh_antialias=point'


def _stacked(tables):
    k_tab, gap_tab = mf.stack_tables(tables)
    return k_tab, gap_tab, tables.pair_roll_rad.size


def _window(k_tab, gap_tab, n_roll, xr, half, a_eff, *, x_rate=1.0e4, a_rate=0.0, zeta=0.0,
            m_e=1.0, dramp=0.0, side=0):
    """``_window_force`` on one torque row (the rectangular tables' first)."""
    force, _, _ = mf._window_force(xr, half, x_rate, a_eff, a_rate, side, 0, 0.0, 2, n_roll,
                                   k_tab, gap_tab, zeta, m_e, dramp)
    return force


def _linear_tables(cfg, k0, k_per_cell, g0, g_per_cell, n_roll=401):
    """Tables linear in the node index (finite everywhere) from the rectangular ones' layout."""
    base = rectangular_tables(cfg, n_roll=n_roll)
    j = np.arange(n_roll, dtype=float)
    k = np.vstack([k0 + k_per_cell * j] * base.torque_n_m.size)
    g = g0 + g_per_cell * j
    return dataclasses.replace(base, drive_stiffness_n_per_m=k, drive_gap_m=g,
                               back_stiffness_n_per_m=k.copy(), back_gap_m=g.copy())


@pytest.fixture(scope='module')
def cfg():
    return config()


def test_a_constant_table_gives_the_point_value(cfg):
    tables = _linear_tables(cfg, 2.0e8, 0.0, 1.0e-6, 0.0)
    k_tab, gap_tab, n = _stacked(tables)
    a_eff = 4.0e-6
    for xr, half in ((100.3, 0.2), (100.3, 3.7), (57.9, 11.25)):  # in one cell, across many
        f = _window(k_tab, gap_tab, n, xr, half, a_eff, zeta=0.05, a_rate=1e-3, m_e=0.01)
        point = 2.0e8 * 3.0e-6 + 2 * 0.05 * math.sqrt(2.0e8 * 0.01) * 1e-3
        # whole cells come from running integrals rounded once: a window of m cells of an
        # n-cell table keeps about eps n / m of the table's total
        assert f == pytest.approx(point, rel=1e-13)


@pytest.mark.parametrize('k_per_cell, g_per_cell', [(3.0e5, 0.0), (0.0, 2.0e-9)])
def test_a_linear_ramp_averages_to_the_midpoint_value(cfg, k_per_cell, g_per_cell):
    # linear in psi: the centred box average is the value at the window's centre, exactly
    k0, g0, a_eff = 1.5e8, 0.2e-6, 3.0e-6
    k_tab, gap_tab, n = _stacked(_linear_tables(cfg, k0, k_per_cell, g0, g_per_cell))
    for xr, half in ((200.25, 0.1), (200.25, 6.4), (151.6, 9.05)):
        point = (k0 + k_per_cell * xr) * (a_eff - g0 - g_per_cell * xr)
        assert _window(k_tab, gap_tab, n, xr, half, a_eff) == pytest.approx(point, rel=1e-13)


def test_the_product_of_two_ramps_loses_its_curvature_term(cfg):
    # k o quadratic with second derivative -2 dk dg: the box mean is the point value minus
    # dk dg W^2 / 12 (W the window in cells)
    k0, dk, g0, dg, a_eff = 1.5e8, 3.0e5, 0.2e-6, 2.0e-9, 3.0e-6
    k_tab, gap_tab, n = _stacked(_linear_tables(cfg, k0, dk, g0, dg))
    xr, half = 180.4, 7.3
    point = (k0 + dk * xr) * (a_eff - g0 - dg * xr)
    expect = point - dk * dg * (2 * half) ** 2 / 12.0
    assert _window(k_tab, gap_tab, n, xr, half, a_eff) == pytest.approx(expect, rel=1e-13)
    assert abs(expect - point) > 1e-6 * point          # the term is resolved, not rounding


def test_contact_beginning_inside_the_window(cfg):
    # constant k, gap ramp g' per cell: the overlap k g' x is positive on one half of a window
    # centred on its zero; mean k g' (W/2)^2 / 2 / W = k g' W / 8
    k0, dg = 1.0e8, 1.0e-8
    k_tab, gap_tab, n = _stacked(_linear_tables(cfg, k0, 0.0, 0.0, -dg))
    xr, half = 120.37, 4.6
    a_eff = -dg * xr                                      # A - g(xr) = 0 at the centre
    expect = k0 * dg * (2 * half) / 8.0
    assert _window(k_tab, gap_tab, n, xr, half, a_eff) == pytest.approx(expect, rel=1e-12)
    # the damping acts on the contact part only: fraction 1/2, mean stiffness k
    f = _window(k_tab, gap_tab, n, xr, half, a_eff, zeta=0.1, m_e=0.02, a_rate=1e-2)
    damp = 0.5 * 2 * 0.1 * math.sqrt(k0 * 0.02) * (1e-2 + dg * 1.0e4)
    assert f == pytest.approx(expect + damp, rel=1e-12)


def test_running_integrals_agree_with_cell_by_cell(cfg):
    # the refined Table 1 tables (C1 reading): the fast path's whole cells against the sum of
    # the per-cell pieces on the same window
    st = RigStepper(config(AA))
    km = st.model.kernel
    n = int(km.geo[mf.G_NROLL])
    gap = km.gap_tab[0]
    fin = np.flatnonzero(np.isfinite(gap))
    xr = float(fin[0] + 0.5 * (fin[-1] - fin[0])) + 0.3
    a_eff = float(np.nanmin(gap[fin])) + 5e-6
    half = 6.7
    for it_, wt in ((0, 0.0), (1, 0.35)):
        fast, _, _ = mf._window_force(xr, half, 1e4, a_eff, 0.0, 0, it_, wt, km.torques.size,
                                      n, km.k_tab, km.gap_tab, 0.0, 1.0, 0.0)
        e = 0.0
        for i in range(int(xr - half), int(xr + half) + 1):
            e += mf._cell_piece(km.k_tab, km.gap_tab, 0, it_, wt, km.torques.size, i, a_eff,
                                max(xr - half - i, 0.0), min(xr + half - i, 1.0), True)[0]
        assert fast == pytest.approx(e / (2 * half), rel=1e-12)


def test_swept_angle_fallback_and_the_option_off_read_the_point_values():
    on = RigStepper(config(AA))
    off = RigStepper(config(POINT))
    u = on.state
    assert np.array_equal(u, off.state)
    point = it.rhs(off.model, 0.0, u, off.profile)
    # off: a step changes nothing; on: no step (begin, rhs) or a window under AA_MIN_CELLS
    assert np.array_equal(it.rhs(off.model, 0.0, u, off.profile, step_s=H_S), point)
    assert np.array_equal(it.rhs(on.model, 0.0, u, on.profile), point)
    assert np.array_equal(it.rhs(on.model, 0.0, u, on.profile, step_s=1e-14), point)
    # a standing gear 1 sweeps nothing: the point value whatever the step
    still = u.copy()
    still[md.N_DOF:] = 0.0
    prof = on.profile._replace(speed_start_rad_s=0.0, speed_end_rad_s=0.0)
    assert np.array_equal(it.rhs(on.model, 0.0, still, prof, step_s=H_S),
                          it.rhs(off.model, 0.0, still, prof))
    # and the step's window does change the forces (the test is not vacuous)
    assert not np.array_equal(it.rhs(on.model, 0.0, u, on.profile, step_s=H_S), point)


def test_the_difference_from_the_point_reading_is_second_order_in_the_step():
    # a contact in the middle of its path (rectangular tables: constant stiffness, parabolic
    # gap): the window's mean is the point's plus (W^2 / 24) times the curvature, so the
    # successive differences of steps h, 2h, 4h shrink fourfold. (Differences, because the
    # point reading's gap rate is the cell's secant, off the window's by a constant.)
    cfg = config(AA, 'operating.output_torque_n_m=100')
    tables = rectangular_tables(cfg, gap_rounding_m=4e-6, n_roll=2001)
    st = RigStepper(cfg, mesh_tables=tables, index_errors=zero_errors(cfg))
    u = st.state
    j = md.N_DOF + md.TH_1R1
    f = [it.rhs(st.model, 0.0, u, st.profile, step_s=m * H_S)[j] for m in (1, 2, 4)]
    assert abs(f[2] - f[1]) > 1e-6 * abs(f[0])
    assert (f[2] - f[1]) / (f[1] - f[0]) == pytest.approx(4.0, rel=0.01)


@pytest.mark.parametrize('case', sorted(CASES))
@pytest.mark.parametrize('back_contact', [False, True])
def test_numba_rhs_matches_numpy_reference_step_average(case, back_contact):
    # as test_dyn_reference.test_numba_rhs_matches_numpy_reference, with each contact read
    # over the window of one 75 kHz step (rigid rotations by fractions of a pitch bring the
    # pairs' windows onto contact entry and exit, the rectangular tables' non-finite ends)
    cfg, tables, errors, st = reference_stepper(case, AA)
    model, prof, sign = st.model, st.profile, st.model.sign
    torque = cfg.operating.output_torque_n_m
    speed = cfg.operating.input_speed_rad_s
    rng = np.random.default_rng(13)
    # the contact path's ends on the kernels' grid, and the window of one step at this speed
    roll = refine_tables(tables, cfg.simulation.mesh_table_refinement).pair_roll_rad
    gap = refine_tables(tables, cfg.simulation.mesh_table_refinement).drive_gap_m
    ends = roll[np.flatnonzero(np.isfinite(gap))[[0, -1]]]
    win = H_S * abs(speed)
    th1_0 = st.state[md.TH_1R1]
    # twelve rigid rotations by fractions of a pitch, then four that put pair 0's window
    # across an end of the path (entry and exit of contact, the non-finite table beyond)
    shifts = [trial * 0.37 * tables.pitch_angle_1_rad for trial in range(12)]
    shifts += [sign * (end + f * win) - th1_0 for end in ends for f in (-0.3, 0.2)]
    differs = 0
    for trial, dth in enumerate(shifts):
        u = perturbed_state(st, cfg, tables, rng, dth, back_contact)
        t = 0.013 * trial
        theta_in = prof.angle_t0_rad + speed * t
        du = it.rhs(model, t, u, prof, step_s=H_S)
        du_ref, scale = reference_rhs(cfg, tables, errors, sign, t, u, theta_in, speed, 0.0,
                                      torque, step_s=H_S)
        err = np.abs(du - du_ref) / np.maximum(scale, 1e-300)
        worst = int(np.argmax(err))
        assert err[worst] <= 5e-12, (trial, worst, du[worst], du_ref[worst], err[worst])
        differs += not np.allclose(du, it.rhs(model, t, u, prof), rtol=1e-9, atol=0.0)
    assert differs >= 4                    # the windows changed the forces (not vacuous)


def test_lanes_equal_single_runs_with_the_option_on():
    cfgs = [config('simulation.integrator=verlet_mm', AA, *o) for o in LANES]
    batch = BatchedStepper(cfgs)
    singles = [RigStepper(c, mesh_tables=batch.steppers[0].mesh_tables) for c in cfgs]
    for k, n in enumerate((250, 400)):
        blocks = batch.advance(n)
        for lane, s in enumerate(singles):
            _assert_same(blocks[lane], s.advance(n), f'lane {lane} block {k}')
            _assert_same_chain(batch.steppers[lane], s, f'lane {lane} block {k}')


def test_the_rig_file_key_is_strict():
    assert config().simulation.mesh_antialias == 'step_average'      # the rig file (vib11)
    assert config(POINT).simulation.mesh_antialias == 'point'
    assert config(AA).simulation.mesh_antialias == 'step_average'
    with pytest.raises(ConfigError, match='simulation.mesh_antialias'):
        config('simulation.mesh_antialias=box')


def test_an_unloaded_start_at_top_speed_stays_finite():
    """A window that grazes contact gets no damping instead of a non-finite ramp.

    Before int13's fix, ``verlet_mm`` x1 with the step-averaged reading diverged 0.16 ms into an
    unloaded start at the top speed (0 N m, 2000 rad/s: ``dx_1b1/dt is not finite``): a window
    whose contact part's mean overlap rounded to zero or below read the damping ramp as
    ``o_mean / dramp`` with the rig file's ``dramp = 0``. ``ode3``, ``verlet`` and the point
    reading ran there. Now 40 ms run, the outputs finite and the mean mesh force of an
    unloaded rig small against a loaded one (< 1 N; 10 N m gives ``T / r_b2`` = 239 N).
    """
    st = RigStepper(config('simulation.integrator=verlet_mm', AA, 'operating.output_torque_n_m=0',
                           'operating.input_speed_rad_s=2000'))
    blocks = [st.advance(750) for _ in range(4)]
    for b in blocks:
        for sig in b.signals.values():
            assert np.all(np.isfinite(sig.data))
    total = np.concatenate([b.signals[channels.MESH_FORCES_TOPIC].data[:, -1] for b in blocks])
    assert abs(float(np.mean(total))) < 1.0
