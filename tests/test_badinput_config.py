"""Every bad configuration gets a one-line ConfigError naming the key and the reason (issue 12).

Each case below is one that a hostile-config sweep found ending in a traceback, a NaN result or
a hang on the landed main; the expected message states the rule that now rejects it. The rules
and their derivations are in docs/errors.md, which maps every case of the issue to its test.
"""
from __future__ import annotations

import math
import pathlib
import re

import numpy as np
import pytest

from gear_sim.cli.main import main as gear_sim_main
from gear_sim.params import ConfigError, load_config
from gear_sim.validity import check_faults, check_gears, mesh_deflection_m

ROOT = pathlib.Path(__file__).resolve().parents[1]
BASE = ROOT / 'config' / 'table1_rig.yaml'


def _file(tmp_path, body: bytes | str, name: str = 'rig.yaml') -> pathlib.Path:
    p = tmp_path / name
    p.write_bytes(body if isinstance(body, bytes) else body.encode())
    return p


def _one_line_error(call) -> str:
    with pytest.raises(ConfigError) as info:
        call()
    text = str(info.value)
    assert text and '\n' not in text and len(text) < 600, text
    return text


@pytest.mark.parametrize('override, message', [
    # profile shift +1 on the standard rack: the tip-rounding centre sits on the rolling line
    # (y_c = r + (x - 1.25 + 0.25) m = r), the fillet envelope degenerates (was 0/0 -> NaN LTE)
    ('gears.profile_shift_1=1', r'profile_shift_1 = 1: .*generates no fillet.* < 1\.000'),
    # shift -1 on 28 teeth: undercut (ISO 21771 limit x_min = 1.25 - 0.25 (1 - sin a) -
    # 14 sin^2 a = -0.552; was a complex number in geometry.py)
    ('gears.profile_shift_2=-1', r'profile_shift_2 >= -0\.552'),
    # a sharp tip (radius 0) has no defined contact normal in the model (was ZeroDivisionError)
    ('gears.gear_tip_radius_per_module=0', r'gear_tip_radius_per_module = 0 is out of range'),
    # shifts -1/-1 on 200/200 teeth at 0.17 rad: inv(alpha_w) = inv(a) + 2 tan(a) (x1 + x2) /
    # (z1 + z2) < 0, no working pressure angle (was "must be real number, not complex"); the
    # limit -inv(0.17) 400 / (2 tan 0.17) = -0.0016566 * 400 / 0.343314 = -1.930
    ('gears.pressure_angle_rad=0.17,gears.n_teeth_1=200,gears.n_teeth_2=200,'
     'gears.profile_shift_1=-1,gears.profile_shift_2=-1',
     r'profile_shift_2 = -2 leaves no working pressure angle .* must exceed -1\.930'),
    ('gears.module_m.=1', r"malformed key .*got part ''"),
    ('gears.module_m.x=1', r'gears\.module_m is a value, not a parameter group'),
    ('.gears=1', r'malformed key'),
    # a 400-digit number: float() overflows (was OverflowError)
    ('gears.module_m=' + '9' * 400, r'gears\.module_m = 99999.*\(400 chars\) is out of range'),
    # 5000 digits: beyond Python's int conversion limit (was ValueError)
    ('gears.n_teeth_1=' + '7' * 5000, r'cannot parse value .*unreadable value'),
    ('gears.n_teeth_1=' + '[' * 2000, r'cannot parse value|nested'),
])
def test_bad_overrides_are_one_line_errors(override, message):
    overrides = override.split(',') if override.startswith('gears.pressure') else [override]
    text = _one_line_error(lambda: load_config(BASE, overrides))
    assert re.search(message, text), text


def test_duplicate_key_is_an_error(tmp_path):
    body = BASE.read_text().replace('      module_m: 3.175e-3\n',
                                    '      module_m: 3.175e-3\n      module_m: 1.0e-3\n')
    text = _one_line_error(lambda: load_config(_file(tmp_path, body)))
    assert 'duplicate key' in text and "'module_m'" in text and 'first at line' in text


