"""Mesh model building blocks: generated geometry, contacts, compliance, errors, load sharing."""
from __future__ import annotations

import dataclasses
import itertools
import math
import pathlib

import numpy as np
import pytest
from gear_sim.mesh.compliance import (
    _deflection,
    _force_from_overlap,
    _tooth_compliance,
    hertz_deflection,
    hertz_log_coefficient,
)
from gear_sim.mesh.contacts import _point_to_flank, pair_contact
from gear_sim.faults import runout_centre_offset, tooth_index_errors
from gear_sim.mesh.geometry import generate_half_profile, involute_function, pair_geometry
from gear_sim.mesh.load_sharing import solve_load_sharing
from gear_sim.params import ConfigError, load_config
from scipy.optimize import brentq

ROOT = pathlib.Path(__file__).resolve().parents[1]
BASE = ROOT / 'config' / 'table1_rig.yaml'


@pytest.fixture(scope='module')
def cfg():
    return load_config(BASE)


@pytest.fixture(scope='module')
def pg(cfg):
    return pair_geometry(cfg.gears)


# ----------------------------------------------------------------------------- geometry

def test_generated_involute_matches_closed_form(cfg):
    # Envelope of the straight rack flank vs. omega(R) = pi/(2z) + inv(a) - inv(a_R)
    # (Litvin & Fuentes 2004); both in double precision, so agreement to ~1e-13 rad.
    a = cfg.gears.pressure_angle_rad
    for z, x in ((28, 0.0), (19, 0.4), (40, -0.3)):
        gp = dataclasses.replace(cfg.gears, n_teeth_1=z, profile_shift_1=x)
        _, _, r, w = generate_half_profile(gp, z, x)
        rb = 0.5 * z * gp.module_m * math.cos(a)
        psi_b = (math.pi / 2 + 2 * x * math.tan(a)) / z + involute_function(a)
        closed = psi_b - involute_function(np.arccos(rb / r))
        assert np.max(np.abs(w - closed)) < 1e-12


def test_fillet_joins_root_circle_and_involute(pg):
    g = pg.gear_1
    r, w = g.profile_radius_m, g.profile_angle_rad
    # starts on the root circle, at the root half angle
    assert r[0] == pytest.approx(g.root_radius_m, rel=1e-12)
    assert w[0] == pytest.approx(g.root_half_angle_rad, rel=1e-12)
    # reaches the form circle exactly where the closed-form involute starts
    i = int(np.argmin(np.abs(r - g.form_radius_m)))
    assert r[i] == pytest.approx(g.form_radius_m, rel=1e-12)
    assert w[i] == pytest.approx(float(g.involute_half_angle_rad(g.form_radius_m)), abs=1e-12)
    # the half profile is single valued along the centreline (needed by the beam integrals)
    assert np.all(np.diff(r * np.cos(w)) > 0)
    # the tooth gets thinner from root to tip above the fillet
    x = r * np.sin(w)
    assert np.all(np.diff(x[i:]) < 1e-15)


def test_pair_identities(cfg, pg):
    gp = cfg.gears
    m, a = gp.module_m, gp.pressure_angle_rad
    assert pg.base_pitch_m == pytest.approx(math.pi * m * math.cos(a), rel=1e-14)
    assert pg.centre_distance_m == pytest.approx(0.5 * (gp.n_teeth_1 + gp.n_teeth_2) * m,
                                                 rel=1e-14)
    # ISO 21771 transverse contact ratio from the tip circles; Table 1 pair about 1.64
    rb, ra = pg.gear_1.base_radius_m, pg.gear_1.tip_radius_m
    eps = (2 * math.sqrt(ra ** 2 - rb ** 2) - pg.centre_distance_m * math.sin(a)) / (
        math.pi * m * math.cos(a))
    assert pg.contact_ratio == pytest.approx(eps, rel=1e-12)
    assert 1.55 < pg.contact_ratio < 1.70
    # tip rounding shortens the involute action
    assert pg.involute_contact_ratio < pg.contact_ratio
    # thickness: s = m (pi/2 + 2 x tan a) minus half the backlash on the pitch circle
    s = m * math.pi / 2 - 0.5 * gp.backlash_m
    assert pg.gear_1.reference_thickness_m == pytest.approx(s, rel=1e-12)
    assert pg.normal_backlash_m == pytest.approx(gp.backlash_m * math.cos(a), rel=1e-12)


