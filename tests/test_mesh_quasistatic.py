"""Quasi-static mesh sweeps: periodicity, symmetry, fault signatures, ISO ranges, tables, CLI."""
from __future__ import annotations

import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from gear_sim.faults import tooth_index_errors
from gear_sim.mesh.geometry import pair_geometry
from gear_sim.mesh.tables import MeshTables
from gear_sim.params import load_config
from gear_sim.mesh.quasistatic import build_mesh_tables, solve_quasistatic

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC_PATH = os.pathsep.join(str(ROOT / 'src' / p) for p in ('gear_sim', 'gear_rig'))
BASE = ROOT / 'config' / 'table1_rig.yaml'
INDEX = ROOT / 'config' / 'scenarios' / 'index_error_gear1.yaml'
RUNOUT = ROOT / 'config' / 'scenarios' / 'runout_gear1.yaml'
# The paper's quasi-static runs turn gear 1 counter-clockwise (section 3).
CCW = ['operating.input_speed_rad_s=100.0']
PPM = 64


@pytest.fixture(scope='module')
def healthy():
    return solve_quasistatic(load_config(BASE, CCW), 10.0, positions_per_mesh_cycle=PPM)


@pytest.fixture(scope='module')
def index():
    return solve_quasistatic(load_config(INDEX, CCW), 10.0, positions_per_mesh_cycle=PPM)


@pytest.fixture(scope='module')
def runout():
    return solve_quasistatic(load_config(RUNOUT, CCW), 10.0, positions_per_mesh_cycle=PPM)


@pytest.fixture(scope='module')
def pg():
    return pair_geometry(load_config(BASE).gears)


def _harmonic_fit(theta, y):
    a = np.stack([np.ones_like(theta), np.cos(theta), np.sin(theta)], 1)
    c, *_ = np.linalg.lstsq(a, y, rcond=None)
    return c, y - a @ c


def test_equilibrium_and_shapes(healthy, pg):
    n = 28 * PPM
    assert healthy.lte_rad.shape == (n,)
    assert healthy.contact_forces_n.shape[0] == n
    # with involute contacts only, the normals are tangent to both base circles and the input
    # torque is Z1/Z2 times the output torque (equal gears: the same); a tilted tip-rounding
    # contact changes the instantaneous ratio and with it the input torque
    inv = np.all((healthy.contact_kind <= 0) | (healthy.contact_forces_n == 0), axis=1)
    assert inv.sum() > n // 2
    assert healthy.input_torque_n_m[inv] == pytest.approx(np.full(inv.sum(), 10.0), rel=1e-9)
    assert np.all(np.abs(healthy.input_torque_n_m[~inv] - 10.0) < 0.05)
    assert healthy.lte_loa_m == pytest.approx(pg.gear_1.base_radius_m * healthy.lte_rad,
                                              rel=1e-15)
    assert np.all(healthy.back_contact_forces_n == 0.0)       # backlash stays open
    assert healthy.load_sharing_ratio.sum(axis=1) == pytest.approx(np.ones(n), rel=1e-12)


def test_healthy_repeats_every_base_pitch(healthy):
    # One angular pitch of gear 1 = one base pitch along the line of action.
    lte = healthy.lte_rad.reshape(28, PPM)
    # identical to rounding (the kernel sees angles that differ by whole pitches)
    assert np.max(np.abs(lte - lte[0])) < 1e-9 * np.max(np.abs(lte))
    pa = healthy.pressure_angle_rad.reshape(28, PPM)
    assert np.max(np.abs(pa - pa[0])) < 1e-10
    k = healthy.mesh_stiffness_n_per_m.reshape(28, PPM)
    assert np.max(np.abs(k - k[0])) < 1e-9 * np.max(k)