@pytest.mark.parametrize('encode, message', [
    (lambda t: t.encode('utf-16'), 'UTF-16'),
    (lambda t: (t + '# Mößbauer\n').encode('latin-1'), r'not UTF-8 text \(byte 0xf6 on line'),
    (lambda t: bytes(np.random.default_rng(12).integers(0, 256, 4096, dtype=np.uint8)),
     'binary data|not UTF-8'),
])
def test_unreadable_encodings_are_one_line_errors(tmp_path, encode, message):
    p = _file(tmp_path, encode(BASE.read_text()))
    text = _one_line_error(lambda: load_config(p))
    assert re.search(message, text), text


def test_deep_nesting_and_huge_integers_in_a_file(tmp_path):
    deep = 'gear_simulator:\n  ros__parameters:\n    gears: ' + '[' * 5000 + ']' * 5000 + '\n'
    assert 'nest' in _one_line_error(lambda: load_config(_file(tmp_path, deep, 'deep.yaml')))
    mid = ('gear_simulator:\n  ros__parameters:\n    gears: ' + '{a: ' * 40 + '1' + '}' * 40
           + '\n')
    assert 'nested more than 32' in _one_line_error(
        lambda: load_config(_file(tmp_path, mid, 'mid.yaml')))
    big = BASE.read_text().replace('n_teeth_1: 28', 'n_teeth_1: ' + '1' * 5000)
    assert 'unreadable value' in _one_line_error(
        lambda: load_config(_file(tmp_path, big, 'big.yaml')))


def test_long_extends_chain_and_non_files(tmp_path):
    prev = BASE
    for i in range(40):
        prev = _file(tmp_path, f'gear_simulator:\n  ros__parameters:\n    extends: {prev}\n',
                     f'c{i}.yaml')
    assert 'longer than 16 files' in _one_line_error(lambda: load_config(prev))
    # a 15-file chain still loads: the limit counts files, not recursion depth
    short = BASE
    for i in range(15):
        short = _file(tmp_path, f'gear_simulator:\n  ros__parameters:\n    extends: {short}\n',
                      f's{i}.yaml')
    assert load_config(short).gears.n_teeth_1 == 28
    assert 'not a regular file' in _one_line_error(lambda: load_config(tmp_path))
    assert 'No such file' in _one_line_error(lambda: load_config(tmp_path / 'none.yaml'))


@pytest.mark.parametrize('overrides, message', [
    # 1 mm run-out: the centre distance closes by up to 1 mm, taking 2 e tan(alpha_w) = 728 um
    # of play, more than the 100 um backlash (was hundreds of NaN LTE positions)
    (['faults.gear_1.runout_eccentricity_m=1e-3'], r'runout_eccentricity_m: .* 727\.9 um'),
    # 1 mm index error: peak-to-peak 2 mm of flank position (was NaN LTE)
    (['faults.gear_1.index_error_amplitudes_m=[1e-3]'], r'gear_1 index errors: .* 2000 um'),
    # 64 harmonics of 1 mm (was a mesh force 988x nominal)
    (['faults.gear_2.index_error_amplitudes_m=[' + ', '.join(['1e-3'] * 64) + ']'],
     r'gear_2 index errors: .*would jam'),
    (['faults.gear_1.index_error_reference_tooth=29'],
     r'faults\.gear_1\.index_error_reference_tooth = 29 is not a tooth of a 28-tooth gear'),
    (['faults.gear_2.index_error_left_table_m=[1e-6, 2e-6]'],
     r'faults\.gear_2\.index_error_left_table_m has 2 values'),
    # 1000 N m on a 1 mm module with a 0.1 mm face (was NaN LTE)
    (['operating.output_torque_n_m=1000', 'gears.module_m=1e-3', 'gears.face_width_m=1e-4',
      'gears.shaft_radius_m=5e-3'],
     r'output_torque_n_m = 1000 N m: estimated mesh deflection .* exceeds the 100 um'),
    (['bearings.ball_diameter_m=0.02'], r'ball_diameter_m = 0\.02 m: the balls do not fit'),
    (['bearings.inner_groove_radius_m=6e-3'], r'inner_groove_radius_m = 0\.006 m is below the '
                                              r'ball radius'),
    (['bearings.n_balls=40'], r'n_balls = 40: at most 15 balls'),
    (['simulation.output_sample_rate_hz=1000', 'operating.input_speed_rad_s=1000'],
     r'output_sample_rate_hz = 1000 Hz is too low for the mesh frequency 4456 Hz'),
])
def test_physically_invalid_rigs_are_rejected_after_loading(overrides, message):
    text = _one_line_error(lambda: load_config(BASE, overrides))
    assert re.search(message, text), text
    # the strict per-key loading alone accepts them: the physical check is what refuses
    load_config(BASE, overrides, check_validity=False)