@pytest.mark.parametrize('x1, x2', [(0.3, 0.1), (0.5, -0.2), (0.0, 0.0)])
def test_profile_shift_zero_backlash_centre_distance(cfg, x1, x2):
    # With zero backlash the operating thicknesses fill the operating circular pitch exactly
    # (definition of the zero-backlash centre distance, ISO 21771 eq. for inv(alpha_w)).
    gp = dataclasses.replace(cfg.gears, n_teeth_1=24, n_teeth_2=37, profile_shift_1=x1,
                             profile_shift_2=x2, backlash_m=0.0)
    pg = pair_geometry(gp)
    rw1 = pg.gear_1.operating_pitch_radius_m
    pitch_w = 2 * math.pi * rw1 / gp.n_teeth_1
    assert pg.gear_1.operating_thickness_m + pg.gear_2.operating_thickness_m == pytest.approx(
        pitch_w, rel=1e-12)
    s_ref = gp.module_m * (math.pi / 2 + 2 * x1 * math.tan(gp.pressure_angle_rad))
    assert pg.gear_1.reference_thickness_m == pytest.approx(s_ref, rel=1e-12)


@pytest.mark.parametrize('overrides, key', [
    ({'n_teeth_1': 10}, 'gears.n_teeth_1'),                          # undercut
    ({'n_teeth_1': 12, 'profile_shift_1': 1.0, 'shaft_radius_m': 0.01},
     'gears.profile_shift_1'),                                       # pointed
    ({'rack_dedendum_per_module': 0.5}, 'contact ratio'),            # epsilon < 1
    ({'rack_addendum_per_module': 0.9, 'rack_dedendum_per_module': 1.25,
      'rack_tip_radius_per_module': 0.4}, 'interference'),
    ({'rack_tip_radius_per_module': 0.5, 'rack_addendum_per_module': 2.0,
      'n_teeth_1': 60, 'n_teeth_2': 60}, 'gears.rack_tip_radius_per_module'),
    ({'shaft_radius_m': 0.045}, 'gears.shaft_radius_m'),
])
def test_bad_geometry_is_a_clear_error(cfg, overrides, key):
    gp = dataclasses.replace(cfg.gears, **overrides)
    with pytest.raises(ConfigError, match=key):
        pair_geometry(gp)


# ----------------------------------------------------------------------------- contacts

def test_point_to_flank_against_dense_involute(pg):
    # Independent check: the distance to a densely sampled involute (brute-force nearest point)
    # equals |d| of the closed-form normal distance (sampling error ~ (ds)^2 / (2 rho)).
    g = pg.gear_1
    rb, psi_b = g.base_radius_m, g.base_half_angle_rad
    roll = np.linspace(0.0, 0.03, 200001)
    t = roll / rb
    for side in (1.0, -1.0):
        # flank in world coordinates, tooth centreline at 0.3 rad
        theta_c = 0.3
        ang0 = theta_c + side * psi_b
        phi = ang0 - side * t   # base-circle tangent point of the string end
        pts = rb * np.stack([np.cos(phi) - side * t * np.sin(phi),
                             np.sin(phi) + side * t * np.cos(phi)], 1)
        rng = np.random.default_rng(3)
        for _ in range(20):
            rad = rng.uniform(g.form_radius_m, g.tip_radius_m)
            # near the flank (within ~0.5 mm), where the normal foot is the nearest point
            ang = theta_c + side * (float(g.involute_half_angle_rad(rad))
                                    + rng.uniform(-0.01, 0.01))
            p = rad * np.array([math.cos(ang), math.sin(ang)])
            d, nx, ny, roll_f = _point_to_flank(p[0], p[1], 0.0, 0.0, rb, theta_c, psi_b, side)
            dist = np.min(np.hypot(*(pts - p).T))
            assert abs(abs(d) - dist) < 1e-9
            foot = p - d * np.array([nx, ny])
            # the foot lies on the sampled curve to within half the sample spacing (7.5e-8 m)
            assert np.min(np.hypot(*(pts - foot).T)) < 1e-7
            assert roll_f == pytest.approx(math.sqrt(foot @ foot - rb ** 2), abs=1e-12)


