"""Tilt of the dynamic mesh force at tip-rounding contacts, both flank sides, both directions.

The mesh tables store each contact normal as its counter-clockwise angle from the nominal line
of action of its side, in the counter-clockwise solving frame of :mod:`gear_sim.mesh.quasistatic`
(``drive_normal_angle_rad``, ``back_normal_angle_rad``). In a counter-clockwise run the dynamic
force on gear 2 must therefore be that line of action turned by the tabulated angle; in a
clockwise run (the mirror image) by minus it. One contact is isolated by leaving only its part
of the gap table finite, and loaded 1 um into overlap.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gear_sim.dynamics import mesh_forces as mf
from gear_sim.dynamics import model as md
from gear_sim.params import load_config
from gear_sim.mesh.quasistatic import build_mesh_tables
from test_dyn_reference import REPO

BASE = REPO / 'config' / 'table1_rig.yaml'


def _tilt(speed: float, side: int) -> tuple[float, float]:
    """(tilt of the dynamic force from the side's line of action, tabulated angle) [rad]."""
    # the tables' own grid (no refinement): the contact is isolated on its nodes
    cfg = load_config(BASE, [f'operating.input_speed_rad_s={speed}',
                             'simulation.mesh_table_refinement=1'])
    tab = build_mesh_tables(cfg, [10.0])
    s = md.speed_sign(speed)
    z = cfg.gears.n_teeth_1
    m = md.build_model(cfg, tab, tuple(np.zeros(z) for _ in range(4)), sign=s)
    psi = tab.pair_roll_rad
    gaps = (tab.drive_gap_m, tab.back_gap_m)[side]
    angles = (tab.drive_normal_angle_rad, tab.back_normal_angle_rad)[side]
    tip = np.flatnonzero(np.isfinite(gaps) & (np.abs(angles) > 0.02))
    i = int(tip[tip.size // 2])
    p = psi[i] + 0.3 * (psi[1] - psi[0])
    gap_tab = m.gap_tab.copy()
    keep = np.zeros(psi.size, dtype=bool)
    keep[i - 2:i + 3] = True
    gap_tab[side, ~keep] = np.inf                 # pair 0 near progress p only
    sigma = s if side == 0 else -s
    th1 = s * p                                   # pair 0 at mesh progress p
    rb1, rb2 = tab.base_radius_1_m, tab.base_radius_2_m
    # side approach sigma (rb1 th1 + rb2 th2) (nominal centres) = gap + 1 um
    th2 = (sigma * (np.interp(p, psi, gaps) + 1e-6) - rb1 * th1) / rb2
    out = np.zeros(6)
    slots = np.zeros(2 * m.n_slots)
    km = m.kernel._replace(gap_tab=gap_tab)
    mf._mesh_forces(0.0, 0.0, th1, 0.0, 0.0, 0.0, 0.0, 0.0, th2, 0.0, 0.0, 0.0, 10.0, km, out,
                    slots, 0.0)
    assert slots[side * m.n_slots:(side + 1) * m.n_slots].sum() > 0.0
    assert slots[(1 - side) * m.n_slots:(2 - side) * m.n_slots].sum() == 0.0
    alw = tab.operating_pressure_angle_rad
    t = np.array([math.sin(alw), sigma * math.cos(alw)])
    f2 = out[3:5]
    return math.atan2(t[0] * f2[1] - t[1] * f2[0], t @ f2), float(np.interp(p, psi, angles))


@pytest.mark.parametrize('speed', [100.0, -100.0])
def test_drive_flank_tip_contact_tilt(speed):
    tilt, table = _tilt(speed, 0)
    assert tilt == pytest.approx(md.speed_sign(speed) * table, abs=1e-9)


@pytest.mark.parametrize('speed', [100.0, -100.0])
def test_back_flank_tip_contact_tilt(speed):
    tilt, table = _tilt(speed, 1)
    assert tilt == pytest.approx(md.speed_sign(speed) * table, abs=1e-9)
