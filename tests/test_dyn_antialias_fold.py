"""The step-averaged mesh reading against the step fold (``simulation.mesh_antialias``).

References: the fold's construction of ``tests/test_dyn_step_alias.py`` (set A case 182's
21/37 geometry, noise-free, at the speed where the fold of the 101st mesh harmonic lands on
order 1 exactly), and set A case 190 (25/31, healthy gear 1, 2561 rpm, 65 N m, the case's own
sensor noise), whose tooth-wise test a ``verlet_mm`` step per sample flags (docs/measurements.md,
the lead's revert of 65b46cd, and fold10). Measured (fold10): on the exact fold the order-1 PM
is 1.486 mrad for ``ode3`` x1 and 0.233 with the step average (ratio 0.16), 2.389 mrad for
``verlet_mm`` x1 and 0.548 with it (0.23), 0.128 for ``verlet_mm`` x4; case 190's tooth-wise
``-log10 p`` is 6.75 for ``verlet_mm`` x1, 0.007 with the step average, 0.01 for ``ode3`` x4.
The bounds sit about halfway (in ratio) between the measured values and no change.
"""
from __future__ import annotations

import pytest

from gear_analysis.diagnosis import sources
from gear_analysis.diagnosis.pipeline import AnalysisSettings
import test_dyn_step_alias as step_alias

_order1 = step_alias._order1
mvd = step_alias.mvd                  # the dataset-script fixture

AA = 'simulation.mesh_antialias=step_average'
#: the point reading, named: the rig file's default is step_average since issue 9's vib11
POINT = 'simulation.mesh_antialias=point'
VMM = 'simulation.integrator=verlet_mm'


@pytest.mark.parametrize('integrator, bound', [('ode3', 0.4), ('verlet_mm', 0.5)])
def test_the_step_average_shrinks_the_fold_on_order_1(mvd, monkeypatch, integrator, bound):
    setting = (f'simulation.integrator={integrator}',)
    point = _order1(mvd, monkeypatch, 1.0, 1, setting + (POINT,))[1]
    averaged = _order1(mvd, monkeypatch, 1.0, 1, setting + (AA,))[1]
    assert point > 1.0e-3, point                       # the fold is there (1.5-2.4 mrad)
    assert averaged < bound * point, (averaged, point)


def _tooth_log10p(mvd, monkeypatch, case, overrides, substeps=1):
    with monkeypatch.context() as mp:
        load = mvd.load_case_config
        mp.setattr(mvd, 'load_case_config',
                   lambda c, first=(): load(c, first=tuple(first) + tuple(overrides)))
        c = dict(case)
        c['substeps'] = substeps
        signals, geometry = mvd.simulate(c)
    d = sources.analyze_vibration(signals, geometry,
                                  settings=AnalysisSettings(window_revolutions=mvd.WINDOW,
                                                            vibration_window_revolutions=mvd.WINDOW))
    g1 = next(g for g in d.gears if g.target == 'gear_1')
    return g1.features()['tooth_log10p']


def test_the_step_average_removes_case_190s_healthy_tooth_flag(mvd, monkeypatch):
    case = mvd.make_cases(240, 20261216)[190]
    assert (case['z1'], case['z2']) == (25, 31)
    assert mvd.target_labels(case)['gear_1'] == 'healthy'
    point = _tooth_log10p(mvd, monkeypatch, case, (VMM, POINT))
    averaged = _tooth_log10p(mvd, monkeypatch, case, (VMM, AA))
    assert point > 4.0, point                          # the rules' threshold: a false alarm
    assert averaged < 1.0, averaged                    # the converged ode3 x4: 0.01
