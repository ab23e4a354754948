"""Operating profiles: speed and load schedules as pure data the stepper is driven by per block.

A profile is a starting operating point plus a time-ordered list of :class:`ProfileEvent` s.
Each event starts, at its sample, a smooth change of the commanded torque and/or speed to a new
target over ``ramp_s`` seconds: the stepper's C1 cubic ramp
(:func:`gear_sim.dynamics.integrator._smooth_step`, ``w(t) = w0 + (w1 - w0)(3 x^2 - 2 x^3)``,
``x = (t - t0) / ramp_s``), so a run-up over 2 s is one event with ``ramp_s = 2``: an S-curve
whose mean speed over the ramp is exactly ``(w0 + w1) / 2`` and whose peak acceleration is
``1.5 (w1 - w0) / ramp_s``.

Kinds (the ``kind`` key of :func:`profile_from_dict`; times in s, speeds in rad/s, torques in
N m, all keys required unless marked optional):

``constant``
    Nothing changes (the rig file's operating point).
``steps``
    ``steps: [{time_s, output_torque_n_m (opt.), input_speed_rad_s (opt.), ramp_s (opt.)}]``:
    each step ramps over ``ramp_s`` (default: the rig file's ``simulation.ramp_duration_s``).
``ramp``
    ``start_s, duration_s`` and the targets ``output_torque_n_m`` and/or ``input_speed_rad_s``.
``run_up`` / ``run_down``
    ``start_s, duration_s, from_speed_rad_s, to_speed_rad_s``: starts at ``from`` and ramps to
    ``to``; ``run_up`` needs ``|to| > |from|``, ``run_down`` the reverse, same sign.
``load_cycle``
    ``low_n_m, high_n_m, period_s, duty, ramp_s``: starts at ``low_n_m``, goes to ``high_n_m``
    at ``k period_s`` and back at ``(k + duty) period_s`` (optional ``start_s``, default 0).

:func:`drive` advances a :class:`~gear_sim.dynamics.stepper.RigStepper` through a profile,
cutting blocks at event samples, and yields the blocks and a ground truth at every change; the
live node can do the same with :meth:`OperatingProfile.events_in` per published block.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Iterator, Mapping

import yaml

from gear_sim.params import ConfigError

KINDS = ('constant', 'steps', 'ramp', 'run_up', 'run_down', 'load_cycle')
MIN_RAMP_S = 1e-4          # as simulation.ramp_duration_s


@dataclass(frozen=True)
class ProfileEvent:
    """A smooth change of the commanded operating point starting at ``time_s``.

    ``None`` targets keep their present value; ``ramp_s`` is the duration of the change [s].
    """

    time_s: float
    output_torque_n_m: float | None
    input_speed_rad_s: float | None
    ramp_s: float


@dataclass(frozen=True)
class OperatingProfile:
    """A starting operating point and the changes that follow.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    start_torque_n_m, start_speed_rad_s : float or None
        Operating point at t = 0 (``None``: the rig file's).
    events : tuple of ProfileEvent
        Sorted by time.
    spec : dict
        The mapping it was built from (recorded in bags and manifests).
    """

    kind: str = 'constant'
    start_torque_n_m: float | None = None
    start_speed_rad_s: float | None = None
    events: tuple = ()
    spec: Mapping = dataclasses.field(default_factory=lambda: {'kind': 'constant'})

    def event_sample(self, event: ProfileEvent, fs: float) -> int:
        """Stream sample at which ``event`` takes effect (rounded to the nearest)."""
        return int(round(event.time_s * fs))

    def events_in(self, first_sample: int, n_samples: int, fs: float) -> list[ProfileEvent]:
        """Events taking effect at samples ``first_sample <= k < first_sample + n_samples``."""
        return [e for e in self.events
                if first_sample <= self.event_sample(e, fs) < first_sample + n_samples]

    def to_yaml(self) -> str:
        """The profile's specification as YAML (for bag metadata and manifests)."""
        return yaml.safe_dump(dict(self.spec), sort_keys=False, default_flow_style=True).strip()

    def mean_abs_speed_rad_s(self, base_speed_rad_s: float, duration_s: float) -> float:
        """Mean |commanded speed| over ``[0, duration_s]`` [rad/s] (exact for the cubic ramp).

        The cubic ramp has the mean of its end values, so each ramp contributes its end
        points' mean over its span.
        """
        w = self.start_speed_rad_s if self.start_speed_rad_s is not None else base_speed_rad_s
        t, total = 0.0, 0.0
        for e in self.events:
            if e.input_speed_rad_s is None or e.time_s >= duration_s:
                continue
            total += abs(w) * (e.time_s - t)
            end = min(e.time_s + e.ramp_s, duration_s)
            x = (end - e.time_s) / e.ramp_s
            step_int = x * x * x * (1.0 - 0.5 * x)       # integral of 3x^2 - 2x^3
            total += abs(w * (end - e.time_s) + (e.input_speed_rad_s - w) * e.ramp_s * step_int)
            w = w + (e.input_speed_rad_s - w) * x * x * (3.0 - 2.0 * x)
            t = end
        total += abs(w) * max(0.0, duration_s - t)
        return total / duration_s


CONSTANT = OperatingProfile()


def _num(spec: Mapping, key: str, where: str, lo: float = -math.inf, hi: float = math.inf,
         default: Any = ...) -> float:
    if key not in spec:
        if default is ...:
            raise ConfigError(f'{where}: missing key {key}')
        return default
    v = spec[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f'{where}.{key} must be a finite number, got {v!r}')
    if not lo <= float(v) <= hi:
        raise ConfigError(f'{where}.{key} = {v!r} is out of range [{lo:g}, {hi:g}]')
    return float(v)


def _only(spec: Mapping, allowed: tuple, where: str) -> None:
    unknown = sorted(set(spec) - set(allowed), key=str)
    if unknown:
        raise ConfigError(f'unknown key {where}.{unknown[0]} (allowed: {", ".join(allowed)})')


_TORQUE = (0.0, 1000.0)      # OperatingParams ranges
_SPEED = (-2000.0, 2000.0)


def profile_from_dict(spec: Mapping | None, *, duration_s: float, default_ramp_s: float,
                      where: str = 'profile') -> OperatingProfile:
    """Strictly build a profile from a mapping (see the module doc for the kinds and keys).

    Parameters
    ----------
    spec : mapping or None
        ``None`` is the constant profile.
    duration_s : float
        Simulated duration [s] (a load cycle is expanded over it; events after it are errors).
    default_ramp_s : float
        Ramp of a step without ``ramp_s`` [s] (the rig file's ``simulation.ramp_duration_s``).

    Raises
    ------
    ConfigError
        Unknown kind or key, missing key, or a value out of range, naming it.
    """
    if spec is None:
        return CONSTANT
    if not isinstance(spec, Mapping) or 'kind' not in spec:
        raise ConfigError(f'{where} must be a mapping with a kind ({", ".join(KINDS)})')
    kind = spec['kind']
    if kind not in KINDS:
        raise ConfigError(f'{where}.kind = {kind!r} is not one of {", ".join(KINDS)}')
    ramp_lo = MIN_RAMP_S
    spec = dict(spec)
    events: list[ProfileEvent] = []
    t0 = w0 = None
    if kind == 'constant':
        _only(spec, ('kind',), where)
    elif kind == 'steps':
        _only(spec, ('kind', 'steps'), where)
        steps = spec.get('steps')
        if not isinstance(steps, list) or not steps:
            raise ConfigError(f'{where}.steps must be a non-empty list of mappings')
        for i, st in enumerate(steps):
            w = f'{where}.steps[{i}]'
            if not isinstance(st, Mapping):
                raise ConfigError(f'{w} must be a mapping')
            _only(st, ('time_s', 'output_torque_n_m', 'input_speed_rad_s', 'ramp_s'), w)
            tq = _num(st, 'output_torque_n_m', w, *_TORQUE, default=None)
            sp = _num(st, 'input_speed_rad_s', w, *_SPEED, default=None)
            if tq is None and sp is None:
                raise ConfigError(f'{w} changes nothing: give output_torque_n_m and/or '
                                  'input_speed_rad_s')
            events.append(ProfileEvent(_num(st, 'time_s', w, 0.0, duration_s), tq, sp,
                                       _num(st, 'ramp_s', w, ramp_lo, 1e4,
                                            default=default_ramp_s)))
    elif kind == 'ramp':
        _only(spec, ('kind', 'start_s', 'duration_s', 'output_torque_n_m', 'input_speed_rad_s'),
              where)
        tq = _num(spec, 'output_torque_n_m', where, *_TORQUE, default=None)
        sp = _num(spec, 'input_speed_rad_s', where, *_SPEED, default=None)
        if tq is None and sp is None:
            raise ConfigError(f'{where} changes nothing: give output_torque_n_m and/or '
                              'input_speed_rad_s')
        events.append(ProfileEvent(_num(spec, 'start_s', where, 0.0, duration_s), tq, sp,
                                   _num(spec, 'duration_s', where, ramp_lo, 1e4)))
    elif kind in ('run_up', 'run_down'):
        _only(spec, ('kind', 'start_s', 'duration_s', 'from_speed_rad_s', 'to_speed_rad_s'),
              where)
        w0 = _num(spec, 'from_speed_rad_s', where, *_SPEED)
        w1 = _num(spec, 'to_speed_rad_s', where, *_SPEED)
        if w0 * w1 < 0.0:
            raise ConfigError(f'{where}: from_speed_rad_s and to_speed_rad_s must have the same '
                              'sign (no reversal mid-run)')
        if (kind == 'run_up') != (abs(w1) > abs(w0)):
            raise ConfigError(f'{where}: a {kind} needs |to_speed_rad_s| '
                              f'{">" if kind == "run_up" else "<"} |from_speed_rad_s|')
        events.append(ProfileEvent(_num(spec, 'start_s', where, 0.0, duration_s), None, w1,
                                   _num(spec, 'duration_s', where, ramp_lo, 1e4)))
    else:   # load_cycle
        _only(spec, ('kind', 'low_n_m', 'high_n_m', 'period_s', 'duty', 'ramp_s', 'start_s'),
              where)
        lo = _num(spec, 'low_n_m', where, *_TORQUE)
        hi = _num(spec, 'high_n_m', where, *_TORQUE)
        period = _num(spec, 'period_s', where, 1e-3, 1e4)
        duty = _num(spec, 'duty', where, 0.01, 0.99)
        ramp = _num(spec, 'ramp_s', where, ramp_lo, 1e4)
        start = _num(spec, 'start_s', where, 0.0, duration_s, default=0.0)
        if ramp > min(duty, 1.0 - duty) * period:
            raise ConfigError(f'{where}.ramp_s = {ramp:g} must not exceed the shorter phase '
                              f'{min(duty, 1.0 - duty) * period:g} s')
        t0 = lo
        k = 0
        while start + k * period < duration_s:
            events.append(ProfileEvent(start + k * period, hi, None, ramp))
            if start + (k + duty) * period < duration_s:
                events.append(ProfileEvent(start + (k + duty) * period, lo, None, ramp))
            k += 1
    events.sort(key=lambda e: e.time_s)
    return OperatingProfile(kind=kind, start_torque_n_m=t0, start_speed_rad_s=w0,
                            events=tuple(events), spec=spec)


def start_overrides(profile: OperatingProfile) -> list[str]:
    """``--set`` strings of the profile's starting operating point (empty for none)."""
    out = []
    if profile.start_torque_n_m is not None:
        out.append(f'operating.output_torque_n_m={profile.start_torque_n_m!r}')
    if profile.start_speed_rad_s is not None:
        out.append(f'operating.input_speed_rad_s={profile.start_speed_rad_s!r}')
    return out


def apply_event(stepper, event: ProfileEvent) -> None:
    """Start an event's change on a stepper (its next sample is the event's)."""
    stepper.set_operating_point(output_torque_n_m=event.output_torque_n_m,
                                input_speed_rad_s=event.input_speed_rad_s,
                                ramp_duration_s=event.ramp_s)


def schedule(profile: OperatingProfile, n_total: int, block_size: int,
             fs: float) -> Iterator[tuple[str, Any]]:
    """The work of a run from sample 0: ``('event', ProfileEvent)`` and ``('advance', n)``.

    Blocks of at most ``block_size`` samples, cut where an event takes effect. An event at
    sample 0 takes effect at sample 1: at sample 0 the stepper would restart at the target
    (new equilibrium) instead of ramping to it. :func:`drive` follows it with one stepper, the
    lane-batched runs with one schedule per lane.
    """
    pending = sorted((e for e in profile.events if profile.event_sample(e, fs) < n_total),
                     key=lambda e: profile.event_sample(e, fs))
    i = 0
    done = 0
    while done < n_total:
        while done > 0 and i < len(pending) and profile.event_sample(pending[i], fs) <= done:
            yield 'event', pending[i]
            i += 1
        n = min(block_size, n_total - done)
        if i < len(pending):
            n = min(n, max(1, profile.event_sample(pending[i], fs) - done))
        yield 'advance', n
        done += n


def drive(stepper, profile: OperatingProfile, n_total: int,
          block_size: int) -> Iterator[tuple[str, Any]]:
    """Advance ``stepper`` by ``n_total`` samples through ``profile``.

    Yields ``('truth', GroundTruth)`` first and at every event (the commanded targets from
    that sample on), and ``('block', RigBlock)`` of at most ``block_size`` samples, a block
    being cut where an event takes effect (:func:`schedule`). The stepper must start at sample
    0 at the profile's starting point (:func:`start_overrides` applied to its configuration).
    """
    if stepper.sample_index != 0:
        raise ValueError('drive() starts at sample 0; reset() the stepper first')
    yield 'truth', stepper.ground_truth()
    for kind, item in schedule(profile, n_total, block_size, stepper.sample_rate_hz):
        if kind == 'event':
            apply_event(stepper, item)
            yield 'truth', stepper.ground_truth()
        else:
            yield 'block', stepper.advance(item)
