"""What every node of the rig does the same way: parameters, paths, the main loop (needs rclpy).

* :func:`declare` declares a parameter with a descriptor (description with units, range);
  :func:`declare_spec` one row of a node's parameter table (:mod:`gear_rig.parameter_spec`);
* :func:`accept_integers_for_doubles` makes an integer value acceptable for a double parameter,
  at start-up (``-p torque:=80``, a params file) and later (``ros2 param set`` / ``param load``):
  rclpy refuses ``expected DOUBLE got INTEGER`` otherwise;
* :func:`find_config` resolves a configuration path from any working directory (as given, then in
  the ``gear_rig`` package share, then in the source checkout);
* :func:`run_node` is the shared ``main``: own SIGINT/SIGTERM handlers that abort the start-up
  at once and afterwards let the node finish what it is doing, start-up errors logged through
  the node's logger (so they reach /rosout), spin until stopped, orderly shutdown.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
from pathlib import Path

import rclpy
import rclpy.exceptions
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

_TYPES = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
          str: ParameterType.PARAMETER_STRING, bool: ParameterType.PARAMETER_BOOL}


def declare(node, name: str, default, description: str, *, low=None, high=None,
            read_only: bool = False, array_of: type | None = None):
    """Declare ``name`` with its type, description and (for numbers) inclusive range.

    ``default`` fixes the type (float, int, str, bool; ``array_of=str`` for a string array,
    ``default`` then a list). Returns the value after the overrides.
    """
    if array_of is str:
        ptype = ParameterType.PARAMETER_STRING_ARRAY
    else:
        ptype = _TYPES[type(default)]
    desc = ParameterDescriptor(type=ptype, description=description, read_only=read_only)
    if low is not None and ptype == ParameterType.PARAMETER_DOUBLE:
        desc.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                        to_value=float(high), step=0.0)]
    elif low is not None and ptype == ParameterType.PARAMETER_INTEGER:
        desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    if ptype == ParameterType.PARAMETER_DOUBLE:
        _integer_override_to_double(node, name)
    if array_of is str:
        node.declare_parameter(name, Parameter.Type.STRING_ARRAY, desc)
        try:
            return list(node.get_parameter(name).value or [])
        except rclpy.exceptions.ParameterUninitializedException:
            return []
    return node.declare_parameter(name, default, desc).value


def declare_spec(node, spec):
    """:func:`declare` of a :class:`gear_rig.parameter_spec.ParameterSpec` row."""
    return declare(node, spec.name, spec.default, spec.description, low=spec.low,
                   high=spec.high, read_only=spec.read_only, array_of=spec.array_of)


def _integer_override_to_double(node, name: str) -> None:
    """An integer start-up value (``-p name:=80``) of a double parameter becomes 80.0.

    rclpy declares with the override's value as it was parsed and refuses an INTEGER for a
    DOUBLE; the overrides are the node's own ``_parameter_overrides`` (filled from the command
    line and the params files in ``Node.__init__``; no public hook exists before declaration).
    """
    overrides = getattr(node, '_parameter_overrides', {})
    p = overrides.get(name)
    if p is not None and p.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, value=float(p.value))


def accept_integers_for_doubles(node) -> None:
    """Convert integers sent for double parameters (``param set``, ``param load``) to floats."""
    def convert(params: list[Parameter]) -> list[Parameter]:
        out = []
        for p in params:
            if p.type_ == Parameter.Type.INTEGER and node.has_parameter(p.name):
                desc = node.describe_parameter(p.name)
                if desc.type == ParameterType.PARAMETER_DOUBLE:
                    p = Parameter(p.name, value=float(p.value))
            out.append(p)
        return out

    node.add_pre_set_parameters_callback(convert)


def share_dir() -> Path | None:
    """The installed share folder of gear_rig, or None (not installed with its data files)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('gear_rig'))
    except (ImportError, LookupError, ValueError, OSError):
        return None