def test_ball_count_limit_is_the_pitch_circle_packing():
    # Table 1: d = 12.7 mm on D_p = (77.706 + 52.291) / 2 mm: pi / asin(d / D_p) = 15.98 -> 15
    d, dp = 12.7e-3, 0.5 * (77.706e-3 + 52.291e-3)
    assert math.floor(math.pi / math.asin(d / dp)) == 15
    load_config(BASE, ['bearings.n_balls=15'])


def test_jam_rule_against_the_backlash():
    cfg = load_config(BASE)
    pg = check_gears(cfg.gears)
    # e tan(alpha_w) limit: the largest run-out the 100 um backlash takes is j / (2 tan a_w)
    e_max = cfg.gears.backlash_m / (2.0 * math.tan(pg.operating_pressure_angle_rad))
    assert e_max == pytest.approx(137.4e-6, rel=1e-3)
    load_config(BASE, [f'faults.gear_1.runout_eccentricity_m={0.999 * e_max!r}'])
    with pytest.raises(ConfigError, match='would jam'):
        load_config(BASE, [f'faults.gear_1.runout_eccentricity_m={1.001 * e_max!r}'])
    # the shipped scenarios are far inside: 7 um amplitude -> 14 um peak-to-peak at most
    check_faults(load_config(ROOT / 'config/scenarios/index_error_both.yaml'), pg)


def test_mesh_deflection_estimate_is_iso_6336_stiffness():
    # Table 1 at 20 N m: F = T / rb2 = 20 / (0.5 * 28 * 3.175e-3 * cos 20 deg) = 478.8 N,
    # c_gamma b = 20 N/(mm um) * (210/206) * 6.35 mm -> 3.70 um
    cfg = load_config(BASE)
    pg = check_gears(cfg.gears)
    f = 20.0 / (0.5 * 28 * 3.175e-3 * math.cos(math.radians(20.0)))
    expected = f / (20.0e9 * 210.0 / 206.0 * 6.35e-3)
    assert mesh_deflection_m(cfg.gears, 20.0, pg) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(3.70e-6, rel=2e-3)


def test_gear_sim_exit_statuses_and_one_line(tmp_path, capsys):
    out = str(tmp_path / 'q.npz')
    cases = [
        (['quasistatic', str(BASE), '--set', 'gears.module_m.=1', '--output', out], 2,
         'malformed key'),
        (['quasistatic', str(BASE), '--torque', '0', '--output', out], 2, 'torque > 0'),
        # 400/399 teeth: 159600 mesh cycles x 64 positions; refused before any allocation
        (['quasistatic', str(BASE), '--set', 'gears.n_teeth_1=400', '--set',
          'gears.n_teeth_2=399', '--output', out], 2, '159600 mesh cycles x 64 positions'),
        (['quasistatic', str(BASE), '--mesh-cycles', '4', '--plot', str(tmp_path / 'p'),
          '--output', out], 2, '--plot needs at least one revolution of gear 1'),
        (['quasistatic', str(BASE), '--mesh-cycles', '0', '--output', out], 2,
         '--mesh-cycles must be >= 1'),
        (['simulate', str(BASE), '--duration', 'nan', '--output', str(tmp_path / 'b')], 2,
         '--duration must be a positive'),
        (['simulate', str(_file(tmp_path, b'\xff\xfe\x00')), '--duration', '1', '--output',
          str(tmp_path / 'b')], 2, 'UTF-16'),
        (['simulate', str(BASE), '--duration', '1', '--output', str(tmp_path)], 1, 'exists'),
    ]
    for argv, status, message in cases:
        assert gear_sim_main(argv) == status, argv
        err = capsys.readouterr().err.strip()
        assert '\n' not in err and message in err and 'Traceback' not in err, err
    assert not (tmp_path / 'q.npz').exists()