def test_involute_contact_identities(pg):
    # At the reference position the loaded flanks touch at the pitch point (zero separation);
    # turning gear 1 by delta closes them by exactly rb1 delta (involute property), and moving
    # gear 2 away along the line of centres by da opens them by da sin(alpha_w).
    g1, g2 = pg.gear_1, pg.gear_2
    a = pg.centre_distance_m
    t1 = -float(g1.involute_half_angle_rad(g1.operating_pitch_radius_m))
    t2 = math.pi - float(g2.involute_half_angle_rad(g2.operating_pitch_radius_m))
    c = pair_contact((0, 0), (a, 0), t1, t2, g1, g2, 1)
    assert c['kind'] == 0
    assert abs(c['gap_m']) < 1e-15
    assert c['point_m'] == pytest.approx([g1.operating_pitch_radius_m, 0.0], abs=1e-12)
    alpha = pg.operating_pressure_angle_rad
    assert c['normal'] == pytest.approx([math.sin(alpha), math.cos(alpha)], abs=1e-14)
    for delta in (1e-5, -3e-5):
        c = pair_contact((0, 0), (a, 0), t1 + delta, t2, g1, g2, 1)
        assert c['gap_m'] == pytest.approx(-g1.base_radius_m * delta, rel=1e-9)
    da = 5e-6
    c = pair_contact((0, 0), (a + da, 0), t1, t2, g1, g2, 1)
    # exact: the line of action turns; first order: da sin(alpha_w)
    assert c['gap_m'] == pytest.approx(da * math.sin(alpha), rel=1e-3)
    # back flanks: the backlash along the line of action
    c = pair_contact((0, 0), (a, 0), t1, t2 + g2.pitch_angle_rad, g1, g2, -1)
    assert c['gap_m'] == pytest.approx(pg.normal_backlash_m, rel=1e-9)


# ----------------------------------------------------------------------------- compliance

def test_beam_integrals_against_uniform_cantilever():
    # For a constant-thickness beam the tabulated integrals must give the textbook cantilever:
    # F L^3 / (3 E I) + 1.2 F L / (G A) (foundation switched off).
    e_mod, nu, w, h, length = 2.1e11, 0.3, 6e-3, 2e-3, 8e-3
    g_mod = e_mod / (2 * (1 + nu))
    eta = np.linspace(0.0, 10e-3, 4001)
    inv_i = np.full_like(eta, 12 / (w * (2 * h) ** 3))
    mom = np.stack([np.concatenate([[0], np.cumsum(0.5 * np.diff(eta) * (
        (eta[1:] ** k + eta[:-1] ** k) * inv_i[0]))]) for k in range(3)])
    area = eta / (2 * h * w)
    scal = np.array([0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 0.0, e_mod, g_mod, w, eta[1]])
    c = _tooth_compliance(scal, mom, area, length, 0.0, 1.0, 0.0)
    inertia = w * (2 * h) ** 3 / 12
    expected = length ** 3 / (3 * e_mod * inertia) + 1.2 * length / (g_mod * 2 * h * w)
    # trapezoidal integration of y^2 on 4001 points: relative error ~1e-7
    assert c == pytest.approx(expected, rel=1e-6)
    # pure axial load: L / (E A)
    c = _tooth_compliance(scal, mom, area, length, 0.0, 1e-12, 1.0)
    assert c == pytest.approx(length / (e_mod * 2 * h * w), rel=1e-6)


