"""Sweep specification: strict loading and expansion into cases.

A spec is a YAML mapping (every key below; unknown keys are errors)::

    base: config/table1_rig.yaml      # rig file, relative to the spec file (required)
    duration_s: 2.0                   # simulated seconds per case (required)
    seed: 7                           # master seed: random draws and per-case noise seeds
    cases:                            # explicit cases: dotted keys of the rig file
      - {faults.gear_1.index_error_amplitudes_m: [7.0e-6]}
    grid:                             # full product of the value lists
      operating.output_torque_n_m: [20.0, 80.0]
    random:                           # n seeded draws
      n: 4
      keys:
        faults.gear_2.runout_eccentricity_m: {uniform: [1.0e-6, 8.0e-6]}
        operating.input_speed_rad_s: {choice: [-104.72, -157.08]}
    profile: {kind: constant}         # optional operating profile of every case
    bag: {topics: cm, float32: true, compression: zstd}   # optional compact-bag options
    lane_width: 4                     # optional: cases per lane-batched kernel call

The cases are the explicit list, then the grid's product (in key order, last key fastest), then
the draws; case ``i`` is ``case_{i:05d}``. Draws use ``numpy.random.default_rng(seed)`` key by key
within a draw, draw by draw. A case that does not set ``simulation.seed`` gets the noise seed
``SeedSequence([seed, i])`` (so cases differ in their noise but a re-run is identical).
Distributions: ``uniform: [lo, hi]``, ``loguniform: [lo, hi]`` (lo > 0), ``choice: [v, ...]``.
Each case may also hold ``profile:`` (its own operating profile). Every case's rig configuration
is built and checked when the spec is loaded, so a typo fails before anything runs.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from gear_sim.dynamics.profiles import OperatingProfile, profile_from_dict, start_overrides
from gear_sim.io.bag_writer import BagOptions, resolve_topics
from gear_sim.params import (ConfigError, RigConfig, apply_overrides, config_from_dict,
                             read_parameter_file, yaml_load)

SPEC_KEYS = ('base', 'duration_s', 'seed', 'cases', 'grid', 'random', 'profile', 'bag',
             'lane_width')
BAG_KEYS = ('topics', 'float32', 'compression')
DISTRIBUTIONS = ('uniform', 'loguniform', 'choice')
MAX_LANE_WIDTH = 64
SEED_KEY = 'simulation.seed'


@dataclass(frozen=True)
class Case:
    """One run of a sweep.

    Attributes
    ----------
    case_id : str
        ``case_00000`` ...
    index : int
        Position in the sweep.
    source : str
        ``cases``, ``grid`` or ``random``.
    overrides : dict
        Dotted rig-file key -> value (the case's own settings, noise seed included).
    profile : OperatingProfile
        Its operating profile.
    cfg : RigConfig
        The checked configuration (profile start applied).
    """

    case_id: str
    index: int
    source: str
    overrides: dict
    profile: OperatingProfile
    cfg: RigConfig


@dataclass(frozen=True)
class SweepSpec:
    """A loaded, expanded sweep (see the module doc)."""

    path: Path
    base: Path
    duration_s: float
    seed: int
    cases: tuple
    varied_keys: tuple
    bag: BagOptions
    lane_width: int
    text: str

    @property
    def fingerprint(self) -> str:
        """Hash of the expanded cases and settings (a resumed sweep must match it)."""
        doc = {'duration_s': self.duration_s, 'bag': [list(self.bag.topics), self.bag.float32,
                                                      self.bag.compression],
               'base': read_parameter_file(self.base),
               'cases': [[c.case_id, _jsonable(c.overrides), dict(c.profile.spec)]
                         for c in self.cases]}
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def _set_dotted(params: dict, key: str, value: Any, where: str) -> dict:
    """``params`` with the existing dotted ``key`` set to ``value`` (typo = error)."""
    try:
        return apply_overrides(params, [f'{key}={json.dumps(_jsonable(value))}'])
    except ConfigError as exc:
        raise ConfigError(f'{where}: {exc}') from exc


def _number_list(v: Any, n: int | None, what: str) -> list:
    if not isinstance(v, list) or (n is not None and len(v) != n) or not v:
        raise ConfigError(f'{what} must be a list of {n or "one or more"} values, got {v!r}')
    return v


def _draw(rng: np.random.Generator, dist: Any, where: str) -> Any:
    if not isinstance(dist, Mapping) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
        raise ConfigError(f'{where} must be one of {{uniform: [lo, hi]}}, '
                          f'{{loguniform: [lo, hi]}}, {{choice: [v, ...]}}; got {dist!r}')
    kind, arg = next(iter(dist.items()))
    if kind == 'choice':
        values = _number_list(arg, None, f'{where}.choice')
        return copy.deepcopy(values[int(rng.integers(len(values)))])
    lo, hi = _number_list(arg, 2, f'{where}.{kind}')
    for x in (lo, hi):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ConfigError(f'{where}.{kind} bounds must be finite numbers, got {arg!r}')
    if not lo <= hi or (kind == 'loguniform' and lo <= 0.0):
        extra = ' and lo > 0' if kind == 'loguniform' else ''
        raise ConfigError(f'{where}.{kind} needs lo <= hi{extra}, got {arg!r}')
    if kind == 'uniform':
        return float(rng.uniform(lo, hi))
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def case_seed(seed: int, index: int) -> int:
    """Noise seed of case ``index`` of a sweep with master ``seed`` (31 bits)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0] & 0x7FFFFFFF)


