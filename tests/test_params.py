"""Strict parameter loading: every config in config/ loads; bad values are clear errors."""
from __future__ import annotations

import math
import pathlib

import pytest
from gear_sim.params import (
    ConfigError,
    RigConfig,
    apply_overrides,
    config_to_dict,
    flat_parameters,
    load_config,
    read_parameter_file,
    yaml_load,
)

ROOT = pathlib.Path(__file__).resolve().parents[1]
BASE = ROOT / 'config' / 'table1_rig.yaml'


RIG_FILES = [ROOT / 'config' / 'table1_rig.yaml',
             *sorted((ROOT / 'config' / 'scenarios').glob('*.yaml'))]


@pytest.mark.parametrize('path', RIG_FILES, ids=lambda p: p.name)
def test_every_shipped_rig_file_loads(path):
    # config/rig_nodes.yaml holds node parameters, not a rig: it names a rig file instead.
    cfg = load_config(path)
    assert isinstance(cfg, RigConfig)


def test_node_parameter_file_names_a_loadable_rig():
    doc = yaml_load((ROOT / 'config' / 'rig_nodes.yaml').read_text())
    params = doc['/**/gear_simulator']['ros__parameters']   # any namespace
    cfg = load_config(ROOT / params['config_file'], params['overrides'])
    assert cfg.operating.output_torque_n_m == pytest.approx(
        params['operating']['output_torque_n_m'], rel=1e-12)


def test_table1_values_are_the_papers():
    # Table 1 of the reference paper, in SI units.
    cfg = load_config(BASE)
    g, b, d = cfg.gears, cfg.bearings, cfg.dynamics
    assert (g.n_teeth_1, g.n_teeth_2) == (28, 28)
    assert g.module_m == pytest.approx(3.175e-3, rel=1e-12)
    assert g.pressure_angle_rad == pytest.approx(math.radians(20.0), rel=1e-12)
    assert g.face_width_m == pytest.approx(6.35e-3, rel=1e-12)
    assert b.contact_stiffness_n_per_m1p5 == pytest.approx(1.2e10, rel=1e-12)
    assert d.output_inertia_kg_m2 == pytest.approx(3.56e-4, rel=1e-12)
    # Race and ball diameters imply 15 um diametral clearance (design notes): 77.706-52.291-25.4.
    assert b.diametral_clearance_m == pytest.approx(15e-6, abs=1e-12)


def test_scenario_overlays_change_only_their_keys():
    base = config_to_dict(load_config(BASE))
    idx = config_to_dict(load_config(ROOT / 'config/scenarios/index_error_gear1.yaml'))
    assert idx['faults']['gear_1']['index_error_amplitudes_m'] == [7e-6]
    idx['faults']['gear_1']['index_error_amplitudes_m'] = []
    assert idx == base
    run = load_config(ROOT / 'config/scenarios/runout_gear1.yaml')
    assert run.faults.gear_1.runout_eccentricity_m == pytest.approx(7e-6, rel=1e-12)
    assert run.faults.gear_1.runout_angle_rad == pytest.approx(math.radians(270.0), rel=1e-12)


@pytest.mark.parametrize('override, message', [
    ('gears.module_m=-1', r'gears\.module_m = -1 is out of range \[0\.0001, 0\.1\] m'),
    ('gears.n_teeth_1=2.5', r'gears\.n_teeth_1 must be an integer in \[6, 400\]'),
    ('gears.n_teeth_1=true', r'gears\.n_teeth_1 must be an integer'),
    ('operating.output_torque_n_m=.nan', r'output_torque_n_m must be finite'),
    ('operating.output_torque_n_m=abc', r'output_torque_n_m must be a number'),
    ('faults.gear_1.index_error_amplitudes_m=[1e-2]', r'index_error_amplitudes_m\[0\] = 0\.01'),
    ('gears.modul_m=1', r'unknown parameter gears\.modul_m'),
    ('gears=1', r'is a parameter group'),
    ('gears.module_m', r'key=value'),
])
def test_bad_override_names_key_and_range(override, message):
    with pytest.raises(ConfigError, match=message):
        load_config(BASE, [override])


def _write(tmp_path, text, name='cfg.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_unknown_key_in_file_is_an_error(tmp_path):
    p = _write(tmp_path, f'gear_simulator:\n  ros__parameters:\n    extends: {BASE}\n'
                         '    gears:\n      modulus_m: 1.0\n')
    with pytest.raises(ConfigError, match=r'unknown parameter gears\.modulus_m'):
        load_config(p)


def test_missing_key_is_an_error(tmp_path):
    text = BASE.read_text().replace('      face_width_m: 6.35e-3\n', '')
    with pytest.raises(ConfigError,
                       match=r'missing parameter gears\.face_width_m \(allowed range'):
        load_config(_write(tmp_path, text))


def test_wrong_layout_and_cycles(tmp_path):
    with pytest.raises(ConfigError, match='no "gear_simulator:" section'):
        load_config(_write(tmp_path, 'gears: {}\n'))
    a = _write(tmp_path, 'gear_simulator:\n  ros__parameters:\n    extends: b.yaml\n', 'a.yaml')
    _write(tmp_path, 'gear_simulator:\n  ros__parameters:\n    extends: a.yaml\n', 'b.yaml')
    with pytest.raises(ConfigError, match='circular'):
        read_parameter_file(a)
    with pytest.raises(ConfigError, match='cannot read config'):
        load_config(tmp_path / 'missing.yaml')


@pytest.mark.parametrize('body, message', [
    ('[1, 2]', r'ros__parameters must be a mapping'),
    ('5', r'ros__parameters must be a mapping'),
    ('{1: a, zz: b}', r'unknown parameter 1 '),
])
def test_malformed_layout_is_a_config_error(tmp_path, body, message):
    p = _write(tmp_path, f'gear_simulator:\n  ros__parameters: {body}\n')
    with pytest.raises(ConfigError, match=message):
        load_config(p)


def test_yaml12_floats_match_the_ros_parser():
    # PyYAML alone would read '210.0e9' as a string; rcl reads it as a double.
    assert yaml_load('a: 210.0e9\nb: 1e5\nc: 7\nd: .inf') == {
        'a': 210.0e9, 'b': 1e5, 'c': 7, 'd': math.inf}


def test_overrides_do_not_mutate_and_flat_names_match_yaml():
    params = read_parameter_file(BASE)
    out = apply_overrides(params, ['gears.module_m=3e-3'])
    assert params['gears']['module_m'] == pytest.approx(3.175e-3)
    assert out['gears']['module_m'] == pytest.approx(3e-3)
    names = {name for name, _, _ in flat_parameters(RigConfig)}
    assert 'gears.module_m' in names and 'faults.gear_2.runout_angle_rad' in names
    for name, _, f in flat_parameters(RigConfig):
        assert f.metadata['doc'] and f.metadata['unit'], name
