"""``gear-rig``: one command for the live rig (what ``ros2 launch`` / ``ros2 param`` do elsewhere).

Subcommands:

``gear-rig run CONFIG [--duration S] [--record BAG] [--real-time-factor X] [--namespace NS]
[--at T:PARAM=VALUE]``
    Starts the nodes of :func:`gear_rig.bringup.rig_nodes` (what ``launch/rig.launch.py`` starts):
    the simulator, the analysis node and (with ``--record``) the bag recorder as separate
    processes, in namespace NS (default: the root namespace), waits until every node is up
    and the subscriptions are matched, then un-pauses the simulator, prints the live diagnoses,
    applies the ``--at`` parameter changes when the simulated time (the rig's clock) reaches
    them, and stops everything cleanly once ``--duration`` simulated seconds have been streamed
    and analysed: SIGINT, then SIGTERM, then SIGKILL, each after a timeout; the recorder is
    stopped last, so it drains every message. A SIGINT or SIGTERM, also one during start-up,
    stops every node the same way (during start-up SIGTERM first: nothing has streamed) and
    exits 130 / 143.
``gear-rig set NODE PARAM VALUE``
    Sets a parameter through the node's parameter service (``ros2 param set``). VALUE is parsed
    as YAML; an integer given for a double parameter is converted, as are ``nan``/``inf``.
    Prints ``Set parameter successful`` or ``Setting parameter failed: <reason>`` (exit 1);
    a value that cannot be sent (a number beyond the double or int64 range, ``1e400``, a
    5000-digit number) is one line and exit 2; nothing is set.
``gear-rig get NODE PARAM``
    Prints a parameter's value and descriptor.
``gear-rig reset`` / ``gear-rig pause`` / ``gear-rig resume``
    Call the simulator's ``~/reset`` and ``~/set_paused`` services.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import signal
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from gear_rig.bringup import ANALYZER_NODE, RECORDER_NODE, SIM_NODE, node_environment

CLI_NODE_PREFIX = 'gear_rig_cli'


# ----------------------------------------------------------------------------------------------
# Parameter and service clients
# ----------------------------------------------------------------------------------------------

def _node_name(text: str) -> str:
    return text if text.startswith('/') else '/' + text


class BadValue(ValueError):
    """A command-line parameter value that cannot be sent as a ROS parameter (exit 2)."""


#: the range of a ROS 2 integer parameter (``int64``)
INT64_RANGE = (-2 ** 63, 2 ** 63 - 1)
_NON_FINITE = ('nan', '+nan', '-nan', 'inf', '+inf', '-inf', 'infinity', '+infinity',
               '-infinity', '.nan', '.inf', '+.inf', '-.inf')
#: what YAML 1.2 reads as a number (decimal, with optional fraction and exponent)
_NUMBER = re.compile(r'[-+]?(\d[\d_]*\.?\d*|\.\d+)([eE][-+]?\d+)?')


def _short(text: str, n: int = 40) -> str:
    text = text.strip()
    return text if len(text) <= n else f'{text[:n]}... ({len(text)} characters)'


def parse_value(text: str):
    """A command-line value as ``ros2 param set`` reads it (YAML), plus ``nan``/``inf``.

    A number YAML cannot read (more than 4300 digits) or one beyond the double range that was
    not written as ``inf`` (``1e400``, a 400-digit decimal) is refused with :class:`BadValue`,
    never sent as a string or as an infinity the user did not write. Integers stay integers
    here; :func:`parameter_value_for` converts them for the parameter's type.
    """
    from gear_sim.params import yaml_load

    stripped = text.strip()
    if stripped.lower() in _NON_FINITE:
        return float(stripped.lower().replace('.', '').replace('infinity', 'inf'))
    try:
        value = yaml_load(text)
    except Exception as exc:  # noqa: BLE001 - not YAML: a plain string, unless a number
        if _NUMBER.fullmatch(stripped):
            raise BadValue(f'{_short(text)} is not a readable number '
                           f"({str(exc).splitlines()[0].split(';')[0]})") from None
        return text
    if value is None:
        return text
    for item in value if isinstance(value, list) else [value]:
        if isinstance(item, float) and math.isinf(item):
            raise BadValue(f'{_short(text)} is beyond the double range (|x| <= '
                           f'{sys.float_info.max:.4g}); write inf for an infinity')
    return value


def parameter_value_for(value, param_type: int | None):
    """``value`` converted for a parameter of type ``param_type`` (``rcl_interfaces``).

    An integer for a double (or a double array) becomes a float, as ``ros2 param set`` does
    not but the rig's nodes accept. Raises :class:`BadValue` for an integer beyond the double
    range (for a double) or beyond ``int64`` (for anything else), so that no
    ``OverflowError`` or message assertion is ever raised by the send.
    """
    from rcl_interfaces.msg import ParameterType

    items = value if isinstance(value, list) else [value]
    to_float = param_type in (ParameterType.PARAMETER_DOUBLE,
                              ParameterType.PARAMETER_DOUBLE_ARRAY)
    out = []
    for item in items:
        if isinstance(item, int) and not isinstance(item, bool):
            digits = len(str(abs(item)))
            if to_float:
                try:
                    item = float(item)
                except OverflowError:
                    raise BadValue(f'a {digits}-digit integer is beyond the double range '
                                   f'(|x| <= {sys.float_info.max:.4g})') from None
            elif not INT64_RANGE[0] <= item <= INT64_RANGE[1]:
                raise BadValue(f'a {digits}-digit integer is beyond the 64-bit range of a '
                               f'ROS integer parameter [{INT64_RANGE[0]}, {INT64_RANGE[1]}]')
        out.append(item)
    return out if isinstance(value, list) else out[0]


def _wait_future(node, future, timeout_s: float):
    import rclpy

    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    if not future.done():
        raise TimeoutError(f'no answer within {timeout_s:g} s')
    return future.result()


_PARAM_CLIENTS: dict = {}


def _param_client(node, target: str):
    """One AsyncParameterClient per (node, target), kept for the node's life.

    rclpy 7.1 gives it no destroy method; its service clients go with the node.
    """
    from rclpy.parameter_client import AsyncParameterClient

    key = (id(node), _node_name(target))
    if key not in _PARAM_CLIENTS:
        _PARAM_CLIENTS[key] = AsyncParameterClient(node, _node_name(target))
    return _PARAM_CLIENTS[key]


def set_parameter(node, target: str, name: str, value, *, timeout_s: float = 5.0):
    """Set one parameter of ``target`` through its parameter services.

    Returns
    -------
    (bool, str)
        Whether it was accepted, and the node's reason when it was not.

    Raises
    ------
    BadValue
        ``value`` cannot be sent as this parameter (see :func:`parameter_value_for`).
    """
    from rclpy.parameter import Parameter

    client = _param_client(node, target)
    if not client.wait_for_services(timeout_sec=timeout_s):
        return False, f'node {_node_name(target)} has no parameter services (not running?)'
    described = _wait_future(node, client.describe_parameters([name]), timeout_s)
    descriptors = list(described.descriptors)
    value = parameter_value_for(value, descriptors[0].type if descriptors else None)
    try:
        param = Parameter(name, value=value)
    except TypeError as exc:
        raise BadValue(f'cannot send {_short(repr(value))}: {exc}') from None
    result = _wait_future(node, client.set_parameters([param]), timeout_s)
    res = result.results[0]
    return bool(res.successful), res.reason


def get_parameter(node, target: str, name: str, *, timeout_s: float = 5.0):
    """``(value, descriptor)`` of a parameter of ``target``."""
    from rclpy.parameter import parameter_value_to_python

    client = _param_client(node, target)
    if not client.wait_for_services(timeout_sec=timeout_s):
        raise TimeoutError(f'node {_node_name(target)} has no parameter services')
    values = _wait_future(node, client.get_parameters([name]), timeout_s).values
    if not values:
        raise TimeoutError(f'node {_node_name(target)} has no parameter {name}')
    descs = _wait_future(node, client.describe_parameters([name]), timeout_s).descriptors
    return parameter_value_to_python(values[0]), descs[0]


def call_service(node, srv_type, name: str, request, *, timeout_s: float = 10.0):
    """Call a service once; returns the response."""
    from gear_rig.contract.qos import service_qos

    client = node.create_client(srv_type, name, qos_profile=service_qos())
    try:
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError(f'service {name} not available')
        return _wait_future(node, client.call_async(request), timeout_s)
    finally:
        node.destroy_client(client)


def _with_cli_node(func):
    """Run ``func(node)`` in a short-lived rclpy context; returns its result."""
    import rclpy

    rclpy.init(args=None)
    node = rclpy.create_node(f'{CLI_NODE_PREFIX}_{os.getpid()}')
    try:
        return func(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def cmd_set(args) -> int:
    """``gear-rig set NODE PARAM VALUE``: 0 set, 1 refused by the node, 2 a bad value."""
    try:
        value = parse_value(args.value)
        ok, reason = _with_cli_node(
            lambda node: set_parameter(node, args.node, args.param, value,
                                       timeout_s=args.timeout))
    except BadValue as exc:
        print(f'gear-rig set: bad value for {args.param}: {exc}', file=sys.stderr)
        return 2
    except TimeoutError as exc:
        print(f'Setting parameter failed: {exc}', file=sys.stderr)
        return 1
    if ok:
        print('Set parameter successful')
        return 0
    print(f'Setting parameter failed: {reason}', file=sys.stderr)
    return 1


def cmd_get(args) -> int:
    """``gear-rig get NODE PARAM``."""
    try:
        value, desc = _with_cli_node(
            lambda node: get_parameter(node, args.node, args.param, timeout_s=args.timeout))
    except TimeoutError as exc:
        print(f'gear-rig get: {exc}', file=sys.stderr)
        return 1
    print(f'{args.param} = {value!r}')
    if desc.description:
        print(f'  {desc.description}')
    for r in desc.floating_point_range:
        print(f'  range [{r.from_value:g}, {r.to_value:g}]')
    for r in desc.integer_range:
        print(f'  range [{r.from_value}, {r.to_value}]')
    return 0


def cmd_service(args) -> int:
    """``gear-rig reset|pause|resume``."""
    if args.command == 'reset':
        from std_srvs.srv import Trigger

        srv, name, req = Trigger, f'{_node_name(args.node)}/reset', Trigger.Request()
    else:
        from gear_msgs.srv import SetPaused

        srv, name = SetPaused, f'{_node_name(args.node)}/set_paused'
        req = SetPaused.Request(paused=args.command == 'pause')
    try:
        resp = _with_cli_node(lambda node: call_service(node, srv, name, req,
                                                        timeout_s=args.timeout))
    except TimeoutError as exc:
        print(f'gear-rig {args.command}: {exc}', file=sys.stderr)
        return 1
    print(resp.message)
    return 0 if resp.success else 1


# ----------------------------------------------------------------------------------------------
# Process management
# ----------------------------------------------------------------------------------------------

class ManagedProcess:
    """A child process with an ordered, escalating stop (SIGINT, SIGTERM, SIGKILL)."""

    def __init__(self, name: str, argv: list[str], *, log_path: Path | None = None,
                 env: dict | None = None) -> None:
        self.name = name
        self.argv = argv
        self.log_path = log_path
        self._log = open(log_path, 'w') if log_path else None  # noqa: SIM115 - closed in stop
        # own process group: a Ctrl-C in the terminal reaches gear-rig only, which then stops
        # the children in order instead of all at once
        self.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL,
                                     stdout=self._log or subprocess.DEVNULL,
                                     stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True)
        self.killed = False
        #: the last signal :meth:`stop` had to send (None: it had exited already)
        self.stopped_by: signal.Signals | None = None

    def alive(self) -> bool:
        """Whether the process is still running."""
        return self.proc.poll() is None

    def stop(self, *, sigint_timeout_s: float = 15.0, sigterm_timeout_s: float = 5.0,
             first: signal.Signals = signal.SIGINT) -> int:
        """Stop it: ``first`` (SIGINT), then SIGTERM, then SIGKILL; returns the exit status.

        ``first=SIGTERM`` skips the SIGINT: a node that has installed its handlers treats both
        alike, and one still importing dies at once without a ``KeyboardInterrupt`` traceback.
        """
        steps = [(first, sigint_timeout_s)]
        if first != signal.SIGTERM:
            steps.append((signal.SIGTERM, sigterm_timeout_s))
        for sig, timeout in steps + [(signal.SIGKILL, 5.0)]:
            if self.proc.poll() is not None:
                break
            if sig == signal.SIGKILL:
                self.killed = True
            self.stopped_by = sig
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                continue
        if self._log:
            self._log.close()
            self._log = None
        return self.proc.returncode if self.proc.returncode is not None else -9

    def log_tail(self, n_lines: int = 20) -> str:
        """The last lines of its log."""
        if not self.log_path or not self.log_path.exists():
            return ''
        return '\n'.join(self.log_path.read_text(errors='replace').splitlines()[-n_lines:])


def fastdds_shm_clean() -> None:
    """Remove Fast DDS shared-memory segments of dead processes (after a SIGKILL)."""
    tool = Path(sys.executable).with_name('fastdds')
    if tool.exists():
        subprocess.run([str(tool), 'shm', 'clean'], stdin=subprocess.DEVNULL,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=30,
                       check=False)


def _python_module(module: str) -> list[str]:
    return [sys.executable, '-m', module]


def write_node_params(path: Path, params: dict[str, dict]) -> Path:
    """Write a ``--params-file`` (``node: ros__parameters: {...}``) for the child nodes."""
    import yaml

    doc = {node: {'ros__parameters': p} for node, p in params.items()}
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def node_argv(spec, params_file: Path, namespace: str = '') -> list[str]:
    """The command line of one :class:`gear_rig.bringup.NodeSpec` (``python -m MODULE ...``)."""
    argv = _python_module(spec.module) + list(spec.arguments) + ['--ros-args']
    if namespace.strip('/'):
        argv += ['-r', f'__ns:=/{namespace.strip("/")}']
    return argv + ['--params-file', str(params_file)]


def parse_at(text: str) -> tuple[float, str, str, str]:
    """Parse ``T:PARAM=VALUE`` (the simulator's) or ``T:NODE/PARAM=VALUE``.

    ``'10:operating.output_torque_n_m=80'`` -> ``(10.0, 'gear_simulator',
    'operating.output_torque_n_m', '80')``.
    """
    t, sep, rest = text.partition(':')
    name, eq, value = rest.partition('=')
    if not sep or not eq or not name:
        raise argparse.ArgumentTypeError(f'--at expects T:PARAM=VALUE, got {text!r}')
    node, _, param = name.rpartition('/')
    try:
        t_s = float(t)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f'--at: bad time {t!r}') from exc
    try:
        parse_value(value)
    except BadValue as exc:
        raise argparse.ArgumentTypeError(f'--at {param}: {exc}') from None
    return t_s, (node.strip('/') or SIM_NODE), param, value


def format_diagnosis(msg) -> str:
    """One line per gear of a ``gear_msgs/Diagnosis``."""
    from gear_rig.contract.stamps import stamp_to_s

    head = (f'[t={stamp_to_s(msg.header.stamp):7.3f} s] {msg.window_revolutions:.0f} rev at '
            f'{msg.output_torque_n_m:g} N m, {msg.input_speed_rad_s:.4g} rad/s:')
    parts = [f'{g.target}: {g.fault} (index score {g.index_error_score:.2f}, run-out score '
             f'{g.runout_score:.2f})' for g in msg.gears]
    return head + ' ' + '; '.join(parts)


class RigMonitor:
    """The ``gear-rig run`` node: watches the rig's clock, diagnoses and /diagnostics."""

    def __init__(self, node, *, print_diagnoses: bool = True, namespace: str = '') -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from gear_msgs.msg import Diagnosis
        from rosgraph_msgs.msg import Clock

        from gear_rig.contract import channels
        from gear_rig.contract.qos import event_qos, monitor_clock_qos

        self.node = node
        self.namespace = namespace.strip('/')
        self.sim_time_s = 0.0
        self.diagnoses: list = []
        self.statuses: dict[str, dict] = {}
        self.print_diagnoses = print_diagnoses
        ns = '/' + self.namespace
        node.create_subscription(Clock, channels.resolve(channels.CLOCK, ns), self._on_clock,
                                 monitor_clock_qos())
        node.create_subscription(Diagnosis, channels.resolve(channels.DIAGNOSIS, ns),
                                 self._on_diagnosis, event_qos())
        node.create_subscription(DiagnosticArray, channels.DIAGNOSTICS_TOPIC,
                                 self._on_diagnostics, event_qos())

    def _on_clock(self, msg) -> None:
        from gear_rig.contract.stamps import stamp_to_s

        self.sim_time_s = max(self.sim_time_s, stamp_to_s(msg.clock))

    def _on_diagnosis(self, msg) -> None:
        self.diagnoses.append(msg)
        if self.print_diagnoses:
            print(format_diagnosis(msg), flush=True)

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            self.statuses[status.name] = {'level': int.from_bytes(status.level, 'little')
                                          if isinstance(status.level, bytes) else status.level,
                                          'message': status.message,
                                          **{kv.key: kv.value for kv in status.values}}

    def status_of(self, node_name: str, part: str = 'stream') -> dict:
        """The latest ``'<ns/node_name>: <part>'`` status of this rig (key-values, level, ...)."""
        name = f'{self.namespace}/{node_name}' if self.namespace else node_name
        return self.statuses.get(f'{name}: {part}', {})


def _spin_until(node, predicate, timeout_s: float, *, poll_s: float = 0.05) -> bool:
    import rclpy

    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if predicate():
            return True
        rclpy.spin_once(node, timeout_sec=poll_s)
    return predicate()


class Interrupted(Exception):
    """A SIGINT/SIGTERM arrived before ``gear-rig run`` started any process."""


class StopSignals:
    """SIGINT/SIGTERM of ``gear-rig run``: installed first, before any import or file read.

    Until :meth:`defer` (before the first child process starts) a signal raises
    :class:`Interrupted` at once: nothing has been started, so nothing needs stopping. From then
    on a signal only sets :attr:`event`; the start-up wait and the run loop check it, and the
    children are stopped in order. :attr:`status` is ``128 + signal number`` (130 for SIGINT,
    143 for SIGTERM) once a signal arrived, else 0.
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum = 0
        self._raise = True
        self._previous = {sig: signal.signal(sig, self._handle)
                          for sig in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, signum, frame) -> None:   # noqa: ARG002 - signal handler signature
        self.signum = self.signum or signum
        self.event.set()
        if self._raise:
            self._raise = False
            raise Interrupted(signum)

    def defer(self) -> None:
        """From now on a signal only sets the event (raises now if one came already)."""
        self._raise = False
        if self.event.is_set():
            raise Interrupted(self.signum)

    @property
    def status(self) -> int:
        """``128 + signum`` after a signal, else 0."""
        return 128 + self.signum if self.signum else 0

    def restore(self) -> None:
        """Put the previous handlers back."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


class _StopRequested(Exception):
    """A signal arrived during the start-up wait: skip to stopping the children."""


#: The largest ROS_DOMAIN_ID the RTPS port mapping allows (port 7400 + 250 x domain + offsets must
#: stay under 65536; Fast DDS refuses "domainId is over 232"). ROS 2 docs, "The ROS_DOMAIN_ID":
#: 0-101 are safe on every platform, 215-232 also on Linux.
MAX_DOMAIN_ID = 232


def domain_id_error(environ=None) -> str | None:
    """Why ``ROS_DOMAIN_ID`` in ``environ`` (default: the process's) cannot be used, or ``None``.

    Unset or empty is the default domain 0. Checked before any node starts: with an
    out-of-range domain the middleware logs an error per participant and nothing connects.
    """
    env = os.environ if environ is None else environ
    text = env.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return None
    try:
        value = int(text)
    except ValueError:
        return f'ROS_DOMAIN_ID={text!r} is not an integer (allowed 0-{MAX_DOMAIN_ID})'
    if not 0 <= value <= MAX_DOMAIN_ID:
        return f'ROS_DOMAIN_ID={value} is out of range (allowed 0-{MAX_DOMAIN_ID})'
    return None


def cmd_run(args) -> int:
    """``gear-rig run CONFIG ...``; returns the exit status."""
    signals = StopSignals()
    try:
        return _cmd_run(args, signals)
    except Interrupted:
        print(f'gear-rig run: {signal.Signals(signals.signum).name} before start-up; nothing '
              'was started', file=sys.stderr)
        return signals.status
    finally:
        signals.restore()


def _cmd_run(args, signals: StopSignals) -> int:
    import rclpy

    from gear_rig.contract import channels
    from gear_sim.params import ConfigError, load_config

    from gear_rig.bringup import params_file_text, rig_nodes
    from gear_rig.node_support import find_config

    domain_error = domain_id_error()
    if domain_error:
        print(f'gear-rig run: {domain_error}', file=sys.stderr)
        return 2
    try:
        config = find_config(args.config)
        load_config(config, args.set or [])  # fail fast, before any process starts
        from gear_sim.cli.simulate import bag_options

        recorded = bag_options(args).topics   # the block topics the recorder keeps
    except (ConfigError, FileNotFoundError) as exc:
        print(f'gear-rig run: configuration error: {exc}', file=sys.stderr)
        return 2
    if args.record and Path(args.record).exists():
        print(f'gear-rig run: {args.record} exists; refusing to overwrite', file=sys.stderr)
        return 2
    workdir = Path(tempfile.mkdtemp(prefix='gear_rig_'))
    log_dir = Path(args.log_dir) if args.log_dir else workdir
    log_dir.mkdir(parents=True, exist_ok=True)
    namespace = (args.namespace or '').strip('/')
    specs = rig_nodes(config=str(config), real_time_factor=args.real_time_factor,
                      duration_s=args.duration, start_paused=True,
                      record=str(Path(args.record).resolve()) if args.record else '',
                      split_size_mb=args.split_size_mb, scenario=args.scenario or config.stem,
                      overrides=tuple(args.set or ()), block_size=args.block_size,
                      window_revolutions=args.window_revolutions,
                      vibration_window_revolutions=args.vibration_window_revolutions,
                      topics=args.topics,
                      float32=args.float32, compression=args.compression)
    params_file = workdir / 'rig_nodes.yaml'
    params_file.write_text(params_file_text(specs))
    procs: list[ManagedProcess] = []
    signals.defer()   # from here a signal stops the children in order (see the finally)
    stop = signals.event
    running = False   # start-up over, the rig un-paused
    rclpy.init(args=None, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node(f'{CLI_NODE_PREFIX}_{os.getpid()}')
    prefix = f'/{namespace}' if namespace else ''
    sim_fqn = f'{prefix}/{SIM_NODE}'
    status = 0
    try:
        monitor = RigMonitor(node, print_diagnoses=not args.quiet, namespace=namespace)
        kinds = {SIM_NODE: 'simulator', ANALYZER_NODE: 'analyzer', RECORDER_NODE: 'recorder'}
        for spec in specs:
            if stop.is_set():
                raise _StopRequested
            procs.append(ManagedProcess(kinds[spec.name], node_argv(spec, params_file, namespace),
                                        log_path=log_dir / f'{kinds[spec.name]}.log',
                                        env=node_environment(os.environ)))
        recording = bool(args.record)

        schedule = sorted(args.at or [])
        # discover the parameter services now: a client created mid-run needs a discovery
        # round trip on a loaded machine before its first request is answered
        schedule = [(t, f'{prefix}/{target}', param, value)
                    for t, target, param, value in schedule]
        param_clients = [_param_client(node, target) for target in {s[1] for s in schedule}]

        def ready() -> bool:
            if stop.is_set() or any(not p.alive() for p in procs):
                return True
            if not all(c.services_are_ready() for c in param_clients):
                return False
            names = set(node.get_fully_qualified_node_names())
            if not {sim_fqn, f'{prefix}/{ANALYZER_NODE}'} <= names:
                return False
            if args.record and f'{prefix}/{RECORDER_NODE}' not in names:
                return False
            # the recorder takes every block topic, the analyser three of them; count the
            # readers the simulator's writers have matched (a reader in the graph is not yet
            # matched, and a block published before the match is lost to it)
            sim = monitor.status_of(SIM_NODE)
            rec = int(recording)
            ns = '/' + namespace
            kept = {t: rec * (channels.resolve(t) in recorded) for t in channels.BLOCK_NAMES}
            need = {channels.resolve(t, ns): n for t, n in kept.items()}
            for name in (channels.ENCODERS, channels.TRANSMISSION_ERROR, channels.BEARING_FORCES):
                need[channels.resolve(name, ns)] = 1 + kept[name]
            need[channels.resolve(channels.GROUND_TRUTH, ns)] = 1 + rec
            need[channels.resolve(channels.CLOCK, ns)] = 1 + rec  # this monitor reads it too
            try:
                return all(int(sim.get(f'matched:{t}', -1)) >= n for t, n in need.items())
            except ValueError:
                return False

        if not _spin_until(node, ready, args.startup_timeout) and not stop.is_set():
            raise RuntimeError('nodes not ready within '
                               f'{args.startup_timeout:g} s (see logs in {log_dir})')
        if stop.is_set():
            raise _StopRequested
        dead = [p for p in procs if not p.alive()]
        if dead:
            raise RuntimeError(f'{dead[0].name} exited at start:\n{dead[0].log_tail()}')
        from gear_msgs.srv import SetPaused

        resp = call_service(node, SetPaused, f'{sim_fqn}/set_paused',
                            SetPaused.Request(paused=False))
        print(f'gear-rig: rig running ({resp.message}); logs in {log_dir}', flush=True)
        running = True
        t_wall0 = time.monotonic()
        while not stop.is_set():
            rclpy.spin_once(node, timeout_sec=0.05)
            while schedule and monitor.sim_time_s >= schedule[0][0]:
                t_s, target, param, value = schedule.pop(0)
                try:
                    ok, reason = set_parameter(node, target, param, parse_value(value))
                except BadValue as exc:
                    ok, reason = False, str(exc)
                print(f'gear-rig: [t={monitor.sim_time_s:7.3f} s] set {target} {param} '
                      f'{value}: {"ok" if ok else "rejected: " + reason}', flush=True)
            dead = [p for p in procs if not p.alive()]
            if dead:
                raise RuntimeError(f'{dead[0].name} exited (status {dead[0].proc.returncode}):'
                                   f'\n{dead[0].log_tail()}')
            sim_state = monitor.status_of(SIM_NODE).get('state')
            if args.duration > 0 and sim_state == 'finished':
                break
            if args.wall_timeout and time.monotonic() - t_wall0 > args.wall_timeout:
                print('gear-rig: wall-clock timeout reached', file=sys.stderr)
                status = 1
                break
        if not stop.is_set():
            # the simulator has finished (it publishes no more): let the analyser work through
            # the blocks still queued for it and publish its last verdict
            _spin_until(node, lambda: _analyzer_idle(monitor), args.drain_timeout)
    except _StopRequested:
        print(f'gear-rig run: {signal.Signals(signals.signum).name} during start-up; stopping '
              'the nodes', file=sys.stderr, flush=True)
    except RuntimeError as exc:
        print(f'gear-rig run: {exc}', file=sys.stderr)
        status = 1
    finally:
        # simulator first (no new messages), then the analyser, the recorder last (it drains).
        # Stopped during start-up, nothing streamed yet: SIGTERM, which a node still importing
        # dies of quietly (SIGINT would print a KeyboardInterrupt traceback into its log)
        first = signal.SIGINT if running else signal.SIGTERM
        killed = not running  # a node ended by SIGTERM before its handlers may leave DDS memory
        for p in sorted(procs, key=lambda p: ('simulator', 'analyzer', 'recorder').index(p.name)):
            rc = p.stop(first=first)
            killed |= p.killed
            if p.stopped_by not in (None, first):
                print(f'gear-rig: {p.name} did not stop on {first.name}; sent '
                      f'{p.stopped_by.name}', file=sys.stderr, flush=True)
            if rc not in (0, -signal.SIGINT) and status == 0 and not stop.is_set():
                print(f'gear-rig: {p.name} exited with status {rc}:\n{p.log_tail()}',
                      file=sys.stderr)
                status = 1
        if killed:
            fastdds_shm_clean()
        recorder = next((p for p in procs if p.name == 'recorder'), None)
        if recorder is not None:
            tail = recorder.log_tail(3)
            summary = [ln for ln in tail.splitlines() if ln.startswith('recorder: wrote')]
            if summary:
                print(f'gear-rig: {summary[-1]}', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
        if log_dir != workdir:      # only the nodes' parameter file is left in it
            shutil.rmtree(workdir, ignore_errors=True)
    # interrupted: 130 (SIGINT) / 143 (SIGTERM), whatever the children answered to it
    return signals.status or status


def analyzer_drained(sim: dict, ana: dict) -> bool:
    """Whether the analyser has taken all the simulator published and has nothing in hand.

    ``sim``, ``ana``: the key-values of the simulator's and the analyser's ``stream`` statuses.
    The analyser is a lossy reader by design (:mod:`gear_rig.contract.qos`): a block its
    keep-last queue replaced before it took it is never received, only known lost (a gap in the
    sample index, or samples before its first block). So the count compared with the
    simulator's ``samples_published`` is ``samples_accounted`` (received + known lost);
    ``samples_received`` alone stays short for ever after one loss (2026-12-16: a rig under
    load whose analyser lost blocks while busy with its first verdict, and a drain that
    waited until the test's 500 s guard). An analyser of before ``samples_accounted`` is
    judged on ``samples_received``.
    """
    try:
        done = int(ana.get('samples_accounted', ana.get('samples_received', -1)))
        return done >= int(sim.get('samples_published', 0)) and ana.get('worker_idle') == 'true'
    except ValueError:
        return False


def _analyzer_idle(monitor: RigMonitor) -> bool:
    """The analyser has accounted for every sample the simulator published (and is idle)."""
    return analyzer_drained(monitor.status_of(SIM_NODE), monitor.status_of(ANALYZER_NODE))


def build_parser() -> argparse.ArgumentParser:
    """The ``gear-rig`` argument parser."""
    parser = argparse.ArgumentParser(prog='gear-rig', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    p = sub.add_parser('run', help='start simulator, analyser and recorder; print diagnoses')
    p.add_argument('config', help='rig YAML file (e.g. config/scenarios/index_error_gear1.yaml)')
    p.add_argument('--duration', type=float, default=0.0,
                   help='simulated seconds to stream, then stop (default: until Ctrl-C)')
    p.add_argument('--record', metavar='BAG', help='record every rig topic into this MCAP bag')
    p.add_argument('--split-size-mb', type=float, default=0.0, metavar='N',
                   help='record a folder of complete bags of about N MB each (long runs)')
    from gear_sim.cli.simulate import add_bag_options

    add_bag_options(p)     # --topics, --float32, --compression: the recorder's compact bag
    p.add_argument('--namespace', default='',
                   help='ROS namespace of the rig (e.g. rig2: topics /rig2/gear_rig/..., '
                        'clock /rig2/clock); default: the root namespace')
    p.add_argument('--real-time-factor', type=float, default=1.0,
                   help='1 = wall clock, >1 faster, 0 = as fast as possible (default 1)')
    p.add_argument('--block-size', type=int, default=0,
                   help='samples per block (default: the config simulation.block_size_samples)')
    p.add_argument('--window-revolutions', type=int, default=8,
                   help='revolutions per analysis window of the LTE source (default 8)')
    p.add_argument('--vibration-window-revolutions', type=int, default=8,
                   help='revolutions per analysis window of the vibration source (default 8; 40 '
                        'overloads a 2-core machine at real time, docs/live_rig.md)')
    p.add_argument('--set', action='append', metavar='KEY=VALUE',
                   help='override a rig-file parameter (dotted key, YAML value); repeatable')
    p.add_argument('--at', action='append', type=parse_at, metavar='T:PARAM=VALUE',
                   help='set a node parameter when simulated time reaches T s, e.g. '
                        '10:operating.output_torque_n_m=80 (simulator) or '
                        '5:gear_analyzer/hop_revolutions=4')
    p.add_argument('--scenario', help='label for the ground truth (default: config file stem)')
    p.add_argument('--log-dir', help="folder for the nodes' logs (default: a temp folder)")
    p.add_argument('--startup-timeout', type=float, default=60.0, help='[s] wall')
    p.add_argument('--drain-timeout', type=float, default=30.0,
                   help='[s] wall, for the analyser to finish the last blocks')
    p.add_argument('--wall-timeout', type=float, default=0.0, help='[s] wall, 0 = none')
    p.add_argument('--quiet', action='store_true', help='do not print each diagnosis')
    p.set_defaults(func=cmd_run)

    p = sub.add_parser('set', help='set a node parameter (ros2 param set)')
    p.add_argument('node', help='node name, e.g. /gear_simulator')
    p.add_argument('param', help='parameter name, e.g. operating.output_torque_n_m')
    p.add_argument('value', help='new value (YAML), e.g. 80')
    p.add_argument('--timeout', type=float, default=10.0, help='[s] wall')
    p.set_defaults(func=cmd_set)

    p = sub.add_parser('get', help='print a node parameter and its descriptor')
    p.add_argument('node')
    p.add_argument('param')
    p.add_argument('--timeout', type=float, default=10.0, help='[s] wall')
    p.set_defaults(func=cmd_get)

    for name, text in (('reset', 'restart the simulation (clock continues)'),
                       ('pause', 'pause the simulator'), ('resume', 'resume the simulator')):
        p = sub.add_parser(name, help=text)
        p.add_argument('--node', default=f'/{SIM_NODE}',
                       help='simulator node (default /gear_simulator; /rig2/gear_simulator for '
                            'a rig in namespace rig2)')
        p.add_argument('--timeout', type=float, default=10.0, help='[s] wall')
        p.set_defaults(func=cmd_service)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gear-rig`` console script."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == '__main__':
    sys.exit(main())