def test_weber_banaschek_inversion_round_trip(cfg):
    gp = cfg.gears
    kw = dict(youngs_modulus_pa=gp.youngs_modulus_pa, poisson_ratio=gp.poisson_ratio,
              face_width_m=gp.face_width_m, radius_eq_m=7.6e-3, depth_1_m=2.4e-3,
              depth_2_m=2.4e-3)
    c_log = hertz_log_coefficient(gp.youngs_modulus_pa, gp.poisson_ratio, gp.face_width_m)
    c_glob = 1e-8
    for force in (1.0, 50.0, 480.0, 5000.0):
        u = c_glob * force + float(hertz_deflection(force, **kw))
        # the deflection law used by the kernels: F (C - c_log ln F)
        c_const = c_glob + (u - c_glob * force) / force + c_log * math.log(force)
        assert _deflection(force, c_const, c_log) == pytest.approx(u, rel=1e-12)
        f_back, slope = _force_from_overlap(u, c_const, c_log)
        assert f_back == pytest.approx(force, rel=1e-10)
        h = 1e-6 * force
        du = _deflection(force + h, c_const, c_log) - _deflection(force - h, c_const, c_log)
        assert slope == pytest.approx(2 * h / du, rel=1e-6)
    # nonlinear: the secant stiffness rises with load
    k = [f / (c_glob * f + float(hertz_deflection(f, **kw))) for f in (10.0, 100.0, 1000.0)]
    assert k[0] < k[1] < k[2]


# ----------------------------------------------------------------------------- errors

def test_index_errors_eq3(cfg):
    f = dataclasses.replace(cfg.faults.gear_1, index_error_amplitudes_m=(7e-6, 1e-6),
                            index_error_reference_tooth=10, index_error_phase_rad=0.0)
    left, right = tooth_index_errors(f, 28)
    tp = 2 * math.pi / 28
    for k in (1, 10, 11, 27, 28):
        m = (k - 10) % 28
        expected = 7e-6 * math.sin(m * tp) + 1e-6 * math.sin(2 * m * tp)
        assert left[k - 1] == pytest.approx(expected, abs=1e-18)
    assert left[9] == 0.0 and np.array_equal(left, right)
    # phase of -pi (the paper's gear 2): the mirror image, reference tooth still zero
    g = dataclasses.replace(f, index_error_amplitudes_m=(5e-6,), index_error_phase_rad=-math.pi)
    left2, _ = tooth_index_errors(g, 28)
    m = np.mod(np.arange(1, 29) - 10, 28)
    assert left2 == pytest.approx(-5e-6 * np.sin(m * tp), abs=1e-18)
    # per-tooth tables add to one flank only
    table = tuple(1e-6 * (i % 3) for i in range(28))
    h = dataclasses.replace(f, index_error_left_table_m=table)
    lt, rt = tooth_index_errors(h, 28)
    assert lt - rt == pytest.approx(np.asarray(table), abs=1e-18)
    with pytest.raises(ConfigError, match='index_error_right_table_m'):
        tooth_index_errors(dataclasses.replace(f, index_error_right_table_m=(1e-6,) * 5), 28)


def test_runout_eq4(cfg):
    f = dataclasses.replace(cfg.faults.gear_1, runout_eccentricity_m=7e-6,
                            runout_angle_rad=math.radians(270))
    dx, dy = runout_centre_offset(f, 0.0)
    assert (dx, dy) == pytest.approx((0.0, -7e-6), abs=1e-20)
    dx, dy = runout_centre_offset(f, np.array([0.0, math.pi / 2]))
    assert dx == pytest.approx([0.0, 7e-6], abs=1e-20)