def _bag_options(spec: Any) -> BagOptions:
    if spec is None:
        return BagOptions()
    if not isinstance(spec, Mapping):
        raise ConfigError(f'bag must be a mapping of {", ".join(BAG_KEYS)}, got {spec!r}')
    unknown = sorted(set(spec) - set(BAG_KEYS), key=str)
    if unknown:
        raise ConfigError(f'unknown key bag.{unknown[0]} (allowed: {", ".join(BAG_KEYS)})')
    f32 = spec.get('float32', False)
    if not isinstance(f32, bool):
        raise ConfigError(f'bag.float32 must be true or false, got {f32!r}')
    try:
        return BagOptions(topics=resolve_topics(spec.get('topics', 'all')), float32=f32,
                          compression=str(spec.get('compression', 'none')))
    except ValueError as exc:
        raise ConfigError(f'bag: {exc}') from exc


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Load, check and expand a sweep spec.

    Raises
    ------
    ConfigError
        Naming the offending key (and case), for unknown or missing keys, bad distributions,
        unknown rig-file keys and out-of-range values of any case.
    """
    path = Path(path).resolve()
    try:
        text = path.read_text(encoding='utf-8')
        doc = yaml_load(text)
    except OSError as exc:
        raise ConfigError(f'cannot read sweep spec {path}: {exc.strerror}') from exc
    except Exception as exc:     # yaml errors
        raise ConfigError(f'{path}: invalid YAML: {exc}') from exc
    if not isinstance(doc, Mapping):
        raise ConfigError(f'{path}: a sweep spec must be a mapping')
    unknown = sorted(set(doc) - set(SPEC_KEYS), key=str)
    if unknown:
        raise ConfigError(f'{path}: unknown key {unknown[0]} (allowed: {", ".join(SPEC_KEYS)})')
    for key in ('base', 'duration_s'):
        if key not in doc:
            raise ConfigError(f'{path}: missing key {key}')
    if not isinstance(doc['base'], str):
        raise ConfigError(f'{path}: base must be a rig-file path, got {doc["base"]!r}')
    base = (path.parent / doc['base']).resolve()
    duration = doc['duration_s']
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or \
            not (math.isfinite(duration) and 0.0 < duration <= 3600.0):
        raise ConfigError(f'{path}: duration_s must be in (0, 3600] s, got {duration!r}')
    seed = doc.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ConfigError(f'{path}: seed must be a non-negative integer, got {seed!r}')
    lane_width = doc.get('lane_width', 1)
    if isinstance(lane_width, bool) or not isinstance(lane_width, int) or \
            not 1 <= lane_width <= MAX_LANE_WIDTH:
        raise ConfigError(f'{path}: lane_width must be an integer in [1, {MAX_LANE_WIDTH}], got '
                          f'{lane_width!r}')
    bag = _bag_options(doc.get('bag'))
    base_params = read_parameter_file(base)

    raw: list[tuple[str, dict]] = []
    cases = doc.get('cases') or []
    if not isinstance(cases, list):
        raise ConfigError(f'{path}: cases must be a list of mappings')
    for i, c in enumerate(cases):
        if not isinstance(c, Mapping):
            raise ConfigError(f'{path}: cases[{i}] must be a mapping of dotted keys')
        raw.append(('cases', dict(c)))
    grid = doc.get('grid') or {}
    if not isinstance(grid, Mapping):
        raise ConfigError(f'{path}: grid must be a mapping of dotted key -> list of values')
    if grid:
        lists = [_number_list(v, None, f'{path}: grid.{k}') for k, v in grid.items()]
        for combo in itertools.product(*lists):
            raw.append(('grid', {k: copy.deepcopy(v) for k, v in zip(grid, combo)}))
    rnd = doc.get('random')
    if rnd is not None:
        if not isinstance(rnd, Mapping) or set(rnd) != {'n', 'keys'}:
            raise ConfigError(f'{path}: random must hold exactly n and keys')
        n = rnd['n']
        if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 1_000_000:
            raise ConfigError(f'{path}: random.n must be an integer in [0, 1e6], got {n!r}')
        if not isinstance(rnd['keys'], Mapping) or not rnd['keys']:
            raise ConfigError(f'{path}: random.keys must map dotted keys to distributions')
        rng = np.random.default_rng(seed)
        for _ in range(n):
            raw.append(('random', {k: _draw(rng, d, f'{path}: random.keys.{k}')
                                   for k, d in rnd['keys'].items()}))
    if not raw:
        raw.append(('cases', {}))

    default_ramp = base_params.get('simulation', {}).get('ramp_duration_s', 0.05)
    global_profile = doc.get('profile')
    out = []
    varied: list[str] = []
    for i, (source, ov) in enumerate(raw):
        case_id = f'case_{i:05d}'
        where = f'{path}: {case_id} ({source})'
        prof_spec = ov.pop('profile', global_profile)
        profile = profile_from_dict(prof_spec, duration_s=float(duration),
                                    default_ramp_s=float(default_ramp),
                                    where=f'{where} profile')
        ov.setdefault(SEED_KEY, case_seed(seed, i))
        params = base_params
        for k, v in ov.items():
            if not isinstance(k, str):
                raise ConfigError(f'{where}: keys must be dotted strings, got {k!r}')
            params = _set_dotted(params, k, v, where)
            if k not in varied:
                varied.append(k)
        params = apply_overrides(params, start_overrides(profile))
        try:
            cfg = config_from_dict(RigConfig, params)
        except ConfigError as exc:
            raise ConfigError(f'{where}: {exc}') from exc
        out.append(Case(case_id=case_id, index=i, source=source, overrides=ov,
                        profile=profile, cfg=cfg))
    return SweepSpec(path=path, base=base, duration_s=float(duration), seed=int(seed),
                     cases=tuple(out), varied_keys=tuple(varied), bag=bag,
                     lane_width=int(lane_width), text=text)


def gear_label(fault) -> str:
    """Ground-truth label of one gear's faults: healthy, index_error, runout, index_error+runout.

    The same names as the analysis' classifier labels.
    """
    index = any(abs(v) > 0.0 for v in (tuple(fault.index_error_amplitudes_m)
                                       + tuple(fault.index_error_left_table_m)
                                       + tuple(fault.index_error_right_table_m)))
    runout = fault.runout_eccentricity_m > 0.0
    if index and runout:
        return 'index_error+runout'
    return 'index_error' if index else ('runout' if runout else 'healthy')


def case_labels(cfg: RigConfig) -> dict:
    """``label_gear_1``, ``label_gear_2`` and the pair's ``label`` (faults anywhere)."""
    g1, g2 = gear_label(cfg.faults.gear_1), gear_label(cfg.faults.gear_2)
    kinds = {k for g in (g1, g2) if g != 'healthy' for k in g.split('+')}
    pair = '+'.join(k for k in ('index_error', 'runout') if k in kinds) or 'healthy'
    return {'label_gear_1': g1, 'label_gear_2': g2, 'label': pair}
