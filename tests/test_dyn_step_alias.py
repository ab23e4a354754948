"""The fixed-step integrator folds mesh harmonics near the step rate onto low modulation orders.

Issue 9 (docs/measurements.md, "pmtrace"): a *healthy* 21/37 run of the labelled set (set A
case 182, 2121 rpm, 37 N m) carried a once-per-turn mesh PM of ~1.5 mrad. It is not the
analysis (exact angles instead of the tachometer, no foreign-shaft removal, bearing forces
instead of the housing's accelerations: the same PM) and not a physical effect: the ``ode3``
step (one per output sample at ``substeps_per_sample = 1``) samples the mesh force, whose kinks at
the contacts' entry and exit have harmonics far above the Nyquist frequency; the step's error
then carries the mesh harmonic ``n`` nearest to the step rate ``S fs`` down to
``|S fs - n Z f_shaft|``, i.e. to the modulation order ``(S fs / f_shaft) mod Z`` of every mesh
harmonic. Where that is within ``~0.5 / R`` of an integer the TSA of ``R`` revolutions keeps it
as steady modulation at that order; it rotates by ``360 deg x`` (its distance from the integer)
per revolution otherwise.

The references are that prediction (the fold's order from ``fs``, the speed and ``Z`` alone)
and its two consequences: a speed change of 0.02 % that moves the fold half an order away
removes the order-1 content, and four steps per sample (the fold at ``4 fs``, where the mesh
force has less content) shrink it. Healthy rig, no sensor noise, every mesh harmonic of the
TSA passband in the mesh-wide tests (the variant that flagged case 182).

What carries the mesh force's content near the step rate (docs/measurements.md, fold8): the
linear reading of the mesh tables (about 85 nodes per mesh pitch: the gap rate, hence the
damping force, jumps at every node and the stiffness kinks there) and the contact damping's
jump at contact onset (Kelvin-Voigt). The rig file reads the tables on a C1 grid 8x finer
(``simulation.mesh_table_refinement``), which brings the model closer to the quasi-static
solver at 8x resolution and shrinks this fold by a quarter; the optional damping ramp
(``simulation.mesh_damping_ramp_m``) shrinks it 5.7x with it here.
"""
from __future__ import annotations

import copy
import math

import pytest

from gear_analysis.diagnosis import sources
from gear_analysis.diagnosis import vibration as vb
from gear_analysis.diagnosis.pipeline import AnalysisSettings

from dataset_script import load_dataset_script

FS_HZ = 75000.0                      # the rig file's output sample rate
#: the mesh tables read at the point (the reading whose fold this file shows; the rig file reads
#: them step-averaged since issue 9's vib11: tests/test_dyn_antialias_fold.py)
POINT = 'simulation.mesh_antialias=point'
#: set A (seed 20261216) case 182 of scripts/make_vibration_dataset.py, without sensor noise
CASE = {'id': 182, 'seed_set': 20261216, 'z1': 21, 'z2': 37, 'label': 'healthy',
        'torque_n_m': 36.75082090974423, 'speed_rad_s': 222.0747484374193,
        'accelerometer_noise_m_s2': 0.0, 'seed': 271679043,
        'faults': {'gear_1': {}, 'gear_2': {}}, 'kinds': {}}


@pytest.fixture(scope='module')
def mvd():
    return load_dataset_script()


