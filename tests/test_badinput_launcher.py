"""``gear-rig``: a signal during ``run`` start-up, and values ``set`` cannot send (issue 12).

* A SIGINT or SIGTERM that reaches ``gear-rig run`` while its nodes are still starting (before the
  rig runs) must stop every node, leave no process behind, close the recorder's bag if it was
  opened, and exit 130 / 143 (128 + the signal number, the shell's convention and that of
  ``gear-sim``/``gear-analysis``). Before, the signal was ignored until start-up ended (3.7-6.7 s,
  or up to the 60 s start-up timeout on a cold Numba cache) and then gave exit 1; a node compiling
  its kernels ignored its own SIGINT and SIGTERM and was SIGKILLed 20 s later. The signal is sent
  to the ``gear-rig`` process only, as a terminal's Ctrl-C does (the nodes run in sessions of their
  own). Whether every node stopped on the first signal ``gear-rig`` sends it (instead of needing
  the escalation to SIGKILL) is read from ``gear-rig``'s own output, never from a clock; no node
  log holds a traceback.
* ``gear-rig set`` with a 400-digit value raised ``OverflowError`` (``float(int)`` beyond the
  IEEE 754 double maximum, 1.7976931348623157e308, ``sys.float_info.max``). A value that cannot be
  sent is now one line and exit 2; a value the node refuses stays exit 1 with the node's reason.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from live_support import rig_env

pytest.importorskip('gear_msgs.msg')
rcl_interfaces = pytest.importorskip('rcl_interfaces.msg')

from gear_rig import launcher  # noqa: E402 - after the skips
from gear_rig.launcher import (INT64_RANGE, BadValue, Interrupted, StopSignals,  # noqa: E402
                               parameter_value_for, parse_value)

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config/scenarios/healthy.yaml'
TORQUE = 'operating.output_torque_n_m'
DOUBLE = rcl_interfaces.ParameterType.PARAMETER_DOUBLE
INTEGER = rcl_interfaces.ParameterType.PARAMETER_INTEGER
DOUBLE_MAX = sys.float_info.max          # 1.7976931348623157e308 (IEEE 754 binary64)
DIGITS_400 = '1' * 400


# ----------------------------------------------------------------------------------------------
# gear-rig run: the ROS domain, checked before anything starts
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize('text, reason', [('233', 'out of range (allowed 0-232)'),
                                          ('-1', 'out of range (allowed 0-232)'),
                                          ('241', 'out of range (allowed 0-232)'),
                                          ('rig2', 'is not an integer (allowed 0-232)')])
def test_run_refuses_a_domain_the_middleware_cannot_map(text, reason, capsys):
    """RTPS maps domain d to UDP port 7400 + 250 d + offsets (< 65536): 232 is the last one."""
    assert launcher.domain_id_error({'ROS_DOMAIN_ID': text}).endswith(reason)
    old = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = text
    try:
        status = launcher.main(['run', 'config/table1_rig.yaml', '--duration', '1'])
    finally:
        if old is None:
            del os.environ['ROS_DOMAIN_ID']
        else:
            os.environ['ROS_DOMAIN_ID'] = old
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith('gear-rig run: ROS_DOMAIN_ID=') and reason in err


@pytest.mark.parametrize('text', ['', '0', '101', '215', '232', ' 7 '])
def test_run_accepts_every_mappable_domain(text):
    assert launcher.domain_id_error({'ROS_DOMAIN_ID': text}) is None
    assert launcher.domain_id_error({}) is None


# ----------------------------------------------------------------------------------------------
# gear-rig set: parsing and conversion (in process, no middleware)
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize('text', [DIGITS_400, '-' + DIGITS_400, DIGITS_400 + '.0', '1e400',
                                  '-1e400', '[1, 1e400]', '7' * 5000])
@pytest.mark.parametrize('ptype', [DOUBLE, INTEGER])
def test_set_refuses_numbers_no_parameter_can_hold(text, ptype):
    # 400 digits: 10**399 > DOUBLE_MAX (about 1.8e308) and > int64; 1e400 is read as an
    # infinity by float(), which the user did not write; 5000 digits are over Python's
    # 4300-digit conversion limit (sys.get_int_max_str_digits)
    with pytest.raises(BadValue) as err:
        parameter_value_for(parse_value(text), ptype)
    message = str(err.value)
    assert '\n' not in message and len(message) < 200, message
    assert ('beyond the double range' in message or 'beyond the 64-bit range' in message
            or 'not a readable number' in message), message


def test_set_converts_what_fits_exactly():
    # an integer for a double becomes the same value as a float (exact below 2**53)
    v = parameter_value_for(parse_value('80'), DOUBLE)
    assert type(v) is float and v == 80.0
    assert parameter_value_for(parse_value('80'), INTEGER) == 80
    assert type(parameter_value_for(parse_value('80'), INTEGER)) is int
    # the int64 limits themselves are sent; one past them is refused
    lo, hi = INT64_RANGE
    assert (lo, hi) == (-2 ** 63, 2 ** 63 - 1)
    assert parameter_value_for(parse_value(str(hi)), INTEGER) == hi
    assert parameter_value_for(parse_value(str(lo)), INTEGER) == lo
    for beyond in (hi + 1, lo - 1):
        with pytest.raises(BadValue, match='64-bit range'):
            parameter_value_for(parse_value(str(beyond)), INTEGER)
    # ... but fit a double (2**63 is exactly representable)
    assert parameter_value_for(parse_value(str(hi + 1)), DOUBLE) == 2.0 ** 63
    # the largest finite double, written as an integer (309 digits), converts exactly
    biggest = int(DOUBLE_MAX)
    assert len(str(biggest)) == 309
    assert parameter_value_for(parse_value(str(biggest)), DOUBLE) == DOUBLE_MAX
    with pytest.raises(BadValue, match='double range'):
        parameter_value_for(parse_value(str(10 ** 309)), DOUBLE)
    # arrays: element by element
    assert parameter_value_for(parse_value('[1, 2.5]'), DOUBLE) == [1.0, 2.5]
    with pytest.raises(BadValue, match='64-bit range'):
        parameter_value_for(parse_value(f'[1, {hi + 1}]'), INTEGER)


@pytest.mark.parametrize('text', ['inf', '+inf', '-inf', '.inf', '-.inf', 'nan', '.nan',
                                  'Infinity'])
def test_set_sends_written_non_finite_values_for_the_node_to_judge(text):
    import math

    v = parameter_value_for(parse_value(text), DOUBLE)
    assert isinstance(v, float) and not math.isfinite(v)
    assert math.isnan(v) == ('nan' in text.lower())
    assert (v < 0) == text.startswith('-')


def test_set_keeps_plain_strings():
    assert parse_value('abc') == 'abc'
    assert parse_value('a: b: c') == 'a: b: c'       # not YAML: the text itself (ros2 does too)
    assert parse_value('12abc') == '12abc'


@pytest.mark.parametrize('value', ['1e400', '7' * 5000])
def test_set_cli_refuses_before_any_node_is_asked(value, capsys):
    # refused while parsing: no middleware, no node needed, one line, exit 2
    status = launcher.main(['set', '/gear_simulator', TORQUE, value])
    out, err = capsys.readouterr()
    assert status == 2
    assert out == '' and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f'gear-rig set: bad value for {TORQUE}: ')
    assert 'Traceback' not in err


def test_at_refuses_an_unsendable_value_at_the_command_line(capsys):
    with pytest.raises(SystemExit) as exc:
        launcher.build_parser().parse_args(['run', str(CONFIG), '--at', f'1:{TORQUE}=1e400'])
    assert exc.value.code == 2                               # argparse's usage error
    assert 'beyond the double range' in capsys.readouterr().err


# ----------------------------------------------------------------------------------------------
# gear-rig set against a running simulator (the real CLI, the real node)
# ----------------------------------------------------------------------------------------------

def _gear_rig(env, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'gear_rig.launcher', *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)


@pytest.mark.live
def test_set_400_digits_against_a_running_simulator(ros_processes, ros_env):
    env = rig_env(ros_env)
    sim = ros_processes.start([sys.executable, '-m', 'gear_sim.ros.simulator_node', '--ros-args',
                               '-p', f'config_file:={CONFIG}', '-p', 'start_paused:=true'],
                              timeout_s=1800, env=env)
    # wait (without a deadline on speed: 1500 s is "did it start at all", wide enough for a cold
    # JIT compile under load where there are no ahead-of-time kernels; 240 s before) until the
    # torque is declared, which the node does once its model is built
    t_end = time.monotonic() + 1500
    while True:
        res = _gear_rig(env, 'get', '/gear_simulator', TORQUE, '--timeout', '5')
        if res.returncode == 0 and f'{TORQUE} = 20.0' in res.stdout:
            break
        assert sim.poll() is None, sim.communicate()[1][-2000:]
        assert time.monotonic() < t_end, res.stdout + res.stderr
        time.sleep(0.5)
    # 400 digits: the parameter is a double and the value is beyond its range -> exit 2
    res = _gear_rig(env, 'set', '/gear_simulator', TORQUE, DIGITS_400)
    assert res.returncode == 2, res.stdout + res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and 'Traceback' not in res.stderr
    assert 'a 400-digit integer is beyond the double range' in res.stderr, res.stderr
    # inf is a value the user wrote: sent, and refused by the node's range check (exit 1)
    res = _gear_rig(env, 'set', '/gear_simulator', TORQUE, 'inf')
    assert res.returncode == 1, res.stdout + res.stderr
    assert 'Setting parameter failed' in res.stderr and 'out of range' in res.stderr
    # nothing was changed: the rig file's 20 N m
    res = _gear_rig(env, 'get', '/gear_simulator', TORQUE)
    assert res.returncode == 0 and f'{TORQUE} = 20.0' in res.stdout, res.stdout + res.stderr
    # an integer for the double: accepted as 35.0
    res = _gear_rig(env, 'set', '/gear_simulator', TORQUE, '35')
    assert res.returncode == 0 and 'Set parameter successful' in res.stdout, res.stderr
    res = _gear_rig(env, 'get', '/gear_simulator', TORQUE)
    assert f'{TORQUE} = 35.0' in res.stdout, res.stdout + res.stderr
    sim.send_signal(signal.SIGINT)
    _, err = sim.communicate(timeout=60)
    assert sim.returncode == 0, err[-2000:]


# ----------------------------------------------------------------------------------------------
# A signal during gear-rig run start-up
# ----------------------------------------------------------------------------------------------

def test_stop_signals_before_and_after_the_children_exist():
    # in process: before defer() a signal aborts at once, after it only sets the event
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    signals = StopSignals()
    try:
        with pytest.raises(Interrupted):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)          # the handler runs at the next bytecode: never reached
        assert signals.status == 128 + signal.SIGTERM == 143
        signals2 = StopSignals()
        try:
            signals2.defer()
            os.kill(os.getpid(), signal.SIGINT)
            assert signals2.event.wait(5)
            assert signals2.status == 130
        finally:
            signals2.restore()
    finally:
        signals.restore()
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    kids = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
        except OSError:
            continue
        if int(stat.rsplit(')', 1)[1].split()[1]) == pid:
            kids.append(int(entry.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def _wait_for(predicate, what: str, proc, timeout_s: float = 240.0) -> None:
    t_end = time.monotonic() + timeout_s   # "did it get there at all", not a speed goal
    while not predicate():
        assert proc.poll() is None, f'gear-rig exited before {what}: ' + proc.communicate()[1]
        assert time.monotonic() < t_end, f'never saw {what}'
        time.sleep(0.02)


@pytest.mark.live
@pytest.mark.parametrize('sig, moment', [(signal.SIGINT, 'spawned'),
                                         (signal.SIGTERM, 'model build'),
                                         (signal.SIGINT, 'model build')])
def test_signal_during_run_start_up_stops_everything(sig, moment, ros_processes, ros_env,
                                                     tmp_path):
    env = rig_env(ros_env)
    bag, logs = tmp_path / 'bag', tmp_path / 'logs'
    if moment == 'model build':
        # an empty Numba cache: the simulator compiles its kernels for tens of seconds, so the
        # signal surely arrives inside that build (the node used to ignore it until the build
        # ended, and gear-rig then escalated to SIGKILL)
        env['NUMBA_CACHE_DIR'] = str(tmp_path / 'numba_cache')
        env['GEAR_SIM_AOT'] = '0'        # no ahead-of-time kernels: those start in no time
    proc = ros_processes.start(
        [sys.executable, '-m', 'gear_rig.launcher', 'run', CONFIG, '--duration', '5',
         '--record', bag, '--log-dir', logs, '--quiet'], timeout_s=300, env=env)
    # ros_processes runs it under timeout(1): gear-rig is timeout's child, the nodes its children
    _wait_for(lambda: _children(proc.pid), 'gear-rig', proc)
    (rig_pid,) = _children(proc.pid)
    nodes: list[int] = []
    try:
        def started() -> bool:
            nodes[:] = _children(rig_pid)
            return len(nodes) == 3       # recorder, analyser, simulator
        _wait_for(started, 'the three nodes', proc)
        if moment == 'model build':
            # the simulator builds its model and compiles (or loads) its kernels; the recorder
            # has opened its bag (its last subscription is /diagnostics)
            sim_log, rec_log = logs / 'simulator.log', logs / 'recorder.log'
            _wait_for(lambda: sim_log.exists() and 'building the model' in sim_log.read_text()
                      and rec_log.exists() and 'recording /diagnostics' in rec_log.read_text(),
                      'the model build', proc)
        os.kill(rig_pid, sig)
        out, err = proc.communicate(timeout=240)
        left = [pid for pid in nodes if _alive(pid)]
    finally:
        for pid in nodes:        # the nodes have sessions of their own: not the fixture's group
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert 'rig running' not in out, 'the signal came after start-up: nothing was tested'
    assert proc.returncode == 128 + sig, (proc.returncode, out, err)
    assert not left, f'nodes left running: {left}'
    assert 'Traceback' not in err, err
    assert f'{signal.Signals(sig).name} during start-up; stopping the nodes' in err, err
    # every node stopped on the first signal gear-rig sends (SIGTERM during start-up: a node
    # still importing dies of it quietly); none needed the escalation to SIGKILL
    assert 'did not stop on' not in err, err
    for log in sorted(logs.glob('*.log')):
        assert 'Traceback' not in log.read_text(), (log.name, log.read_text()[-3000:])
    if moment == 'model build' or bag.exists():
        # the bag was opened: it is closed and readable (no stream had started: no blocks)
        from rosbags.highlevel import AnyReader

        assert (bag / 'metadata.yaml').is_file(), sorted(p.name for p in bag.iterdir())
        with AnyReader([bag]) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts.get('/gear_rig/encoders', 0) == 0, counts
        assert 'recorder: wrote' in out, out
    if moment == 'model build':
        # the build was cut short, not waited for
        assert 'model ready' not in (logs / 'simulator.log').read_text()


_SWALLOWED_SIGNAL = r"""
import os, signal, sys, threading, time
from gear_rig import node_support

