"""Seeded broken bags: every one is read, recovered to an exact prefix, or one error line.

From one small closed rig bag (written by the rig's MCAP writer with 64 KiB chunks) the seeded
generator makes (counts printed; ``-s`` shows them):

* ``cut``: the MCAP file truncated at a random offset, ``metadata.yaml`` kept or removed;
* ``flip``: 1-16 random bytes of the MCAP file overwritten;
* ``random``: random bytes as the MCAP file, with or without a ``metadata.yaml``;
* ``metadata``: a damaged ``metadata.yaml`` (random bytes, cut, YAML of the wrong shape).

Asserted for each, with and without ``recover``: :func:`read_bag` returns or raises a one-line
:class:`AnalysisError`, nothing else; a recovered ``cut`` bag holds exactly the first samples
of the recording, gap-free, in whole blocks. A seeded subset also goes through
``gear-analysis diagnose`` (exit 0 or 2, one line on stderr for 2).
"""
from __future__ import annotations

import collections
import shutil
from pathlib import Path

import numpy as np
import pytest

from badinput_bags import BLOCK, rig_signals, write_rig_bag
from gear_analysis.cli import main
from gear_analysis.errors import AnalysisError
from gear_analysis.io.bag_reader import ENCODERS_TOPIC, read_bag

SEED = 4012
N_CUT, N_FLIP, N_RANDOM, N_METADATA = 90, 90, 20, 30
N_CLI = 30


def _damage(rng, kind: str, good: Path, dest: Path) -> Path:
    shutil.copytree(good, dest)
    mcap = next(dest.glob('*.mcap'))
    meta = dest / 'metadata.yaml'
    raw = mcap.read_bytes()
    if kind == 'cut':
        mcap.write_bytes(raw[:int(rng.integers(0, len(raw)))])
        if rng.random() < 0.5:
            meta.unlink()
    elif kind == 'flip':
        b = bytearray(raw)
        for pos in rng.integers(0, len(b), size=int(rng.integers(1, 17))):
            b[pos] = int(rng.integers(0, 256))
        mcap.write_bytes(bytes(b))
    elif kind == 'random':
        mcap.write_bytes(rng.bytes(int(rng.integers(0, 200_000))))
        if rng.random() < 0.5:
            meta.unlink()
    else:
        text = meta.read_bytes()
        choice = int(rng.integers(3))
        meta.write_bytes(rng.bytes(int(rng.integers(0, 2000))) if choice == 0 else
                         text[:int(rng.integers(0, len(text)))] if choice == 1 else
                         b'rosbag2_bagfile_information:\n  - ' + rng.bytes(20).hex().encode())
    return dest


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    assert text and '\n' not in text and len(text) < 800, text
    return text


def test_fuzz_broken_bags(tmp_path, capsys):
    good = write_rig_bag(tmp_path / 'good', [rig_signals(3.0)], chunk_bytes=64 * 1024)
    full = read_bag(good).topics[ENCODERS_TOPIC]
    rng = np.random.default_rng(SEED)
    kinds = ['cut'] * N_CUT + ['flip'] * N_FLIP + ['random'] * N_RANDOM + \
        ['metadata'] * N_METADATA
    cli_cases = set(rng.choice(len(kinds), size=N_CLI, replace=False).tolist())
    tried, outcome = collections.Counter(), collections.Counter()
    for i, kind in enumerate(kinds):
        bag = _damage(rng, kind, good, tmp_path / f'case{i}')
        tried[kind] += 1
        for recover in (False, True):
            mode = 'recover' if recover else 'plain'
            try:
                got = read_bag(bag, recover=recover)
            except AnalysisError as exc:
                _one_line(exc)
                outcome[f'{kind} {mode}: error'] += 1
                continue
            except Exception as exc:  # noqa: BLE001 - nothing else may escape
                pytest.fail(f'{kind} case {i} ({mode}): {type(exc).__name__}: {exc}')
            outcome[f'{kind} {mode}: read'] += 1
            if kind == 'cut' and ENCODERS_TOPIC in got.topics:
                enc = got.topics[ENCODERS_TOPIC]
                n = enc.sample_index.size
                assert n % BLOCK == 0 or n == full.sample_index.size
                np.testing.assert_array_equal(enc.sample_index, np.arange(n))
                np.testing.assert_array_equal(enc.data, full.data[:n])
                outcome['cut: exact prefix'] += 1
        if i in cli_cases:
            status = main(['diagnose', str(bag), '--recover'] if rng.random() < 0.5 else
                          ['diagnose', str(bag)])
            err = capsys.readouterr().err.strip()
            assert status in (0, 2), (kind, i, status, err)
            if status == 2:
                assert '\n' not in err and err.startswith('gear-analysis: error: '), err
            outcome[f'cli exit {status}'] += 1
    with capsys.disabled():
        print(f'\nfuzz bags (seed {SEED}): tried {dict(tried)}; {dict(sorted(outcome.items()))}')
    assert sum(tried.values()) == len(kinds)
    assert outcome['cut: exact prefix'] >= 20
