"""gear-sim sweep: strict specs, case expansion, failures recorded, SIGINT + resume."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from gear_analysis.io.bag_reader import read_bag
from gear_rig.contract import channels
from gear_analysis.io.dataset import open_dataset
from gear_sim.params import ConfigError
from gear_sim.sweep.manifest import read_manifest
from gear_sim.sweep.runner import run_sweep
from gear_sim.sweep.spec import case_seed, load_spec
from test_dyn_reference import REPO, TABLE1

ISSUE_SPEC = f"""
base: {TABLE1}
duration_s: 2.0
seed: 7
cases:
  - {{faults.gear_1.index_error_amplitudes_m: [7.0e-6]}}
grid:
  operating.output_torque_n_m: [20.0, 80.0]
  faults.gear_1.runout_eccentricity_m: [0.0, 5.0e-6]
random:
  n: 4
  keys:
    faults.gear_2.runout_eccentricity_m: {{uniform: [1.0e-6, 8.0e-6]}}
    operating.input_speed_rad_s: {{choice: [-104.72, -157.08]}}
"""


def _write(tmp_path, text: str, name: str = 'spec.yaml'):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_issue_spec_expands_cases_then_grid_then_draws(tmp_path):
    spec = load_spec(_write(tmp_path, ISSUE_SPEC))
    assert [c.source for c in spec.cases] == ['cases'] + ['grid'] * 4 + ['random'] * 4
    assert [c.case_id for c in spec.cases][:2] == ['case_00000', 'case_00001']
    grid = [(c.cfg.operating.output_torque_n_m, c.cfg.faults.gear_1.runout_eccentricity_m)
            for c in spec.cases[1:5]]
    assert grid == [(20.0, 0.0), (20.0, 5e-6), (80.0, 0.0), (80.0, 5e-6)]   # last key fastest
    draws = [c.cfg.faults.gear_2.runout_eccentricity_m for c in spec.cases[5:]]
    assert all(1e-6 <= d <= 8e-6 for d in draws) and len(set(draws)) == 4
    assert {c.cfg.operating.input_speed_rad_s for c in spec.cases[5:]} <= {-104.72, -157.08}
    # seeded: the same spec gives the same draws; another seed other ones
    again = load_spec(_write(tmp_path, ISSUE_SPEC, 'again.yaml'))
    assert [c.cfg for c in again.cases] == [c.cfg for c in spec.cases]
    other = load_spec(_write(tmp_path, ISSUE_SPEC.replace('seed: 7', 'seed: 8'), 'o.yaml'))
    assert [c.cfg.faults.gear_2.runout_eccentricity_m for c in other.cases[5:]] != draws
    # per-case noise seeds differ and follow SeedSequence([seed, index])
    seeds = [c.cfg.simulation.seed for c in spec.cases]
    assert seeds == [case_seed(7, i) for i in range(9)] and len(set(seeds)) == 9
    assert spec.cases[0].cfg.faults.gear_1.index_error_amplitudes_m == (7e-6,)


@pytest.mark.parametrize('text, message', [
    ('durtion_s: 1.0', 'unknown key durtion_s'),
    ('cases: [{faults.gear_1.runout_eccentricty_m: 1.0e-6}]',
     'case_00000 .*unknown parameter faults.gear_1.runout_eccentricty_m'),
    ('grid: {operating.output_torque_n_m: [20.0, 2000.0]}',
     r'case_00001 \(grid\).*output_torque_n_m = 2000.0 is out of range \[0, 1000\]'),
    ('random: {n: 2, keys: {operating.output_torque_n_m: {normal: [1, 2]}}}',
     'random.keys.operating.output_torque_n_m must be one of'),
    ('random: {n: 2, keys: {operating.output_torque_n_m: {uniform: [5.0, 1.0]}}}',
     'needs lo <= hi'),
    ('bag: {topics: cm, float16: true}', 'unknown key bag.float16'),
    ('bag: {topics: vibration}', "unknown topic 'vibration'"),
    ('profile: {kind: run_up, start_s: 0.0, duration_s: 0.5, from_speed_rad_s: -120.0,'
     ' to_speed_rad_s: -90.0}', r'run_up needs \|to_speed_rad_s\| >'),
    ('lane_width: 0', 'lane_width must be an integer in'),
])
def test_spec_errors_name_the_key(tmp_path, text, message):
    body = f'base: {TABLE1}\nduration_s: 0.1\n{text}\n'
    with pytest.raises(ConfigError, match=message):
        load_spec(_write(tmp_path, body))


SMALL = f"""
base: {TABLE1}
duration_s: 0.03
seed: 3
cases:
  - {{faults.gear_1.index_error_amplitudes_m: [7.0e-6]}}
  - {{operating.output_torque_n_m: 1000.0, dynamics.coupling_stiffness_n_m_per_rad: 1.0}}
  - {{faults.gear_2.runout_eccentricity_m: 4.0e-6}}