def _issue_case_files(tmp_path) -> dict[str, list[str]]:
    """The config cases of issue 12, each as the arguments that name the rig (file, --set)."""
    text = BASE.read_text()
    deep = 'gear_simulator:\n  ros__parameters:\n    gears: ' + '[' * 5000 + ']' * 5000 + '\n'
    chain = BASE
    for i in range(40):
        chain = _file(tmp_path, f'gear_simulator:\n  ros__parameters:\n    extends: {chain}\n',
                      f'chain{i}.yaml')
    dup = text.replace('      module_m: 3.175e-3\n',
                       '      module_m: 3.175e-3\n      module_m: 1.0e-3\n')
    assert dup != text

    def sets(*overrides):
        return [str(BASE)] + [a for o in overrides for a in ('--set', o)]

    return {
        'profile shift +1': sets('gears.profile_shift_1=1'),
        'profile shift -1': sets('gears.profile_shift_2=-1'),
        'sharp tip': sets('gears.gear_tip_radius_per_module=0'),
        'shifts -1/-1, 200/200 teeth, 0.17 rad': sets(
            'gears.pressure_angle_rad=0.17', 'gears.n_teeth_1=200', 'gears.n_teeth_2=200',
            'gears.profile_shift_1=-1', 'gears.profile_shift_2=-1'),
        'binary file': [str(_file(tmp_path, bytes(np.random.default_rng(12).integers(
            0, 256, 4096, dtype=np.uint8)), 'binary.yaml'))],
        'UTF-16 file': [str(_file(tmp_path, text.encode('utf-16'), 'utf16.yaml'))],
        'Latin-1 file': [str(_file(tmp_path, (text + '# Mößbauer\n').encode('latin-1'),
                                   'latin1.yaml'))],
        '5000-digit integer (--set)': sets('gears.n_teeth_1=' + '7' * 5000),
        '5000-digit integer (file)': [str(_file(tmp_path, text.replace(
            'n_teeth_1: 28', 'n_teeth_1: ' + '1' * 5000), 'big.yaml'))],
        'deep nesting': [str(_file(tmp_path, deep, 'deep.yaml'))],
        'extends chain of 40 files': [str(chain)],
        '--set gears.module_m.=1': sets('gears.module_m.=1'),
        '400-digit value': sets('gears.module_m=' + '9' * 400),
        'duplicate key': [str(_file(tmp_path, dup, 'dup.yaml'))],
        '1 mm run-out': sets('faults.gear_1.runout_eccentricity_m=1e-3'),
        '1 mm index error': sets('faults.gear_1.index_error_amplitudes_m=[1e-3]'),
        '64 harmonics of 1 mm': sets('faults.gear_2.index_error_amplitudes_m=['
                                     + ', '.join(['1e-3'] * 64) + ']'),
        '1000 N m, 1 mm module, 0.1 mm face': sets(
            'operating.output_torque_n_m=1000', 'gears.module_m=1e-3', 'gears.face_width_m=1e-4',
            'gears.shaft_radius_m=5e-3'),
    }


@pytest.mark.parametrize('command', ['quasistatic', 'simulate'])
def test_every_issue_config_case_is_exit_2_with_one_line(tmp_path, capsys, command):
    # through the command a user types: status 2, one line naming the command, no traceback,
    # nothing written
    out = tmp_path / 'out'
    for case, rig in _issue_case_files(tmp_path).items():
        argv = [command, *rig, '--output', str(out)]
        if command == 'simulate':
            argv += ['--duration', '0.01']
        status = gear_sim_main(argv)
        err = capsys.readouterr().err.strip()
        assert status == 2, (case, err)
        assert '\n' not in err and 'Traceback' not in err, (case, err)
        assert err.startswith(f'gear-sim {command}: configuration error: '), (case, err)
        assert not out.exists(), case
