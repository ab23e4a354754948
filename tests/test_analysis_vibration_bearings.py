"""Vibration: the bearings' ball-pass lines left out of the modulation tests (issue 9, bpf9).

``gear_rig.contract.truth.BearingKinematics`` / ``NominalBearings`` (parsed from the rig
file's ``bearings`` section), ``vibration.bearing_line_orders`` and
``vibration.bearing_modulation_orders``.

References: the textbook defect frequencies of a rolling bearing with a fixed outer ring
(Randall, *Vibration-based Condition Monitoring*, 2011, ch. 2: ``BPFO = (Z_b / 2)(1 - d / D_p
cos alpha)``), evaluated by hand for Table 1's SKF 209-size bearing; the simulator's own cage
ratio (``gear_sim.params.BearingParams.cage_ratio``) as an independent implementation; the
order bookkeeping of set B case 85 (docs/analysis.md, Calibration, "B.85").
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from gear_analysis.diagnosis import vibration as vb
from gear_rig.contract.truth import (BearingKinematics, GroundTruthError, NominalBearings,
                                     bearing_kinematics, gearing_from_config_yaml,
                                     nominal_gearing)

RIG_FILE = Path(__file__).resolve().parents[1] / 'config' / 'table1_rig.yaml'
TABLE1 = {'n_balls': 9, 'ball_diameter_m': 12.7e-3, 'outer_race_diameter_m': 77.706e-3,
          'inner_race_diameter_m': 52.291e-3, 'contact_angle_rad': 0.0}
GEARS = 'gears: {n_teeth_1: 25, n_teeth_2: 31, module_m: 3.175e-3, pressure_angle_rad: 0.349}\n'


def _table1() -> NominalBearings:
    kin = bearing_kinematics(TABLE1)
    return NominalBearings(kin, kin)


def test_bpfo_of_table_1_bearing_against_the_textbook_formula_by_hand():
    # D_p = (77.706 + 52.291) / 2 = 64.9985 mm; d / D_p = 12.7 / 64.9985 = 0.195389;
    # BPFO = 4.5 x (1 - 0.195389) = 3.62075 orders (by hand, 6 digits); FTF = 0.40231,
    # BPFI = 4.5 x 1.195389 = 5.37925, BSF = (64.9985 / 25.4)(1 - 0.195389^2) = 2.46130
    b = bearing_kinematics(TABLE1)
    assert b.pitch_diameter_m == pytest.approx(64.9985e-3, abs=1e-10)
    assert b.bpfo_order == pytest.approx(3.62075, abs=1e-5)
    assert b.ftf_order == pytest.approx(0.40231, abs=1e-5)
    assert b.bpfi_order == pytest.approx(5.37925, abs=1e-5)
    assert b.bsf_order == pytest.approx(2.46130, abs=1e-5)
    assert b.bpfo_order + b.bpfi_order == pytest.approx(9.0, abs=1e-12)   # Z_b, an identity
    # the simulator's cage (ball-set) ratio from the same rig file: the same ball pass
    from gear_sim.params import load_config
    cfg = load_config(RIG_FILE)
    assert cfg.bearings.n_balls * cfg.bearings.cage_ratio == pytest.approx(b.bpfo_order,
                                                                           rel=1e-12)


def test_rig_file_and_ground_truth_layouts_give_the_bearings_of_both_shafts():
    g = gearing_from_config_yaml(RIG_FILE.read_text())          # nested under the node name
    assert g.bearings is not None and g.bearings.shaft_1 == g.bearings.shaft_2
    assert g.bearings.of_shaft(2).n_balls == 9
    assert g.bearings.of_shaft(1).bpfo_order == pytest.approx(3.62075, abs=1e-5)
    dotted = GEARS + ''.join(f'bearings.{k}: {v}\n' for k, v in TABLE1.items())
    assert gearing_from_config_yaml(dotted).bearings == g.bearings
    # the simulator's GroundTruth.config_yaml (what a bag and the live analyser read)
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.params import load_config
    gt = RigStepper(load_config(RIG_FILE, ['bearings.n_balls=8'])).ground_truth()
    eight = gearing_from_config_yaml(gt.config_yaml).bearings
    assert eight.shaft_1.n_balls == eight.shaft_2.n_balls == 8
    assert eight.shaft_1.bpfo_order == pytest.approx(4.0 * (1 - 12.7 / 64.9985), rel=1e-9)
    # no bearings section: no bearing data, the gearing as before
    plain = gearing_from_config_yaml(GEARS)
    assert plain.bearings is None
    assert plain == nominal_gearing(25, 31, 3.175e-3, 0.349)


@pytest.mark.parametrize('change, message', [
    ({'n_balls': 'nine'}, 'bearings.n_balls'),
    ({'n_balls': 9.5}, 'bearings.n_balls'),
    ({'n_balls': 2}, 'bearings.n_balls'),
    ({'n_balls': True}, 'bearings.n_balls'),
    ({'ball_diameter_m': -1e-3}, 'bearings.ball_diameter_m'),
    ({'ball_diameter_m': float('nan')}, 'bearings.ball_diameter_m'),
    ({'ball_diameter_m': 70e-3}, 'bearings.ball_diameter_m'),
    ({'outer_race_diameter_m': None}, 'bearings.outer_race_diameter_m'),
    ({'inner_race_diameter_m': 80e-3}, 'bearings.inner_race_diameter_m'),
    ({'contact_angle_rad': 1.6}, 'bearings.contact_angle_rad'),
    ({'contact_angle_rad': 'steep'}, 'bearings.contact_angle_rad'),
])
def test_bad_bearing_values_are_errors_naming_the_key(change, message):
    values = dict(TABLE1, **change)
    with pytest.raises(GroundTruthError, match=message.replace('.', r'\.')):
        bearing_kinematics(values)
    text = GEARS + 'bearings: {' + ', '.join(f'{k}: {v!r}' if isinstance(v, str) else
                                             f'{k}: {v}' for k, v in values.items()) + '}\n'
    text = text.replace('nan', '.nan').replace('None', 'null')
    with pytest.raises(GroundTruthError, match=message.replace('.', r'\.')):
        gearing_from_config_yaml(text)


def test_missing_bearing_key_and_non_mapping_are_errors():
    values = {k: v for k, v in TABLE1.items() if k != 'ball_diameter_m'}
    with pytest.raises(GroundTruthError, match=r'lacks bearings\.ball_diameter_m'):
        bearing_kinematics(values)
    with pytest.raises(GroundTruthError, match='bearings must be a mapping'):
        bearing_kinematics([9, 12.7e-3])
    # the contact angle may be left out (0, a deep-groove bearing under radial load)
    no_angle = {k: v for k, v in TABLE1.items() if k != 'contact_angle_rad'}
    assert bearing_kinematics(no_angle) == bearing_kinematics(TABLE1)
    with pytest.raises(GroundTruthError, match='NominalBearings'):
        nominal_gearing(25, 31, 3.175e-3, 0.349, bearings=TABLE1)


def test_order_bookkeeping_of_set_b_case_85():
    # 25/31, gear 2 the target (2665 rpm at the input; the orders do not depend on the speed):
    # the input shaft's 2 BPFO = 7.24150 input orders lies at 7.24150 x 31 / 25 = 8.97946
    # orders of shaft 2, 0.0205 from order 9. Gear 2 is averaged over 8 revolutions (a window
    # of 10 input revolutions x 25 / 31): 0.0205 < 0.5 / 8 = 0.0625, order 9 is left out; no
    # other line of K = 3 lands within 0.0625 of an integer 1..15.
    lines = vb.bearing_line_orders(_table1(), 2, 31 / 25)
    assert lines.size == 2 * vb.BEARING_HARMONICS
    assert lines[:3] == pytest.approx([3.62075, 7.24150, 10.86225], abs=1e-5)  # own shaft
    assert lines[4] == pytest.approx(8.97946, abs=1e-5)                       # input's 2 BPFO
    assert list(vb.bearing_modulation_orders(lines, 31, 8, 15)) == [9]
    # 0.5 / R against the distance 0.02054: R = 24 still leaves order 9 out, R = 25 keeps it
    assert list(vb.bearing_modulation_orders(lines, 31, 24, 15)) == [9]
    assert list(vb.bearing_modulation_orders(lines, 31, 25, 15)) == []
    # gear 1 over 10 revolutions: no line near an integer (the nearest, 3 BPFO_2 x 25 / 31 =
    # 8.760, is 0.24 away)
    lines_1 = vb.bearing_line_orders(_table1(), 1, 25 / 31)
    assert lines_1[5] == pytest.approx(3 * 3.62075 * 25 / 31, abs=1e-5)
    assert list(vb.bearing_modulation_orders(lines_1, 25, 10, 12)) == []
    # the additive line itself sits at |l - m Z| from harmonic m: l = 27.1 with Z = 25 lies
    # at 2.1, i.e. 0.1 from order 2 (left out where 0.1 < 0.5 / R: R = 4, not R = 5)
    assert list(vb.bearing_modulation_orders([27.1], 25, 4, 12)) == [2]
    assert list(vb.bearing_modulation_orders([27.1], 25, 5, 12)) == []
    # no bearing data: no line, nothing left out
    assert vb.bearing_line_orders(None, 2, 31 / 25).size == 0
    assert vb.bearing_modulation_orders(None, 31, 8, 15).size == 0


def _record(rng, *, z, n, n_rev, line_order, line_am, tooth_order, tooth_pm, noise, n_ch=4):
    """(R, n, C) revolutions of mesh harmonics 1..6, AM by an asynchronous line, tooth-wise PM.

    The carrier ``sum_h A_h cos(h Z phi)`` is amplitude-modulated at the (non-integer) shaft
    order ``line_order`` (a bearing's varying compliance: the lines at ``h Z +- l``) by
    ``line_am``, and phase-modulated at the integer order ``tooth_order`` by ``h tooth_pm``
    (a tooth-wise index error); white noise per channel, a different gain and phase each.
    """
    phi = 2 * np.pi * (np.arange(n_rev)[:, None] + np.arange(n)[None, :] / n)   # (R, n)
    amps = [1.0, 0.6, 0.4, 0.3, 0.2, 0.15]
    gains = np.linspace(0.5, 1.5, n_ch)
    phases = np.linspace(0.0, 2.5, n_ch)
    am = 1.0 + line_am * np.cos(line_order * phi + 0.4)
    out = np.stack([g * am * sum(a * np.cos(h * z * phi + c0 * h
                                            + h * tooth_pm * np.cos(tooth_order * phi - 0.9))
                                 for h, a in enumerate(amps, start=1))
                    for g, c0 in zip(gains, phases)], axis=-1)
    return out + noise * rng.standard_normal(out.shape)


def _features(revs, **kw):
    coef = np.fft.rfft(revs, axis=1) * (2.0 / revs.shape[1])
    return vb.features_from_coefficients(coef, revs.shape[1], n_teeth=31, other_teeth=25,
                                         **kw)[0]


def test_a_ball_pass_line_near_an_integer_order_is_flagged_without_the_bearings_only():
    # B.85's case in miniature: gear 2 of a 25/31 pair over 8 revolutions, a 2 % AM at the
    # input shaft's 2 BPFO (8.97946 orders of shaft 2), noise 0.01 per channel (seeded). Without
    # the bearings the tooth-wise test reads it as modulation at order 9 (-log10 p 5.6, above
    # the shipped 4); with Table 1's bearings order 9 is left out and the record reads healthy
    # (2.1: what is left is the line's leakage into orders 8 and 10, about 0.02 / 1 of it, per
    # revolution as nearly synchronous as the line). A real tooth-wise PM of 2 mrad at order 3
    # (away from every line and from the other shaft's orders, tooth_orders(31, 8, 25)) is
    # still detected with them (7.7).
    n, n_rev = 512, 8
    line = 2 * bearing_kinematics(TABLE1).bpfo_order * 31 / 25
    lines = vb.bearing_line_orders(_table1(), 2, 31 / 25)
    assert 3 in vb.tooth_orders(31, n_rev, 25)
    # the 10-revolution constants shipped before vib12 (tooth_log10p 4.0; the 40-revolution
    # ones raise it to 9.294, above this miniature's 5.6 either way)
    th10 = dataclasses.replace(vb.VIBRATION_CALIBRATED, tooth_log10p=4.0)
    healthy = _record(np.random.default_rng(86), z=31, n=n, n_rev=n_rev, line_order=line,
                      line_am=0.02, tooth_order=3, tooth_pm=0.0, noise=0.01)
    without = _features(healthy)
    with_b = _features(healthy, bearing_lines=lines)
    assert without.tooth_log10p > 5.0 and without.n_bearing_orders == 0
    assert with_b.tooth_log10p < 3.0
    assert with_b.n_bearing_orders == 1 and with_b.bearing_order1 == 0
    assert vb.classify_vibration(without, th10).fault == 'index_error'
    assert vb.classify_vibration(with_b, th10).fault == 'healthy'
    faulty = _record(np.random.default_rng(186), z=31, n=n, n_rev=n_rev, line_order=line,
                     line_am=0.02, tooth_order=3, tooth_pm=2e-3, noise=0.01)
    f = _features(faulty, bearing_lines=lines)
    assert f.tooth_log10p > 6.0 and f.n_bearing_orders == 1
    assert vb.classify_vibration(f, th10).index_error_detected


def test_no_bearings_path_is_the_rule_before():
    # bearing_lines None (a bag or caller without bearing data), an empty list, or lines that
    # land near no integer order: exactly the features of the tooth-wise orders of
    # tooth_orders alone (the code path before the bearings), bit for bit
    revs = _record(np.random.default_rng(3), z=31, n=512, n_rev=8, line_order=8.98,
                   line_am=0.01, tooth_order=3, tooth_pm=1e-3, noise=0.02)
    coef = np.fft.rfft(revs, axis=1) * (2.0 / 512)
    ref = vb.mesh_wide_features(coef, 31, np.arange(1, 7), vb.tooth_orders(31, 8, 25))
    for lines in (None, [], [3.3, 7.5]):
        f = _features(revs, bearing_lines=lines)
        assert f.n_bearing_orders == 0 and f.bearing_order1 == 0
        for key, value in ref.items():
            assert getattr(f, key) == value, (lines, key)
    assert _features(revs) == _features(revs, bearing_lines=None)


def test_a_line_at_order_one_leaves_the_order_one_tests_out():
    # a line at |Z - l| = 1.01 from a mesh harmonic (l = 29.99 with Z = 31, R = 8): it would
    # read as a once-per-turn modulation; the order-1 tests are not made (0) and flagged
    revs = _record(np.random.default_rng(5), z=31, n=512, n_rev=8, line_order=29.99,
                   line_am=0.01, tooth_order=3, tooth_pm=0.0, noise=0.02)
    assert list(vb.bearing_modulation_orders([29.99], 31, 8, 15)) == [1]
    plain = _features(revs)
    f = _features(revs, bearing_lines=[29.99])
    assert plain.order1_harmonic_log10p > 4.0               # the line reads as order 1
    assert f.bearing_order1 == 1 and f.n_bearing_orders == 0
    assert f.order1_log10p == f.pm1_log10p == f.am1_log10p == f.order1_harmonic_log10p == 0.0
    assert vb.classify_vibration(f).fault == 'healthy'
    assert math.isfinite(f.tooth_log10p)


def test_bearing_kinematics_is_a_plain_dataclass():
    b = BearingKinematics(9, 12.7e-3, 0.5 * (77.706e-3 + 52.291e-3))
    assert b.contact_angle_rad == 0.0 and b == bearing_kinematics(TABLE1)


def test_set_b_case_85_reads_healthy_with_the_bearings_of_its_configuration(monkeypatch):
    # gear_sim through the measured chain, set B case 85 of the labelled set (25/31, 2665 rpm,
    # 130 N m, healthy, 0.5 m/s^2 accelerometer noise; the dataset script's overrides and its
    # fixed torque grid of the mesh tables). Measured in the labelled set (FEATURES_VERSION 16:
    # the point mesh reading, 6 harmonics, no line fit, pinned here): gear 2's tooth_log10p 4.16
    # without the bearings (read index error, the threshold 4.0), 0.32 with them (order 9 left
    # out). FEATURES_VERSION 17 reads it healthy with its bearings: 6e-5 in the labelled set.

    from gear_analysis.diagnosis import sources
    from gear_analysis.diagnosis.sources import AnalysisSettings
    from test_analysis_vibration_alias import dataset_script

    mvd = dataset_script()
    case = {'id': 85, 'seed_set': 777, 'z1': 25, 'z2': 31, 'label': 'healthy',
            'torque_n_m': 129.651447114781, 'speed_rad_s': 279.12172596058986,
            'accelerometer_noise_m_s2': 0.5, 'seed': 1557287256,
            'faults': {'gear_1': {}, 'gear_2': {}}, 'kinds': {}}
    settings = AnalysisSettings(window_revolutions=10, vibration_window_revolutions=10)
    signals, geometry = mvd.simulate(case)                      # FEATURES_VERSION 17
    shipped = {x.target: (x.fault, x.features())
               for x in sources.analyze_vibration(signals, geometry, settings=settings).gears}
    assert shipped['gear_2'][0] == 'healthy' and shipped['gear_2'][1]['tooth_log10p'] < 0.01
    load = mvd.load_case_config                                 # FEATURES_VERSION 16
    monkeypatch.setattr(mvd, 'load_case_config', lambda c, first=(): load(
        c, first=tuple(first) + ('simulation.mesh_antialias=point',)))
    monkeypatch.setattr(vb, 'MESH_WIDE_HARMONICS', 6)
    monkeypatch.setattr(vb, 'LINE_FIT_HARMONICS', 0)
    signals, geometry = mvd.simulate(case)
    assert geometry.bearings == _table1()
    out = {}
    # the 10-revolution constants of that time (tooth_log10p 4.0; vib12 ships 9.294 for 40)
    th10 = dataclasses.replace(vb.VIBRATION_CALIBRATED, tooth_log10p=4.0)
    for name, g in (('with', geometry), ('without', dataclasses.replace(geometry,
                                                                        bearings=None))):
        d = sources.analyze_vibration(signals, g, settings=settings, thresholds=th10)
        out[name] = {x.target: (x.fault, x.features()) for x in d.gears}
    fault, f = out['without']['gear_2']
    assert f['tooth_log10p'] == pytest.approx(4.16, abs=0.05) and fault == 'index_error'
    assert f['n_bearing_orders'] == 0 and f['n_revolutions'] == 8
    fault, f = out['with']['gear_2']
    assert f['tooth_log10p'] == pytest.approx(0.32, abs=0.05) and fault == 'healthy'
    assert f['n_bearing_orders'] == 1 and f['bearing_order1'] == 0
    # gear 1 (10 revolutions): no line near a tooth-wise order, the same features either way
    assert out['with']['gear_1'][1] == dict(out['without']['gear_1'][1])
    assert out['with']['gear_1'][0] == 'healthy'


def test_the_gears_are_checked_before_the_bearings():
    # a configuration bad in both: the gears' error is the one reported (as before bpf9)
    text = ('gears: {n_teeth_1: abc, n_teeth_2: 31, module_m: 3.175e-3, pressure_angle_rad: '
            '0.349}\nbearings: {n_balls: nine}\n')
    with pytest.raises(GroundTruthError, match='gears of the configuration are not numeric'):
        gearing_from_config_yaml(text)


@pytest.mark.parametrize('text, message', [
    (GEARS + 'bearings: {n_balls: 9}\n', r'lacks bearings\.ball_diameter_m'),          # partial
    (GEARS + 'bearings: hello\n', 'bearings must be a mapping'),
    (GEARS + 'bearings: [9, 0.0127]\n', 'bearings must be a mapping'),
    (GEARS + 'node: {ros__parameters: {bearings: 9}}\n', 'bearings must be a mapping'),
    # an integer of 5000 digits (Python refuses to convert more than 4300) and nesting deeper
    # than the parser's recursion: PyYAML raises ValueError / RecursionError, not YAMLError
    (GEARS + 'bearings: {n_balls: ' + '9' * 5000 + '}\n', 'cannot be read: ValueError'),
    ('gears: {n_teeth_1: ' + '9' * 5000 + '}\n', 'cannot be read: ValueError'),
    (GEARS + 'x: ' + '[' * 20000 + ']' * 20000 + '\n', 'cannot be read: RecursionError'),
    # 10**400 teeth is an integer but no float
    ('gears: {n_teeth_1: 1' + '0' * 400 + ', n_teeth_2: 31, module_m: 3.175e-3, '
     'pressure_angle_rad: 0.349}\n', 'not numeric'),
])
def test_a_partial_or_hostile_configuration_is_a_ground_truth_error(text, message):
    # the live analyser (analyzer_node._on_ground_truth) rejects a GroundTruthError with a
    # reason and goes on; any other exception would end its executor (review8)
    with pytest.raises(GroundTruthError, match=message):
        gearing_from_config_yaml(text)
    # an empty bearings section is none: the gearing without bearing data
    assert gearing_from_config_yaml(GEARS + 'bearings:\n').bearings is None


def test_the_section_search_visits_each_mapping_once_without_recursion():
    from gear_rig.contract import truth

    class Counted(dict):
        """A mapping that counts its lookups (one per visit of the search)."""

        visits = 0

        def get(self, *args):
            Counted.visits += 1
            return super().get(*args)

    # YAML aliases share one subtree: 4 references per level, 12 levels, 13 distinct mappings
    # (4**12 = 16.8 million paths to the leaf); a search per path visits those millions
    node = Counted(leaf=1.0)
    for _ in range(12):
        node = Counted(a=node, b=node, c=node, d=node)
    assert truth._find_section(Counted(x=node), 'bearings') is None
    assert Counted.visits == 14
    # a chain of 5000 nested mappings (deeper than Python's recursion limit of 1000) with the
    # section at the bottom
    deep = {'bearings': dict(TABLE1)}
    for i in range(5000):
        deep = {f'k{i}': deep}
    assert truth._find_section(deep, 'bearings') == TABLE1
    # depth first, the keys in order: the first match wins, as before
    assert truth._find_section({'a': {'b': {'bearings': {'n': 1}}}, 'bearings.n': 2},
                               'bearings') == {'n': 2}
    assert truth._find_section({'a': {'b': {'bearings': {'n': 1}}}, 'c': {'bearings': {'n': 3}}},
                               'bearings') == {'n': 1}


def test_the_eighth_ball_pass_harmonic_sits_next_to_order_one_on_a_28_28_pair():
    # By hand: 8 BPFO = 8 x 3.62075 = 28.9660 orders; with Z = 28 it sits at modulation offset
    # 28.9660 - 28 = 0.9660 of every mesh harmonic, 0.0340 below order 1 (at any speed: the
    # orders are kinematic). Over 10 revolutions that is 0.34 of a cycle, inside the 1 / R = 0.1
    # the fit takes; bpf9's K = 3 lines do not reach it. Over 30 revolutions (1.02 cycles) it
    # is resolved and not fitted. docs/analysis.md, Calibration ("the line fit", vib11).
    lines = vb.bearing_line_orders(_table1(), 1, 1.0, n_harmonics=10)
    offs = vb.line_offsets(lines, 28, np.arange(1, 14), 10, cycles=1.0)
    assert offs[0] == pytest.approx([8 * 3.62075 - 29.0], abs=1e-4)
    assert offs[0][0] == pytest.approx(-0.0340, abs=1e-4)
    assert all(o.size == 0 for o in offs[1:])          # no other order of 28/28 has a line
    k3 = vb.bearing_line_orders(_table1(), 1, 1.0, n_harmonics=3)
    assert all(o.size == 0 for o in vb.line_offsets(k3, 28, np.arange(1, 14), 10, cycles=1.0))
    assert vb.line_offsets(lines, 28, [1], 30, cycles=1.0)[0].size == 0
    # the tolerance is cycles / R on the signed offset; no lines, no offsets
    assert vb.line_offsets(lines, 28, [1], 29, cycles=1.0)[0].size == 1      # 0.986 cycles
    assert vb.line_offsets(None, 28, [1, 2], 10)[1].size == 0


def test_line_fit_test_without_lines_is_the_plain_f_test():
    # J = 0: the least-squares mean is the mean, the residual scatter the sample scatter, so T
    # and -log10 p are those of mesh_modulation's test, F(2, 2R - 2) (to rounding)
    rng = np.random.default_rng(11)
    x = rng.standard_normal(10) + 1j * rng.standard_normal(10) + (0.3 - 0.2j)
    mu, t, lp = vb.line_fit_test(x, [])
    s2 = np.sum(np.abs(x - x.mean()) ** 2) / 9
    assert mu == pytest.approx(x.mean(), rel=1e-12)
    assert t == pytest.approx(abs(x.mean()) ** 2 / (s2 / 10), rel=1e-12)
    assert lp == pytest.approx(float(vb.f2_log10_sf(t, 18.0)), rel=1e-12)


def test_line_fit_test_keeps_its_false_alarm_rate_beside_a_strong_line():
    # 4000 seeded records of R = 10 revolutions: white circular Gaussian scatter (unit
    # variance) plus a line 5 standard deviations strong turning 2 pi x -0.034 per revolution
    # (the 28/28 pair's 8 BPFO), no synchronous part. The plain test (the mean against the
    # scatter) reads the line as synchronous; the fit keeps the nominal rate: the complex
    # linear model's T is exactly F(2, 2 (R - 2)) under the null. Tolerances: 4 binomial
    # standard deviations (5 %: +-1.4 %, 1 %: +-0.63 %, 0.1 %: +-0.2 %).
    rng = np.random.default_rng(2026)
    r = np.arange(10)
    line = np.exp(2j * np.pi * -0.034 * r)
    lp_fit, lp_plain = [], []
    for _ in range(4000):
        x = ((rng.standard_normal(10) + 1j * rng.standard_normal(10)) / math.sqrt(2.0)
             + 5.0 * np.exp(2j * np.pi * rng.random()) * line)
        lp_fit.append(vb.line_fit_test(x, [-0.034])[2])
        lp_plain.append(vb.line_fit_test(x, [])[2])
    lp_fit, lp_plain = np.array(lp_fit), np.array(lp_plain)
    for level, rate, tol in ((1.30103, 0.05, 0.014), (2.0, 0.01, 0.0063), (3.0, 0.001, 0.002)):
        assert np.mean(lp_fit > level) == pytest.approx(rate, abs=tol), level
    assert np.mean(lp_plain > 4.0) > 0.5               # without the fit: a false alarm


def test_line_fit_test_estimates_the_synchronous_part_beside_the_line():
    # a synchronous value mu = 1.5 e^{0.7 i} beside the same line (amplitude 3, R = 20, the
    # line turning 0.68 cycles, so the two are separable): mean of mu over 2000 seeded records
    # within 4 standard errors of mu, and its scatter as (X^H X)^-1_00 predicts (within 10 %).
    rng = np.random.default_rng(7)
    r = np.arange(20)
    d = -0.034
    line = np.exp(2j * np.pi * d * r)
    mu0 = 1.5 * np.exp(0.7j)
    est = []
    for _ in range(2000):
        x = ((rng.standard_normal(20) + 1j * rng.standard_normal(20)) / math.sqrt(2.0)
             + mu0 + 3.0 * np.exp(2j * np.pi * rng.random()) * line)
        est.append(vb.line_fit_test(x, [d])[0])
    est = np.array(est)
    X = np.stack((np.ones(20), line), axis=1)
    g00 = float(np.real(np.linalg.inv(X.conj().T @ X)[0, 0]))
    se = math.sqrt(g00 / 2000)
    assert abs(est.mean() - mu0) < 4 * se
    assert np.mean(np.abs(est - mu0) ** 2) == pytest.approx(g00, rel=0.1)
    # a line the window cannot tell from a constant: no test (0), not a false alarm
    assert vb.line_fit_test(mu0 + 0 * r, [1e-9]) == (0j, 0.0, 0.0)


def test_line_fit_test_with_two_lines_the_window_cannot_tell_apart():
    # review9: two bearing lines 1e-12 orders apart (not merged by line_offsets' 1e-9) make the
    # columns of X nearly equal: X^H X is singular to rounding (condition ~1e22) without a
    # LinAlgError, and inverting it gave mu = 4.47 + 20.5i for data whose synchronous part is 2.
    # Over R = 10 revolutions they are one line (1e-11 cycles apart): the fit must read them as
    # the one line, to rounding of the basis (1e-6 relative), and keep its finite, valid test.
    rng = np.random.default_rng(1)
    x = rng.standard_normal(10) + 1j * rng.standard_normal(10) + 2.0
    one = vb.line_fit_test(x, [0.05])
    for gap in (1e-12, 1e-14):
        two = vb.line_fit_test(x, [0.05, 0.05 + gap])
        assert two[0] == pytest.approx(one[0], rel=1e-6), gap
        assert two[1] == pytest.approx(one[1], rel=1e-6) and two[2] == pytest.approx(one[2],
                                                                                     rel=1e-6)
    # three equal lines are the one line too; lines that are told apart keep their own fit
    assert vb.line_fit_test(x, [0.05] * 3)[0] == pytest.approx(one[0], rel=1e-9)
    sep = vb.line_fit_test(x, [0.05, -0.05])
    X = np.stack((np.ones(10), np.exp(0.1j * np.pi * np.arange(10)),
                  np.exp(-0.1j * np.pi * np.arange(10))), axis=1)
    beta = np.linalg.lstsq(X, x, rcond=None)[0]
    assert sep[0] == pytest.approx(beta[0], rel=1e-9)