bag: {{topics: cm, float32: true, compression: zstd}}
"""


def test_a_failing_case_is_recorded_and_the_others_finish(tmp_path):
    spec = load_spec(_write(tmp_path, SMALL))
    out = tmp_path / 'out'
    # the 1000 N m load on a 1 N m/rad coupling twists it by 1000 rad: no equilibrium
    assert run_sweep(spec, str(out), workers=1, progress=False) == 1
    rows = {r['case_id']: r for r in read_manifest(out / 'manifest.parquet')}
    assert [rows[c]['status'] for c in sorted(rows)] == ['done', 'failed', 'done']
    assert 'SimulationDiverged' in rows['case_00001']['error']
    assert 'twist exceeds' in rows['case_00001']['error']
    assert not (out / 'bags' / 'case_00001').exists()
    assert rows['case_00000']['label'] == 'index_error'
    assert rows['case_00000']['label_gear_1'] == 'index_error'
    assert rows['case_00002']['label_gear_2'] == 'runout'
    assert rows['case_00002']['label_gear_1'] == 'healthy'
    # the reader: finished cases only, labels, operating point, float64 signals
    ds = open_dataset(out)
    assert [r.case_id for r in ds] == ['case_00000', 'case_00002']
    rec = ds.filter(label='runout').rows
    assert len(rec) == 1
    r = next(iter(ds.filter(label='runout')))
    assert r.output_torque_n_m == 20.0
    acc = r.channel('/gear_rig/accelerometers', '1b1_x')
    assert acc.dtype == np.float64 and acc.shape == (round(0.03 * 75000),)
    assert '/gear_rig/mesh_forces' not in r.signals()
    # a re-run has nothing to do (failed cases are finished too unless --retry-failed)
    assert run_sweep(spec, str(out), workers=1, progress=False) == 1


SIGINT_SPEC = f"""
base: {TABLE1}
duration_s: 0.25
seed: 11
grid:
  faults.gear_1.runout_eccentricity_m: [0.0, 2.0e-6, 4.0e-6, 6.0e-6, 8.0e-6, 1.0e-5]
  operating.output_torque_n_m: [20.0, 40.0, 60.0, 80.0]
