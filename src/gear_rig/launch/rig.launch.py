"""``ros2 launch gear_rig rig.launch.py``: one virtual gearbox rig (simulator, analyser, recorder).

Arguments (``name:=value``):

* ``config``: rig YAML (default ``config/scenarios/index_error_gear1.yaml``; a relative path is
  found from any working directory: the working directory, then the gear_rig share);
* ``namespace``: ROS namespace of the whole rig (default: none). Topics, clock and services move
  with it (``/rig2/gear_rig/encoders``, ``/rig2/clock``, ``/rig2/gear_simulator/reset``), so two
  rigs run side by side in one domain; status names on ``/diagnostics`` carry it too;
* ``real_time_factor``: 1 = wall clock, 0 = as fast as possible (default 1);
* ``duration_s``: simulated seconds, then the simulator stops publishing (default 0 = never);
* ``record``: bag path; empty (default) = no recorder;
* ``split_size_mb``: record a folder of complete bags of about this size (default 0 = one bag);
* ``window_revolutions``: revolutions per verdict, and per window of the LTE source (default 8);
* ``vibration_window_revolutions``: revolutions per window of the vibration source (default 8
  on the live rig: a 40-revolution window overloads a 2-core machine at real time,
  docs/live_rig.md; longer than ``window_revolutions``, none before that many revolutions);
* ``topics``, ``float32``, ``compression``: the recorder's compact-bag options, as
  ``gear-sim simulate --topics/--float32/--compression`` (defaults ``all``, ``false``,
  ``none``; e.g. ``topics:=cm float32:=true compression:=zstd``).

The nodes and their parameters come from :func:`gear_rig.bringup.rig_nodes`, the description that
``gear-rig run`` starts as processes on a machine without ``ros2``.
"""
from __future__ import annotations

ARGUMENTS = {
    'config': ('config/scenarios/index_error_gear1.yaml', 'rig YAML file'),
    'namespace': ('', 'ROS namespace of the rig (empty: the root namespace)'),
    'real_time_factor': ('1.0', '1 = wall clock, > 1 faster, 0 = as fast as possible'),
    'duration_s': ('0.0', 'simulated seconds to stream (0 = until stopped)'),
    'record': ('', 'bag to record every rig topic into (empty: no recorder)'),
    'split_size_mb': ('0.0', 'record a folder of bags of about this many MB (0: one bag)'),
    'window_revolutions': ('8', 'input-shaft revolutions per verdict (the LTE window)'),
    'vibration_window_revolutions': ('8', "input-shaft revolutions of the vibration source's "
                                     'window'),
    'topics': ('all', 'block topics the recorder keeps: all, cm, sensors or a comma-separated '
               'list (encoders,accelerometers)'),
    'float32': ('false', 'record signal blocks as float32 (the encoders stay float64)'),
    'compression': ('none', 'MCAP chunk compression of the bag: none or zstd'),
}


def node_specs(values: dict[str, str]):
    """The :class:`gear_rig.bringup.NodeSpec` list for launch-argument ``values`` (strings)."""
    from gear_rig.bringup import rig_nodes

    v = {name: values.get(name, default) for name, (default, _) in ARGUMENTS.items()}
    return rig_nodes(config=v['config'], real_time_factor=float(v['real_time_factor']),
                     duration_s=float(v['duration_s']), record=v['record'],
                     split_size_mb=float(v['split_size_mb']),
                     window_revolutions=int(v['window_revolutions']),
                     vibration_window_revolutions=int(v['vibration_window_revolutions']),
                     topics=v['topics'],
                     float32=_flag(v['float32']), compression=v['compression'])


def _flag(text: str) -> bool:
    """A launch argument as a bool (``true``/``false``, as ROS writes them; also 1/0)."""
    value = str(text).strip().lower()
    if value not in ('true', 'false', '1', '0'):
        raise ValueError(f'expected true or false, got {text!r}')
    return value in ('true', '1')


def generate_launch_description():
    """The launch description (needs ``launch`` and ``launch_ros``: a full ROS 2 install)."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from gear_rig.bringup import NODE_ENVIRONMENT

    def nodes(context):
        values = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
        namespace = values['namespace'].strip('/')
        return [Node(package=spec.package, executable=spec.executable, name=spec.name,
                     namespace=namespace or None, parameters=[spec.parameters],
                     arguments=list(spec.arguments), output='screen',
                     additional_env=dict(NODE_ENVIRONMENT))
                for spec in node_specs(values)]

    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()]
        + [OpaqueFunction(function=nodes)])
