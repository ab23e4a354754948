"""Stepper (blocks, ramps, reset, ground truth), bearings, low-speed LTE, the simulate command."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gear_rig.contract import channels
from gear_sim.dynamics import model as md
from gear_sim.dynamics.bearings import bearing_force, radial_stiffness
from gear_sim.faults import tooth_index_errors
from gear_sim.params import RigConfig, config_from_dict, yaml_load
from gear_sim.dynamics.stepper import RigStepper
from test_dyn_reference import REPO, config

SPEED = 104.71975511965977


@pytest.fixture(scope='module')
def tables():
    return RigStepper(config()).model.tables


def test_blocks_join_exactly_and_reset_replays(tables):
    cfg = config()
    a = RigStepper(cfg, mesh_tables=tables)
    b = RigStepper(cfg, mesh_tables=tables)
    first = [a.advance(300), a.advance(450)]
    whole = b.advance(750)
    assert first[1].first_sample_index == 300 and a.sample_index == 750
    assert a.time_s == pytest.approx(750 / 75000.0, abs=1e-15)
    for topic in channels.BLOCK_TOPICS:
        joined = np.concatenate([blk.signals[topic].data for blk in first])
        np.testing.assert_array_equal(joined, whole.signals[topic].data, err_msg=topic)
        names, units = channels.topic_channels(a.n_slots)[topic]
        assert whole.signals[topic].channel_names == names
        assert whole.signals[topic].units == units
        assert whole.signals[topic].data.shape == (750, len(names))
    a.reset()
    assert a.sample_index == 0
    again = a.advance(750)
    for topic in channels.BLOCK_TOPICS:     # accelerometer noise restarts from its seed too
        np.testing.assert_array_equal(again.signals[topic].data, whole.signals[topic].data)


def test_torque_change_ramps_smoothly_without_restart(tables):
    cfg = config('operating.output_torque_n_m=20')
    st = RigStepper(cfg, mesh_tables=tables)
    steady = st.advance(3000).signals[channels.MESH_FORCES_TOPIC].data[:, -1]
    st.set_operating_point(output_torque_n_m=100.0)
    assert st.output_torque_n_m == 100.0 and st.sample_index == 3000
    ramp = st.advance(int(cfg.simulation.ramp_duration_s * 75000) + 3000)
    total = ramp.signals[channels.MESH_FORCES_TOPIC].data[:, -1]
    rb2 = tables.base_radius_2_m
    # after the ramp: the new load (mean over whole mesh cycles)
    n_cyc = int(round(75000 / (28 * SPEED / (2 * math.pi))))    # samples per mesh cycle
    tail = total[-10 * n_cyc:]
    assert np.mean(tail) == pytest.approx(100.0 / rb2, rel=0.01)
    # no jump: per-sample changes stay of the size the mesh itself makes at 100 N m
    late = st.advance(3000).signals[channels.MESH_FORCES_TOPIC].data[:, -1]
    assert np.max(np.abs(np.diff(total))) < 1.5 * np.max(np.abs(np.diff(late)))
    assert np.max(np.abs(np.diff(steady))) < np.max(np.abs(np.diff(late)))
    gt = st.ground_truth()
    assert gt.output_torque_n_m == 100.0 and gt.first_sample_index == 3000


def test_speed_change_reaches_new_speed(tables):
    st = RigStepper(config(), mesh_tables=tables)
    st.advance(750)
    st.set_operating_point(input_speed_rad_s=-1.5 * SPEED)
    st.advance(int(st.cfg.simulation.ramp_duration_s * 75000) + 750)
    enc = st.advance(4500).signals[channels.ENCODERS_TOPIC].data
    mean_speed = (enc[-1, 0] - enc[0, 0]) / (4499 / 75000.0)
    assert mean_speed == pytest.approx(-1.5 * SPEED, rel=2e-3)
    # gear 2 turns the other way at the tooth ratio, the output follows gear 2
    assert (enc[-1, 1] - enc[0, 1]) / (enc[-1, 0] - enc[0, 0]) == pytest.approx(-1.0, rel=1e-3)
    with pytest.raises(ValueError, match='reversing'):
        st.set_operating_point(input_speed_rad_s=SPEED)
    with pytest.raises(ValueError, match='out of range'):
        st.set_operating_point(output_torque_n_m=-5.0)


def test_ground_truth_mirrors_faults_and_config():
    cfg = config('faults.gear_1.index_error_amplitudes_m=[7e-6]',
                 'faults.gear_2.runout_eccentricity_m=3e-6')
    st = RigStepper(cfg)
    gt = st.ground_truth()
    left, right = tooth_index_errors(cfg.faults.gear_1, 28)
    np.testing.assert_array_equal(gt.gear_faults[0].index_error_left_m, left)
    np.testing.assert_array_equal(gt.gear_faults[0].index_error_right_m, right)
    assert gt.gear_faults[1].runout_eccentricity_m == 3e-6
    assert gt.shaft_frequency_hz == pytest.approx(1000.0 / 60.0)
    assert gt.gear_mesh_frequency_hz == pytest.approx(28 * 1000.0 / 60.0)
    params = yaml_load(gt.config_yaml)['gear_simulator']['ros__parameters']
    assert config_from_dict(RigConfig, params) == cfg


def test_ground_truth_text_follows_the_operating_point(tables):
    """The ground truth's parameter text is kept, and made again when the operating point changes.

    The live node sends a ground truth every second; the text always reads back as the
    stepper's configuration at its current operating point.
    """
    cfg = config()
    st = RigStepper(cfg, mesh_tables=tables)
    first = st.ground_truth().config_yaml
    assert st.ground_truth().config_yaml is first            # kept, not dumped again
    st.set_operating_point(output_torque_n_m=60.0)
    text = st.ground_truth().config_yaml
    params = yaml_load(text)['gear_simulator']['ros__parameters']
    assert params['operating']['output_torque_n_m'] == 60.0
    assert params['operating']['input_speed_rad_s'] == cfg.operating.input_speed_rad_s
    st.set_operating_point(input_speed_rad_s=-1.5 * SPEED)
    params = yaml_load(st.ground_truth().config_yaml)['gear_simulator']['ros__parameters']
    assert params['operating'] == {'output_torque_n_m': 60.0, 'input_speed_rad_s': -1.5 * SPEED}
    st.set_operating_point(output_torque_n_m=cfg.operating.output_torque_n_m,
                           input_speed_rad_s=cfg.operating.input_speed_rad_s)
    assert st.ground_truth().config_yaml == first


def test_bearing_force_hertz_sum_by_hand():
    b = config().bearings
    assert b.radial_clearance_m == pytest.approx(7.5e-6, abs=1e-12)   # 15 um diametral / 2
    x = b.radial_clearance_m + 10e-6
    fx, fy = bearing_force(b, x, 0.0, 0.0)
    # balls at 0 and +-40 deg are loaded (cos 80 deg x 17.5 um < 7.5 um clearance)
    loads = [b.contact_stiffness_n_per_m1p5 * max(0.0, x * math.cos(a) - 7.5e-6) ** 1.5
             for a in np.deg2rad([0.0, 40.0, -40.0, 80.0, -80.0])]
    expected = loads[0] + 2 * loads[1] * math.cos(math.radians(40.0)) \
        + 2 * loads[3] * math.cos(math.radians(80.0))
    assert -fx == pytest.approx(expected, rel=1e-12)
    assert fy == pytest.approx(0.0, abs=1e-9 * expected)
    assert bearing_force(b, 7e-6, 0.0, 0.0) == (0.0, 0.0)       # inside the clearance
    # the stiffness varies with the cage angle: ball on the load line vs between two balls
    k_on = radial_stiffness(b, 1000.0, 0.0)
    k_between = radial_stiffness(b, 1000.0, math.pi / 9 / b.cage_ratio)
    assert k_on > k_between > 0.0


@pytest.mark.parametrize('speed_sign', [1.0, -1.0])
def test_low_speed_dynamic_lte_matches_quasistatic(speed_sign):
    """Slow rotation: the gear angles follow the quasi-static LTE (rigid-bearing model).

    The dynamic LTE also holds the bearing and shaft deflections along the line of action; the
    comparable quantity adds back ``s (c1 - c2) . t`` (the rigid-centre equivalent LTE).
    """
    from gear_sim.mesh.quasistatic import solve_quasistatic

    speed = speed_sign * 0.05
    cfg = config('operating.output_torque_n_m=50', f'operating.input_speed_rad_s={speed}',
                 'faults.gear_1.index_error_amplitudes_m=[7e-6]',
                 'simulation.output_sample_rate_hz=2000.0', 'simulation.substeps_per_sample=48',
                 'sensors.housing_natural_frequency_hz=500.0')
    st = RigStepper(cfg)
    thp = 2 * math.pi / 28
    n = int(round(1.2 * thp / abs(speed) * 2000.0))
    step = 8
    angle, lte = [], []
    tab = st.model.tables
    s = st.model.sign
    alw = tab.operating_pressure_angle_rad
    t_d = np.array([math.sin(alw), s * math.cos(alw)])
    for _ in range(n // step):
        u = st.state
        c1 = u[3:5]
        c2 = u[12:14]
        lte_loa = tab.base_radius_1_m * u[5] + tab.base_radius_2_m * u[14]
        angle.append(u[md.PRESCRIBED_DOF])
        lte.append(lte_loa + s * (c1 - c2) @ t_d)
        st.advance(step)
    angle = np.array(angle)
    lte = np.array(lte) * s          # counted in the direction of motion, as the quasi-static
    qs = solve_quasistatic(cfg, 50.0, positions_per_mesh_cycle=256, n_mesh_cycles=2)
    qs_lte = np.interp(s * angle, qs.input_angle_rad, qs.lte_loa_m)
    assert np.mean(lte) == pytest.approx(np.mean(qs_lte), rel=0.01)
    err = np.abs(lte - qs_lte)
    assert np.max(err) < 0.03 * (np.max(qs_lte) - np.min(qs_lte)) + 0.2e-6


def test_cli_simulate_writes_bag_and_rejects_bad_parameters(tmp_path, capsys):
    from gear_sim.cli.main import main
    from gear_rig.contract.typestore import rig_typestore
    from gear_sim.io.bag_writer import read_block_topic
    from rosbags.rosbag2 import Reader

    bag = tmp_path / 'run'
    cfg_path = str(REPO / 'config' / 'scenarios' / 'runout_gear1.yaml')
    rc = main(['simulate', cfg_path, '--duration', '0.025', '--set',
               'operating.output_torque_n_m=50', '--set', 'simulation.block_size_samples=750',
               '--output', str(bag)])
    assert rc == 0
    data, names, fs, first = read_block_topic(bag, channels.BEARING_FORCES_TOPIC)
    assert data.shape == (1875, 12) and names == channels.BEARING_FORCE_CHANNELS
    assert fs == 75000.0 and first == 0 and np.all(np.isfinite(data))
    store = rig_typestore()
    with Reader(bag) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
        for conn, stamp, raw in reader.messages():
            if conn.topic == channels.GROUND_TRUTH_TOPIC:
                gt = store.deserialize_cdr(raw, conn.msgtype)
    assert set(topics) == set(channels.BLOCK_TOPICS) | {channels.GROUND_TRUTH_TOPIC,
                                                         channels.CLOCK_TOPIC} | set(
        channels.TACHOMETER_TOPICS.values())
    assert topics[channels.ENCODERS_TOPIC] == 3 and topics[channels.CLOCK_TOPIC] == 3
    assert topics[channels.TACHOMETER_TOPICS['input']] == 3
    assert gt.scenario == 'runout_gear1' and gt.output_torque_n_m == 50.0
    assert gt.gear_faults[0].runout_eccentricity_m == 7e-6
    # bad parameters: a clear error naming the key, exit status 2; an existing bag: status 1
    rc = main(['simulate', cfg_path, '--duration', '0.01', '--set', 'bearings.n_balls=1',
               '--output', str(tmp_path / 'bad')])
    err = capsys.readouterr().err
    assert rc == 2 and 'bearings.n_balls' in err and 'out of range' in err
    assert main(['simulate', cfg_path, '--duration', '0.01', '--output', str(bag)]) == 1
    assert main(['simulate', cfg_path, '--duration', '-1', '--output',
                 str(tmp_path / 'neg')]) == 2


def test_housing_accelerometer_matches_scipy_and_resonance():
    from scipy import signal

    from gear_sim.dynamics.sensors import HousingAccelerometers, housing_biquad

    sens = config('sensors.accelerometer_noise_m_s2=0.0').sensors
    fs = 75000.0
    wn = 2 * np.pi * sens.housing_natural_frequency_hz
    # independent discretisation: scipy's bilinear transform of the prewarped analogue filter
    wp = 2 * fs * np.tan(wn / (2 * fs))
    z = sens.housing_damping_ratio
    bz, az = signal.bilinear([1.0 / sens.housing_mass_kg, 0.0, 0.0], [1.0, 2 * z * wp, wp * wp],
                             fs=fs)
    b, a = housing_biquad(sens, fs)
    np.testing.assert_allclose(b, bz, rtol=1e-12)
    np.testing.assert_allclose(a, az, rtol=1e-12, atol=1e-15)
    # at the resonance the gain is that of the analogue resonator, 1 / (2 zeta m_h)
    _, h = signal.freqz(b, a, worN=[wn], fs=2 * np.pi * fs)
    assert abs(h[0]) == pytest.approx(1.0 / (2 * z * sens.housing_mass_kg), rel=1e-9)
    # streaming in blocks equals one lfilter over the whole record
    rng = np.random.default_rng(3)
    force = rng.standard_normal((3000, 8))
    acc = HousingAccelerometers(sens, fs, 8, seed=1)
    out = np.concatenate([acc.process(force[:1000]), acc.process(force[1000:])])
    np.testing.assert_allclose(out, signal.lfilter(b, a, force, axis=0), rtol=1e-10, atol=1e-12)
    # the noise has the configured RMS and is seeded
    noisy = config('sensors.accelerometer_noise_m_s2=0.5').sensors
    n1 = HousingAccelerometers(noisy, fs, 8, seed=4).process(np.zeros((20000, 8)))
    n2 = HousingAccelerometers(noisy, fs, 8, seed=4).process(np.zeros((20000, 8)))
    np.testing.assert_array_equal(n1, n2)
    assert np.std(n1) == pytest.approx(0.5, rel=0.02)     # 160000 draws: 0.2 % standard error


def test_static_equilibrium_with_a_large_index_error_and_run_out_is_found():
    # A case of the issue-9 labelled set (set 20261216, case 161) that stopped the stepper at
    # start-up: 21/37 teeth, 35 N m, 827 rpm, an eq. 3 index error of 14 + 4.2 + 5.6 um and 6.1
    # um of run-out on gear 1. From the guess at the fault-free mesh overlap the damped Newton
    # stalled at 350 N of residual (a contact kink); a start moved along the line of action by
    # 5 or 20 um converges, and every such start gives the same equilibrium.
    from gear_sim.dynamics import _aot
    from gear_sim.dynamics import integrator as it
    from gear_sim.dynamics import stepper as stp
    from gear_sim.dynamics.stepper import SimulationDiverged

    cfg = config('gears.n_teeth_1=21', 'gears.n_teeth_2=37',
                 'operating.output_torque_n_m=35.02295852966057',
                 'operating.input_speed_rad_s=86.6558256098161',
                 'faults.gear_1.index_error_amplitudes_m=[1.3968533801647416e-05, '
                 '4.152079244991173e-06, 5.632791007015019e-06]',
                 'faults.gear_1.index_error_reference_tooth=14',
                 'faults.gear_1.index_error_phase_rad=1.5887059952774223',
                 'faults.gear_1.runout_eccentricity_m=6.139243124817248e-06',
                 'faults.gear_1.runout_angle_rad=0.11286651974412142')
    st = RigStepper(cfg)                         # raised SimulationDiverged before the retry
    model, prof = st.model, st._prof
    u0 = stp.rigid_rotation_state(model, 0.0, cfg.operating.input_speed_rad_s)
    with pytest.raises(SimulationDiverged, match='initial equilibrium'):
        stp._static_solve(model, prof, 0.0, u0, guess=True, kernels=_aot.JIT)
    sols = [stp._static_solve(model, prof, 0.0, u0, guess=True, kernels=_aot.JIT,
                              overlap_shift_m=s) for s in stp.OVERLAP_RETRY_M]
    for u in sols[1:]:
        np.testing.assert_allclose(u[:md.N_DOF], sols[0][:md.N_DOF], rtol=0, atol=1e-12)
    # an equilibrium: the free dofs' inertia forces are below the solver's 1e-3 N
    du = np.empty(md.N_STATE)
    it._rhs(0.0, sols[0], du, model.kernel, prof)
    free = [i for i in range(md.N_DOF) if i != md.PRESCRIBED_DOF]
    forces = du[md.N_DOF + np.array(free)] * model.par[md.P_MASS + np.array(free)]
    assert np.max(np.abs(forces)) < 1e-3
    blk = st.advance(750)                        # and it runs
    assert np.all(np.isfinite(blk.signals[channels.TRANSMISSION_ERROR_TOPIC].data))


def _fresh(st, u, n):
    """The integrator started afresh (no carried ``work``) from ``u`` at ``st``'s sample."""
    from gear_sim.dynamics import integrator as it
    return it.advance(st.model, u, st.sample_index, n, st.profile,
                      sample_rate_hz=st.sample_rate_hz, substeps=st.substeps,
                      integrator=st.integrator, kernels=st.kernels)