def _order1(mvd, monkeypatch, fold_order: float, substeps: int,
            overrides: tuple = ()) -> tuple[float, float]:
    """Gear 1's ``order1_log10p`` [1] and order-1 PM [rad] at ``fs / f_1 mod 21 = fold_order``.

    The 101st mesh harmonic lies near ``fs`` (2120-2122 rpm); ``substeps``: integration steps
    per output sample; ``overrides``: rig-file ``key=value`` settings added to the case's, after
    :data:`POINT` (this file is about the point reading's fold; the rig file's default is the
    step average since issue 9's vib11, and a later ``simulation.mesh_antialias`` wins). The
    PM is the magnitude of the complex mean PM of harmonic 1 at order 1 that
    ``vibration.mesh_modulation`` returns (recorded on its way out).
    """
    with monkeypatch.context() as mp:         # undone on return: the next call starts afresh
        mp.setattr(vb, 'MESH_WIDE_HARMONICS', None)
        calls = []
        modulation = vb.mesh_modulation

        def recording(coef, n_teeth, harmonics, orders, *args, **kwargs):
            out = modulation(coef, n_teeth, harmonics, orders, *args, **kwargs)
            calls.append((int(n_teeth), list(orders), out))
            return out

        mp.setattr(vb, 'mesh_modulation', recording)
        load = mvd.load_case_config
        mp.setattr(mvd, 'load_case_config',
                   lambda c, first=(): load(c, first=tuple(first) + (POINT,)
                                            + tuple(overrides)))
        case = copy.deepcopy(CASE)
        case['speed_rad_s'] = 2.0 * math.pi * FS_HZ / (21 * 101 + fold_order)
        if substeps != 1:
            case['substeps'] = substeps
        signals, geometry = mvd.simulate(case)
        d = sources.analyze_vibration(signals, geometry,
                                      settings=AnalysisSettings(window_revolutions=mvd.WINDOW,
                                                                vibration_window_revolutions=mvd.WINDOW))
    g1 = next(g for g in d.gears if g.target == 'gear_1')
    pm = [abs(out['pm'][orders.index(1)]) for z, orders, out in calls if z == 21 and 1 in orders]
    assert len(pm) == 1
    return dict(zip(g1.feature_names, g1.feature_values))['order1_log10p'], pm[0]


def _order1_log10p(mvd, monkeypatch, fold_order: float, substeps: int) -> float:
    return _order1(mvd, monkeypatch, fold_order, substeps)[0]


def test_case_182_is_the_fold_of_the_101st_mesh_harmonic():
    # fs / f_1 = 2121.983 = 21 x 101 + 0.983: the fold sits 0.017 orders from order 1, i.e. it
    # turns by 6 deg per revolution (a 10-revolution mean keeps 95.5 % of it)
    f1 = CASE['speed_rad_s'] / (2.0 * math.pi)
    assert (FS_HZ / f1) % 21 == pytest.approx(0.983, abs=5e-4)


def test_step_fold_on_order_1_reads_as_once_per_turn_modulation(mvd, monkeypatch):
    # measured (docs/measurements.md, pmtrace): 19.1 on the fold, 0.02 half an order off it,
    # 0.01 with four steps per sample; the bounds leave a decade to either side
    on = _order1_log10p(mvd, monkeypatch, 1.0, 1)
    off = _order1_log10p(mvd, monkeypatch, 0.5, 1)
    assert on > 8.0, on
    assert off < 2.0, off


def test_four_steps_per_sample_remove_the_fold_from_order_1(mvd, monkeypatch):
    # the same speed as the fold on order 1 above; with S = 4 the step fold is at order
    # (4 fs / f_1) mod 21 = 4.0 (and much weaker), the output sampling's own fold (order 1) holds
    # only the mesh force's physical content near fs, which is small
    assert _order1_log10p(mvd, monkeypatch, 1.0, 4) < 2.0


def test_c1_tables_and_the_damping_ramp_shrink_the_fold(mvd, monkeypatch):
    # the fold on order 1 (S = 1). Measured (docs/measurements.md, fold8): PM 1.909 mrad with
    # the tables read linearly on their own grid (main's model before fold8), 1.476 mrad on the
    # rig file's C1 grid 8x finer, 0.336 mrad with a 4 um damping ramp beside it (1.904 / 1.486 /
    # 0.329 with vib8's median channel weights). The mesh-wide
    # PM of a noise-free run is deterministic; the bounds sit halfway (in ratio) between the
    # measured values: the C1 grid removes a fifth and more, with the ramp three quarters and more
    linear = _order1(mvd, monkeypatch, 1.0, 1, ('simulation.mesh_table_refinement=1',))[1]
    c1 = _order1(mvd, monkeypatch, 1.0, 1)[1]
    ramp = _order1(mvd, monkeypatch, 1.0, 1, ('simulation.mesh_damping_ramp_m=4e-6',))[1]
    assert linear > 1.5e-3, linear
    assert c1 < 0.88 * linear, (c1, linear)
    assert ramp < 0.4 * linear, (ramp, linear)
