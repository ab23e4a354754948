"""The ground truth as data: the nominal gearing of a rig file and the fault label of a truth.

A ``gear_msgs/GroundTruth`` carries the whole parameter set as ROS 2 YAML (``config_yaml``); a
subscriber needs only the tooth counts, module and pressure angle from it, and the fault label.
Both the live analyser and the offline reader call these functions (never their own parsers).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import yaml


class GroundTruthError(ValueError):
    """A ground truth (or parameter file) lacks the gearing, or holds non-physical values."""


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
    """

    n_teeth_1: int
    n_teeth_2: int
    module_m: float
    pressure_angle_rad: float

    def base_radius_m(self, gear: int) -> float:
        """Base radius of gear 1 or 2, ``m Z cos(alpha) / 2`` [m]."""
        z = self.n_teeth_1 if gear == 1 else self.n_teeth_2
        return 0.5 * self.module_m * z * math.cos(self.pressure_angle_rad)

    @property
    def is_one_to_one(self) -> bool:
        """Equal tooth counts: the two gears cannot be told apart, diagnose per pair."""
        return self.n_teeth_1 == self.n_teeth_2


def nominal_gearing(n_teeth_1, n_teeth_2, module_m, pressure_angle_rad) -> NominalGearing:
    """A checked :class:`NominalGearing`; :class:`GroundTruthError` names what is wrong."""
    try:
        z1, z2 = int(n_teeth_1), int(n_teeth_2)
        m, alpha = float(module_m), float(pressure_angle_rad)
    except (TypeError, ValueError, OverflowError) as exc:
        raise GroundTruthError(f'the gears of the configuration are not numeric: {exc}') from exc
    if z1 < 1 or z2 < 1 or float(n_teeth_1) != z1 or float(n_teeth_2) != z2:
        raise GroundTruthError(f'tooth counts must be positive integers, got {n_teeth_1!r} and '
                               f'{n_teeth_2!r}')
    if not (math.isfinite(m) and m > 0.0):
        raise GroundTruthError(f'gears.module_m = {module_m!r} must be finite and > 0 [m]')
    if not (math.isfinite(alpha) and 0.0 < alpha < 0.5 * math.pi):
        raise GroundTruthError(f'gears.pressure_angle_rad = {pressure_angle_rad!r} must be in '
                               '(0, pi/2) [rad]')
    return NominalGearing(z1, z2, m, alpha)


def _find_gears(data):
    """The ``gears`` mapping of a parameter tree (nested or dotted keys), else None."""
    if isinstance(data, dict):
        if isinstance(data.get('gears'), dict):
            return data['gears']
        dotted = {k.split('.', 1)[1]: v for k, v in data.items()
                  if isinstance(k, str) and k.startswith('gears.')}
        if dotted:
            return dotted
        for value in data.values():
            found = _find_gears(value)
            if found is not None:
                return found
    return None


def gearing_from_config_yaml(text: str) -> NominalGearing:
    """The nominal gearing of a ROS 2 parameter file's text (``gears.*`` keys, nested or dotted).

    Raises
    ------
    GroundTruthError
        Unreadable YAML, no gears section, a missing key or a non-physical value.
    """
    try:
        data = yaml.safe_load(text) if text else None
    except yaml.YAMLError as exc:
        raise GroundTruthError(f'the configuration is not valid YAML: {exc}') from exc
    gears = _find_gears(data)
    if gears is None:
        raise GroundTruthError('the configuration has no gears section')
    try:
        return nominal_gearing(gears['n_teeth_1'], gears['n_teeth_2'], gears['module_m'],
                               gears['pressure_angle_rad'])
    except KeyError as exc:
        raise GroundTruthError(f'the configuration lacks gears.{exc.args[0]}') from exc


def fault_flags(ground_truth) -> tuple[bool, bool]:
    """``(index_error, runout)`` injected anywhere, from a ``gear_msgs/GroundTruth``."""
    def nonzero(values) -> bool:
        return any(abs(float(v)) > 0.0 for v in values)

    index = any(nonzero(f.index_error_left_m) or nonzero(f.index_error_right_m)
                or nonzero(f.index_error_amplitudes_m) for f in ground_truth.gear_faults)
    runout = any(float(f.runout_eccentricity_m) > 0.0 for f in ground_truth.gear_faults)
    return index, runout