# ----------------------------------------------------------------------------- load sharing

def _brute_force(gaps, lev1, lev2, cconst, c_log, torque):
    """Enumerate active sets; solve each set's equalities with nested brentq root finders.

    For an active set S every contact in S is closed (F > 0), so the rotation must exceed
    max_S g / lever_1, and the forces follow from the deflection law by bracketing; a set is a
    solution when the torque balance has a root there and every contact outside S stays open.
    This is independent of the Newton iterations and of the active-set-free logic of the solver.
    """
    n = len(gaps)
    found = []

    def force(overlap, j):
        return brentq(lambda lf: math.exp(lf) * (cconst[j] - c_log * lf) - overlap,
                      -60.0, 25.0, xtol=1e-15)

    for r in range(1, n + 1):
        for act in itertools.combinations(range(n), r):
            lo = max(gaps[j] / lev1[j] for j in act) * (1 + 1e-15) + 1e-18

            def balance(delta, act=act):
                return sum(lev2[j] * math.exp(force(lev1[j] * delta - gaps[j], j))
                           for j in act) - torque

            hi = lo + 1e-9
            while balance(hi) < 0:
                hi = lo + 2 * (hi - lo)
            if balance(lo) > 0:
                continue
            delta = brentq(balance, lo, hi, xtol=1e-18, rtol=1e-15)
            if all(lev1[j] * delta - gaps[j] <= 0 for j in range(n) if j not in act):
                forces = np.zeros(n)
                for j in act:
                    forces[j] = math.exp(force(lev1[j] * delta - gaps[j], j))
                found.append((delta, forces))
    return found


def test_load_sharing_matches_brute_force_active_sets():
    rng = np.random.default_rng(20240607)
    c_log = 5.0e-13
    for _ in range(25):
        n = int(rng.integers(2, 5))
        gaps = rng.uniform(-2e-6, 12e-6, n)
        lev1 = rng.uniform(0.040, 0.043, n)
        lev2 = rng.uniform(0.040, 0.043, n)
        cconst = rng.uniform(8e-9, 2e-8, n) + 14 * c_log
        torque = float(rng.uniform(5.0, 150.0))
        sol = solve_load_sharing(gaps, lev1, lev2, cconst, c_log, torque)
        ref = _brute_force(gaps, lev1, lev2, cconst, c_log, torque)
        assert len(ref) >= 1
        # the solution is unique: every brute-force solution coincides with ours
        for delta, forces in ref:
            assert sol.rotation_rad == pytest.approx(delta, rel=1e-9, abs=1e-15)
            assert sol.forces_n == pytest.approx(forces, rel=1e-7, abs=1e-6)
        # equilibrium and complementarity
        assert float(lev2 @ sol.forces_n) == pytest.approx(torque, rel=1e-10)
        overlap = lev1 * sol.rotation_rad - gaps
        assert np.all(sol.forces_n[overlap <= 0] == 0.0)
        assert np.all(sol.forces_n[overlap > 0] > 0.0)


def test_load_sharing_root_with_bisection_reference():
    # Single contact: the rotation must solve lever2 F(lever1 delta - g) = T (brentq reference).
    gaps, lev1, lev2, cc, c_log = [3e-6], [0.0418], [0.0418], [1.5e-8], 5e-13
    torque = 20.0
    sol = solve_load_sharing(gaps, lev1, lev2, cc, c_log, torque)

    def residual(delta):
        e = lev1[0] * delta - gaps[0]
        f = brentq(lambda f: f * (cc[0] - c_log * math.log(f)) - e, 1e-9, 1e7, xtol=1e-14)
        return lev2[0] * f - torque

    ref = brentq(residual, gaps[0] / lev1[0] + 1e-12, 1e-2, xtol=1e-16)
    assert sol.rotation_rad == pytest.approx(ref, rel=1e-10)
