"""Dynamics test fixtures and the Numba-versus-NumPy-reference tests of the right-hand side.

Fixtures: test-input mesh tables and a slow NumPy reference of eq. 1.

``rectangular_tables`` is a legitimate *test input* (not a stand-in for the mesh model): every
tooth pair touches with a constant stiffness over ``|psi| <= eps theta_p / 2`` and not at all
outside, so load sharing switches between one and two pairs exactly as a contact ratio ``eps``
demands; back flanks sit one normal backlash away.

``reference_rhs`` evaluates eq. 1 literally, ``M^-1 (f_ext - C v - K q - f_b - f_R)``, with the
matrices of :func:`gear_sim.dynamics.model.linear_matrices`, ball angles from ``np.cos`` of each
ball and
mesh overlaps from the explicit tangent-point construction of every flank of every tooth
(involute base angles, roll lengths along the lines tangent to both base circles), the partner of
each tooth found by search. It shares no code with the Numba kernels.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gear_sim.dynamics import model as md
from gear_sim.mesh.tables import MeshTables, refine_tables
from gear_sim.params import load_config

REPO = Path(__file__).resolve().parents[1]
TABLE1 = REPO / 'config' / 'table1_rig.yaml'


def config(*overrides: str):
    """Table 1 configuration with ``--set`` style overrides."""
    return load_config(TABLE1, list(overrides))


def rectangular_tables(cfg, *, k_pair=1.0e8, eps=1.6, n_roll=401, torques=(1.0, 1000.0),
                       k_slope=0.0, gap_rounding_m=0.0, normal_angle_rad=0.0) -> MeshTables:
    """Constant-stiffness rectangular engagement (see module docstring).

    ``k_slope`` [1/N m] makes the stiffness grow linearly with torque (``k (1 + k_slope T)``),
    ``gap_rounding_m`` adds a parabolic no-load gap that opens towards the ends of the
    engagement (a crude tip relief), ``normal_angle_rad`` tilts every contact normal.
    """
    g = cfg.gears
    rp1 = g.n_teeth_1 * g.module_m / 2.0
    rp2 = g.n_teeth_2 * g.module_m / 2.0
    a0 = g.pressure_angle_rad
    thp = 2.0 * math.pi / g.n_teeth_1
    roll = np.linspace(-1.4 * thp, 1.4 * thp, n_roll)
    half = 0.5 * eps * thp
    inside = np.abs(roll) <= half
    gap = np.where(inside, gap_rounding_m * (roll / half) ** 2, np.inf)
    tq = np.asarray(torques, dtype=float)
    kk = np.where(inside, k_pair, 0.0)[None, :] * (1.0 + k_slope * tq[:, None])
    ang = np.where(inside, normal_angle_rad, 0.0)
    return MeshTables(
        torque_n_m=tq, pair_roll_rad=roll, drive_stiffness_n_per_m=kk, drive_gap_m=gap,
        drive_normal_angle_rad=ang, back_stiffness_n_per_m=kk.copy(),
        back_gap_m=gap + g.backlash_m * math.cos(a0), back_normal_angle_rad=ang.copy(),
        base_radius_1_m=rp1 * math.cos(a0), base_radius_2_m=rp2 * math.cos(a0),
        centre_distance_m=rp1 + rp2, operating_pressure_angle_rad=a0, pitch_angle_1_rad=thp,
        contact_ratio=eps, backlash_m=g.backlash_m)


def zero_errors(cfg) -> tuple[np.ndarray, ...]:
    """No index errors on either gear."""
    z1, z2 = cfg.gears.n_teeth_1, cfg.gears.n_teeth_2
    return (np.zeros(z1), np.zeros(z1), np.zeros(z2), np.zeros(z2))


# --------------------------------------------------------------------------------------------
# slow reference of eq. 1
# --------------------------------------------------------------------------------------------

def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def reference_bearing_force(bearing, x, y, theta, vx, vy):
    """Force on the node [N]: sum over balls at the cage angle, each angle from np.cos."""
    kappa = 0.5 * (1.0 - bearing.ball_diameter_m / bearing.pitch_diameter_m
                   * math.cos(bearing.contact_angle_rad))
    phi = kappa * theta + 2.0 * np.pi * np.arange(bearing.n_balls) / bearing.n_balls
    delta = x * np.cos(phi) + y * np.sin(phi) - 0.5 * bearing.diametral_clearance_m
    load = bearing.contact_stiffness_n_per_m1p5 * np.clip(delta, 0.0, None) ** 1.5
    c = bearing.housing_damping_n_s_per_m
    return -np.sum(load * np.cos(phi)) - c * vx, -np.sum(load * np.sin(phi)) - c * vy


def _flank_overlap(sigma, c1, c2, rb1, rb2, beta1, beta2):
    """Rigid overlap [m] of a flank pair from its tangent points (sigma +1 left, -1 right).

    ``beta_i`` are the involute base-point angles of the two flanks in the global frame.
    """
    d_vec = c2 - c1
    d = math.hypot(*d_vec)
    gamma = math.atan2(d_vec[1], d_vec[0])
    alpha = math.acos((rb1 + rb2) / d)
    length = math.sqrt(d * d - (rb1 + rb2) ** 2)
    bt1 = gamma - sigma * alpha
    bt2 = bt1 + math.pi
    if sigma > 0:   # left flanks unwind counter-clockwise
        return -length + rb1 * _wrap(beta1 - bt1) + rb2 * _wrap(beta2 - bt2)
    return -length + rb1 * _wrap(bt1 - beta1) + rb2 * _wrap(bt2 - beta2)


#: Gauss-Legendre nodes and weights on [0, 1] (3 points: exact for the quadratic k o of a cell)
_GL_X = 0.5 + 0.5 * np.array([-math.sqrt(0.6), 0.0, math.sqrt(0.6)])
_GL_W = np.array([5.0, 8.0, 5.0]) / 18.0


def window_integrals(roll, gap, stiffness, a_eff, lo, hi):
    """Integrals over ``lo <= psi <= hi`` of a pair's contact (``simulation.mesh_antialias``).

    ``(int k o, int k, int o, change of the gap, length)`` [SI x rad] over the part of the
    window where the overlap ``o = a_eff - gap(psi)`` is positive and the gap finite, the gap
    read linearly on ``roll`` and ``stiffness(psi)`` the torque-interpolated linear reading:
    pieces between the table nodes and the zero of the overlap, Gauss-Legendre on each.
    """
    out = np.zeros(5)
    cuts = np.concatenate([[lo], roll[(roll > lo) & (roll < hi)], [hi]])
    for p, q in zip(cuts[:-1], cuts[1:]):
        mid = 0.5 * (p + q)
        if not roll[0] <= mid < roll[-1]:
            continue
        i = int(np.searchsorted(roll, mid, side='right')) - 1
        g0, g1 = gap[i], gap[i + 1]
        if not (np.isfinite(g0) and np.isfinite(g1)):
            continue
        slope = (g1 - g0) / (roll[i + 1] - roll[i])

        def over(x, g0=g0, slope=slope, r0=roll[i]):
            return a_eff - (g0 + slope * (x - r0))

        if slope != 0.0:                      # the zero of the (linear) overlap in the cell
            root = roll[i] + (a_eff - g0) / slope
            if slope > 0.0:
                q = min(q, root)
            else:
                p = max(p, root)
        elif over(mid) <= 0.0:
            continue
        if q <= p:
            continue
        x = p + (q - p) * _GL_X
        k = np.array([stiffness(xx) for xx in x])
        o = over(x)
        out += (q - p) * np.array([_GL_W @ (k * o), _GL_W @ k, _GL_W @ o, 0.0, 1.0])
        out[3] += slope * (q - p)
    return out


def reference_mesh(cfg, tables, errors, sign, zeta, q, v, torque, step_s=0.0):
    """Mesh generalised forces on gear 1 and gear 2 [(fx, fy, tz), (fx, fy, tz)].

    ``step_s`` > 0: each contact force averaged over the mesh angle a step of that length [s]
    sweeps, centred on the pair's progress (``simulation.mesh_antialias: step_average``, the
    definition of ``gear_sim.dynamics.mesh_forces``, "Anti-aliased reading"), by quadrature
    (:func:`window_integrals`) instead of the kernels' closed form.
    """
    g = cfg.gears
    z1, z2 = g.n_teeth_1, g.n_teeth_2
    rb1, rb2 = tables.base_radius_1_m, tables.base_radius_2_m
    alw = tables.operating_pressure_angle_rad
    inv_w = math.tan(alw) - alw
    thp1, thp2 = 2 * math.pi / z1, 2 * math.pi / z2
    th1, w1, th2, w2 = q[5], v[5], q[14], v[14]
    f1, f2 = cfg.faults.gear_1, cfg.faults.gear_2
    r1 = f1.runout_eccentricity_m * np.array([math.cos(th1 + f1.runout_angle_rad),
                                              math.sin(th1 + f1.runout_angle_rad)])
    r2 = f2.runout_eccentricity_m * np.array([math.cos(th2 + f2.runout_angle_rad),
                                              math.sin(th2 + f2.runout_angle_rad)])
    c1 = np.array([q[3], q[4]]) + r1
    c2 = np.array([tables.centre_distance_m + q[12], q[13]]) + r2
    cd1 = np.array([v[3], v[4]]) + w1 * np.array([-r1[1], r1[0]])
    cd2 = np.array([v[12], v[13]]) + w2 * np.array([-r2[1], r2[0]])
    d_vec = c2 - c1
    d = math.hypot(*d_vec)
    gamma = math.atan2(d_vec[1], d_vec[0])
    alpha = math.acos((rb1 + rb2) / d)
    roll = tables.pair_roll_rad
    # torque interpolation of the stiffness rows
    tq = tables.torque_n_m
    tc = min(max(torque, tq[0]), tq[-1])

    def stiffness(tab, psi):
        rows = np.array([np.interp(psi, roll, row) for row in tab])
        return float(np.interp(tc, tq, rows)) if tq.size > 1 else float(rows[0])

    e1l, e1r, e2l, e2r = errors
    # involute base angles of zero-backlash teeth, each half a pitch thick on the operating pitch
    # circle (flank sigma of a tooth: base point at centre + sigma (theta_p / 4 + inv alpha_w)),
    # placed so that at zero angles the drive flank of tooth 1 of each gear passes through the
    # pitch point
    def base_angles(sigma, gear, k):
        if gear == 1:
            centre = th1 + k * thp1 - sign * thp1 / 4.0
            return centre + sigma * (thp1 / 4.0 + inv_w)
        centre = th2 + k * thp2 + math.pi - sign * thp2 / 4.0
        return centre + sigma * (thp2 / 4.0 + inv_w)

    # run-out roll (mesh_forces doc, "Contact position on the line of action"): the tangent
    # points of the run-out centres alone against the nominal ones, by atan2 / acos / hypot
    ce1, ce2 = r1, np.array([tables.centre_distance_m, 0.0]) + r2
    de_vec = ce2 - ce1
    de = math.hypot(*de_vec)
    gamma_e = math.atan2(de_vec[1], de_vec[0])
    alpha_e = math.acos((rb1 + rb2) / de)
    alpha_n = math.acos((rb1 + rb2) / tables.centre_distance_m)
    len_e = math.sqrt(de * de - (rb1 + rb2) ** 2)          # T1 T2
    len_n = math.sqrt(tables.centre_distance_m ** 2 - (rb1 + rb2) ** 2)
    dv = w2 * np.array([-r2[1], r2[0]]) - w1 * np.array([-r1[1], r1[0]])
    de_dot = float(de_vec @ dv) / de
    gamma_dot = float(de_vec[0] * dv[1] - de_vec[1] * dv[0]) / de ** 2
    alpha_dot = (rb1 + rb2) * de_dot / (de * de * math.sqrt(1.0 - ((rb1 + rb2) / de) ** 2))
    len_dot = de * de_dot / len_e

    def path_ends(gap):
        fin = np.flatnonzero(np.isfinite(gap))
        if fin.size == 0:
            return 0.0, 0.0
        return (roll[fin[-1]], roll[fin[0]]) if gap is tables.drive_gap_m else (
            roll[fin[0]], roll[fin[-1]])

    f_gear2 = np.zeros(2)
    t1 = t2 = 0.0
    for side in ('drive', 'back'):
        sigma = sign if side == 'drive' else -sign
        k_tab = getattr(tables, f'{side}_stiffness_n_per_m')
        gap_tab = getattr(tables, f'{side}_gap_m')
        ang_tab = getattr(tables, f'{side}_normal_angle_rad')
        ca, sa = math.cos(alpha), math.sin(alpha)
        t = np.array([math.cos(gamma) * sa - math.sin(gamma) * sigma * ca,
                      math.sin(gamma) * sa + math.cos(gamma) * sigma * ca])
        e1, e2 = (e1l, e2l) if sigma > 0 else (e1r, e2r)
        # gear-1 roll of the flank from its tangent point T1 (angle gamma - sigma alpha'),
        # run-out minus nominal, in mesh-progress units (roll = sigma sign psi + const)
        shift = sign * sigma * sigma * ((-sigma * alpha_n) - (gamma_e - sigma * alpha_e))
        shift_dot = sign * sigma * sigma * (-(gamma_dot - sigma * alpha_dot))
        end1, end2 = path_ends(gap_tab)
        # the gear-2 tip end moves with T1 T2, the gear-1 tip end stays at its gear-1 roll;
        # linear in between
        d2 = sign * sigma * (len_e - len_n) / rb1
        d2_dot = sign * sigma * len_dot / rb1
        f_side = 0.0
        for k1 in range(z1):
            u_roll = sign * _wrap(th1 + k1 * thp1) + shift
            lam = (end1 - u_roll) / (end1 - end2) if end1 != end2 else 0.0
            psi = u_roll - d2 * lam
            u_dot = sign * w1 + shift_dot
            psi_dot = u_dot - d2_dot * lam - d2 * (-u_dot / (end1 - end2) if end1 != end2
                                                   else 0.0)
            if step_s > 0.0:
                half = 0.5 * step_s * abs(psi_dot)
                if psi + half <= roll[0] or psi - half >= roll[-1]:
                    continue
                overlaps = [_flank_overlap(sigma, c1, c2, rb1, rb2,
                                           base_angles(sigma, 1, k1), base_angles(sigma, 2, k2))
                            for k2 in range(z2)]
                k2 = int(np.argmin(np.abs(overlaps)))
                a_eff = overlaps[k2] + sigma * math.cos(g.pressure_angle_rad) * (e1[k1]
                                                                                 + e2[k2])
                e_i, k_i, o_i, g_i, l_i = window_integrals(
                    roll, gap_tab, lambda x: stiffness(k_tab, x), a_eff, psi - half, psi + half)
                if l_i <= 0.0 or k_i <= 0.0:
                    continue
                damping = 2 * zeta * math.sqrt(k_i / l_i * _me(cfg, tables)) * l_i / (2 * half)
                ramp = cfg.simulation.mesh_damping_ramp_m
                if o_i / l_i < 0.0:
                    damping = 0.0         # a window grazing contact: no damping without overlap
                elif o_i / l_i < ramp:
                    x = o_i / l_i / ramp
                    damping *= x * x * (3.0 - 2.0 * x)
                rate = ((cd1 - cd2) @ t + sigma * (rb1 * w1 + rb2 * w2)
                        - g_i / l_i * psi_dot)
                force = e_i / (2 * half) + damping * rate
                if force <= 0.0:
                    continue
                pc = min(max(psi, roll[0]), roll[-1])
                ang = sign * float(np.interp(pc, roll, ang_tab))
                rot = np.array([[math.cos(ang), -math.sin(ang)],
                                [math.sin(ang), math.cos(ang)]])
                f_gear2 += force * (rot @ t)
                f_side += force
                continue
            if not roll[0] <= psi < roll[-1]:
                continue
            gp = np.interp(psi, roll, gap_tab)
            i = int(np.searchsorted(roll, psi, side='right')) - 1
            if not (np.isfinite(gap_tab[i]) and np.isfinite(gap_tab[i + 1])):
                continue
            overlaps = [_flank_overlap(sigma, c1, c2, rb1, rb2, base_angles(sigma, 1, k1),
                                       base_angles(sigma, 2, k2)) for k2 in range(z2)]
            k2 = int(np.argmin(np.abs(overlaps)))
            # gap and index errors of eq. 2
            ov = overlaps[k2] - gp + sigma * math.cos(g.pressure_angle_rad) * (e1[k1] + e2[k2])
            if ov <= 0.0:
                continue
            kk = stiffness(k_tab, psi)
            slope = (gap_tab[i + 1] - gap_tab[i]) / (roll[i + 1] - roll[i])
            rate = (cd1 - cd2) @ t + sigma * (rb1 * w1 + rb2 * w2) - slope * psi_dot
            damping = 2 * zeta * math.sqrt(kk * _me(cfg, tables))
            ramp = cfg.simulation.mesh_damping_ramp_m
            if ov < ramp:                 # the damping ramp at contact onset: a cubic step
                x = ov / ramp
                damping *= x * x * (3.0 - 2.0 * x)
            force = kk * ov + damping * rate
            if force <= 0.0:
                continue
            ang = sign * float(np.interp(psi, roll, ang_tab))  # CCW table, mirrored
            rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
            f_gear2 += force * (rot @ t)
            f_side += force
        t1 -= sigma * rb1 * f_side
        t2 -= sigma * rb2 * f_side
    f_gear1 = -f_gear2
    t1 += r1[0] * f_gear1[1] - r1[1] * f_gear1[0]
    t2 += r2[0] * f_gear2[1] - r2[1] * f_gear2[0]
    return (f_gear1[0], f_gear1[1], t1), (f_gear2[0], f_gear2[1], t2)


def _me(cfg, tables):
    i = cfg.dynamics.gear_inertia_kg_m2
    return i * i / (i * tables.base_radius_2_m ** 2 + i * tables.base_radius_1_m ** 2)


def reference_rhs(cfg, tables, errors, sign, t, u, theta_in, speed_in, acc_in, torque,
                  step_s=0.0):
    """du/dt by eq. 1 with the prescribed input (angle, speed, acceleration) given.

    ``step_s``: as for :func:`reference_mesh`.
    """
    n = md.N_DOF
    q = np.array(u[:n], dtype=float)
    v = np.array(u[n:], dtype=float)
    q[md.PRESCRIBED_DOF] = theta_in
    v[md.PRESCRIBED_DOF] = speed_in
    m, c, k = md.linear_matrices(cfg)
    f = -c @ v - k @ q
    # housing damping is in C; the bearing function adds it again, so take the Hertz part only
    for name, b in zip(md.BEARING_NAMES, md.BEARING_DOF):
        fx, fy = reference_bearing_force(cfg.bearings, q[b], q[b + 1], q[b + 2], 0.0, 0.0)
        f[b] += fx
        f[b + 1] += fy
    zeta = cfg.simulation.mesh_damping_ratio
    # the kernels read the tables on the grid refine_tables makes (its C1 interpolation is
    # checked against scipy's in test_dyn_mesh_tables_refine.py); this reference reads that grid
    # linearly as eq. 2 does
    tables = refine_tables(tables, cfg.simulation.mesh_table_refinement)
    g1, g2 = reference_mesh(cfg, tables, errors, sign, zeta, q, v, torque, step_s)
    f[3:6] += g1
    f[12:15] += g2
    f[md.OUTPUT_DOF] += sign * torque
    acc = np.linalg.solve(m, f)
    acc[md.PRESCRIBED_DOF] = acc_in
    du = np.concatenate([v, acc])
    # the scale of the rounding: sum of the magnitudes of every contribution
    scale = np.concatenate([np.abs(v), (np.abs(c) @ np.abs(v) + np.abs(k) @ np.abs(q)
                                        + np.abs(f) + abs(torque)) / np.diag(m)])
    return du, scale


# --------------------------------------------------------------------------------------------
# tests: the Numba right-hand side against the reference
# --------------------------------------------------------------------------------------------

import pytest  # noqa: E402

from gear_sim.dynamics import integrator as it  # noqa: E402
from gear_sim.dynamics.stepper import RigStepper  # noqa: E402


def _faulty_errors(cfg):
    z = cfg.gears.n_teeth_1
    m = np.arange(z)
    rng = np.random.default_rng(7)
    e1l = 7e-6 * np.sin(2 * np.pi * np.mod(m - 9, z) / z)
    e2l = -5e-6 * np.sin(2 * np.pi * np.mod(m - 9, z) / z)
    return (e1l, e1l + 1e-6 * rng.standard_normal(z), e2l, e2l + 1e-6 * rng.standard_normal(z))


def perturbed_state(st, cfg, tables, rng, dth, back_contact):
    """The stepper's state turned rigidly by ``dth`` [rad], then perturbed at random.

    Gear 1's angles on by ``dth``, gear 2's and the output's back; the positions perturbed by
    1-3 um / urad and the speeds at random (seeded ``rng``); with ``back_contact`` gear 2
    turned back by the backlash and 60 um more (over ``tables``' base radius) onto its back
    flanks.
    """
    n = md.N_DOF
    u = st.state
    for i in (2, 5, 8):
        u[i] += dth
    for i in (11, 14, 17, 18):
        u[i] -= dth
    pert = np.where(np.arange(n) % 3 == 2, 3e-6, 1e-6) * rng.standard_normal(n)
    pert[md.OUTPUT_DOF] = 3e-6 * rng.standard_normal()
    u[:n] += pert
    u[n:] += np.where(np.arange(n) % 3 == 2, 0.5, 1e-3) * rng.standard_normal(n)
    if back_contact:
        u[14] -= st.model.sign * (cfg.gears.backlash_m * math.cos(cfg.gears.pressure_angle_rad)
                                  + 60e-6) / tables.base_radius_2_m
    return u


CASES = {
    'healthy_ccw_100Nm': (('operating.output_torque_n_m=100',
                           'operating.input_speed_rad_s=104.72'), {}, False),
    'faulty_cw_20Nm': (('operating.output_torque_n_m=20',
                        'faults.gear_1.runout_eccentricity_m=7e-6',
                        'faults.gear_1.runout_angle_rad=4.712',
                        'faults.gear_2.runout_eccentricity_m=4e-6',
                        'faults.gear_2.runout_angle_rad=1.0',
                        'simulation.mesh_damping_ramp_m=3e-6'),
                       dict(gap_rounding_m=4e-6, normal_angle_rad=0.02, k_slope=1e-3,
                            torques=(1.0, 10.0, 100.0, 1000.0)), True),
}


def reference_stepper(case: str, *extra: str):
    """``(cfg, tables, errors, stepper)`` of ``CASES[case]`` (``extra``: more overrides)."""
    overrides, table_kw, faulty = CASES[case]
    cfg = config(*overrides, *extra)
    tables = rectangular_tables(cfg, **table_kw)
    errors = _faulty_errors(cfg) if faulty else zero_errors(cfg)
    return cfg, tables, errors, RigStepper(cfg, mesh_tables=tables, index_errors=errors)


@pytest.mark.parametrize('case', sorted(CASES))
@pytest.mark.parametrize('back_contact', [False, True])
def test_numba_rhs_matches_numpy_reference(case, back_contact):
    cfg, tables, errors, st = reference_stepper(case)
    model, prof, sign = st.model, st.profile, st.model.sign
    torque = cfg.operating.output_torque_n_m
    speed = cfg.operating.input_speed_rad_s
    rng = np.random.default_rng(11)
    checked_contacts = 0
    for trial in range(12):
        # a rigid rotation to another mesh position, then a random perturbation
        u = perturbed_state(st, cfg, tables, rng, trial * 0.37 * tables.pitch_angle_1_rad,
                            back_contact)
        t = 0.013 * trial
        theta_in = prof.angle_t0_rad + speed * t
        du = it.rhs(model, t, u, prof)
        du_ref, scale = reference_rhs(cfg, tables, errors, sign, t, u, theta_in, speed, 0.0,
                                      torque)
        # agreement to 5e-12 of the size of the terms summed for each derivative: a contact
        # within rounding of a table node reads the gap rate of either interval (piecewise
        # constant), and the two computations of its mesh progress round differently; on the
        # 8x refined grid that reaches 1.8e-12 (trial 0; 1e-13 on the tables' own grid)
        err = np.abs(du - du_ref) / np.maximum(scale, 1e-300)
        worst = int(np.argmax(err))
        assert err[worst] <= 5e-12, (worst, du[worst], du_ref[worst], err[worst])
        slots, _ = it.mesh_and_bearing_forces(model, t, u, prof)
        side = slice(model.n_slots, 2 * model.n_slots) if back_contact else slice(0,
                                                                                 model.n_slots)
        checked_contacts += int(np.count_nonzero(slots[side]))
    # the states did exercise the intended flanks (1 or 2 pairs in contact each time)
    assert checked_contacts >= 12


def test_prescribed_ramp_is_smooth_and_integrates_its_speed():
    # ramp 10 -> 30 rad/s over 0.2 s from t0 = 0.1 s, angle 1.0 rad at t0
    prof = md.OperatingProfile(speed_t0_s=0.1, speed_ramp_s=0.2, speed_start_rad_s=10.0,
                               speed_end_rad_s=30.0, angle_t0_rad=1.0, torque_t0_s=0.0,
                               torque_ramp_s=1.0, torque_start_n_m=0.0, torque_end_n_m=0.0)
    t = np.linspace(0.0, 0.5, 50001)
    th, w, a = np.array([it.input_kinematics(x, prof) for x in t]).T
    # speed is the derivative of the angle, acceleration that of the speed (central differences)
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(th, dt)[1:-1], w[1:-1], atol=2e-6)
    np.testing.assert_allclose(np.gradient(w, dt)[2:-2], a[2:-2], atol=0.02)
    assert w[0] == 10.0 and w[-1] == 30.0
    # before the ramp: constant speed backwards from the anchor; after: 30 rad/s from the end
    assert th[0] == pytest.approx(1.0 - 10.0 * 0.1, abs=1e-15)
    assert th[-1] == pytest.approx(1.0 + 0.2 * 20.0 + 30.0 * 0.2, abs=1e-12)
    assert np.max(np.abs(a)) == pytest.approx(1.5 * 20.0 / 0.2, rel=1e-6)   # 6 x (1 - x) peak
