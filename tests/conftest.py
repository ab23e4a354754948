"""Shared fixtures of the workspace tests: ROS isolation, process launching and clean-up.

Every test runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ROS domain id of its own
(autouse fixture ``ros_domain_id``), so that parallel test runs on one machine (several people,
pytest-xdist workers) and a real ROS graph on the network never see each other. ROS processes are
started through the ``ros_processes`` fixture, which runs each one under ``timeout`` in its own
process group with no stdin, and at teardown kills whatever is left and removes the Fast DDS
shared-memory segments that killed processes leave behind (``fastdds shm clean``, which removes
only segments whose owner is dead, so it is safe next to other live ROS processes).

Test groups (markers, registered in ``pytest.ini``): ``live`` for tests that use the ROS 2
middleware, ``slow`` for tests over about 10 s; each module sets them with one ``pytestmark``
line, and :func:`pytest_collection_modifyitems` adds ``live`` to any test that starts ROS
processes through ``ros_processes``.
"""
from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)

#: Largest domain id Fast DDS accepts: its port formula 7400 + 250 * id + offsets must stay
#: below 65536 (ROS 2 docs, "The ROS_DOMAIN_ID"; /work/shared/ros2-jazzy-from-pypi.md).
MAX_ROS_DOMAIN_ID = 232

_test_counter = itertools.count()


def xdist_worker_index() -> int:
    """Index of this pytest-xdist worker ('gw3' -> 3), 0 without xdist."""
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    digits = ''.join(ch for ch in worker if ch.isdigit())
    return int(digits) if digits else 0


def ros_domain_id_for(pid: int, worker: int, test_number: int) -> int:
    """Domain id in 1..MAX_ROS_DOMAIN_ID derived from the process, the worker and the test.

    Domain 0 (the default, where a user's own ROS graph lives) is never used. Consecutive tests of
    one run get consecutive ids; different processes start at pid-dependent offsets (7919 is a
    prime, so neighbouring pids spread out).
    """
    return 1 + (pid * 7919 + worker * 29 + test_number) % MAX_ROS_DOMAIN_ID


def ros_environment(domain_id: int) -> dict[str, str]:
    """Environment variables that isolate ROS 2 traffic on this host in ``domain_id``."""
    return {
        'ROS_DOMAIN_ID': str(domain_id),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'ROS_STATIC_PEERS': '',
    }


def pytest_configure(config):
    """Isolate the whole session too, for fixtures with a wider scope than one test."""
    os.environ.update(ros_environment(ros_domain_id_for(os.getpid(), xdist_worker_index(), 0)))
    os.environ.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; conflicts with the range


@pytest.fixture(autouse=True)
def ros_domain_id(monkeypatch) -> int:
    """ROS domain id of this test, already set in ``os.environ`` (with LOCALHOST discovery)."""
    domain_id = ros_domain_id_for(os.getpid(), xdist_worker_index(), next(_test_counter) + 1)
    for name, value in ros_environment(domain_id).items():
        monkeypatch.setenv(name, value)
    monkeypatch.delenv('ROS_LOCALHOST_ONLY', raising=False)
    return domain_id


