"""Lane-batched kernel: every lane equals the single-run stepper; a failing lane stops alone."""
from __future__ import annotations

import numpy as np
import pytest

from gear_rig.contract import channels
from gear_sim.dynamics.batched import BatchedStepper, lane_key
from gear_sim.dynamics.stepper import RigStepper, SimulationDiverged
from test_dyn_reference import config

#: parameter sets that share the mesh tables (same gears, torque, direction) but differ in
#: faults, damping, stiffness, noise seed and sensors (tachometer marks passed within the
#: first blocks, so the lanes have pulses to compare: at 1000 rpm 0.3 rad is 215 samples in)
LANES = (
    (),
    ('faults.gear_1.index_error_amplitudes_m=[7e-6, 2e-6]',
     'sensors.tachometer_mark_angle_rad=0.5'),
    ('faults.gear_2.runout_eccentricity_m=5e-6', 'faults.gear_2.runout_angle_rad=1.0',
     'simulation.seed=5'),
    ('dynamics.shaft_bending_damping_n_s_per_m=60.0',
     'dynamics.shaft_torsional_stiffness_n_m_per_rad=3.0e5',
     'sensors.tachometer_mark_angle_rad=0.3', 'sensors.accelerometer_noise_m_s2=0.5'),
)


@pytest.fixture(scope='module')
def cfgs():
    return [config(*o) for o in LANES]


def _assert_same(batched_block, single_block, what: str) -> int:
    """1e-12 relative to each channel's largest magnitude (the issue's tolerance).

    Every block topic (measured encoders and accelerometers with their ``clipped`` channel,
    truth encoders, exact LTE and forces) and the tachometer pulses. Returns the pulses seen.
    """
    assert set(batched_block.signals) == set(single_block.signals) == set(channels.BLOCK_TOPICS)
    assert batched_block.first_sample_index == single_block.first_sample_index, what
    assert batched_block.start_time_s == single_block.start_time_s, what
    for topic in channels.BLOCK_TOPICS:
        sa, sb = batched_block.signals[topic], single_block.signals[topic]
        assert (sa.channel_names, sa.units) == (sb.channel_names, sb.units), f'{what} {topic}'
        a, b = sa.data, sb.data
        assert a.shape == b.shape, f'{what} {topic}'
        err = np.max(np.abs(a - b), axis=0)
        scale = np.max(np.abs(b), axis=0)
        assert np.all(err <= 1e-12 * scale), f'{what} {topic}: {err / np.maximum(scale, 1e-300)}'
    # the measured encoders are not the truth (graduation, eccentricity, x4 counting)
    assert not np.array_equal(batched_block.signals[channels.ENCODERS_TOPIC].data,
                              batched_block.signals[channels.TRUTH_ENCODERS_TOPIC].data), what
    assert len(batched_block.tach) == len(single_block.tach) == 2, what
    pulses = 0
    for ta, tb in zip(batched_block.tach, single_block.tach):
        assert (ta.shaft, ta.first_pulse_index, ta.interval_start_s, ta.interval_end_s,
                ta.timer_resolution_s) == (tb.shaft, tb.first_pulse_index, tb.interval_start_s,
                                           tb.interval_end_s, tb.timer_resolution_s), what
        assert ta.pulse_times_s.shape == tb.pulse_times_s.shape, f'{what} tach {ta.shaft}'
        np.testing.assert_allclose(ta.pulse_times_s, tb.pulse_times_s, rtol=1e-12, atol=0.0,
                                   err_msg=f'{what} tach {ta.shaft}')
        pulses += ta.pulse_times_s.size
    return pulses


def _chain_state(stepper) -> tuple:
    """The lane's measured sensor chain: noise stream, filter states, discs, pulse counts."""
    st = stepper.measurement.state()
    return tuple(st[k] for k in ('noise', 'housing_filter', 'anti_alias_filter', 'finite',
                                 'graduation_rad', 'eccentricity_phase_rad', 'tach_last',
                                 'tach_count'))


def _assert_same_chain(lane_stepper, single_stepper, what: str) -> None:
    a, b = _chain_state(lane_stepper), _chain_state(single_stepper)
    assert a[0] == b[0], f'{what}: noise stream'
    for x, y, name in zip(a[1:], b[1:], ('housing filter', 'anti-alias filter', 'finite',
                                          'graduation', 'eccentricity', 'tach last',
                                          'tach count')):
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f'{what}: {name}')
        else:
            assert x == y, f'{what}: {name}'


