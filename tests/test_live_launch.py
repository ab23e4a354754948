"""Bringup: the launch file, installed configs, namespaces, two rigs side by side in one domain.

There is no ``launch``/``launch_ros`` on this machine (no PyPI wheel carries them), so the launch
file is exercised through what it describes: its :func:`node_specs` (the same
:func:`gear_rig.bringup.rig_nodes` that ``gear-rig run`` starts) are started here as the very
processes ``ros2 launch`` would start (``python -m MODULE ... --ros-args -r __ns:=...
--params-file ...``). Where ``launch`` is importable, its description is built too.
"""
from __future__ import annotations

import importlib.util
import runpy
import signal
import sys
import time
from pathlib import Path

import pytest
from live_support import read_bag_messages, rig_env

pytest.importorskip('gear_msgs.msg')
pytest.importorskip('gear_sim.dynamics.stepper')

REPO = Path(__file__).resolve().parents[1]
LAUNCH_FILE = REPO / 'src/gear_rig/launch/rig.launch.py'
FS_HZ = 75000.0  # simulation.output_sample_rate_hz of config/table1_rig.yaml


def test_launch_file_describes_the_rig_gear_rig_starts():
    launch_file = runpy.run_path(str(LAUNCH_FILE))
    specs = launch_file['node_specs']({'record': '/tmp/x', 'namespace': 'rig2'})
    assert [s.name for s in specs] == ['gear_recorder', 'gear_analyzer', 'gear_simulator']
    setup_text = (REPO / 'src/gear_sim/setup.py').read_text() + (
        REPO / 'src/gear_analysis/setup.py').read_text()
    for spec in specs:
        # the executable ros2 launch starts is the console script of the module gear-rig starts
        assert f"'{spec.executable} = {spec.module}:main'" in setup_text, spec
        assert importlib.util.find_spec(spec.module) is not None
    sim = specs[-1].parameters
    assert sim['config_file'] == 'config/scenarios/index_error_gear1.yaml'
    assert sim['start_when_matched'] == 2          # recording: wait for analyser and recorder
    assert specs[0].arguments == ['--output', '/tmp/x']
    # the recorder's compact-bag options, with gear-rig run's and gear-sim simulate's names
    compact = launch_file['node_specs']({'record': '/tmp/x', 'topics': 'cm', 'float32': 'true',
                                         'compression': 'zstd'})
    assert compact[0].arguments == ['--output', '/tmp/x', '--topics', 'cm', '--float32',
                                    '--compression', 'zstd']
    # a subset leaves some writers without the recorder's reader: wait for the analyser only
    assert compact[-1].parameters['start_when_matched'] == 1
    with pytest.raises(ValueError, match='expected true or false'):
        launch_file['node_specs']({'record': '/tmp/x', 'float32': 'yes please'})
    # (src/gear_rig/launch is a namespace portion named 'launch' when src/gear_rig is on the path;
    # a real launch package, where installed, is a regular package and wins)
    if getattr(importlib.util.find_spec('launch'), 'origin', None) and \
            importlib.util.find_spec('launch_ros') is not None:
        description = launch_file['generate_launch_description']()
        names = [a.name for a in description.entities if hasattr(a, 'name')]
        assert 'namespace' in names and 'record' in names


def test_configs_and_launch_files_install_into_the_share(tmp_path):
    sys.path.insert(0, str(REPO / 'scripts'))
    try:
        from link_data_files import link_package
    finally:
        sys.path.pop(0)
    from gear_sim.params import load_config

    assert link_package(str(REPO / 'src/gear_rig'), str(tmp_path)) >= 8
    share = tmp_path / 'share/gear_rig'
    for rel in ('launch/rig.launch.py', 'launch/rig.launch.xml', 'config/rig_nodes.yaml',
                'config/table1_rig.yaml', 'config/scenarios/index_error_gear1.yaml'):
        assert (share / rel).is_file(), rel
    # a scenario's extends: resolves inside the share as well
    cfg = load_config(share / 'config/scenarios/index_error_gear1.yaml')
    assert cfg.gears.n_teeth_1 == 28


def test_params_file_applies_in_a_namespace(ros_domain_id, tmp_path, monkeypatch):
    import rclpy

    from gear_sim.ros.simulator_node import SimulatorNode

    monkeypatch.chdir(tmp_path)   # the relative config_file of the file is found anyway
    context = rclpy.Context()
    rclpy.init(context=context, args=['simulator', '--ros-args', '-r', '__ns:=/rig9',
                                      '--params-file', str(REPO / 'config/rig_nodes.yaml'),
                                      '-p', 'start_paused:=true'])
    node = SimulatorNode(context=context)
    try:
        node.configure()
        assert node.get_parameter('config_file').value.endswith('index_error_gear1.yaml')
        assert node.get_parameter('operating.output_torque_n_m').value == 20.0
        assert node.get_parameter('simulation.block_size_samples').value == 2250
        topics = {name for name, _ in node.get_publisher_names_and_types_by_node(
            'gear_simulator', '/rig9')}
        assert {'/rig9/gear_rig/encoders', '/rig9/gear_rig/ground_truth', '/rig9/clock',
                '/diagnostics'} <= topics, topics
    finally:
        node.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _check_rig_bag(msgs, namespace: str, fault: str, duration_s: float) -> None:
    ns = f'/{namespace}'
    foreign = [t for t in msgs if not (t.startswith(ns + '/') or t == '/diagnostics')]
    assert not foreign, f'{namespace} recorded another rig: {foreign}'
    blocks = msgs[f'{ns}/gear_rig/encoders']
    expected = 0
    for m in blocks:
        assert m.first_sample_index == expected
        expected += m.n_samples
    assert expected == round(duration_s * FS_HZ)
    clock = [m.clock.sec + 1e-9 * m.clock.nanosec for m in msgs[f'{ns}/clock']]
    assert len(clock) == len(blocks) and all(b > a for a, b in zip(clock[:-1], clock[1:]))
    diagnoses = msgs.get(f'{ns}/gear_rig/diagnosis', [])
    verdicts = [g.fault for d in diagnoses for g in d.gears]
    assert set(verdicts) <= {fault}, verdicts
    names = {st.name for arr in msgs['/diagnostics'] for st in arr.status}
    assert f'{namespace}/gear_simulator: stream' in names
    # the analyser's own account (as in test_live_rig.py): how many windows it analysed depends
    # on the machine's speed; each gave each source a verdict or a counted "no verdict", and
    # with no gap in what it received the last window has verdicts
    account = [{kv.key: kv.value for kv in st.values} for arr in msgs['/diagnostics']
               for st in arr.status if st.name == f'{namespace}/gear_analyzer: stream'][-1]
    assert int(account['windows_due']) == (int(account['windows_analysed'])
                                           + int(account['windows_skipped'])), account
    for source in ('vibration', 'lte'):
        n = int(account[f'diagnoses_{source}']) + int(account[f'no_verdict_{source}'])
        assert n == int(account['windows_analysed']), (source, account)
        assert sum(d.source == source for d in diagnoses) == int(account[f'diagnoses_{source}'])
    if int(account['gaps']) == 0:
        assert verdicts, account