bag: {{topics: cm, float32: true, compression: zstd}}
"""
# 24 cases: after the first finished case (when the test sends SIGINT) about 23 cases of work are
# left, seconds even on a fast machine, so a test process starved for a moment still interrupts
# the sweep part-way (12 cases once finished in the 3 s a loaded machine took to deliver it; a
# try where all finished first is made again)


def _sweep_cmd(spec, out):
    return [sys.executable, '-m', 'gear_sim.cli.main', 'sweep', str(spec), '--output',
            str(out), '--workers', '1', '--quiet']


def _env():
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        str(REPO / 'src' / p) for p in ('gear_rig', 'gear_sim', 'gear_analysis'))
    return env


def _comparable(rows):
    return [{k: v for k, v in r.items() if k != 'wall_s'} for r in rows]


def test_sigint_then_resume_gives_the_uninterrupted_manifest_and_bags(tmp_path):
    spec = _write(tmp_path, SIGINT_SPEC)
    full = tmp_path / 'full'
    done = subprocess.run(_sweep_cmd(spec, full), env=_env(), capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, done.stderr
    # the child starts with SIGINT at its default, as from a terminal: a suite started as a
    # background job of a shell without job control (`cmd &` in a script) inherits SIGINT
    # ignored, Python then installs no handler and the sweep runs on through the SIGINT (two
    # fresh-clone runs here failed so, all cases done, return code 0)
    # A test process starved for longer than the other 23 cases take would send the SIGINT to
    # a sweep that has finished: then that try tested nothing, and the sweep is interrupted
    # again from scratch (3 tries; a sweep that never stops part-way fails below)
    for attempt in range(3):
        cut = tmp_path / f'cut{attempt}'
        proc = subprocess.Popen(_sweep_cmd(spec, cut), env=_env(), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        manifest = cut / 'manifest.parquet'
        deadline = time.monotonic() + 600       # a guard against a hung run, not a speed test
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                if any(r['status'] == 'done' for r in read_manifest(manifest)):
                    break
            except Exception:   # noqa: BLE001 - the manifest is replaced atomically; retry
                pass
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)
        rows = read_manifest(manifest)
        n_done = sum(r['status'] == 'done' for r in rows)
        if n_done < len(rows):
            break
        print(f'sweep interrupt try {attempt}: all {n_done} cases done before the SIGINT landed')
    assert proc.returncode == 130, err
    assert 'interrupted' in err
    assert 1 <= n_done < len(rows)        # stopped part-way
    for r in rows:                         # nothing half-written is listed as done
        if r['status'] == 'done':
            bag = read_bag(cut / r['bag'])
            assert bag.topics['/gear_rig/encoders'].data.shape[0] == round(0.25 * 75000)
        else:
            assert r['status'] == 'pending'
    assert not (cut / 'bags' / '.partial').exists()
    again = subprocess.run(_sweep_cmd(spec, cut), env=_env(), capture_output=True, text=True,
                           timeout=900)
    assert again.returncode == 0, again.stderr
    a, b = read_manifest(full / 'manifest.parquet'), read_manifest(manifest)
    assert _comparable(a) == _comparable(b)
    assert all(r['status'] == 'done' for r in b)
    for r in a:
        ba, bb = read_bag(full / r['bag']), read_bag(cut / r['bag'])
        assert sorted(ba.topics) == sorted(bb.topics)
        for t in ba.topics:
            np.testing.assert_array_equal(ba.topics[t].data, bb.topics[t].data, err_msg=t)
        assert [g.output_torque_n_m for g in ba.ground_truth] == \
            [g.output_torque_n_m for g in bb.ground_truth]


def test_running_scheduler_by_address_and_csv_manifest(tmp_path):
    """The same spec on a scheduler given by address (here a local one started by the test)."""
    from distributed import LocalCluster

    spec = load_spec(_write(tmp_path, SMALL.replace('duration_s: 0.03', 'duration_s: 0.02')))
    out = tmp_path / 'out'
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        rc = run_sweep(spec, str(out), scheduler=cluster.scheduler_address,
                       manifest_format='csv', progress=False)
    assert rc == 1
    rows = read_manifest(out / 'manifest.csv')
    assert [r['status'] for r in rows] == ['done', 'failed', 'done']
    assert rows[0]['faults.gear_1.index_error_amplitudes_m'] == '[7e-06]'
    assert [r.case_id for r in open_dataset(out)] == ['case_00000', 'case_00002']


def test_another_spec_in_the_same_folder_is_refused(tmp_path):
    out = tmp_path / 'out'
    one = load_spec(_write(tmp_path, SMALL.replace('duration_s: 0.03', 'duration_s: 0.01')))
    assert run_sweep(one, str(out), workers=1, progress=False) == 1
    other = load_spec(_write(tmp_path, SMALL.replace('duration_s: 0.03', 'duration_s: 0.02'),
                             'other.yaml'))
    assert run_sweep(other, str(out), workers=1, progress=False) == 2


LANES_SPEC = f"""
base: {TABLE1}
duration_s: 0.04
seed: 5
cases:
  - {{faults.gear_1.index_error_amplitudes_m: [7.0e-6], sensors.tachometer_mark_angle_rad: 1.0}}
  - {{sensors.tachometer_mark_angle_rad: 2.2,
     profile: {{kind: steps,
                steps: [{{time_s: 0.013, output_torque_n_m: 35.0, ramp_s: 0.004}}]}}}}
  - {{faults.gear_2.runout_eccentricity_m: 4.0e-6,
     profile: {{kind: run_up, start_s: 0.0, duration_s: 0.04, from_speed_rad_s: -100.0,
                to_speed_rad_s: -115.0}}}}
  - {{profile: {{kind: load_cycle, low_n_m: 20.0, high_n_m: 30.0, period_s: 0.02, duty: 0.5,
                ramp_s: 0.003}}}}
  - {{operating.output_torque_n_m: 80.0}}