swallowed = []


def factory():
    threading.Timer(0.2, os.kill, args=(os.getpid(), signal.SIGTERM)).start()
    t_end = time.monotonic() + 120.0
    while time.monotonic() < t_end:
        try:
            time.sleep(0.05)
        except KeyboardInterrupt:
            if not swallowed:          # lost, as in a ctypes callback during a Numba compile
                swallowed.append(1)
                continue
            raise
    print('never interrupted')
    sys.exit(3)


print('status', node_support.run_node(factory, [], prog='swallow_test'), 'swallowed',
      len(swallowed))
"""


_SIGNAL_IN_FINALISER = r"""
import os, signal, sys, threading, time
from gear_rig import node_support

finalised = []


class Slow:
    def __del__(self):      # as llvmlite's ObjectRef.__del__ during a cold-cache build
        finalised.append(1)
        time.sleep(1.0)     # the signal (at 0.2 s) lands in here: KeyboardInterrupt, unraisable


def factory():
    threading.Timer(0.2, os.kill, args=(os.getpid(), signal.SIGTERM)).start()
    Slow()
    t_end = time.monotonic() + 120.0
    while time.monotonic() < t_end:
        time.sleep(0.05)
    print('never interrupted')
    sys.exit(3)


print('status', node_support.run_node(factory, [], prog='finaliser_test'), 'finalised',
      len(finalised))
