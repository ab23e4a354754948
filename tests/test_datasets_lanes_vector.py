"""The lane-major ODE3 kernel (``dynamics.lanes``): every lane equals its single run.

Source of the reference: the single-run stepper (``RigStepper``, the kernel every other test
checks against the physics) on the same configuration and operating changes. Tolerance: the
issue's 1e-12 relative to each channel's largest magnitude (``_assert_same`` of
``test_datasets_lanes``); the kernel performs the single run's operations in the same order,
so the final states are required equal bit for bit as well. Widths 1, 3 (not a multiple of
the 4-double vector) and 8; a few thousand samples per lane over blocks of different lengths.
"""
from __future__ import annotations

import numpy as np
import pytest

from gear_sim.dynamics import lanes, model as md
from gear_sim.dynamics.batched import BatchedStepper
from gear_sim.dynamics.stepper import RigStepper, SimulationDiverged
from test_datasets_lanes import _assert_same, _assert_same_chain
from test_dyn_reference import config

#: lanes of one batch (same gears, torque grid, direction of rotation and settings) that differ
#: in speed, faults (index errors, run-out of either gear), stiffness and damping, seeds and
#: the mesh reading (``OTHER``: the reading the test does not give the rest; a step_average lane
#: takes the single run's mesh, lane by lane); the second value is the load torque [N m] each
#: lane is set to before its first block
OTHER = 'other reading'
VARIED = (
    ((), 20.0),
    (('faults.gear_1.index_error_amplitudes_m=[7e-6, 2e-6]',), 35.0),
    (('faults.gear_2.runout_eccentricity_m=5e-6', 'faults.gear_2.runout_angle_rad=1.0',
      'simulation.seed=5'), 20.0),
    (('dynamics.shaft_bending_damping_n_s_per_m=60.0',
      'dynamics.shaft_torsional_stiffness_n_m_per_rad=3.0e5'), 50.0),
    (('operating.input_speed_rad_s=-157.08', 'faults.gear_1.runout_eccentricity_m=3e-6'),
     20.0),
    (('faults.gear_2.index_error_amplitudes_m=[4e-6]',
      'dynamics.coupling_stiffness_n_m_per_rad=2.0e4'), 10.0),
    (('operating.input_speed_rad_s=-130.0', OTHER), 20.0),
    (('faults.gear_1.runout_eccentricity_m=6e-6', 'faults.gear_1.runout_angle_rad=2.0',
      'faults.gear_2.index_error_amplitudes_m=[3e-6, 1e-6]',
      'bearings.housing_damping_n_s_per_m=900.0'), 40.0),
)


READINGS = {'point': 'step_average', 'step_average': 'point'}


def _pair(width: int, reading: str):
    """A batch of the first ``width`` VARIED lanes and their single runs, torques set."""
    chosen = VARIED[:width] if width != 3 else (VARIED[1], VARIED[2], VARIED[4])
    cfgs = [config(*(x for x in o if x != OTHER),
                   f'simulation.mesh_antialias={READINGS[reading] if OTHER in o else reading}')
            for o, _ in chosen]
    batch = BatchedStepper(cfgs, kernel='lane_major')
    singles = [RigStepper(c, mesh_tables=batch.steppers[0].mesh_tables) for c in cfgs]
    for lane, (_, torque) in enumerate(chosen):
        for s in (batch.steppers[lane], singles[lane]):
            s.set_operating_point(output_torque_n_m=torque, ramp_duration_s=0.002)
    return batch, singles


@pytest.mark.parametrize('reading', ['point', 'step_average'])
@pytest.mark.parametrize('width', [1, 3, 8])
def test_each_lane_equals_its_single_run(width, reading):
    """Three blocks continued from the carried work, as the single runs continue them.

    Lane 1 changes speed at the second block: it (alone) begins afresh there, as its single
    run does; on the step-averaged reading a fresh begin at every block would differ from the
    single run's continued stepping by about 1e-5 relative.
    """
    batch, singles = _pair(width, reading)
    assert batch._lane_major
    for k, n in enumerate((1200, 700, 1100)):        # 3000 samples, blocks of three lengths
        if k == 1 and width > 1:                     # a speed change on lane 1 only
            for s in (batch.steppers[1], singles[1]):
                s.set_operating_point(input_speed_rad_s=-120.0, ramp_duration_s=0.003)
        blocks = batch.advance(n)
        for lane, s in enumerate(singles):
            _assert_same(blocks[lane], s.advance(n), f'width {width} lane {lane} block {k}')
            _assert_same_chain(batch.steppers[lane], s, f'width {width} lane {lane}')
    for lane, s in enumerate(singles):
        np.testing.assert_array_equal(batch.steppers[lane].state, s.state)
    assert lanes._advance_ode3.signatures             # the batch ran on the lane-major kernel
    if width == 8:                                    # the lanes really differ
        te = [b.state[md.TH_1R1] + b.state[md.TH_2R1] for b in batch.steppers]
        assert len(set(te)) == 8


def test_the_kernel_choice():
    """By default ode3 batches of MIN_LANES point-reading lanes or more run lane-major."""
    point = config('simulation.mesh_antialias=point')
    narrow = [point] * (lanes.MIN_LANES - 1)
    assert not BatchedStepper(narrow)._lane_major
    assert BatchedStepper(narrow + [point])._lane_major
    assert not BatchedStepper(narrow + [point], kernel='per_lane')._lane_major
    averaged = config('simulation.mesh_antialias=step_average')
    assert not BatchedStepper(narrow + [averaged])._lane_major
    assert BatchedStepper(narrow + [averaged], kernel='lane_major')._lane_major
    with pytest.raises(ValueError, match='ode3 lanes only'):
        BatchedStepper([config('simulation.integrator=verlet')], kernel='lane_major')
    with pytest.raises(ValueError, match='kernel must be'):
        BatchedStepper([config()], kernel='vector')


def test_a_lane_diverging_mid_block_stops_alone():
    """A lane diverging mid-block stops with the single run's status; the others go on.

    Lane 1 of 3 starts with its gear 1 spinning 5000 rad/s faster than its shaft: the mesh
    throws the gear out of its bounds some 13 samples into the block (y_1R1 beyond 1 mm at
    0.17 ms here), reported at the single run's very sample and dof; lanes 0 and 2 go on
    equal to their single runs, in that block and the next.
    """
    cfgs = [config(*VARIED[i][0], 'simulation.mesh_antialias=point') for i in (0, 1, 2)]
    batch = BatchedStepper(cfgs, kernel='lane_major')
    singles = [RigStepper(c, mesh_tables=batch.steppers[0].mesh_tables) for c in cfgs]
    for s in (batch.steppers[1], singles[1]):
        s._u[md.N_DOF + md.TH_1R1] += 5000.0
    blocks = batch.advance(500)
    with pytest.raises(SimulationDiverged) as ref:
        singles[1].advance(500)
    assert isinstance(blocks[1], SimulationDiverged)
    assert str(blocks[1]) == str(ref.value)
    assert 0.0 < blocks[1].time_s < 500 / batch.sample_rate_hz     # mid-block
    for lane in (0, 2):
        _assert_same(blocks[lane], singles[lane].advance(500), f'healthy lane {lane}')
    blocks = batch.advance(300)
    assert blocks[1] is None
    for lane in (0, 2):
        _assert_same(blocks[lane], singles[lane].advance(300), f'healthy lane {lane}, next')
        np.testing.assert_array_equal(batch.steppers[lane].state, singles[lane].state)