def test_healthy_load_sharing_is_symmetric():
    # Equal gears: the force of a pair at mesh progress +psi equals that at -psi (approach and
    # recess are mirror images) wherever only involute contacts carry load. (Where a tip
    # rounding is loaded the mirror is not exact: its normal is tangent to one base circle
    # only, and gear 1 is the driver, so the roles of the two gears differ.)
    # Pair 0 sits in column 0, pair 1 in column 1.
    r = solve_quasistatic(load_config(BASE, CCW), 20.0, positions_per_mesh_cycle=PPM,
                          n_mesh_cycles=2, with_errors=False)
    f = r.contact_forces_n
    inv = np.all((r.contact_kind <= 0) | (f == 0), axis=1)
    i = np.arange(0, PPM + 1)
    both = inv[i] & inv[PPM - i]
    assert both.sum() > PPM // 2
    # Not bit-exact: gear 1 (not gear 2) is turned by the LTE, which moves the contact along
    # the flanks by rb1 LTE ~ 3 um at 20 N m; over a ~15 mm path along which the compliance
    # changes by ~50 % that is ~1e-4 relative.
    assert f[i[both], 0] == pytest.approx(f[PPM - i[both], 1], rel=1e-3, abs=1e-3)
    # and the asymmetry vanishes with the load (the shift scales with the LTE)
    r0 = solve_quasistatic(load_config(BASE, CCW), 0.5, positions_per_mesh_cycle=PPM,
                           n_mesh_cycles=2, with_errors=False)
    g = r0.contact_forces_n
    inv0 = np.all((r0.contact_kind <= 0) | (g == 0), axis=1)
    b0 = inv0[i] & inv0[PPM - i]
    assert g[i[b0], 0] == pytest.approx(g[PPM - i[b0], 1], rel=1e-4, abs=1e-4)


def test_directions_are_mirror_images():
    ccw = solve_quasistatic(load_config(BASE, CCW), 30.0, n_mesh_cycles=2)
    cw = solve_quasistatic(load_config(BASE), 30.0, n_mesh_cycles=2)
    assert cw.direction == -1 and ccw.direction == 1
    assert cw.lte_rad == pytest.approx(ccw.lte_rad, rel=1e-10)
    assert cw.pressure_angle_rad == pytest.approx(ccw.pressure_angle_rad, rel=1e-10)


def test_iso_6336_stiffness_ranges(pg):
    # ISO 6336-1 for solid steel spur gears: single-pair stiffness c' about 14 N/(mm um) and
    # mesh stiffness c_gamma = c' (0.75 eps + 0.25) about 20 N/(mm um), per mm face width.
    # Accepted: within -30 % / +40 % of these (ISO method B itself is an approximation; PE-method
    # results in the literature lie within this band).
    r = solve_quasistatic(load_config(BASE, CCW), 50.0, n_mesh_cycles=1)
    b_mm = 6.35
    k = r.mesh_secant_stiffness_n_per_m * 1e-6 / b_mm    # N/um per mm of face width
    single = (r.contact_forces_n > 0).sum(axis=1) == 1
    c_single = float(np.max(k[single]))
    c_gamma = float(np.mean(k))
    assert 0.7 * 14 < c_single < 1.4 * 14
    assert 0.7 * 20 < c_gamma < 1.4 * 20
    assert c_gamma > c_single


def test_stiffness_rises_with_torque():
    # Hertzian (Weber-Banaschek) nonlinearity: the mesh stiffens with load.
    k = [solve_quasistatic(load_config(BASE, CCW), t, n_mesh_cycles=1)
         .mesh_secant_stiffness_n_per_m.mean() for t in (10.0, 100.0)]
    assert k[1] > 1.05 * k[0]


