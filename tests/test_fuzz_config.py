"""Seeded hostile configurations: every one loads or is one ConfigError line; none crashes.

Four kinds, generated from ``config/table1_rig.yaml`` with a seeded generator (the counts are
printed; run with ``-s`` to see them):

* ``value``: one key set by ``--set`` to a hostile value (bounds and just beyond, NaN, inf,
  400-digit numbers, strings, lists, mappings, null, booleans, deep nesting);
* ``physical``: 1-4 keys of gears/bearings/faults/operating set to random *in-range* values, the
  cases only the physical validity check can refuse;
* ``text``: the file itself damaged (bytes flipped, inserted, cut, re-encoded, keys doubled);
* ``key``: malformed ``--set`` keys.

The rule asserted: :func:`load_config` returns a :class:`RigConfig` or raises a one-line
:class:`ConfigError`, nothing else. A config that loads must have a finite generated geometry,
and a quasi-static sweep of it (3 mesh cycles, 8 positions each, at the operating torque) must
be finite at every position or mark the position unsolved (the command then exits 3): finite
or nothing.
"""
from __future__ import annotations

import collections
import dataclasses
import math
import pathlib

import numpy as np
import pytest

from gear_sim.params import ConfigError, RigConfig, flat_parameters, load_config

ROOT = pathlib.Path(__file__).resolve().parents[1]
BASE = ROOT / 'config' / 'table1_rig.yaml'
SEED = 20261216
N_VALUE, N_PHYSICAL, N_TEXT, N_KEY = 160, 160, 100, 40
#: loaded physical cases that also get a small quasi-static sweep
N_SWEEP = 40

LEAVES = [(name, tp, f) for name, tp, f in flat_parameters(RigConfig)]


def _yaml(value) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return '.nan'
        if math.isinf(value):
            return '.inf' if value > 0 else '-.inf'
        return repr(value)
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if value is None:
        return 'null'
    return str(value)


def _hostile_value(rng, f) -> str:
    lo, hi = f.metadata['range']
    pool = [
        _yaml(lo), _yaml(hi), _yaml(lo - abs(lo) * 1e-6 - 1e-12), _yaml(hi + abs(hi) * 1e-6),
        '0', '-1', '.nan', '.inf', '-.inf', '9' * 400, '-' + '9' * 400, '1e400', 'abc', "''",
        'null', 'true', '[1, 2]', '[]', '{a: 1}', '[' * 50 + ']' * 50, '0x1F', '1_000',
        _yaml(float(rng.uniform(lo, hi))), _yaml(int(rng.integers(-10**6, 10**6))),
        '[' + ', '.join(['1e-3'] * int(rng.integers(1, 70))) + ']',
    ]
    return pool[int(rng.integers(len(pool)))]


def _in_range_value(rng, tp, f) -> str:
    lo, hi = f.metadata['range']
    origin = getattr(tp, '__origin__', None)
    if origin is tuple:
        n = int(rng.integers(0, 4))
        amp = 10.0 ** rng.uniform(-8, -3)
        return '[' + ', '.join(repr(float(rng.uniform(-amp, amp))) for _ in range(n)) + ']'
    if tp is int:
        return str(int(rng.integers(int(lo), int(hi) + 1)))
    if lo > 0 and hi / lo > 100:
        return repr(float(10.0 ** rng.uniform(math.log10(lo), math.log10(hi))))
    return repr(float(rng.uniform(lo, hi)))


PHYSICAL_GROUPS = ('gears.', 'bearings.', 'faults.', 'operating.')