"""


def test_a_start_up_signal_inside_a_finaliser_is_one_line_and_sent_again(ros_env):
    """A start-up interrupt raised inside a ``__del__`` is one log line, not a traceback.

    Suite at 6ade90a with cold caches under load: SIGTERM during the simulator's model build
    landed in llvmlite's ``ObjectRef.__del__``; Python printed it as "Exception ignored in ...
    Traceback" into the node's log (the resend then stopped the build).
    """
    res = subprocess.run([sys.executable, '-c', _SIGNAL_IN_FINALISER], env=rig_env(ros_env),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, (res.stdout, res.stderr)
    assert res.stdout.split() == ['status', '0', 'finalised', '1'], (res.stdout, res.stderr)
    assert 'Traceback' not in res.stderr, res.stderr
    assert ('finaliser_test: the start-up interrupt was raised inside Slow.__del__ and lost '
            'there; sending it again in 2 s') in res.stderr, res.stderr


def test_a_start_up_signal_lost_in_a_callback_is_sent_again(ros_env):
    """A start-up interrupt swallowed once still aborts the construction.

    CI at 6db7293: SIGINT to gear-rig during a cold-cache build; the simulator's interrupt was
    raised inside llvmlite's ctypes object-cache callback, swallowed ("Exception ignored on
    calling ctypes callback function"), and the node built on until gear-rig sent SIGKILL.
    """
    res = subprocess.run([sys.executable, '-c', _SWALLOWED_SIGNAL], env=rig_env(ros_env),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, (res.stdout, res.stderr)
    assert res.stdout.split() == ['status', '0', 'swallowed', '1'], (res.stdout, res.stderr)


_INTERRUPT_IN_EXTENSION_INIT = r"""
import os, signal, sys, threading, time
from gear_rig import node_support