def test_index_error_step_signature(healthy, index, pg):
    # In the single-contact zone the pair alone carries the load at the same deflection, so the
    # LTE changes exactly by the pair's index error: a displacement e of gear 1's loaded (left)
    # flank counter-clockwise brings the contact forward by e / r1 (rad) -> LTE - e / r1.
    left, _ = tooth_index_errors(load_config(INDEX).faults.gear_1, 28)
    r1 = pg.gear_1.pitch_radius_m
    one_h = (healthy.contact_forces_n > 0).sum(1) == 1
    one_i = (index.contact_forces_n > 0).sum(1) == 1
    col_h = np.argmax(healthy.contact_forces_n, 1)
    col_i = np.argmax(index.contact_forces_n, 1)
    both = one_h & one_i & (col_h == col_i)
    assert both.sum() > 28 * 10
    tooth = index.contact_gear1_tooth[np.arange(index.lte_rad.size), col_i]
    diff = index.lte_rad - healthy.lte_rad
    expected = -left[tooth - 1] / r1
    assert diff[both] == pytest.approx(expected[both], abs=1e-12)
    # step-like: constant within each tooth's single-contact zone, different between teeth
    steps = {int(t): diff[both & (tooth == t)] for t in np.unique(tooth[both])}
    assert all(np.ptp(v) < 1e-12 for v in steps.values())
    # one sine harmonic: sin(m theta_p) takes 15 distinct values over 28 teeth
    assert len({round(float(v[0]) * 1e9, 3) for v in steps.values()}) >= 14


def test_index_error_repeats_every_revolution():
    cfg = load_config(INDEX, CCW)
    r = solve_quasistatic(cfg, 10.0, positions_per_mesh_cycle=16, n_mesh_cycles=28 + 3)
    n_rev = 28 * 16
    assert r.lte_rad[n_rev:] == pytest.approx(r.lte_rad[:3 * 16], rel=1e-9, abs=1e-15)


def test_index_error_makes_load_sharing_asymmetric(healthy, index, runout):
    d_index = np.max(np.abs(index.load_sharing_ratio - healthy.load_sharing_ratio))
    d_runout = np.max(np.abs(runout.load_sharing_ratio - healthy.load_sharing_ratio))
    # index: a tooth ahead of its neighbour takes more of the load in the double-contact zone;
    # run-out: the load sharing stays (only the contact ratio moves by ~e sin(a)/p_b).
    assert d_index > 0.05
    assert d_runout < 0.03
    assert d_index > 3 * d_runout


def test_runout_smooth_once_per_turn_lte(healthy, runout, pg):
    # Eq. 4 moves gear 1's centre by e (cos, sin)(theta + theta_e); its component along the line
    # of action d = (sin a, cos a) closes the mesh, so LTE_loa changes by
    # -e sin(theta + theta_e + a): a smooth once-per-turn sinusoid of amplitude e.
    e, th_e = 7e-6, math.radians(270)
    a = pg.operating_pressure_angle_rad
    th = runout.input_angle_rad
    diff = runout.lte_loa_m - healthy.lte_loa_m
    c, res = _harmonic_fit(th, diff)
    assert math.hypot(c[1], c[2]) == pytest.approx(e, rel=0.01)
    assert math.atan2(c[2], c[1]) == pytest.approx(
        math.atan2(-e * math.cos(th_e + a), -e * math.sin(th_e + a)), abs=math.radians(0.5))
    # smooth: what is left after one harmonic is below 1 % of e in RMS
    assert np.std(res) < 0.01 * e


def test_runout_pressure_angle_swing(runout, pg):
    # Where only involute contacts are loaded, the force is along the actual line of action:
    # alpha = alpha_w - (e / (a sin(alpha_w))) cos(theta + theta_e + alpha_w) to first order
    # in e / a (change of centre distance and rotation of the centre line).
    e, th_e = 7e-6, math.radians(270)
    a_w = pg.operating_pressure_angle_rad
    inv = np.all((runout.contact_kind <= 0) | (runout.contact_forces_n == 0), axis=1)
    th = runout.input_angle_rad[inv]
    expected = a_w - e / (pg.centre_distance_m * math.sin(a_w)) * np.cos(th + th_e + a_w)
    # neglected second-order terms ~ (e/a)^2 / sin(a)^2 ~ 5e-8 rad (0.1 % of the 2.3e-4 swing)
    assert runout.pressure_angle_rad[inv] == pytest.approx(expected, abs=2e-7)


