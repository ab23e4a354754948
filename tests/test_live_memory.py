"""A node's memory (:mod:`gear_rig.memory`) without ROS: the probe, the arena cap, the trim.

glibc only (the rig's platform, Linux): each check runs in a fresh interpreter, so the
allocator state it measures is its own. Expected values follow from glibc's documented
behaviour: a new thread's first ``malloc`` gets a new arena while there are fewer than
``M_ARENA_MAX``; ``malloc_trim(0)`` returns the free pages inside every arena (glibc >= 2.8),
which ``free`` alone does not while a live block sits above them.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gear_rig import memory

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(memory.mallinfo() == {} or not sys.platform.startswith('linux'),
                                reason='glibc only')


def _child(code: str, **env) -> dict:
    """Run ``code`` in a fresh interpreter (gear_rig importable); it prints one JSON line."""
    path = os.pathsep.join([str(REPO / 'src' / 'gear_rig'), os.environ.get('PYTHONPATH', '')])
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=path, **env), timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


THREADS = """
import json, threading
from gear_rig import memory
cap = memory.apply_allocator_policy()
held, started = [], threading.Barrier(7)
def work():
    held.append([bytearray(1000) for _ in range(2000)])   # small blocks: from the arena
    started.wait()
    started.wait()
threads = [threading.Thread(target=work) for _ in range(6)]
[t.start() for t in threads]
started.wait()
arenas = memory.heap_mappings()['arenas']
started.wait()
[t.join() for t in threads]
print(json.dumps({'cap': cap, 'arenas': arenas}))
"""


def test_the_arena_cap_keeps_six_allocating_threads_to_one_thread_arena():
    capped = _child(THREADS)                               # the default: GEAR_MALLOC_ARENA_MAX 2
    assert capped['cap'] == memory.DEFAULT_ARENA_MAX == 2
    assert capped['arenas'] == 1                           # 2 = the main heap + one
    free = _child(THREADS, GEAR_MALLOC_ARENA_MAX='0')      # glibc's default: one per thread
    assert free['cap'] == 0
    assert free['arenas'] >= 2, free


TRIM = """
import json
from gear_rig import memory
memory.apply_allocator_policy()
blocks = [bytes(100_000) for _ in range(2000)]            # 200 MB below the mmap threshold
keep = blocks[::50]                                       # a live block every 5 MB
del blocks
before = memory.proc_status()['RssAnon']
trimmed = memory.trim()
after = memory.proc_status()['RssAnon']
print(json.dumps({'before': before, 'after': after, 'trimmed': trimmed, 'kept': len(keep)}))
"""


def test_trim_returns_the_free_pages_that_free_alone_keeps():
    r = _child(TRIM)
    # 196 MB freed between live blocks: most of it still in the RSS until the trim (measured
    # 143 MB -> 11 MB, 2026-12-16)
    assert r['before'] > 100e6, r
    assert r['trimmed'] and r['before'] - r['after'] > 100e6, r


def test_the_trimmer_keeps_its_period_and_counts():
    never = memory.Trimmer({'GEAR_MALLOC_TRIM_S': '0'})
    assert not never.maybe() and never.n == 0
    every = memory.Trimmer({'GEAR_MALLOC_TRIM_S': '1e-9'})
    assert every.maybe() and every.maybe() and every.n == 2
    assert every.stats()['malloc_trims'] == 2
    assert float(every.stats()['malloc_trim_s']) >= 0.0
    hourly = memory.Trimmer({'GEAR_MALLOC_TRIM_S': '3600'})
    assert not hourly.maybe() and hourly.n == 0


def test_the_probe_is_off_by_default_and_names_the_site_that_grew(tmp_path):
    assert memory.MemoryProbe.from_environ('analyzer', {}) is None
    r = _child(f"""
import json, os, time
from gear_rig import memory
path = {str(tmp_path / 'analyzer.memory.jsonl')!r}
def lines_written(n):   # waits for the probe's thread (a hang guard, not a speed goal)
    t_end = time.monotonic() + 60
    while not (os.path.exists(path) and len(open(path).read().splitlines()) >= n):
        assert time.monotonic() < t_end, 'the probe wrote fewer than %d lines' % n
        time.sleep(0.02)
probe = memory.MemoryProbe.from_environ('analyzer')
lines_written(1)                                   # its first sample: the reference snapshot
grown = [bytearray(1_000_000) for _ in range(20)]  # 20 MB from this line
lines_written(2)                                   # a periodic sample after the growth
probe.close()
lines = open(path).read().splitlines()
print(json.dumps({{'n': len(lines), 'last': json.loads(lines[-1])}}))
""", GEAR_MEMORY_PROBE=str(tmp_path), GEAR_MEMORY_PROBE_S='0.2',
               GEAR_MEMORY_PROBE_TRACE='simulator,analyzer')
    last = r['last']
    # the first sample, at least one every 0.2 s, one at close (how many periodic ones fit in
    # the child's life depends on the machine's speed: the child waits for them, not a clock)
    assert r['n'] >= 3
    # 1 MB blocks are above glibc's mmap threshold: mmapped, not in an arena
    assert last['RssAnon'] > 20e6 and last['malloc']['mmapped'] > 20e6, last
    site, size_diff = last['top_growth'][0][:2]
    assert site.endswith(':12') and size_diff >= 20e6, last['top_growth'][:3]