def test_a_new_state_or_operating_point_mid_run_restarts_the_integration(tables):
    # review9: RigStepper.advance carries the integrator's work between blocks (the rig file's
    # step-averaged reading needs it for the bit-exact join); a state set through the setter or
    # a new operating point mid-run must start afresh (integrator.begin), as integrator.advance
    # without work does from that state and profile: the same bits. The carried work of the
    # block before belongs to the old state and reads differently (checked, so the comparison
    # can fail).
    from gear_sim.dynamics import integrator as it
    cfg = config()
    assert cfg.simulation.mesh_antialias == 'step_average'
    st = RigStepper(cfg, mesh_tables=tables)
    first = _fresh(st, st.state, 300)           # st's first block and the work it carries
    st.advance(300)
    np.testing.assert_array_equal(st.state, first.state)
    u = st.state
    u[md.N_DOF:] *= 1.001                       # a perturbed velocity at the same time
    carried = first.work
    st.state = u
    ref = _fresh(st, u, 200)
    stale = it.advance(st.model, u, st.sample_index, 200, st.profile,
                       sample_rate_hz=st.sample_rate_hz, substeps=st.substeps,
                       integrator=st.integrator, work=carried, kernels=st.kernels)
    assert not np.array_equal(stale.state, ref.state)
    st.advance(200)
    np.testing.assert_array_equal(st.state, ref.state)
    # a new operating point mid-run: a new profile from this sample on
    st.set_operating_point(output_torque_n_m=60.0)
    ref = _fresh(st, st.state, 250)
    st.advance(250)
    np.testing.assert_array_equal(st.state, ref.state)