def test_tip_rounding_contacts_are_pressure_angle_spikes(healthy, pg):
    a_w = pg.operating_pressure_angle_rad
    loaded_tip = np.any((healthy.contact_kind >= 1) & (healthy.contact_forces_n > 0), axis=1)
    dev = np.abs(healthy.pressure_angle_rad - a_w)
    assert loaded_tip.sum() > 28            # at least once per mesh cycle at 10 N m
    assert np.all(dev[~loaded_tip] < 1e-12)
    assert np.min(dev[loaded_tip]) > math.radians(0.01)
    # tip contacts tilt the normal away from the line of action
    tilt = np.abs(healthy.contact_normal_angle_rad[(healthy.contact_kind >= 1)
                                                   & (healthy.contact_forces_n > 0)])
    assert np.min(tilt) > math.radians(0.05)


def test_mesh_tables_reproduce_quasistatic_forces(pg):
    cfg = load_config(BASE)
    mt = build_mesh_tables(cfg, [0.0, 20.0, 100.0], n_roll=257)
    assert isinstance(mt, MeshTables)
    tp = mt.pitch_angle_1_rad
    # zero gap on the involute, positive on the tip rounding, backlash on the back flanks
    psi = mt.pair_roll_rad
    inv_zone = np.abs(psi) < 0.3 * tp
    assert np.max(np.abs(mt.drive_gap_m[inv_zone])) < 1e-10
    fin = np.isfinite(mt.drive_gap_m)
    assert np.all(mt.drive_gap_m[fin] > -1e-10)
    back_mid = np.abs(psi - 0.5 * tp) < 0.2 * tp
    assert mt.back_gap_m[back_mid] == pytest.approx(pg.normal_backlash_m, rel=1e-9)
    # tables cover the whole engagement: no contact at both ends
    assert not np.isfinite(mt.drive_gap_m[0]) and not np.isfinite(mt.drive_gap_m[-1])
    # the dynamics' force law, stiffness * (rb1 LTE - gap), gives back the quasi-static forces
    r = solve_quasistatic(load_config(BASE, CCW), 20.0, positions_per_mesh_cycle=32,
                          n_mesh_cycles=1, with_errors=False)
    for p in range(0, 32, 3):
        lte = r.lte_loa_m[p]
        for c, n in ((0, 0), (1, 1), (r.contact_forces_n.shape[1] - 1, -1)):
            f = r.contact_forces_n[p, c]
            if f <= 0 or r.contact_kind[p, c] != 0:
                continue
            ps = r.input_angle_rad[p] - n * tp
            k = np.interp(ps, psi, mt.drive_stiffness_n_per_m[1])
            g = np.interp(ps, psi, mt.drive_gap_m)
            assert k * (lte - g) == pytest.approx(f, rel=0.01)


def test_cli_writes_npz_and_figures(tmp_path):
    out = tmp_path / 'qs.npz'
    cmd = [sys.executable, '-m', 'gear_sim.cli.main', 'quasistatic', str(INDEX), '--torque', '10',
           '--torque', '100', '--positions-per-mesh-cycle', '16', '--output', str(out),
           '--plot', str(tmp_path / 'figs')]
    env = {'PYTHONPATH': SRC_PATH, 'PATH': '/usr/bin:/bin',
           'MPLBACKEND': 'Agg'}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    d = np.load(out)
    n = 28 * 16
    for key in ('input_angle_rad', 'lte_rad', 'contact_forces_n', 'load_sharing_ratio',
                'pressure_angle_rad', 'mesh_stiffness_n_per_m', 'contact_ratio'):
        assert key in d.files
    assert d['lte_rad'].shape == (2, n)
    assert d['contact_forces_n'].shape[:2] == (2, n)
    assert float(d['contact_ratio']) == pytest.approx(1.638, abs=1e-3)
    figs = sorted(p.name for p in (tmp_path / 'figs').glob('*.png'))
    assert len(figs) == 6 and all((tmp_path / 'figs' / f).stat().st_size > 10000 for f in figs)
    bad = subprocess.run(cmd[:5] + ['--set', 'gears.n_teeth_1=9', '--output', str(out)],
                         capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode == 2 and 'gears.n_teeth_1' in bad.stderr


def test_core_does_not_import_rclpy():
    code = ('import sys, gear_sim.mesh.quasistatic, gear_sim.cli.quasistatic; '
            'sys.exit("rclpy" in sys.modules)')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env={'PYTHONPATH': SRC_PATH, 'PATH': '/usr/bin'})
    assert proc.returncode == 0, proc.stderr