@pytest.fixture
def ros_env(ros_domain_id) -> dict[str, str]:
    """A full environment for a child ROS process of this test (a copy of ``os.environ``)."""
    env = dict(os.environ)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def clean_fastdds_shared_memory() -> str:
    """Remove zombie Fast DDS shared-memory files (``/dev/shm/fastrtps_*`` of dead processes)."""
    tool = VENV / 'tools' / 'fastdds' / 'fastdds.py'
    if not tool.is_file():
        return 'fastdds tool not found'
    result = subprocess.run([sys.executable, str(tool), 'shm', 'clean'], capture_output=True,
                            text=True, stdin=subprocess.DEVNULL, timeout=60, check=False)
    return result.stdout + result.stderr


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RosProcesses:
    """Starts child processes for one test and guarantees none outlives it."""

    def __init__(self, env: dict[str, str]):
        self.env = env
        self.started: list[subprocess.Popen] = []

    def start(self, args: list[str], *, timeout_s: float, cwd: Path | None = None,
              env: dict[str, str] | None = None) -> subprocess.Popen:
        """Start ``args`` under ``timeout`` (SIGTERM after ``timeout_s``, SIGKILL 5 s later).

        The child gets no stdin, its own session (so its whole process group can be killed) and
        pipes for stdout and stderr (read them with ``communicate``).
        """
        command = ['timeout', '--kill-after=5', f'{timeout_s:g}', *map(str, args)]
        process = subprocess.Popen(
            command, cwd=cwd or REPO_ROOT, env=env or self.env, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.started.append(process)
        return process

    def stop_all(self, grace_s: float = 5.0) -> list[int]:
        """SIGTERM every process group still alive, SIGKILL after ``grace_s``; return the pgids."""
        leftover = [p.pid for p in self.started if _group_alive(p.pid)]
        for pgid in leftover:
            os.killpg(pgid, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        while any(_group_alive(pgid) for pgid in leftover) and time.monotonic() < deadline:
            time.sleep(0.05)
        for pgid in leftover:
            if _group_alive(pgid):
                os.killpg(pgid, signal.SIGKILL)
        for process in self.started:
            try:
                process.communicate(timeout=grace_s)
            except (subprocess.TimeoutExpired, ValueError):
                pass
        return leftover


@pytest.fixture
def ros_processes(ros_env):
    """Launcher of this test's ROS processes; kills leftovers and cleans shared memory after."""
    launcher = RosProcesses(ros_env)
    yield launcher
    leftover = launcher.stop_all()
    clean_fastdds_shared_memory()
    still_alive = [pgid for pgid in leftover if _group_alive(pgid)]
    assert not still_alive, f'processes survived SIGKILL: {still_alive}'


#: fixtures that start ROS processes: a test that uses one is ``live`` even when its module's
#: ``pytestmark`` forgets it, so the fast group (``-m "not live and not slow"``) never starts DDS.
LIVE_FIXTURES = ('ros_processes',)


def pytest_collection_modifyitems(config, items):
    """Mark every test that uses a fixture of :data:`LIVE_FIXTURES` as ``live``."""
    for item in items:
        if item.get_closest_marker('live') is None and \
                any(name in getattr(item, 'fixturenames', ()) for name in LIVE_FIXTURES):
            item.add_marker(pytest.mark.live)


#: a test of the fast group (no ``slow``/``live`` marker) that takes longer is listed at the end
#: of the run, so its module can be given ``pytestmark = pytest.mark.slow`` (a report, never a
#: failure: how long a test takes depends on the machine)
FAST_GROUP_LIMIT_S = 10.0
_slow_unmarked: list[tuple[str, float]] = []


def pytest_runtest_logreport(report):
    """Remember fast-group tests whose call took over :data:`FAST_GROUP_LIMIT_S`."""
    if report.when == 'call' and report.duration > FAST_GROUP_LIMIT_S and \
            'slow' not in report.keywords and 'live' not in report.keywords:
        _slow_unmarked.append((report.nodeid, report.duration))


def pytest_terminal_summary(terminalreporter):
    """List the unmarked tests over the limit (see :data:`FAST_GROUP_LIMIT_S`)."""
    if _slow_unmarked:
        terminalreporter.section('unmarked tests over %g s (consider pytest.mark.slow)'
                                 % FAST_GROUP_LIMIT_S)
        for nodeid, duration in _slow_unmarked:
            terminalreporter.write_line(f'{duration:7.1f} s  {nodeid}')


def pytest_sessionfinish(session, exitstatus):
    """Leave no zombie shared-memory segments behind, whatever the tests did."""
    if (VENV / 'tools' / 'fastdds').is_dir():
        clean_fastdds_shared_memory()
