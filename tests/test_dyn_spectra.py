"""Spectral content of dynamic runs with the real mesh tables (Table 1 rig, 1000 rpm).

Each run covers an integer number of input revolutions after a short transient, so with the
speed constant FFT bin ``k`` is shaft order ``k / N_REV``. Sources of the expected values:
GMF = Z_1 f_shaft (28 orders); ball-pass (variable-compliance) order Z_b (1 - d/D_p cos a) / 2
= 3.621 for the 209 bearing (Harris & Kotzalas, Rolling Bearing Analysis, eq. for the cage
speed); statics: mean mesh force T / r_b2, half of it on each bearing of a shaft; index error of
one harmonic A: once-per-turn LTE_loa of about A cos(alpha_0) (the error moves the flank along
its normal by that much); run-out e: once-per-turn LTE_loa e (the centre moves along the line of
action by e cos(...)) and an effective-pressure-angle swing e / (a sin alpha_w) (the line of
action tilts by the centre offset over the centre distance, see docs/dynamics.md).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gear_rig.contract import channels
from gear_sim.dynamics.bearings import ball_pass_orders
from gear_sim.dynamics.stepper import RigStepper
from test_dyn_reference import REPO, config

N_REV = 5                      # 3.621 x 5 = 18.1: the ball-pass line falls close to a bin
SPEED = 104.71975511965977     # 1000 rpm
FS = 75000.0
SAMPLES_PER_REV = int(round(FS * 2 * math.pi / SPEED))   # 4500


def _run(*overrides, path=None):
    from gear_sim.params import load_config

    base = [f'operating.input_speed_rad_s={-SPEED}', 'sensors.accelerometer_noise_m_s2=0.0']
    cfg = (load_config(path, base + list(overrides)) if path else config(*base, *overrides))
    st = RigStepper(cfg)
    st.advance(SAMPLES_PER_REV // 2)             # transient
    block = st.advance(N_REV * SAMPLES_PER_REV)
    return cfg, st, block


def _amp(x):
    """Single-sided amplitude spectrum per bin (bin k = order k / N_REV), Hann window.

    The window keeps the leakage of the non-synchronous lines (ball pass, its harmonics and
    their sidebands of the mesh harmonics) from filling the other bins.
    """
    x = np.asarray(x) - np.mean(x)
    w = np.hanning(x.size + 1)[:-1]
    return 2.0 * np.abs(np.fft.rfft(x * w)) / np.sum(w)


@pytest.fixture(scope='module')
def healthy():
    return _run('operating.output_torque_n_m=100')


@pytest.fixture(scope='module')
def index_error():
    return _run('operating.output_torque_n_m=100',
                path=REPO / 'config' / 'scenarios' / 'index_error_gear1.yaml')


@pytest.fixture(scope='module')
def runout():
    return _run('operating.output_torque_n_m=100',
                path=REPO / 'config' / 'scenarios' / 'runout_gear1.yaml')


def test_mean_forces_obey_statics(healthy):
    cfg, st, block = healthy
    rb2 = st.model.geo[1]
    f_mesh = 100.0 / rb2
    total = block.signals[channels.MESH_FORCES_TOPIC].data[:, -1]
    assert np.mean(total) == pytest.approx(f_mesh, rel=5e-3)
    bear = block.signals[channels.BEARING_FORCES_TOPIC]
    loa = {n: bear.data[:, bear.channel_names.index(f'{n}_loa')] for n in channels.BEARINGS}
    # shaft 1 is pushed back along the drive line, shaft 2 forward; half per bearing
    for name, sign in (('1b1', -1), ('1b2', -1), ('2b1', 1), ('2b2', 1)):
        assert np.mean(loa[name]) == pytest.approx(sign * f_mesh / 2, rel=5e-3)


def test_gmf_and_harmonics_in_lte_and_bearing_forces(healthy):
    cfg, st, block = healthy
    z1 = cfg.gears.n_teeth_1
    lte = block.signals[channels.TRANSMISSION_ERROR_TOPIC].data[:, 0]
    bear = block.signals[channels.BEARING_FORCES_TOPIC]
    f1b1 = bear.data[:, bear.channel_names.index('1b1_loa')]
    for sig in (lte, f1b1):
        a = _amp(sig)
        harmonics = [m * z1 * N_REV for m in (1, 2, 3)]
        others = np.ones(a.size, bool)
        others[0] = False
        for h in range(z1 * N_REV, 4 * z1 * N_REV, z1 * N_REV):
            others[h - 1:h + 2] = False
        floor = np.median(a[1:4 * z1 * N_REV][others[1:4 * z1 * N_REV]])
        for h in harmonics:
            assert a[h] > 30.0 * floor, (h, a[h], floor)
        # the strongest line below 4 GMF is a mesh harmonic
        assert int(np.argmax(a[1:4 * z1 * N_REV])) + 1 in harmonics


def test_ball_pass_line_in_bearing_forces(healthy):
    cfg, st, block = healthy
    order = ball_pass_orders(cfg.bearings)
    assert order == pytest.approx(3.621, abs=1e-3)
    k = int(round(order * N_REV))
    bear = block.signals[channels.BEARING_FORCES_TOPIC]
    lte = block.signals[channels.TRANSMISSION_ERROR_TOPIC].data[:, 1]
    for sig in [bear.data[:, bear.channel_names.index(n)] for n in ('1b1_x', '1b1_y', '2b2_loa')]\
            + [lte]:
        a = _amp(sig)
        band = a[N_REV // 2:27 * N_REV]        # orders 0.5 .. 27: below the mesh
        peak = int(np.argmax(band)) + N_REV // 2
        assert abs(peak - k) <= 1, (peak, k)
        rest = np.delete(band, np.arange(k - 2, k + 3) - N_REV // 2)
        assert a[peak] > 10.0 * np.median(rest)


def test_index_error_once_per_turn(index_error, healthy):
    cfg, st, block = index_error
    lte_loa = block.signals[channels.TRANSMISSION_ERROR_TOPIC].data[:, 1]
    a1 = _amp(lte_loa)[N_REV]
    expected = 7e-6 * math.cos(cfg.gears.pressure_angle_rad)
    assert a1 == pytest.approx(expected, rel=0.1)
    healthy_a1 = _amp(healthy[2].signals[channels.TRANSMISSION_ERROR_TOPIC].data[:, 1])[N_REV]
    assert healthy_a1 < 0.01 * expected


def test_runout_once_per_turn_lte_and_pressure_angle(runout, index_error):
    cfg, st, block = runout
    e = cfg.faults.gear_1.runout_eccentricity_m
    lte_loa = block.signals[channels.TRANSMISSION_ERROR_TOPIC].data[:, 1]
    assert _amp(lte_loa)[N_REV] == pytest.approx(e, rel=0.1)
    mesh = block.signals[channels.MESH_FORCES_TOPIC]
    press = mesh.data[:, mesh.channel_names.index('pressure_angle')]
    a = st.model.tables.centre_distance_m
    alw = st.model.tables.operating_pressure_angle_rad
    swing = e / (a * math.sin(alw))
    assert _amp(press)[N_REV] == pytest.approx(swing, rel=0.05)
    # index errors do not swing the line of action: at most a fraction of the run-out's swing
    ie = index_error[2].signals[channels.MESH_FORCES_TOPIC]
    ie_press = ie.data[:, ie.channel_names.index('pressure_angle')]
    assert _amp(ie_press)[N_REV] < 0.2 * swing
