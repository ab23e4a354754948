"""``gear-analysis diagnose/report`` on small bags, bad-input errors, and the core's imports.

The bags are written here with rosbags, from synthetic signals (``gear_analysis.synthetic``).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gear_analysis.io.bag_reader import BEARING_FORCES_TOPIC, ENCODERS_TOPIC, write_block_bag
from gear_analysis.cli import main
from gear_analysis.synthetic import quasi_static_signals

ROOT = Path(__file__).resolve().parents[1]
FS_HZ = 75_000.0
SHAFT_HZ = 1000.0 / 60.0
CONFIG = (ROOT / 'config' / 'table1_rig.yaml').read_text()


def _write(path: Path, *, revolutions: float = 10.6, drop_blocks=(), nan_at=None,
           with_encoders: bool = True, runout_m: float = 0.0) -> Path:
    t = np.arange(int(FS_HZ * revolutions / SHAFT_HZ)) / FS_HZ
    phi = 2 * np.pi * SHAFT_HZ * t
    s = quasi_static_signals(phi, torque_n_m=20.0, runout_m=runout_m, modulation=0.02)
    theta = np.column_stack([-phi, s['theta_2_rad'], s['theta_2_rad']])
    if nan_at is not None:
        theta[nan_at, 0] = np.nan
    topics = {BEARING_FORCES_TOPIC: (('1b1_x', '1b1_y', '1b1_loa'), ('N',) * 3,
                                     np.column_stack([s['force_n']] * 3))}
    if with_encoders:
        topics[ENCODERS_TOPIC] = (('theta_1', 'theta_2', 'theta_out'), ('rad',) * 3, theta)
    write_block_bag(path, FS_HZ, topics, drop_blocks=drop_blocks,
                    ground_truth={'config_yaml': CONFIG, 'output_torque_n_m': 20.0,
                                  'input_speed_rad_s': -2 * np.pi * SHAFT_HZ})
    return path


def test_diagnose_json_schema_and_gap_report(tmp_path, capsys):
    # Block 10 (samples 7500..8249) lost: reported, and the window comes from after it.
    bag = _write(tmp_path / 'runout', revolutions=16.0, runout_m=6e-6, drop_blocks=[10])
    assert main(['diagnose', str(bag), '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {'window', 'gears', 'metrics', 'source_topic', 'output_torque_n_m',
                        'input_speed_rad_s', 'thresholds_source', 'ground_truth_fault'}
    assert out['window']['gaps'] == [[8250, 750]]
    assert out['window']['revolutions'] == 8
    assert out['window']['first_sample_index'] >= 8250
    assert out['source_topic'] == '/gear_rig/encoders (LTE by eq. 5)'   # no LTE channel
    (g,) = out['gears']
    assert g['target'] == 'pair' and g['per_pair'] is True
    for key in ('index_error', 'runout'):
        assert g[key]['detected'] == (g[key]['score'] >= 1.0)
    assert g['fault'] == 'runout'
    # A run-out of 6 um along the line of action, read back in um.
    assert g['features']['runout_um'] == pytest.approx(6.0, rel=0.02)
    assert {'fm0', 'fm4', 'm6a', 'm8a', 'na4', 'nb4', 'er', 'ser', 'rms', 'kurtosis',
            'crest_factor'} <= set(out['metrics'])


def test_diagnose_text_and_report_pages(tmp_path, capsys):
    bag = _write(tmp_path / 'healthy')
    assert main(['diagnose', str(bag)]) == 0
    text = capsys.readouterr().out
    assert 'pair (1:1 pair: both gears together): fault = healthy' in text
    out_dir = tmp_path / 'report'
    assert main(['report', str(bag), '--output', str(out_dir)]) == 0
    page = (out_dir / 'index.md').read_text()
    pngs = sorted(p.name for p in out_dir.glob('*.png'))
    assert {'lte.png', 'tsa_lte_pair.png', 'demodulation.png', 'vibration.png', 'metrics.png',
            'verdict.png'} <= set(pngs)
    for name in pngs:
        assert f']({name})' in page
        assert (out_dir / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_bad_inputs_are_clear_errors(tmp_path, capsys):
    short = _write(tmp_path / 'short', revolutions=4.0)
    assert main(['diagnose', str(short)]) == 2
    err = capsys.readouterr().err
    assert 'needs 8 complete revolutions' in err and 'has 2' in err
    assert main(['diagnose', str(_write(tmp_path / 'noenc', with_encoders=False))]) == 2
    assert 'no /gear_rig/encoders' in capsys.readouterr().err
    assert main(['diagnose', str(_write(tmp_path / 'nan', nan_at=12345))]) == 2
    assert 'theta_1_rad has a NaN' in capsys.readouterr().err
    assert main(['diagnose', str(tmp_path / 'nothing')]) == 2
    assert 'no bag at' in capsys.readouterr().err


def test_analysis_core_imports_neither_rclpy_nor_gear_sim():
    code = ('import sys; import gear_analysis.diagnosis.pipeline, gear_analysis.cli, '
            'gear_analysis.report,'
            ' gear_analysis.io.bag_reader; bad = [m for m in ("rclpy", "gear_sim") if m in '
            'sys.modules]; print(bad); sys.exit(1 if bad else 0)')
    env = {'PYTHONPATH': f'{ROOT / "src" / "gear_analysis"}:{ROOT / "src" / "gear_rig"}',
           'PATH': '/usr/bin:/bin'}
    proc = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_diagnose_a_gear_sim_bag(tmp_path, capsys):
    # End to end on the simulator's own bag (gear-sim simulate): its topics, channel layout,
    # ground truth and configuration are read as a real recording's would be.
    pytest.importorskip('gear_sim.cli.simulate', reason='the simulator is not available')
    bag = tmp_path / 'index'
    env = {'PYTHONPATH': f'{ROOT / "src" / "gear_sim"}:{ROOT / "src" / "gear_analysis"}:'
                         f'{ROOT / "src" / "gear_rig"}',
           'PATH': '/usr/bin:/bin', 'HOME': str(tmp_path)}
    # the suite's own kernel and table caches: those it names, else the user's cache folder, where
    # `make setup` put the ahead-of-time kernels (gear_sim.dynamics._aot). A fresh HOME without
    # them makes this run compile every kernel with the JIT: 384 s in CI, and over the 900 s
    # hang guard in a fresh clone beside two helpers' simulations (load 5, 2026-12-17)
    env.update({k: os.environ[k] for k in ('NUMBA_CACHE_DIR', 'GEAR_SIM_CACHE_DIR')
                if k in os.environ})
    env['XDG_CACHE_HOME'] = os.environ.get('XDG_CACHE_HOME') or str(Path.home() / '.cache')
    proc = subprocess.run([sys.executable, '-m', 'gear_sim.cli.main', 'simulate',
                           str(ROOT / 'config' / 'scenarios' / 'index_error_gear1.yaml'),
                           '--duration', '0.66', '--output', str(bag)],
                          env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    # 0.66 s at 1000 rpm: 11 revolutions, short of the vibration source's default 40
    assert main(['diagnose', str(bag), '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out['sources']) == ['lte'] and out['source'] == 'lte'
    assert 'the window needs 40 complete revolutions' in out['errors']['vibration']
    assert main(['diagnose', str(bag), '--json', '--vibration-revolutions', '8']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['sources']['vibration']['window']['revolutions'] == 8
    assert out['sources']['lte']['window']['revolutions'] == 8     # --revolutions' default
    assert out['ground_truth_fault'] == 'index_error'
    # the LTE rule reads the measured encoders, never the model's exact LTE
    lte = out['sources']['lte']
    assert lte['source_topic'] == '/gear_rig/encoders (LTE by eq. 5)'
    assert lte['output_torque_n_m'] == pytest.approx(20.0)
    (g,) = lte['gears']
    assert g['fault'] == 'index_error' and g['target'] == 'pair'
    # vibration (tachometer + accelerometers) is the primary verdict and agrees here
    assert out['source'] == 'vibration' and out['sources']['vibration']['source'] == 'vibration'
    assert out['sources']['vibration']['gears'][0]['fault'] == 'index_error'
    assert out['agree'] is True


def test_bad_rate_and_geometry_are_analysis_errors():
    # A corrupt recording must end as a clear error (exit status 2), not a traceback.
    from types import SimpleNamespace

    from gear_analysis.io.bag_reader import _assemble, geometry_from_config_yaml
    from gear_analysis.errors import AnalysisError
    from gear_analysis.diagnosis.pipeline import RigSignals, analyze
    from gear_rig.contract.truth import NominalGearing

    stamp = SimpleNamespace(sec=0, nanosec=0)
    block = SimpleNamespace(channel_names=['theta_1'], units=['rad'], sample_rate_hz=0.0,
                            first_sample_index=0, n_samples=2, data=[0.0, 1.0],
                            header=SimpleNamespace(stamp=stamp))
    with pytest.raises(AnalysisError, match='sample_rate_hz = 0.0'):
        _assemble(ENCODERS_TOPIC, [block])
    with pytest.raises(AnalysisError, match='not numeric'):
        geometry_from_config_yaml('gears: {n_teeth_1: abc, n_teeth_2: 28, module_m: 3e-3, '
                                  'pressure_angle_rad: 0.35}')
    phi = np.linspace(0.0, 20 * np.pi, 1000)
    good = NominalGearing(28, 28, 3.175e-3, 0.349)
    for fs, geometry, message in ((0.0, good, 'fs_hz'), (np.nan, good, 'fs_hz'),
                                  (FS_HZ, NominalGearing(0, 28, 3.175e-3, 0.349), 'geometry'),
                                  (FS_HZ, NominalGearing(28, 28, -1.0, 0.349), 'geometry')):
        signals = RigSignals(fs_hz=fs, sample_index=np.arange(phi.size), theta_1_rad=phi,
                             theta_2_rad=-phi)
        with pytest.raises(AnalysisError, match=message):
            analyze(signals, geometry)