def _cases():
    rng = np.random.default_rng(SEED)
    text = BASE.read_text()
    cases = []
    for _ in range(N_VALUE):
        name, _tp, f = LEAVES[int(rng.integers(len(LEAVES)))]
        cases.append(('value', [f'{name}={_hostile_value(rng, f)}'], None))
    physical = [leaf for leaf in LEAVES if leaf[0].startswith(PHYSICAL_GROUPS)]
    for _ in range(N_PHYSICAL):
        picks = rng.choice(len(physical), size=int(rng.integers(1, 5)), replace=False)
        cases.append(('physical', [f'{physical[i][0]}={_in_range_value(rng, *physical[i][1:])}'
                                   for i in picks], None))
    raw = text.encode()
    for _ in range(N_TEXT):
        kind = int(rng.integers(6))
        if kind == 0:      # flip bytes
            b = bytearray(raw)
            for pos in rng.integers(0, len(b), size=int(rng.integers(1, 20))):
                b[pos] = int(rng.integers(0, 256))
            body = bytes(b)
        elif kind == 1:    # cut
            body = raw[:int(rng.integers(0, len(raw)))]
        elif kind == 2:    # re-encode
            body = text.encode(['utf-16', 'utf-32', 'utf-16-le', 'cp1252'][int(rng.integers(4))],
                               errors='replace') + ('é'.encode('latin-1') if rng.random() < 0.5
                                                    else b'')
        elif kind == 3:    # a line doubled (duplicate key) or dropped (missing key)
            lines = text.splitlines(keepends=True)
            i = int(rng.integers(3, len(lines)))
            lines.insert(i, lines[i]) if rng.random() < 0.5 else lines.pop(i)
            body = ''.join(lines).encode()
        elif kind == 4:    # random bytes
            body = rng.bytes(int(rng.integers(1, 5000)))
        else:              # deep nesting in a value
            depth = int(rng.integers(10, 3000))
            body = text.replace('n_teeth_1: 28', 'n_teeth_1: ' + '[' * depth + ']' * depth
                                ).encode()
        cases.append(('text', [], body))
    keys = ['gears.module_m.', '.gears.module_m', 'gears..module_m', 'gears', 'gears.module_m.x',
            'gears.module_m[0]', 'gears.mödule_m', ' ', '', 'a' * 5000, 'faults.gear_3.x',
            'faults.gear_1.index_error_amplitudes_m.0', 'gears.module_m=1']
    for _ in range(N_KEY):
        cases.append(('key', [f'{keys[int(rng.integers(len(keys)))]}=1'], None))
    return cases


def _finite_or_marked(cfg) -> str:
    """Small quasi-static sweep: 'finite', or 'marked' when unsolved positions are marked."""
    from gear_sim.cli.quasistatic import _finite_or_marked as solved_mask
    from gear_sim.mesh.quasistatic import solve_quasistatic

    torque = cfg.operating.output_torque_n_m
    if torque <= 0.0:
        return 'no load'
    res = solve_quasistatic(cfg, torque, positions_per_mesh_cycle=8, n_mesh_cycles=3)
    ok = solved_mask(res)
    lte_bad = ~np.isfinite(res.lte_rad)
    assert not np.any(lte_bad & ok), 'a non-finite LTE is not marked unsolved'
    return 'finite' if ok.all() else 'marked'


def test_fuzz_hostile_configs(tmp_path):
    tried = collections.Counter()
    outcome = collections.Counter()
    rules = collections.Counter()
    swept = 0
    for i, (kind, overrides, body) in enumerate(_cases()):
        path = BASE
        if body is not None:
            path = tmp_path / f'case{i}.yaml'
            path.write_bytes(body)
        tried[kind] += 1
        try:
            cfg = load_config(path, overrides)
        except ConfigError as exc:
            text = str(exc)
            assert text and '\n' not in text and len(text) < 700, (kind, overrides, text)
            outcome[f'{kind}: refused'] += 1
            if kind == 'physical':
                rules[text.split(' ')[0].split('[')[0].rstrip(':')] += 1
            continue
        except Exception as exc:  # noqa: BLE001 - the point: nothing else may escape
            pytest.fail(f'{kind} case {i} {overrides!r}: {type(exc).__name__}: {exc}')
        assert isinstance(cfg, RigConfig)
        outcome[f'{kind}: loaded'] += 1
        if kind == 'physical' and swept < N_SWEEP:
            swept += 1
            outcome[f'sweep: {_finite_or_marked(cfg)}'] += 1
    print(f'\nfuzz configs (seed {SEED}): tried {dict(tried)}; {dict(sorted(outcome.items()))}'
          f'\nphysical cases refused by key: {dict(rules.most_common())}')
    assert sum(tried.values()) == N_VALUE + N_PHYSICAL + N_TEXT + N_KEY
    # the generator must reach both sides of every rule kind, or it tests nothing
    assert outcome['physical: loaded'] >= 20 and outcome['physical: refused'] >= 20
    assert outcome['sweep: marked'] == 0, 'a loaded rig has positions without a solution'


def test_fuzz_cases_are_reproducible():
    a, b = _cases(), _cases()
    assert [(k, o, x) for k, o, x in a] == [(k, o, x) for k, o, x in b]
    assert dataclasses.is_dataclass(RigConfig)
