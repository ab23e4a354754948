"""A node's memory, measured and kept in hand: an opt-in probe and the glibc allocator policy.

Plain module (no rclpy). Two parts:

* :class:`MemoryProbe` (off unless ``GEAR_MEMORY_PROBE=<folder>`` is set): a daemon thread that
  every ``GEAR_MEMORY_PROBE_S`` wall seconds (default 60) appends one JSON line to
  ``<folder>/<prog>.memory.jsonl``: ``/proc/self/status`` (RssAnon, RssFile, threads),
  ``/proc/self/smaps_rollup``, the anonymous mappings by kind (main heap, thread arenas),
  glibc's ``mallinfo2`` (bytes in use vs free inside the malloc arenas, mmapped blocks), the
  number of Python objects and the modules imported since the last sample; with
  ``GEAR_MEMORY_PROBE_TRACE=1`` (every node) or a comma-separated list of ``prog`` names (e.g.
  ``analyzer``) also the Python heap traced by :mod:`tracemalloc` and the 15 allocation sites
  that grew most since the first snapshot. It tells a growing structure (traced bytes and
  ``in_use`` grow) from allocator retention (``free_in_arenas`` grows, ``in_use`` flat) and
  from a first use (new modules, a Numba compile or cache load: a step, once).
* :func:`apply_allocator_policy` / :func:`trim`: the glibc settings the rig's nodes run with
  (see docs/live_rig.md, "Memory over hours"): at most ``GEAR_MALLOC_ARENA_MAX`` (default 2)
  malloc arenas, set by ``mallopt(M_ARENA_MAX)`` at start-up before any thread allocates, and
  ``malloc_trim(0)`` now and then to hand the free pages inside the heap back to the system.
  ``GEAR_MALLOC_ARENA_MAX=0`` leaves glibc's default (8 arenas per core). A no-op off glibc.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import json
import os
import threading
import time
from pathlib import Path

#: glibc's ``mallopt`` parameter number of ``M_ARENA_MAX`` (malloc.h)
M_ARENA_MAX = -8
DEFAULT_ARENA_MAX = 2


class _MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        'arena', 'ordblks', 'smblks', 'hblks', 'hblkhd', 'usmblks', 'fsmblks', 'uordblks',
        'fordblks', 'keepcost')]


def _libc():
    try:
        lib = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        lib.mallinfo2.restype = _MallInfo2
        lib.malloc_trim.argtypes = [ctypes.c_size_t]
        lib.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
        return lib
    except (OSError, AttributeError):
        return None


_LIBC = _libc()


def apply_allocator_policy(environ=None) -> int:
    """Cap the number of glibc malloc arenas (``GEAR_MALLOC_ARENA_MAX``, default 2).

    Call first thing in a node's ``main``, before threads start: glibc gives each thread that
    meets a locked arena a new one (up to 8 per core); the rclpy executor, the DDS threads and a
    worker thread each allocating big, varying numpy buffers then leave free pages stranded in
    several heaps. Returns the cap applied (0: left to glibc, or not glibc).
    """
    env = os.environ if environ is None else environ
    try:
        n = int(env.get('GEAR_MALLOC_ARENA_MAX', DEFAULT_ARENA_MAX))
    except ValueError:
        n = DEFAULT_ARENA_MAX
    if n <= 0 or _LIBC is None:
        return 0
    return n if _LIBC.mallopt(M_ARENA_MAX, n) == 1 else 0


def trim() -> bool:
    """``malloc_trim(0)``: return the free memory of every arena to the system (glibc only)."""
    return bool(_LIBC is not None and _LIBC.malloc_trim(0))


def mallinfo() -> dict:
    """The glibc heap figures [bytes]: ``in_use``, ``free_in_arenas``, ``mmapped``, ``arena``."""
    if _LIBC is None:
        return {}
    m = _LIBC.mallinfo2()
    return {'arena': m.arena, 'in_use': m.uordblks, 'free_in_arenas': m.fordblks,
            'mmapped': m.hblkhd, 'releasable_top': m.keepcost}


def _proc_fields(path: str, parse) -> dict:
    """``{key: parse(value)}`` of a ``key: value`` file of /proc, skipping what ``parse`` refuses.

    ``parse`` returns the value or None (the line is left out); an unreadable file gives {}.
    """
    out = {}
    try:
        with open(path) as fh:
            for line in fh:
                key, _, value = line.partition(':')
                parsed = parse(key, value.split())
                if parsed is not None:
                    out[key] = parsed
    except OSError:
        pass
    return out


def _kib_field(key: str, parts: list) -> int | None:
    """``N kB`` as bytes."""
    return int(parts[0]) * 1024 if len(parts) == 2 and parts[1] == 'kB' else None


def proc_status(pid: str = 'self') -> dict:
    """RssAnon, RssFile, RssShmem, VmRSS [bytes] and Threads of ``/proc/PID/status``."""
    def parse(key, parts):
        if key in ('RssAnon', 'RssFile', 'RssShmem', 'VmRSS'):
            return _kib_field(key, parts)
        return int(parts[0]) if key == 'Threads' else None

    return _proc_fields(f'/proc/{pid}/status', parse)


def smaps_rollup(pid: str = 'self') -> dict:
    """The byte counts of ``/proc/PID/smaps_rollup`` (Rss, Pss_Anon, Pss_File, ...)."""
    return _proc_fields(f'/proc/{pid}/smaps_rollup', _kib_field)


def heap_mappings(pid: str = 'self') -> dict:
    """Anonymous memory of ``/proc/PID/smaps`` by kind [bytes].

    ``heap_rss`` (``[heap]``, glibc's main arena), ``arena_rss`` over the thread arenas
    (``arenas``: their count; anonymous reservations of 64 MiB aligned to 64 MiB, a read-write
    part and a ``---p`` rest), and ``other_anon_rss`` (mmapped blocks of 128 KiB and more, thread
    stacks, ...).
    """
    out = {'heap_rss': 0, 'arenas': 0, 'arena_rss': 0, 'other_anon_rss': 0}
    try:
        with open(f'/proc/{pid}/smaps') as fh:
            text = fh.read()
    except OSError:
        return out
    maps = []          # [lo, hi, perms, name, rss]
    for line in text.splitlines():
        head = line.split()
        if head and '-' in head[0] and len(head) >= 5 and ':' in head[3]:
            lo, hi = (int(x, 16) for x in head[0].split('-'))
            maps.append([lo, hi, head[1], head[5] if len(head) > 5 else '', 0])
        elif maps and line.startswith('Rss:'):
            maps[-1][4] = int(line.split()[1]) * 1024
    size = 64 << 20
    for i, (lo, hi, perms, name, rss) in enumerate(maps):
        if name == '[heap]':
            out['heap_rss'] += rss
        elif name or perms.startswith('---'):
            continue
        elif lo % size == 0 and (hi - lo == size or (
                i + 1 < len(maps) and maps[i + 1][0] == hi and not maps[i + 1][3]
                and maps[i + 1][2].startswith('---') and maps[i + 1][1] - lo == size)):
            out['arenas'] += 1
            out['arena_rss'] += rss
        else:
            out['other_anon_rss'] += rss
    return out


class MemoryProbe:
    """Samples this process's memory into a JSON-lines file (see the module docstring)."""

    def __init__(self, path: Path, period_s: float = 60.0, trace: bool = False) -> None:
        self.path, self.period_s, self.trace = Path(path), float(period_s), trace
        self._stop = threading.Event()
        self._first = None
        self._modules: set = set()
        self._t0 = time.monotonic()
        if trace:
            import tracemalloc

            tracemalloc.start(1)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._thread = threading.Thread(target=self._run, name='gear_memory_probe', daemon=True)
        self._thread.start()

    @classmethod
    def from_environ(cls, prog: str, environ=None):
        """The probe ``GEAR_MEMORY_PROBE`` asks for, or ``None`` (the default: off)."""
        env = os.environ if environ is None else environ
        folder = env.get('GEAR_MEMORY_PROBE', '')
        if not folder:
            return None
        return cls(Path(folder) / f'{prog}.memory.jsonl',
                   float(env.get('GEAR_MEMORY_PROBE_S', '60')),
                   env.get('GEAR_MEMORY_PROBE_TRACE', '') in ('1', prog)
                   or prog in env.get('GEAR_MEMORY_PROBE_TRACE', '').split(','))

    def sample(self) -> dict:
        """One record: the figures of the module docstring, ``t_s`` since the probe started."""
        import gc

        import sys

        modules = set(sys.modules)
        new = sorted(modules - self._modules) if self._modules else []
        self._modules = modules
        rec = {'t_s': round(time.monotonic() - self._t0, 1), **proc_status(),
               'smaps': smaps_rollup(), 'maps': heap_mappings(), 'malloc': mallinfo(),
               'gc_objects': len(gc.get_objects()), 'modules': len(modules),
               'new_modules': new[:40]}
        if self.trace:
            import tracemalloc

            snap = tracemalloc.take_snapshot()
            rec['traced'] = tracemalloc.get_traced_memory()[0]
            if self._first is None:
                self._first = snap
            top = snap.compare_to(self._first, 'lineno')[:15]
            rec['top_growth'] = [[str(s.traceback[0]), s.size_diff, s.size, s.count_diff]
                                 for s in top]
        return rec

    def _run(self) -> None:
        while True:
            try:
                line = json.dumps(self.sample())
                with open(self.path, 'a') as fh:
                    fh.write(line + '\n')
            except Exception:  # noqa: BLE001 - a probe must never take the node down
                pass
            if self._stop.wait(self.period_s):
                return

    def close(self) -> None:
        """Stop, and take a last sample."""
        self._stop.set()
        self._thread.join(5.0)
        try:
            with open(self.path, 'a') as fh:
                fh.write(json.dumps(self.sample()) + '\n')
        except Exception:  # noqa: BLE001 - shutting down
            pass


class Trimmer:
    """Calls :func:`trim` at most every ``GEAR_MALLOC_TRIM_S`` wall seconds (default 30; 0: never).

    Call :meth:`maybe` from a thread that has just freed big buffers (the analyser's worker after
    a window). Counts the trims (``n``) and their total duration (``busy_s``).
    """

    def __init__(self, environ=None) -> None:
        env = os.environ if environ is None else environ
        try:
            self.period_s = float(env.get('GEAR_MALLOC_TRIM_S', '30'))
        except ValueError:
            self.period_s = 30.0
        self._last = time.monotonic()
        self.n = 0
        self.busy_s = 0.0

    def stats(self) -> dict:
        """``malloc_trims`` and ``malloc_trim_s`` (their total duration [s]) for /diagnostics."""
        return {'malloc_trims': self.n, 'malloc_trim_s': f'{self.busy_s:.6f}'}

    def maybe(self) -> bool:
        """Trim if the period has passed; whether it trimmed."""
        if self.period_s <= 0 or time.monotonic() - self._last < self.period_s:
            return False
        t0 = time.monotonic()
        trim()
        self._last = time.monotonic()
        self.busy_s += self._last - t0
        self.n += 1
        return True