def test_two_namespaced_rigs_in_one_domain_do_not_cross(ros_processes, ros_env, tmp_path):
    """Rig A by ``gear-rig run --namespace``, rig B from the launch file's node list."""
    import rclpy

    from gear_rig.bringup import params_file_text
    from gear_rig.launcher import RigMonitor, _analyzer_idle, node_argv

    env = rig_env(ros_env)
    duration = 2.0
    bag_a, bag_b = tmp_path / 'bag_a', tmp_path / 'bag_b'
    tmp_a = tmp_path / 'tmp_a'      # rig A's temporary folder: empty again after a clean run
    tmp_a.mkdir()
    rig_a = ros_processes.start(
        [sys.executable, '-m', 'gear_rig.launcher', 'run', REPO / 'config/scenarios/healthy.yaml',
         '--namespace', 'rig_a', '--duration', duration, '--real-time-factor', 0, '--record',
         bag_a, '--log-dir', tmp_path / 'logs_a', '--quiet',
         # hang guards (each ends at its event): two rigs start and analyse on the shared cores,
         # and a drain cut short (default 30 s) would lose rig A's verdicts
         '--startup-timeout', 300, '--drain-timeout', 300], timeout_s=600,
        env={**env, 'TMPDIR': str(tmp_a)})
    specs = runpy.run_path(str(LAUNCH_FILE))['node_specs'](
        {'config': 'config/scenarios/index_error_gear1.yaml', 'real_time_factor': '0',
         'duration_s': str(duration), 'record': str(bag_b)})
    params = tmp_path / 'rig_b.yaml'
    params.write_text(params_file_text(specs))
    procs = {s.name: ros_processes.start(node_argv(s, params, 'rig_b'), timeout_s=600,
                                         cwd=Path('/'), env=env) for s in specs}
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('live_test_rig_b_monitor', context=context)
    monitor = RigMonitor(node, print_diagnoses=False, namespace='rig_b')
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        t_end = time.monotonic() + 500     # hang guard: waits for events, counts nothing
        while not (monitor.status_of('gear_simulator').get('state') == 'finished'
                   and _analyzer_idle(monitor)):
            assert time.monotonic() < t_end, monitor.statuses
            assert all(p.poll() is None for p in procs.values()), 'a rig B node exited'
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    for name in ('gear_simulator', 'gear_analyzer', 'gear_recorder'):   # recorder last
        procs[name].send_signal(signal.SIGINT)
        _, err = procs[name].communicate(timeout=60)
        assert procs[name].returncode == 0, err
    out, err = rig_a.communicate(timeout=600)
    assert rig_a.returncode == 0, out + err
    # gear-rig's work folder (the nodes' parameter file) and each node's Fast DDS profiles file
    # are removed when the logs are elsewhere and the nodes end normally
    assert sorted(p.name for p in tmp_a.iterdir()) == [], sorted(tmp_a.iterdir())
    _check_rig_bag(read_bag_messages(bag_a), 'rig_a', 'healthy', duration)
    _check_rig_bag(read_bag_messages(bag_b), 'rig_b', 'index_error', duration)


def test_every_node_starts_with_one_blas_thread_unless_the_caller_chose():
    # gear_rig.bringup.NODE_ENVIRONMENT: OpenBLAS's spinning worker threads cost the rig's
    # shared cores (8.0 ms of CPU for one 72,000-sample dot product, 0.015 ms with one thread).
    from gear_rig.bringup import NODE_ENVIRONMENT, node_environment

    assert NODE_ENVIRONMENT == {'OPENBLAS_NUM_THREADS': '1'}
    env = node_environment({'PATH': '/bin'})
    assert env == {'PATH': '/bin', 'OPENBLAS_NUM_THREADS': '1'}
    assert node_environment({'OPENBLAS_NUM_THREADS': '2'})['OPENBLAS_NUM_THREADS'] == '2'
    # the launch files set the same variable on each node they start
    xml = (REPO / 'src/gear_rig/launch/rig.launch.xml').read_text()
    assert xml.count('<env name="OPENBLAS_NUM_THREADS" value="1"/>') == xml.count('<node ')
    assert 'additional_env=dict(NODE_ENVIRONMENT)' in (
        REPO / 'src/gear_rig/launch/rig.launch.py').read_text()
