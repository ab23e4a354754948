"""Operating profiles: strict parsing, event timing, and a run-up against constant speed."""
from __future__ import annotations

import numpy as np
import pytest

from gear_analysis.dsp.tsa import tsa
from gear_sim.dynamics import integrator as it
from gear_sim.dynamics import model as md
from gear_sim.dynamics import profiles
from gear_sim.dynamics.stepper import RigStepper
from gear_sim.params import ConfigError
from test_dyn_reference import config

FS = 75000.0


def test_load_cycle_expands_to_alternating_events():
    p = profiles.profile_from_dict({'kind': 'load_cycle', 'low_n_m': 10.0, 'high_n_m': 50.0,
                                    'period_s': 0.1, 'duty': 0.25, 'ramp_s': 0.01},
                                   duration_s=0.3, default_ramp_s=0.05)
    assert p.start_torque_n_m == 10.0
    assert [(round(e.time_s, 12), e.output_torque_n_m) for e in p.events] == [
        (0.0, 50.0), (0.025, 10.0), (0.1, 50.0), (0.125, 10.0), (0.2, 50.0), (0.225, 10.0)]
    assert profiles.start_overrides(p) == ['operating.output_torque_n_m=10.0']


@pytest.mark.parametrize('spec, message', [
    ({'kind': 'sine'}, 'kind'),
    ({'kind': 'ramp', 'start_s': 0.0, 'duration_s': 0.1}, 'changes nothing'),
    ({'kind': 'ramp', 'start_s': 0.0, 'duration_s': 0.1, 'output_torque_n_m': 2000.0},
     r'output_torque_n_m = 2000.0 is out of range'),
    ({'kind': 'run_up', 'start_s': 0.0, 'duration_s': 0.1, 'from_speed_rad_s': -50.0,
      'to_speed_rad_s': 60.0}, 'same sign'),
    ({'kind': 'steps', 'steps': [{'time_s': 0.1, 'torque': 3.0}]}, r'unknown key .*torque'),
    ({'kind': 'load_cycle', 'low_n_m': 1.0, 'high_n_m': 2.0, 'period_s': 0.1, 'duty': 0.5,
      'ramp_s': 0.08}, 'must not exceed the shorter phase'),
])
def test_profile_errors_name_the_key(spec, message):
    with pytest.raises(ConfigError, match=message):
        profiles.profile_from_dict(spec, duration_s=1.0, default_ramp_s=0.05)


