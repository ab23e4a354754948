"""The ground truth as data: the nominal gearing of a rig file and the fault label of a truth.

A ``gear_msgs/GroundTruth`` carries the whole parameter set as ROS 2 YAML (``config_yaml``); a
subscriber needs only the tooth counts, module and pressure angle from it, the bearings' nominal
kinematics (ball count, ball and pitch diameters, contact angle: what a condition-monitoring
system knows from the bearings' part numbers, optional) and the fault label.
Both the live analyser and the offline reader call these functions (never their own parsers).
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import yaml


class GroundTruthError(ValueError):
    """A ground truth (or parameter file) lacks the gearing, or holds non-physical values."""


@dataclass(frozen=True)
class BearingKinematics:
    """Nominal kinematics of a rolling bearing (inner ring turning with the shaft, outer fixed).

    The defect frequencies in orders of the shaft speed (Randall, *Vibration-based Condition
    Monitoring*, 2011, ch. 2; Harris & Kotzalas, *Rolling Bearing Analysis*, ch. 7), with
    ``r = d / D_p cos(alpha)``: outer-race ball pass ``BPFO = (Z_b / 2)(1 - r)``, inner-race
    ``BPFI = (Z_b / 2)(1 + r)``, cage ``FTF = (1 - r) / 2``, ball spin ``BSF = (D_p / 2 d)
    (1 - r^2)``.

    Attributes
    ----------
    n_balls : int
        Rolling elements [1].
    ball_diameter_m : float
        Ball diameter ``d`` [m].
    pitch_diameter_m : float
        Pitch (cage) diameter ``D_p`` [m], the mean of the inner and outer raceway diameters.
    contact_angle_rad : float
        Contact angle ``alpha`` [rad] (0 for a radially loaded deep-groove bearing).
    """

    n_balls: int
    ball_diameter_m: float
    pitch_diameter_m: float
    contact_angle_rad: float = 0.0

    @property
    def _ratio(self) -> float:
        return self.ball_diameter_m / self.pitch_diameter_m * math.cos(self.contact_angle_rad)

    @property
    def ftf_order(self) -> float:
        """Cage (fundamental train) frequency over shaft frequency, ``(1 - r) / 2`` [1]."""
        return 0.5 * (1.0 - self._ratio)

    @property
    def bpfo_order(self) -> float:
        """Outer-race ball pass frequency over shaft frequency, ``Z_b FTF`` [1]."""
        return self.n_balls * self.ftf_order

    @property
    def bpfi_order(self) -> float:
        """Inner-race ball pass frequency over shaft frequency, ``(Z_b / 2)(1 + r)`` [1]."""
        return 0.5 * self.n_balls * (1.0 + self._ratio)

    @property
    def bsf_order(self) -> float:
        """Ball spin frequency over shaft frequency, ``(D_p / 2 d)(1 - r^2)`` [1]."""
        r = self._ratio
        return 0.5 * self.pitch_diameter_m / self.ball_diameter_m * (1.0 - r * r)


@dataclass(frozen=True)
class NominalBearings:
    """The rolling bearings of the two shafts (both supports of a shaft alike).

    Attributes
    ----------
    shaft_1, shaft_2 : BearingKinematics
        The bearings of the input (gear 1) and output (gear 2) shaft.
    """

    shaft_1: BearingKinematics
    shaft_2: BearingKinematics

    def of_shaft(self, shaft: int) -> BearingKinematics:
        """The bearing of shaft 1 or 2."""
        return self.shaft_1 if shaft == 1 else self.shaft_2


@dataclass(frozen=True)
class NominalGearing:
    """The nominal gearing of the pair: what a condition-monitoring system knows of the gears.

    Attributes
    ----------
    n_teeth_1, n_teeth_2 : int
        Teeth of gear 1 (input shaft) and gear 2 (output shaft) [1].
    module_m : float
        Module [m].
    pressure_angle_rad : float
        Pressure angle of the generating rack [rad].
    bearings : NominalBearings or None
        The shafts' rolling bearings (:class:`NominalBearings`); ``None`` where the
        configuration holds none (the analysis then knows no bearing line, as before issue 9).
    """

    n_teeth_1: int
    n_teeth_2: int
    module_m: float
    pressure_angle_rad: float
    bearings: NominalBearings | None = None

    def base_radius_m(self, gear: int) -> float:
        """Base radius of gear 1 or 2, ``m Z cos(alpha) / 2`` [m]."""
        z = self.n_teeth_1 if gear == 1 else self.n_teeth_2
        return 0.5 * self.module_m * z * math.cos(self.pressure_angle_rad)

    @property
    def is_one_to_one(self) -> bool:
        """Equal tooth counts: the two gears cannot be told apart, diagnose per pair."""
        return self.n_teeth_1 == self.n_teeth_2


def nominal_gearing(n_teeth_1, n_teeth_2, module_m, pressure_angle_rad,
                    bearings: NominalBearings | None = None) -> NominalGearing:
    """A checked :class:`NominalGearing`; :class:`GroundTruthError` names what is wrong."""
    try:
        z1, z2 = int(n_teeth_1), int(n_teeth_2)
        whole = float(n_teeth_1) == z1 and float(n_teeth_2) == z2   # 10**400: OverflowError
        m, alpha = float(module_m), float(pressure_angle_rad)
    except (TypeError, ValueError, OverflowError) as exc:
        raise GroundTruthError(f'the gears of the configuration are not numeric: {exc}') from exc
    if z1 < 1 or z2 < 1 or not whole:
        raise GroundTruthError(f'tooth counts must be positive integers, got {n_teeth_1!r} and '
                               f'{n_teeth_2!r}')
    if not (math.isfinite(m) and m > 0.0):
        raise GroundTruthError(f'gears.module_m = {module_m!r} must be finite and > 0 [m]')
    if not (math.isfinite(alpha) and 0.0 < alpha < 0.5 * math.pi):
        raise GroundTruthError(f'gears.pressure_angle_rad = {pressure_angle_rad!r} must be in '
                               '(0, pi/2) [rad]')
    if bearings is not None and not isinstance(bearings, NominalBearings):
        raise GroundTruthError(f'bearings must be NominalBearings or None, got {bearings!r}')
    return NominalGearing(z1, z2, m, alpha, bearings)


def _number(section: str, values: dict, key: str, low: float, high: float, *,
            integer: bool = False, open_low: bool = False):
    """``values[key]`` checked to lie in ``[low, high]`` (``(low, high]`` with ``open_low``)."""
    name = f'{section}.{key}'
    if key not in values:
        raise GroundTruthError(f'the configuration lacks {name}')
    raw = values[key]
    try:
        if isinstance(raw, bool):
            raise TypeError('a boolean')
        v = float(raw)
    except (TypeError, ValueError, OverflowError) as exc:
        raise GroundTruthError(f'{name} = {raw!r} is not numeric ({exc})') from exc
    inside = (low < v if open_low else low <= v) and v <= high
    if not (math.isfinite(v) and inside) or (integer and v != int(v)):
        kind = 'an integer' if integer else 'finite'
        bracket = '(' if open_low else '['
        raise GroundTruthError(f'{name} = {raw!r} must be {kind} in {bracket}{low:g}, {high:g}]')
    return int(v) if integer else v


def bearing_kinematics(values: dict, section: str = 'bearings') -> BearingKinematics:
    """A checked :class:`BearingKinematics` from a rig file's ``bearings`` mapping.

    Keys (those of ``gear_sim.params.BearingParams``): ``n_balls`` (integer, 3..40),
    ``ball_diameter_m``, ``outer_race_diameter_m``, ``inner_race_diameter_m`` (each in
    (0, 10] m, inner below outer, the ball below the pitch diameter) and
    ``contact_angle_rad`` ([0, pi/2), default 0). Other keys (stiffness, clearance) are the
    simulator's and are ignored.

    Raises
    ------
    GroundTruthError
        A missing key, a non-numeric or out-of-range value: the message names the key.
    """
    if not isinstance(values, dict):
        raise GroundTruthError(f'{section} must be a mapping, got {values!r}')
    n = _number(section, values, 'n_balls', 3, 40, integer=True)
    d = _number(section, values, 'ball_diameter_m', 0.0, 10.0, open_low=True)
    d_out = _number(section, values, 'outer_race_diameter_m', 0.0, 10.0, open_low=True)
    d_in = _number(section, values, 'inner_race_diameter_m', 0.0, 10.0, open_low=True)
    alpha = (_number(section, values, 'contact_angle_rad', 0.0, 0.5 * math.pi - 1e-9)
             if 'contact_angle_rad' in values else 0.0)
    if not d_in < d_out:
        raise GroundTruthError(f'{section}.inner_race_diameter_m = {d_in!r} must be below '
                               f'{section}.outer_race_diameter_m = {d_out!r}')
    if not d < 0.5 * (d_out + d_in):
        raise GroundTruthError(f'{section}.ball_diameter_m = {d!r} must be below the pitch '
                               f'diameter {0.5 * (d_out + d_in)!r} [m]')
    return BearingKinematics(n, d, 0.5 * (d_out + d_in), alpha)


def _find_section(data, name: str, *, any_value: bool = False):
    """The ``name`` mapping of a parameter tree (nested or dotted keys), else None.

    Depth first, the keys in order (the first match wins); iterative and visiting each mapping
    once, so a hostile tree (deep nesting, YAML aliases sharing one subtree many times) costs
    no recursion and at most one pass over its distinct mappings. ``any_value``: a ``name`` key
    whose value is not a mapping is returned too (for the caller to reject), not passed over.
    """
    stack, seen = [data], set()
    while stack:
        node = stack.pop()
        if not isinstance(node, dict) or id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node.get(name), dict) or (any_value and name in node):
            return node[name]
        dotted = {k.split('.', 1)[1]: v for k, v in node.items()
                  if isinstance(k, str) and k.startswith(name + '.')}
        if dotted:
            return dotted
        stack.extend(reversed(list(node.values())))
    return None


def _find_gears(data):
    """The ``gears`` mapping of a parameter tree (nested or dotted keys), else None."""
    return _find_section(data, 'gears')


def gearing_from_config_yaml(text: str) -> NominalGearing:
    """The nominal gearing of a ROS 2 parameter file's text (``gears.*`` keys, nested or dotted).

    The ``bearings`` section (the same one for both shafts, as the rig file has it), where
    present, gives :attr:`NominalGearing.bearings` (:func:`bearing_kinematics`); without it (or
    with an empty one) the gearing has none and the analysis runs as without bearing data. A
    ``bearings`` key that is not a mapping, or one that lacks a key or holds a bad value, is an
    error like the gears' (the whole ground truth is rejected, never half read).

    Raises
    ------
    GroundTruthError
        Unreadable YAML (also nesting too deep to parse, an integer of more digits than Python
        converts), no gears section, a missing key or a non-physical value.
    """
    try:
        data = yaml.safe_load(text) if text else None
    except yaml.YAMLError as exc:
        raise GroundTruthError(f'the configuration is not valid YAML: {exc}') from exc
    except (RecursionError, ValueError, TypeError, OverflowError) as exc:
        # deep nesting, an integer of more than sys.get_int_max_str_digits() digits
        raise GroundTruthError(f'the configuration cannot be read: {type(exc).__name__}: '
                               f'{str(exc)[:200]}') from None
    gears = _find_gears(data)
    if gears is None:
        raise GroundTruthError('the configuration has no gears section')
    try:
        gearing = nominal_gearing(gears['n_teeth_1'], gears['n_teeth_2'], gears['module_m'],
                                  gears['pressure_angle_rad'])
    except KeyError as exc:
        raise GroundTruthError(f'the configuration lacks gears.{exc.args[0]}') from exc
    section = _find_section(data, 'bearings', any_value=True)
    if section is None:             # no bearings section (or an empty one): no bearing data
        return gearing
    kin = bearing_kinematics(section)
    return dataclasses.replace(gearing, bearings=NominalBearings(kin, kin))


@functools.lru_cache(maxsize=8)
def cached_gearing_from_config_yaml(text: str) -> NominalGearing:
    """:func:`gearing_from_config_yaml`, kept for the last 8 texts (the live analyser's reader).

    The simulator repeats its ground truth every second with the same text, and parsing it took
    about 35 ms (2026-12-17, beside a real-time soak). A text that is rejected is not kept:
    it raises the same :class:`GroundTruthError` every time. The gearing is frozen, so the
    callers share it.
    """
    return gearing_from_config_yaml(text)


def fault_flags(ground_truth) -> tuple[bool, bool]:
    """``(index_error, runout)`` injected anywhere, from a ``gear_msgs/GroundTruth``."""
    def nonzero(values) -> bool:
        return any(abs(float(v)) > 0.0 for v in values)

    index = any(nonzero(f.index_error_left_m) or nonzero(f.index_error_right_m)
                or nonzero(f.index_error_amplitudes_m) for f in ground_truth.gear_faults)
    runout = any(float(f.runout_eccentricity_m) > 0.0 for f in ground_truth.gear_faults)
    return index, runout
