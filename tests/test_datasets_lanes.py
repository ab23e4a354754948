"""Lane-batched kernel: every lane equals the single-run stepper; a failing lane stops alone."""
from __future__ import annotations

import numpy as np
import pytest

from gear_rig.contract import channels
from gear_sim.dynamics.batched import BatchedStepper, lane_key
from gear_sim.dynamics.stepper import RigStepper, SimulationDiverged
from test_dyn_reference import config

#: parameter sets that share the mesh tables (same gears, torque, direction) but differ in
#: faults, damping, stiffness and noise seed
LANES = (
    (),
    ('faults.gear_1.index_error_amplitudes_m=[7e-6, 2e-6]',),
    ('faults.gear_2.runout_eccentricity_m=5e-6', 'faults.gear_2.runout_angle_rad=1.0',
     'simulation.seed=5'),
    ('dynamics.shaft_bending_damping_n_s_per_m=60.0',
     'dynamics.shaft_torsional_stiffness_n_m_per_rad=3.0e5'),
)


@pytest.fixture(scope='module')
def cfgs():
    return [config(*o) for o in LANES]


def _assert_same(batched_block, single_block, what: str) -> None:
    """1e-12 relative to each channel's largest magnitude (the issue's tolerance)."""
    for topic in channels.BLOCK_TOPICS:
        a = batched_block.signals[topic].data
        b = single_block.signals[topic].data
        assert a.shape == b.shape, f'{what} {topic}'
        err = np.max(np.abs(a - b), axis=0)
        scale = np.max(np.abs(b), axis=0)
        assert np.all(err <= 1e-12 * scale), f'{what} {topic}: {err / np.maximum(scale, 1e-300)}'


def test_lanes_equal_single_runs_across_blocks_and_operating_changes(cfgs):
    batch = BatchedStepper(cfgs)
    singles = [RigStepper(c, mesh_tables=batch.steppers[0]._tables) for c in cfgs]
    assert len({lane_key(c) for c in cfgs}) == 1
    for k, n in enumerate((300, 450, 200)):
        if k == 1:       # a load step on lane 2 only, with its own ramp
            for s in (batch.steppers[2], singles[2]):
                s.set_operating_point(output_torque_n_m=35.0, ramp_duration_s=0.002)
        blocks = batch.advance(n)
        for lane, s in enumerate(singles):
            ref = s.advance(n)
            assert blocks[lane].first_sample_index == ref.first_sample_index
            _assert_same(blocks[lane], ref, f'lane {lane} block {k}')
    # lanes really differ (not one parameter set copied four times)
    lte = [batch.steppers[i].state for i in range(4)]
    assert min(np.max(np.abs(lte[0] - x)) for x in lte[1:]) > 0.0
    for lane, s in enumerate(singles):
        np.testing.assert_array_equal(batch.steppers[lane].state, s.state)
        assert batch.steppers[lane].ground_truth() == s.ground_truth()


def test_a_diverging_lane_is_reported_and_the_others_go_on(cfgs):
    batch = BatchedStepper(cfgs[:2])
    single = RigStepper(cfgs[1], mesh_tables=batch.steppers[0]._tables)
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


def test_lanes_must_share_tables():
    with pytest.raises(ValueError, match='share gears'):
        BatchedStepper([config(), config('operating.output_torque_n_m=80.0')])


def test_verlet_lanes_equal_single_runs():
    """The lanes use whichever integrator the configurations select (here Verlet)."""
    cfgs = [config('simulation.integrator=verlet', *o) for o in LANES]
    batch = BatchedStepper(cfgs)
    singles = [RigStepper(c, mesh_tables=batch.steppers[0]._tables) for c in cfgs]
    for k, n in enumerate((250, 400)):
        blocks = batch.advance(n)
        for lane, s in enumerate(singles):
            _assert_same(blocks[lane], s.advance(n), f'verlet lane {lane} block {k}')
    with pytest.raises(ValueError, match='share gears'):
        BatchedStepper([cfgs[0], config()])          # ode3 and verlet lanes do not mix