def test_lanes_equal_single_runs_across_blocks_and_operating_changes(cfgs):
    batch = BatchedStepper(cfgs)
    singles = [RigStepper(c, mesh_tables=batch.steppers[0].mesh_tables) for c in cfgs]
    assert len({lane_key(c) for c in cfgs}) == 1
    pulses = [0] * len(cfgs)
    for k, n in enumerate((300, 450, 200)):
        if k == 1:       # a load step on lane 2 only, with its own ramp
            for s in (batch.steppers[2], singles[2]):
                s.set_operating_point(output_torque_n_m=35.0, ramp_duration_s=0.002)
        blocks = batch.advance(n)
        for lane, s in enumerate(singles):
            ref = s.advance(n)
            assert blocks[lane].first_sample_index == ref.first_sample_index
            pulses[lane] += _assert_same(blocks[lane], ref, f'lane {lane} block {k}')
            _assert_same_chain(batch.steppers[lane], s, f'lane {lane} block {k}')
    assert pulses[1] >= 2 and pulses[3] >= 2        # both shafts of the marked lanes pulsed
    # lanes really differ (not one parameter set copied four times)
    lte = [batch.steppers[i].state for i in range(4)]
    assert min(np.max(np.abs(lte[0] - x)) for x in lte[1:]) > 0.0
    # ... and so do their chains (seeded per lane: lane 2 has another seed than lane 0)
    assert _chain_state(batch.steppers[0])[0] != _chain_state(batch.steppers[2])[0]
    for lane, s in enumerate(singles):
        np.testing.assert_array_equal(batch.steppers[lane].state, s.state)
        assert batch.steppers[lane].ground_truth() == s.ground_truth()


def test_a_lane_block_over_several_calls_is_measured_as_one_block(cfgs):
    """restart/finish: lane 1's block spans two calls; the chain sees it whole, as a single run."""
    batch = BatchedStepper(cfgs[:2])
    singles = [RigStepper(c, mesh_tables=batch.steppers[0].mesh_tables) for c in cfgs[:2]]
    first = batch.advance(300, restart=[True, True], finish=[True, False])
    assert first[1] is None                    # lane 1's block goes on
    _assert_same(first[0], singles[0].advance(300), 'lane 0 block 0')
    with pytest.raises(ValueError, match='restarts exactly'):
        batch.advance(10, restart=[True, True], finish=[True, True])
    second = batch.advance(200, restart=[True, False], finish=[True, True])
    _assert_same(second[0], singles[0].advance(200), 'lane 0 block 1')
    whole = singles[1].advance(500)
    assert second[1].n_samples == 500
    assert _assert_same(second[1], whole, 'lane 1 block over two calls') >= 2
    for lane, s in enumerate(singles):
        _assert_same_chain(batch.steppers[lane], s, f'lane {lane}')
        np.testing.assert_array_equal(batch.steppers[lane].state, s.state)
    with pytest.raises(ValueError, match='restarts exactly'):
        batch.advance(10, restart=[True, False], finish=[True, True])


def test_a_diverging_lane_is_reported_and_the_others_go_on(cfgs):
    batch = BatchedStepper(cfgs[:2])
    single = RigStepper(cfgs[1], mesh_tables=batch.steppers[0].mesh_tables)
    # lane 0: a state far outside the bearing clearance diverges at once (displacement bound)
    u = batch.steppers[0]._u
    u[0] = 2e-3
    blocks = batch.advance(100)
    assert isinstance(blocks[0], SimulationDiverged)
    assert 'x_1b1' in str(blocks[0]) and 'exceeds' in str(blocks[0])
    _assert_same(blocks[1], single.advance(100), 'surviving lane')
    blocks = batch.advance(50)
    assert blocks[0] is None
    _assert_same(blocks[1], single.advance(50), 'surviving lane, next block')
    _assert_same_chain(batch.steppers[1], single, 'surviving lane')


def test_lanes_must_share_tables():
    with pytest.raises(ValueError, match='share gears'):
        BatchedStepper([config(), config('operating.output_torque_n_m=80.0')])


def test_verlet_lanes_equal_single_runs():
    """The lanes use whichever integrator the configurations select (here Verlet)."""
    cfgs = [config('simulation.integrator=verlet', *o) for o in LANES]
    batch = BatchedStepper(cfgs)
    singles = [RigStepper(c, mesh_tables=batch.steppers[0].mesh_tables) for c in cfgs]
    for k, n in enumerate((250, 400)):
        blocks = batch.advance(n)
        for lane, s in enumerate(singles):
            _assert_same(blocks[lane], s.advance(n), f'verlet lane {lane} block {k}')
            _assert_same_chain(batch.steppers[lane], s, f'verlet lane {lane} block {k}')
    with pytest.raises(ValueError, match='share gears'):
        BatchedStepper([cfgs[0], config()])          # ode3 and verlet lanes do not mix