def factory():
    threading.Timer(0.2, os.kill, args=(os.getpid(), signal.SIGTERM)).start()
    try:
        t_end = time.monotonic() + 120.0
        while time.monotonic() < t_end:
            time.sleep(0.05)
    except KeyboardInterrupt as exc:   # as an extension module's initialisation turns it
        raise ImportError('initialization failed') from exc
    print('never interrupted')
    sys.exit(3)


print('status', node_support.run_node(factory, [], prog='init_test'))
"""


_HALF_BUILT_FINALISER = r"""
import gc, os, signal, sys, threading, time
from gear_rig import node_support


class Engine:
    # as llvmlite's ExecutionEngine: its finaliser needs what its constructor had not set

    def __init__(self):
        threading.Timer(0.2, os.kill, args=(os.getpid(), signal.SIGTERM)).start()
        t_end = time.monotonic() + 120.0
        while time.monotonic() < t_end:
            time.sleep(0.05)
        self._as_parameter_ = 1

    def __del__(self):
        self._as_parameter_


def factory():
    Engine()
    print('never interrupted')
    sys.exit(3)


status = node_support.run_node(factory, [], prog='fin_test')
gc.collect()
print('status', status)
"""


def test_a_half_built_objects_finaliser_after_a_start_up_signal_is_one_line(ros_env):
    """An object the start-up interrupt left half-built fails in its finaliser: one line.

    The suite at 5758bad: a SIGTERM reached the simulator inside llvmlite's ExecutionEngine
    constructor; when the half-built engine was collected its ``__del__`` raised AttributeError
    ("no attribute '_as_parameter_'") and Python printed a traceback into the node's log. Without
    a start-up interrupt such an error is still printed in full.
    """
    res = subprocess.run([sys.executable, '-c', _HALF_BUILT_FINALISER], env=rig_env(ros_env),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, (res.stdout, res.stderr)
    assert res.stdout.split() == ['status', '0'], (res.stdout, res.stderr)
    assert 'Traceback' not in res.stderr, res.stderr
    assert ("fin_test: after the start-up interrupt, Engine.__del__ failed in clean-up: "
            "AttributeError: 'Engine' object has no attribute '_as_parameter_'") in res.stderr, \
        res.stderr
    # no interrupt: the same finaliser error is Python's usual report
    plain = _HALF_BUILT_FINALISER.replace(
        'threading.Timer(0.2, os.kill, args=(os.getpid(), signal.SIGTERM)).start()',
        'raise RuntimeError("no engine")').replace(
        '    Engine()\n', '    try:\n        Engine()\n    except RuntimeError:\n        pass\n')
    res = subprocess.run([sys.executable, '-c', plain], env=rig_env(ros_env),
                         capture_output=True, text=True, timeout=300)
    assert 'Exception ignored in' in res.stderr and 'AttributeError' in res.stderr, \
        (res.stdout, res.stderr)


def test_a_start_up_signal_turned_into_an_import_error_is_one_line(ros_env):
    """A start-up interrupt an extension module's initialisation re-raises as its own error.

    CI at 5a3c174 (cold caches, load 5): SIGINT to gear-rig during the model build; its SIGTERM
    reached the analyser inside ``import scipy.signal`` (scipy.spatial's pybind11 module), whose
    initialisation turned the KeyboardInterrupt into "ImportError: initialization failed"; the
    node died of it with a traceback in its log. It is the same stop: status 0, one line.
    """
    res = subprocess.run([sys.executable, '-c', _INTERRUPT_IN_EXTENSION_INIT],
                         env=rig_env(ros_env), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, (res.stdout, res.stderr)
    assert res.stdout.split() == ['status', '0'], (res.stdout, res.stderr)
    assert 'Traceback' not in res.stderr, res.stderr
    assert ('init_test: the start-up interrupt was raised inside the construction and came out '
            'as ImportError: initialization failed; stopping') in res.stderr, res.stderr
    # an error of its own during the construction, with no signal, is still a crash
    plain = _INTERRUPT_IN_EXTENSION_INIT.replace(
        'threading.Timer(0.2, os.kill, args=(os.getpid(), signal.SIGTERM)).start()',
        "raise ImportError('initialization failed')")
    res = subprocess.run([sys.executable, '-c', plain], env=rig_env(ros_env),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 1 and 'Traceback' in res.stderr, (res.stdout, res.stderr)
    assert 'ImportError: initialization failed' in res.stderr, res.stderr
