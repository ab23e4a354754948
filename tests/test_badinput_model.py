"""What the model cannot solve is a clear exit 3; what it writes with exit 0 is finite.

Regression tests of issue 12: no NaN or infinite value in a ``gear-sim quasistatic`` npz with
exit 0 (unsolved positions are marked in ``solved`` and exit 3); a rig without a static
equilibrium at start-up (3 balls) is a one-line model error naming what to change, not a
traceback; a SIGTERM or SIGINT while ``gear-sim simulate`` runs ends it with 143 / 130 and one
line, leaving a closed, readable bag.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gear_sim.cli.main import main
from gear_sim.params import load_config

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / 'config' / 'table1_rig.yaml'


def test_quasistatic_npz_is_finite_with_exit_0(tmp_path, capsys):
    out = tmp_path / 'q.npz'
    argv = ['quasistatic', str(ROOT / 'config/scenarios/runout_gear1.yaml'), '--torque', '20',
            '--torque', '200', '--mesh-cycles', '4', '--positions-per-mesh-cycle', '16',
            '--output', str(out)]
    assert main(argv) == 0
    capsys.readouterr()
    data = np.load(out)
    for name in data.files:
        if data[name].dtype.kind == 'f':
            assert np.all(np.isfinite(data[name])), name
    assert data['solved'].all() and data['healthy_solved'].all()
    assert data['solved'].shape == (2, 64)
    none = data['contact_kind'] < 0
    assert none.any() and np.all(data['contact_normal_angle_rad'][none] == 0.0)


def test_unsolved_positions_are_marked_not_hidden():
    # 1 mm of run-out on a 100 um backlash: the loader refuses it (the teeth jam); built
    # without the physical check, the sweep finds positions with no contact solution, and
    # exactly those are marked unsolved
    from gear_sim.cli.quasistatic import sweep

    cfg = load_config(BASE, ['faults.gear_1.runout_eccentricity_m=1e-3'], check_validity=False)
    data = sweep(cfg, [20.0], 8, 'jam', n_mesh_cycles=28)
    bad = ~np.isfinite(data['lte_rad'][0]) | ~np.isfinite(data['pressure_angle_rad'][0])
    assert bad.any()
    np.testing.assert_array_equal(data['solved'][0], ~bad & np.all(
        np.isfinite(data['contact_forces_n'][0]), axis=1) & np.isfinite(
        data['mesh_secant_stiffness_n_per_m'][0]))


def test_no_static_equilibrium_is_a_model_error_with_what_to_change(tmp_path, capsys):
    bag = tmp_path / 'three_balls'
    status = main(['simulate', str(BASE), '--set', 'bearings.n_balls=3', '--duration', '0.01',
                   '--quiet', '--output', str(bag)])
    err = capsys.readouterr().err.strip()
    assert status == 3, err
    assert '\n' not in err and 'no static equilibrium at start-up' in err
    assert 'bearings.n_balls' in err and not bag.exists()


@pytest.mark.parametrize('sig, status', [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_during_simulate_ends_with_status_and_a_closed_bag(tmp_path, ros_env, sig,
                                                                   status):
    from gear_analysis.io.bag_reader import ENCODERS_TOPIC, read_bag

    bag = tmp_path / 'bag'
    # timeout(1) as a hang guard only (the run is signalled once it simulates): wide enough for
    # a cold JIT compile of the single-run kernel under load where there are no ahead-of-time
    # kernels (300 s before)
    proc = subprocess.Popen(
        ['timeout', '--kill-after=5', '1800', sys.executable, '-m', 'gear_sim.cli.main',
         'simulate', str(BASE), '--duration', '60', '--output', str(bag)],
        cwd=ROOT, env=ros_env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True)
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if 'simulated' in line:     # the run loop is going: blocks are in the bag
            break
    # signal the Python process itself (the child of `timeout`)
    child = int(subprocess.run(['pgrep', '-P', str(proc.pid)], capture_output=True,
                               text=True).stdout.split()[0])
    os.kill(child, sig)
    _, rest = proc.communicate(timeout=120)
    assert proc.returncode == status, lines + [rest]
    assert rest.strip().splitlines()[-1] in ('gear-sim simulate: terminated',
                                              'gear-sim simulate: interrupted')
    got = read_bag(bag)          # closed: metadata and summary written
    enc = got.topics[ENCODERS_TOPIC]
    assert enc.sample_index.size > 0
    np.testing.assert_array_equal(enc.sample_index, np.arange(enc.sample_index.size))


@pytest.mark.live
def test_no_static_equilibrium_in_the_simulator_node_is_a_fatal_line(ros_processes, ros_env):
    # the same rig in the live simulator: a start-up error logged as one FATAL line naming what
    # to change and exit 2 (the node's status for a rig it cannot start), not a traceback
    env = dict(ros_env)
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT / 'src/gear_sim'), str(ROOT / 'src/gear_rig'),
                                         str(ROOT / 'src/gear_analysis'),
                                         env.get('PYTHONPATH', '')])
    proc = ros_processes.start([sys.executable, '-m', 'gear_sim.ros.simulator_node', '--ros-args',
                                '-p', f'config_file:={BASE}',
                                '-p', "overrides:=['bearings.n_balls=3']"],
                               timeout_s=300, env=env)
    out, err = proc.communicate(timeout=300)
    text = out + err
    assert proc.returncode == 2, text[-3000:]
    assert 'Traceback' not in text, text[-3000:]
    fatal = [ln for ln in text.splitlines() if '[FATAL]' in ln]
    assert len(fatal) == 1, text[-3000:]
    assert 'cannot start: no static equilibrium at start-up' in fatal[0]
    assert 'initial equilibrium not found' in fatal[0] and 'bearings.n_balls' in fatal[0]