def test_clockwise_loads_right_flanks_with_the_right_sign(pg):
    # Gear 1 clockwise: the right flanks lead and carry the load. A right flank displaced
    # counter-clockwise (positive error) moves back from its mate, so the LTE grows by e / r1
    # while that tooth alone carries the load; errors on the (unloaded) left flanks do nothing.
    table = [0.0] * 28
    table[4] = 5e-6
    base = solve_quasistatic(load_config(BASE), 10.0, positions_per_mesh_cycle=16)
    right = solve_quasistatic(load_config(BASE, [f'faults.gear_1.index_error_right_table_m='
                                                 f'{table}']), 10.0, positions_per_mesh_cycle=16)
    left = solve_quasistatic(load_config(BASE, [f'faults.gear_1.index_error_left_table_m='
                                                f'{table}']), 10.0, positions_per_mesh_cycle=16)
    assert left.lte_rad == pytest.approx(base.lte_rad, rel=1e-12, abs=1e-18)
    rows = np.arange(base.lte_rad.size)
    col = np.argmax(right.contact_forces_n, 1)
    single = ((right.contact_forces_n > 0).sum(1) == 1) & ((base.contact_forces_n > 0).sum(1)
                                                            == 1)
    tooth5 = single & (right.contact_gear1_tooth[rows, col] == 5)
    assert tooth5.sum() >= 3
    diff = right.lte_rad - base.lte_rad
    assert diff[tooth5] == pytest.approx(5e-6 / pg.gear_1.pitch_radius_m, rel=1e-9)
    others = single & (right.contact_gear1_tooth[rows, col] != 5)
    assert np.max(np.abs(diff[others])) < 1e-15


def test_unequal_pair_hunting_period():
    # 28:35 teeth: the same pair meets again after lcm = 140 mesh cycles (5 turns of gear 1).
    # Healthy results still repeat every pitch; the input torque is Z1/Z2 of the output torque
    # wherever only involutes are loaded; an index error on gear 2 repeats only over the hunting
    # period, not after one turn of gear 1.
    over = CCW + ['gears.n_teeth_2=35']
    ppm = 8
    h = solve_quasistatic(load_config(BASE, over), 20.0, positions_per_mesh_cycle=ppm)
    assert h.lte_rad.size == 140 * ppm
    lte = h.lte_rad.reshape(140, ppm)
    assert np.max(np.abs(lte - lte[0])) < 1e-9 * np.max(lte)
    inv = np.all((h.contact_kind <= 0) | (h.contact_forces_n == 0), axis=1)
    assert h.input_torque_n_m[inv] == pytest.approx(np.full(inv.sum(), 20.0 * 28 / 35),
                                                    rel=1e-9)
    f = solve_quasistatic(load_config(BASE, over + ['faults.gear_2.index_error_amplitudes_m='
                                                    '[5.0e-6]']), 20.0,
                          positions_per_mesh_cycle=ppm, n_mesh_cycles=140 + 28)
    turn = 28 * ppm
    hunt = 140 * ppm
    # angles after 5 turns carry ~1e-15 rad of rounding
    assert f.lte_rad[hunt:] == pytest.approx(f.lte_rad[:turn], rel=1e-9, abs=1e-13)
    assert np.max(np.abs(f.lte_rad[turn:2 * turn] - f.lte_rad[:turn])) > 1e-7