bag: {{topics: all}}
"""


def test_lane_batched_sweep_writes_the_bags_of_single_runs(tmp_path):
    """Lanes with their own profiles (events at other samples) give the single-run bags.

    Signal blocks (measured, truth encoders), ground truth and tachometer pulses: the marks of
    cases 0 and 1 are passed inside lane blocks that the batch advances in several pieces
    (about samples 716 of 0-750, cut at 1, and 1600 of 975-1725, cut at 1500).
    """
    spec = load_spec(_write(tmp_path, LANES_SPEC))
    assert run_sweep(spec, str(tmp_path / 'one'), workers=1, progress=False) == 0
    assert run_sweep(spec, str(tmp_path / 'lanes'), workers=1, progress=False,
                     lane_width=4) == 0
    from gear_sim.sweep.runner import plan_tasks

    # the 80 N m case has other tables: a task of its own
    assert [[c.case_id[-1] for c in t] for t in plan_tasks(list(spec.cases), 4)] == \
        [['0', '1', '2', '3'], ['4']]
    a = read_manifest(tmp_path / 'one' / 'manifest.parquet')
    b = read_manifest(tmp_path / 'lanes' / 'manifest.parquet')
    assert _comparable(a) == _comparable(b)
    for r in a:
        ba, bb = read_bag(tmp_path / 'one' / r['bag']), read_bag(tmp_path / 'lanes' / r['bag'])
        # topics: all = every SignalBlock topic, the truth encoders included
        assert sorted(ba.topics) == sorted(bb.topics) == sorted(channels.BLOCK_TOPICS)
        assert ba.all_topics == bb.all_topics
        for t in ba.topics:
            # bit for bit: a lane restarts and finishes its stepping only at its own block
            # boundaries, whatever pieces the batch advances in
            np.testing.assert_array_equal(ba.topics[t].data, bb.topics[t].data, err_msg=t)
        assert sorted(ba.tach) == sorted(bb.tach) == ['input', 'output'], r['case_id']
        for shaft in ba.tach:
            for x, y in zip(ba.tach[shaft], bb.tach[shaft]):
                np.testing.assert_array_equal(x, y, err_msg=f'{r["case_id"]} tach {shaft}')
        if r['case_id'] in ('case_00000', 'case_00001'):
            assert all(bb.tach[shaft][0].size == 1 for shaft in bb.tach), r['case_id']
        assert [(g.first_sample_index, g.output_torque_n_m, g.input_speed_rad_s)
                for g in ba.ground_truth] == \
            [(g.first_sample_index, g.output_torque_n_m, g.input_speed_rad_s)
             for g in bb.ground_truth]
    truths = read_bag(tmp_path / 'lanes' / 'bags' / 'case_00003').ground_truth
    assert [g.output_torque_n_m for g in truths] == [20.0, 30.0, 20.0, 30.0, 20.0]