def source_root() -> Path | None:
    """The repository checkout this module runs from (an editable install), or None."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'config').is_dir() and (parent / 'src' / 'gear_rig').is_dir():
            return parent
    return None


def find_config(path: str | Path) -> Path:
    """A configuration file from any working directory.

    An absolute path, or a relative one that exists from the working directory, is taken as it
    is; otherwise it is looked up relative to the ``gear_rig`` package share (where
    ``config/`` and ``launch/`` are installed), then relative to the source checkout.

    Raises
    ------
    FileNotFoundError
        Naming every place looked at.
    """
    p = Path(path).expanduser()
    if p.is_absolute() or p.exists():
        if p.exists():
            return p.resolve() if not p.is_absolute() else p
        raise FileNotFoundError(f'{p} does not exist')
    tried = [Path.cwd() / p]
    for base in (share_dir(), source_root()):
        if base is not None:
            cand = base / p
            if cand.exists():
                return cand
            tried.append(cand)
    raise FileNotFoundError(f'{path} not found; looked in ' + ', '.join(map(str, tried)))


#: history resource limit of the rig's stream writers and readers [messages]: 6 s of the default
#: 30 ms blocks (2 s of 10 ms ones)
STREAM_QUEUE_SAMPLES = 200
#: heartbeat period of the rig's reliable stream writers [s] (Fast DDS default: 3 s): how soon a
#: reader learns of a sample the transport lost and asks for it again (see
#: :func:`middleware_profiles_xml`)
STREAM_HEARTBEAT_PERIOD_S = 0.05


def namespace_from_args(argv: list[str]) -> str:
    """The ``__ns`` remap of a ROS command line (``-r __ns:=/rig2``), else ``'/'``."""
    ns = '/'
    for arg in argv:
        if arg.startswith('__ns:='):
            ns = arg.split(':=', 1)[1]
    return ns


def middleware_profiles_xml(namespace: str, samples: int = STREAM_QUEUE_SAMPLES,
                            heartbeat_period_s: float = STREAM_HEARTBEAT_PERIOD_S) -> str:
    """Fast DDS profiles for the rig's stream topics: bounded histories, prompt repairs.

    * **Bounded histories.** Fast DDS keeps up to ``resource_limits.max_samples`` (5000 by
      default) samples in a KEEP_ALL history, and ROS QoS cannot set it: with 72 kB blocks a
      lagging lossless reader let the writer and reader histories grow past 1 GB each (measured
      here). These profiles set the limit to ``samples``, so a KEEP_ALL writer holds at most
      ``samples`` unacknowledged messages (then ``publish`` blocks and the simulator retries:
      back-pressure) and memory stays bounded.
    * **Prompt repairs.** A sample the transport loses (a shared-memory segment or port that
      overflowed in a burst) is sent again only when the reader learns of it from the writer's
      next heartbeat, by default up to 3 s later. A reliable reader delivers in order, so its
      topic stalls meanwhile; a keep-last reader (the analyser's) that receives more than its
      depth in the stall drops the oldest of what it holds, i.e. loses data although the
      analyser keeps up (measured: 24-28 of 100 tachometer pulses in ``test_live_analyzer``).
      The writers here send a heartbeat every ``heartbeat_period_s`` [s] (50 ms: 5 blocks of
      10 ms at real time, under 2 of the default 30 ms), so a repair comes within a few blocks.

    rmw_fastrtps applies a ``data_writer``/``data_reader`` profile whose name is the topic's
    name; these name the block and tachometer topics and the clock of a rig in ``namespace``
    (limits and heartbeat), and its ground truth (heartbeat only: a latched keep-last topic).
    """
    from gear_rig.contract import channels

    limits = (f'<topic><resourceLimitsQos><max_samples>{samples}</max_samples>'
              f'<max_instances>1</max_instances>'
              f'<max_samples_per_instance>{samples}</max_samples_per_instance>'
              f'<allocated_samples>{min(samples, 20)}</allocated_samples>'
              '</resourceLimitsQos></topic>')
    sec = int(heartbeat_period_s)
    nanosec = int(round((heartbeat_period_s - sec) * 1e9))
    times = (f'<times><heartbeatPeriod><sec>{sec}</sec><nanosec>{nanosec}</nanosec>'
             '</heartbeatPeriod></times>')
    names = [channels.resolve(n, namespace)
             for n in (*channels.BLOCK_NAMES, *channels.TACHOMETERS.values(), channels.CLOCK)]
    entries = []
    for name in names:
        for profile in (name, 'rt' + name):   # the ROS name and the DDS topic name
            entries.append(f'  <data_writer profile_name="{profile}">{limits}{times}'
                           '</data_writer>')
            entries.append(f'  <data_reader profile_name="{profile}">{limits}</data_reader>')
    # the latched ground truth keeps its own keep-last depth, but is repaired as promptly: with
    # 3 s heartbeats a ground truth lost at the end of a run was still unrepaired when the
    # simulator exited (302 published, 300 in the bag, RTF 0 soak)
    gt = channels.resolve(channels.GROUND_TRUTH, namespace)
    for profile in (gt, 'rt' + gt):
        entries.append(f'  <data_writer profile_name="{profile}">{times}</data_writer>')
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"><profiles>\n'
            + '\n'.join(entries) + '\n</profiles></dds>\n')


#: Name prefix of the per-process Fast DDS profiles files, followed by ``<pid>_``
PROFILES_PREFIX = 'gear_rig_fastdds_'


def remove_stale_profiles(folder: Path) -> list[Path]:
    """Delete the profiles files of node processes that no longer exist; returns them.

    A node removes its own file when it ends; one killed (SIGKILL) cannot, and its file would
    stay in the temporary folder for good. The owner is the pid in the name; a file whose pid
    is alive (or not ours to signal) is kept.
    """
    removed = []
    for path in folder.glob(f'{PROFILES_PREFIX}*_*.xml'):
        pid_text = path.name[len(PROFILES_PREFIX):].split('_', 1)[0]
        if not pid_text.isdigit():
            continue
        try:
            os.kill(int(pid_text), 0)
            continue                        # alive
        except PermissionError:
            continue                        # alive, another user's
        except (ProcessLookupError, OverflowError):
            pass
        try:
            path.unlink()
            removed.append(path)
        except OSError:
            pass                            # gone already, or not ours
    return removed


def bound_middleware_queues(argv: list[str]) -> str:
    """Point Fast DDS at :func:`middleware_profiles_xml` for this process (before rclpy.init).

    A profiles file the user set (``FASTRTPS_DEFAULT_PROFILES_FILE``) is left alone. Returns the
    file used ('' if none was written).
    """
    import os
    import tempfile

    if os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE'):
        return ''
    remove_stale_profiles(Path(tempfile.gettempdir()))
    fd, path = tempfile.mkstemp(prefix=f'{PROFILES_PREFIX}{os.getpid()}_', suffix='.xml')
    with os.fdopen(fd, 'w') as fh:
        fh.write(middleware_profiles_xml(namespace_from_args(argv)))
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = path
    return path


#: Period [s] at which a start-up signal is sent again until the construction has been aborted
#: (a KeyboardInterrupt raised inside a ctypes callback is lost; see :func:`run_node`).
RESIGNAL_S = 2.0


def raised_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` was raised by a ``KeyboardInterrupt``: one in its cause or context chain."""
    seen: set[int] = set()
    link: BaseException | None = exc
    while link is not None and id(link) not in seen:
        if isinstance(link, KeyboardInterrupt):
            return True
        seen.add(id(link))
        link = link.__cause__ or link.__context__
    return False


def run_node(factory, argv: list[str] | None, *, prog: str, start=None, stop=None,
             config_errors: tuple = ()) -> int:
    """The ``main`` of a node: build, start, spin until SIGINT/SIGTERM, stop, shut down.

    ``factory()`` builds the node; ``start(node)`` (optional) runs after it is built and may raise
    one of ``config_errors`` (logged as FATAL through the node's logger, exit status 2);
    ``stop(node)`` (optional) runs before the node is destroyed.
    """
    from gear_rig.memory import MemoryProbe, apply_allocator_policy

    apply_allocator_policy()          # before any thread allocates (docs/live_rig.md, memory)
    probe = MemoryProbe.from_environ(prog)
    argv = list(sys.argv if argv is None else [prog] + list(argv))
    profiles = bound_middleware_queues(argv)
    stop_event = threading.Event()
    # While the node is being built (loading the rig, Numba compiling for tens of seconds) there
    # is nothing to finish: a signal aborts the construction at once (KeyboardInterrupt; the
    # half-built node is destroyed without its ``stop``, which expects a started node); once it
    # spins, a signal only ends the loop. A KeyboardInterrupt raised while the main thread is in
    # a ctypes callback (llvmlite's object-cache hook during a compile) is swallowed ("Exception
    # ignored on calling ctypes callback function") and the build would go on, so the handler
    # sends the signal again every RESIGNAL_S until the raise has reached this function; from
    # there on (the clean-up) a signal only sets the stop event.
    constructing = [True]
    interrupted_start = False

    def resend(signum) -> None:
        if constructing[0]:
            os.kill(os.getpid(), signum)

    def on_signal(signum, frame):   # noqa: ARG001 - signal handler signature
        nonlocal interrupted_start
        stop_event.set()
        if constructing[0]:
            interrupted_start = True
            timer = threading.Timer(RESIGNAL_S, resend, args=(signum,))
            timer.daemon = True
            timer.start()
            raise KeyboardInterrupt

    previous_hook = sys.unraisablehook

    def on_unraisable(unraisable) -> None:
        # the start-up interrupt raised inside a finaliser or a ctypes callback (llvmlite's
        # ObjectRef.__del__, its object-cache hook): Python would print it as a traceback; it
        # is expected, lost there, and sent again (one line instead)
        where = getattr(unraisable.object, '__qualname__', None) or type(unraisable.object)
        if constructing[0] and isinstance(unraisable.exc_value, KeyboardInterrupt):
            print(f'{prog}: the start-up interrupt was raised inside {where} and lost there; '
                  f'sending it again in {RESIGNAL_S:g} s', file=sys.stderr, flush=True)
            return
        if interrupted_start and unraisable.exc_value is not None:
            # an object the interrupt left half-built fails in its finaliser when it is
            # collected (llvmlite's ExecutionEngine.__del__: "no attribute '_as_parameter_'",
            # the interrupt having come inside its constructor; the suite, 2026-12-17): expected
            # after an interrupted start, so one line instead of a traceback
            exc = unraisable.exc_value
            print(f'{prog}: after the start-up interrupt, {where} failed in clean-up: '
                  f'{type(exc).__name__}: {exc} (an object the interrupt left half-built)',
                  file=sys.stderr, flush=True)
            return
        previous_hook(unraisable)

    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    sys.unraisablehook = on_unraisable
    node = None
    status = 0
    try:
        node = factory()
        if start is not None:
            start(node)
        constructing[0] = False
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop_event.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        constructing[0] = False
    except Exception as exc:
        constructing[0] = False
        if interrupted_start and raised_by_interrupt(exc):
            # the start-up interrupt raised inside an extension module's initialisation, which
            # turns it into its own error (scipy.spatial's pybind11 module under a SIGTERM from
            # gear-rig: "ImportError: initialization failed", CI at 5a3c174): the same stop
            print(f'{prog}: the start-up interrupt was raised inside the construction and '
                  f'came out as {type(exc).__name__}: {exc}; stopping', file=sys.stderr,
                  flush=True)
        elif isinstance(exc, (rclpy.exceptions.ParameterException, ValueError,
                              FileNotFoundError, *config_errors)):
            logger = node.get_logger() if node is not None else rclpy.logging.get_logger(prog)
            logger.fatal(f'cannot start: {exc}')
            status = 2
        else:
            raise
    finally:
        constructing[0] = False
        if profiles:
            os.unlink(profiles)
        if node is not None:
            if stop is not None and not interrupted_start:
                try:
                    stop(node)
                except Exception as exc:  # noqa: BLE001 - shutting down; say it, go on
                    node.get_logger().error(f'while stopping: {exc!r}')
            node.destroy_node()
        rclpy.try_shutdown()
        if probe is not None:
            probe.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        sys.unraisablehook = previous_hook
    return status


def diagnostic_array(stamp_s: float, statuses):
    """``diagnostic_msgs/DiagnosticArray`` stamped ``stamp_s`` [s].

    ``statuses``: ``(level, name, message, {key: value})`` tuples; ``level`` one of
    ``DiagnosticStatus.OK/WARN/ERROR`` or its name (``'OK'``, ``'WARN'``, ``'ERROR'``: what the
    plain modules that format statuses return); values are turned into strings here.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from gear_rig.contract.stamps import time_msg

    msg = DiagnosticArray()
    msg.header.stamp = time_msg(stamp_s)
    msg.status = [DiagnosticStatus(level=getattr(DiagnosticStatus, level)
                                   if isinstance(level, str) else level,
                                   name=name, message=message, hardware_id='gear_rig',
                                   values=[KeyValue(key=k, value=str(v)) for k, v in kv.items()])
                  for level, name, message, kv in statuses]
    return msg


def status_name(node, part: str) -> str:
    """``'<namespace/node>: <part>'``: a status name that tells two rigs apart on /diagnostics.

    (``'gear_simulator: stream'`` in the root namespace, ``'rig2/gear_simulator: stream'``).
    """
    return f'{node.get_fully_qualified_name().lstrip("/")}: {part}'
