"""What a rig is made of: the nodes, their executables and parameters (plain Python, no rclpy).

One description that both starters use: ``launch/rig.launch.py`` (``ros2 launch gear_rig
rig.launch.py`` on a full ROS 2 install) turns it into ``launch_ros`` ``Node`` actions, and
``gear-rig run`` (this machine has no ``ros2``) into processes. So the launch file starts what
``gear-rig run`` starts, and the tests of the one exercise the other.
"""
from __future__ import annotations

from dataclasses import dataclass, field

SIM_NODE = 'gear_simulator'
ANALYZER_NODE = 'gear_analyzer'
RECORDER_NODE = 'gear_recorder'

#: Environment every node of the rig starts with (where the caller has not set the variable):
#: one BLAS thread per process. The rig's three processes share the machine's cores, and
#: OpenBLAS's worker threads spin-wait for work: in a process that had imported
#: gear_analysis, one ``np.dot`` of two 72,000-sample vectors cost 8.0 ms of CPU, against
#: 0.015 ms with ``OPENBLAS_NUM_THREADS=1`` (2-core machine, 2026-12-16, vibspeed9). The
#: variable is read when NumPy loads OpenBLAS, so it must be set before the process starts.
NODE_ENVIRONMENT = {'OPENBLAS_NUM_THREADS': '1'}


def node_environment(environ: dict) -> dict:
    """``environ`` with :data:`NODE_ENVIRONMENT` added where it does not set a variable."""
    env = dict(environ)
    for name, value in NODE_ENVIRONMENT.items():
        env.setdefault(name, value)
    return env


@dataclass(frozen=True)
class NodeSpec:
    """One node of the rig.

    Attributes
    ----------
    name : str
        Node name (the namespace is the rig's).
    package, executable : str
        What ``ros2 run`` / ``launch_ros`` start.
    module : str
        The same as ``python -m MODULE`` (what ``gear-rig run`` starts).
    parameters : dict
        ROS parameters (``--params-file`` / ``parameters=[...]``).
    arguments : list of str
        Command-line arguments before ``--ros-args``.
    """

    name: str
    package: str
    executable: str
    module: str
    parameters: dict = field(default_factory=dict)
    arguments: list = field(default_factory=list)


def rig_nodes(*, config: str, real_time_factor: float = 1.0, duration_s: float = 0.0,
              record: str = '', split_size_mb: float = 0.0, start_paused: bool = False,
              scenario: str = '', overrides: tuple[str, ...] = (), block_size: int = 0,
              window_revolutions: int = 8, vibration_window_revolutions: int = 8,
              topics: str = 'all', float32: bool = False,
              compression: str = 'none') -> list[NodeSpec]:
    """The nodes of one rig: simulator, analyser and (with ``record``, a bag path) the recorder.

    ``config`` is the rig file (found from any working directory by the simulator); the other
    arguments are the node parameters of the same name (see ``config/rig_nodes.yaml``), and
    ``topics``, ``float32``, ``compression`` the recorder's compact-bag options (the options of
    the same names of ``gear-sim simulate``; checked by the recorder, exit 2 if unknown).
    """
    every_topic = str(topics).strip() in ('', 'all')
    sim = {'config_file': str(config), 'real_time_factor': float(real_time_factor),
           'duration_s': float(duration_s), 'start_paused': bool(start_paused),
           'scenario': scenario,
           # the first block waits for the analyser, and for the recorder on every writer
           # when it records every topic (with a subset some writers never get its reader)
           'start_when_matched': 2 if record and every_topic else 1}
    if overrides:
        sim['overrides'] = list(overrides)
    if block_size:
        sim['simulation.block_size_samples'] = int(block_size)
    nodes = []
    if record:
        args = ['--output', str(record)]
        if split_size_mb:
            args += ['--split-size-mb', f'{float(split_size_mb):g}']
        if not every_topic:
            args += ['--topics', str(topics).strip()]
        if float32:
            args.append('--float32')
        if compression != 'none':
            args += ['--compression', str(compression)]
        nodes.append(NodeSpec(RECORDER_NODE, 'gear_sim', 'recorder',
                              'gear_sim.ros.recorder_node', {}, args))
    nodes.append(NodeSpec(ANALYZER_NODE, 'gear_analysis', 'analyzer',
                          'gear_analysis.ros.analyzer_node',
                          {'window_revolutions': int(window_revolutions),
                           'vibration_window_revolutions': int(vibration_window_revolutions)}))
    nodes.append(NodeSpec(SIM_NODE, 'gear_sim', 'simulator', 'gear_sim.ros.simulator_node', sim))
    return nodes


def params_file_text(nodes: list[NodeSpec]) -> str:
    """A ROS 2 ``--params-file`` (``node: ros__parameters: {...}``) for these nodes.

    Keyed ``/**/node``, so it applies in any namespace.
    """
    import yaml

    def nested(params: dict) -> dict:
        out: dict = {}
        for key, value in params.items():   # 'simulation.block_size_samples' -> nested keys
            *parents, leaf = key.split('.')
            d = out
            for part in parents:
                d = d.setdefault(part, {})
            d[leaf] = value
        return out

    doc = {f'/**/{n.name}': {'ros__parameters': nested(n.parameters)} for n in nodes
           if n.parameters}
    return yaml.safe_dump(doc, sort_keys=False)