def test_mean_speed_of_a_cubic_ramp_is_exact():
    p = profiles.profile_from_dict({'kind': 'run_up', 'start_s': 0.1, 'duration_s': 0.4,
                                    'from_speed_rad_s': -60.0, 'to_speed_rad_s': -140.0},
                                   duration_s=0.8, default_ramp_s=0.05)
    t = (np.arange(8000) + 0.5) * 1e-4       # midpoint rule, error O(dt^2)
    prof = md.OperatingProfile(0.1, 0.4, -60.0, -140.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    w = np.array([it.input_kinematics(x, prof)[1] for x in t])
    # (0.1 s x 60 + 0.4 s x 100 (the ramp averages its ends) + 0.3 s x 140) / 0.8 s = 110
    assert p.mean_abs_speed_rad_s(-60.0, 0.8) == pytest.approx(110.0, rel=1e-12)
    assert np.mean(np.abs(w)) == pytest.approx(110.0, rel=1e-6)


def test_drive_cuts_blocks_at_events_and_reports_the_truth():
    cfg = config('simulation.block_size_samples=400')
    p = profiles.profile_from_dict({'kind': 'steps', 'steps': [
        {'time_s': 0.0, 'output_torque_n_m': 25.0, 'ramp_s': 0.002},
        {'time_s': 0.007, 'input_speed_rad_s': -110.0}]}, duration_s=0.02, default_ramp_s=0.003)
    items = list(profiles.drive(RigStepper(cfg), p, 1000, 400))
    blocks = [(b.first_sample_index, b.n_samples) for k, b in items if k == 'block']
    truths = [(g.first_sample_index, g.output_torque_n_m, g.input_speed_rad_s)
              for k, g in items if k == 'truth']
    # the event at t = 0 takes effect at sample 1; 0.007 s is sample 525
    assert blocks == [(0, 1), (1, 400), (401, 124), (525, 400), (925, 75)]
    assert truths[0][:2] == (0, 20.0)
    assert truths[1][:2] == (1, 25.0) and truths[2][0] == 525 and truths[2][2] == -110.0


def _lte_and_angle(profile, *overrides, duration_s=0.9):
    cfg = config('faults.gear_1.index_error_amplitudes_m=[7e-6]',
                 'faults.gear_1.runout_eccentricity_m=5e-6',
                 'sensors.accelerometer_noise_m_s2=0.0', *overrides,
                 *profiles.start_overrides(profile))
    enc, lte = [], []
    for kind, item in profiles.drive(RigStepper(cfg), profile, int(duration_s * FS), 750):
        if kind == 'block':
            enc.append(item.signals['/gear_rig/encoders'].data[:, 0])
            lte.append(item.signals['/gear_rig/transmission_error'].data[:, 0])
    return np.concatenate(lte), np.concatenate(enc)


def test_run_up_tsa_equals_constant_speed_at_the_same_mean_speed():
    """Physics: below the first mesh mode the LTE is a function of the angle, not the speed.

    The shaft orders (run-out and index error at 1 per revolution, ~17 Hz) and the mean LTE
    (static mesh and shaft deflection) lie far below every mode of the rig. Order 56, the
    second mesh harmonic, differs by 98 % between the runs because the run-up sweeps 2 x GMF
    through 860 - 1070 Hz, where the rig has a mode, so it is not compared. A run-up from
    -90 to -120 rad/s over the record (S-curve, mean 105 rad/s) and a constant -105 rad/s
    must then give the same TSA of the LTE: shaft orders 1..10 within 2 % of their
    peak-to-peak (measured 0.7 %), the mean within 2 % (measured 0.8 %). The first mesh
    harmonic (order 28, ~490 Hz; its dynamic amplification (1 - (f/f_n)^2)^-1 changes with
    speed) must agree within 6 % of its amplitude (measured 3.0 %).
    """
    d = 0.9
    run_up = profiles.profile_from_dict({'kind': 'run_up', 'start_s': 0.0, 'duration_s': d,
                                         'from_speed_rad_s': -90.0, 'to_speed_rad_s': -120.0},
                                        duration_s=d, default_ramp_s=0.05)
    assert run_up.mean_abs_speed_rad_s(-90.0, d) == pytest.approx(105.0, rel=1e-12)
    l0, e0 = _lte_and_angle(profiles.CONSTANT, 'operating.input_speed_rad_s=-105.0',
                            duration_s=d)
    l1, e1 = _lte_and_angle(run_up, duration_s=d)
    # both turned through the same angle (same mean speed), within one sample of rotation
    assert abs(e1[-1] - e1[0]) == pytest.approx(abs(e0[-1] - e0[0]), abs=120.0 / FS)
    n = 512
    a, b = tsa(l0, e0, fs=FS, n_per_rev=n), tsa(l1, e1, fs=FS, n_per_rev=n)
    assert a.n_revolutions == b.n_revolutions == 13
    sa, sb = np.fft.rfft(a.average), np.fft.rfft(b.average)
    orders = np.arange(sa.size)
    low = (orders >= 1) & (orders <= 10)
    la = np.fft.irfft(np.where(low, sa, 0.0), n)
    lb = np.fft.irfft(np.where(low, sb, 0.0), n)
    assert np.max(np.abs(la - lb)) <= 0.02 * np.ptp(la)
    assert np.mean(b.average) == pytest.approx(np.mean(a.average), rel=0.02)
    assert abs(sa[1]) > 0.1 * abs(sa[0])             # the fault order is really there
    assert abs(sb[28] - sa[28]) <= 0.06 * abs(sa[28])
