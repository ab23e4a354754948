"""Rig parameters: frozen dataclasses in SI units, loaded strictly from YAML.

The YAML layout is the ROS 2 parameter-file layout, so one file serves the offline commands and the
live node::

    gear_simulator:
      ros__parameters:
        extends: ../table1_rig.yaml   # optional: a base file, overlaid key by key
        gears:
          module_m: 3.175e-3
          ...

Nested mappings under ``ros__parameters`` map to nested dataclasses; the dotted path of a leaf
(``gears.module_m``) is its ROS parameter name. Loading is strict: an unknown key, a missing key, a
value of the wrong type or out of its range raises :class:`ConfigError` naming the key and the
allowed range. There are no silent defaults for physical values.

Every leaf field carries metadata made by :func:`spec`: its allowed closed range, its unit and a
one-line description (used for error messages and for the ROS parameter descriptors).
"""
from __future__ import annotations

import dataclasses
import math
import os
import re
import stat
import sys
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import yaml

SIM_NODE_NAME = 'gear_simulator'
#: values of simulation.integrator (gear_sim.dynamics.integrator.INTEGRATORS)
INTEGRATORS = ('ode3', 'verlet', 'verlet_mm')
#: values of simulation.mesh_antialias (gear_sim.dynamics.mesh_forces, "Anti-aliased reading")
MESH_ANTIALIAS = ('point', 'step_average')


class _Yaml12Loader(yaml.SafeLoader):
    """SafeLoader that reads YAML 1.2 floats too (``1.2e10`` without an exponent sign).

    PyYAML follows YAML 1.1 and would read ``210.0e9`` as a string, whereas the ROS 2 parameter
    parser reads it as a double; the two must agree on the same file.
    """


_Yaml12Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?'
               r'|\.[0-9_]+(?:[eE][-+]?[0-9]+)?'
               r'|[0-9][0-9_]*[eE][-+]?[0-9]+'
               r'|\.inf|\.Inf|\.INF|-\.inf|-\.Inf|-\.INF|\.nan|\.NaN|\.NAN)$'),
    list('-+0123456789.'))


def _construct_mapping_unique(loader: yaml.SafeLoader, node: yaml.MappingNode,
                              deep: bool = False) -> dict:
    """Mapping constructor that rejects a key given twice (PyYAML silently keeps the last)."""
    seen: dict = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                'while constructing a mapping', node.start_mark,
                'found an unhashable key', key_node.start_mark) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                'while constructing a mapping', node.start_mark,
                f'found duplicate key {_short(key)} (first at line {seen[key] + 1})',
                key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_Yaml12Loader.add_constructor('tag:yaml.org,2002:map', _construct_mapping_unique)

#: Largest rig file read [bytes]; the shipped ones are about 5 kB.
MAX_CONFIG_BYTES = 1 << 20
#: Deepest ``extends`` chain followed (a file, its base, the base's base, ...).
MAX_EXTENDS_DEPTH = 16
#: Deepest nesting of mappings and lists accepted in a parameter file (the rig needs 4).
MAX_NESTING_DEPTH = 32


def _short(value: Any, limit: int = 60) -> str:
    """``repr`` cut to ``limit`` characters (a 5000-digit number must not fill the terminal)."""
    try:
        text = repr(value)
    except ValueError:           # an int beyond sys.int_info.str_digits_check_threshold
        return f'<integer with more than {sys.get_int_max_str_digits()} digits>'
    return text if len(text) <= limit else f'{text[:limit - 15]}... ({len(text)} chars)'


def _clip(text: str, limit: int = 80) -> str:
    """A user-typed name cut to ``limit`` characters for an error message."""
    return text if len(text) <= limit else f'{text[:limit - 15]}... ({len(text)} chars)'


def _nesting_depth(value: Any, limit: int) -> int:
    """Nesting depth of mappings/lists, counted iteratively, stopping past ``limit``."""
    stack = [(value, 1)]
    deepest = 0
    while stack:
        v, d = stack.pop()
        if isinstance(v, (Mapping, list, tuple)):
            deepest = max(deepest, d)
            if deepest > limit:
                return deepest
            items = v.values() if isinstance(v, Mapping) else v
            stack.extend((c, d + 1) for c in items)
    return deepest


def yaml_load(text_or_stream: Any) -> Any:
    """Parse YAML the way the ROS 2 parameter parser does (YAML 1.2 floats).

    A key given twice in one mapping is an error (:class:`yaml.YAMLError`), as are integers
    too long for Python to convert (``ValueError`` from ``int``, re-raised as a YAMLError) and
    nesting so deep that the parser recurses out of stack.
    """
    try:
        return yaml.load(text_or_stream, Loader=_Yaml12Loader)
    except RecursionError:
        raise yaml.YAMLError('nesting too deep for the YAML parser') from None
    except ValueError as exc:    # int('5000 digits'): Exceeds the limit for integer conversion
        raise yaml.YAMLError(f'unreadable value: {str(exc).splitlines()[0]}') from None


class ConfigError(ValueError):
    """A configuration value is unknown, missing, mistyped or out of range."""


def spec(lo: float, hi: float, unit: str, doc: str, *, n_max: int | None = None) -> Any:
    """Field metadata: closed range ``[lo, hi]``, SI unit and description.

    For tuple fields the range applies to every element and ``n_max`` bounds the length.
    """
    return field(metadata={'range': (lo, hi), 'unit': unit, 'doc': doc, 'n_max': n_max})


# --------------------------------------------------------------------------------------------
# Parameter groups. Field order is the order of the YAML file.
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class GearPairParams:
    """Spur gear pair generated by a rack (the paper's Table 1)."""

    n_teeth_1: int = spec(6, 400, '1', 'teeth on gear 1 (input shaft)')
    n_teeth_2: int = spec(6, 400, '1', 'teeth on gear 2 (output shaft)')
    module_m: float = spec(1e-4, 0.1, 'm', 'module')
    pressure_angle_rad: float = spec(0.17, 0.62, 'rad', 'rack (standard) pressure angle')
    face_width_m: float = spec(1e-4, 1.0, 'm', 'face width')
    youngs_modulus_pa: float = spec(1e9, 1e12, 'Pa', 'Young modulus of both gears')
    poisson_ratio: float = spec(0.0, 0.49, '1', 'Poisson ratio of both gears')
    rack_addendum_per_module: float = spec(0.5, 2.0, '1',
                                           'rack addendum in modules (cuts the gear dedendum)')
    rack_dedendum_per_module: float = spec(0.5, 2.0, '1',
                                           'rack dedendum in modules (sets the gear addendum)')
    rack_tip_radius_per_module: float = spec(0.0, 0.5, '1',
                                             'rack tip rounding radius in modules (fillet)')
    gear_tip_radius_per_module: float = spec(0.01, 0.3, '1',
                                             'gear tip rounding radius in modules (a sharp '
                                             'corner, 0, is not modelled)')
    profile_shift_1: float = spec(-1.0, 1.0, '1', 'profile shift coefficient of gear 1')
    profile_shift_2: float = spec(-1.0, 1.0, '1', 'profile shift coefficient of gear 2')
    shaft_radius_m: float = spec(1e-3, 1.0, 'm', 'gear bore (shaft) radius')
    backlash_m: float = spec(0.0, 1e-3, 'm',
                             'circumferential backlash on the pitch circle, made by thinning '
                             'both gears equally')
    oil_viscosity_pa_s: float = spec(0.0, 10.0, 'Pa s', 'lubricant dynamic viscosity')


@dataclass(frozen=True)
class BearingParams:
    """Deep-groove ball bearing (the 209 bearing of Table 1); the same on all four supports."""

    n_balls: int = spec(3, 40, '1', 'number of balls')
    ball_diameter_m: float = spec(1e-3, 0.2, 'm', 'ball diameter')
    outer_race_diameter_m: float = spec(1e-3, 1.0, 'm', 'outer raceway (groove bottom) diameter')
    inner_race_diameter_m: float = spec(1e-3, 1.0, 'm', 'inner raceway (groove bottom) diameter')
    inner_groove_radius_m: float = spec(1e-4, 0.2, 'm', 'inner groove curvature radius')
    outer_groove_radius_m: float = spec(1e-4, 0.2, 'm', 'outer groove curvature radius')
    contact_stiffness_n_per_m1p5: float = spec(1e6, 1e13, 'N/m^1.5',
                                               'Hertzian ball load-deflection constant')
    contact_angle_rad: float = spec(0.0, 0.7, 'rad', 'nominal contact angle')
    housing_damping_n_s_per_m: float = spec(0.0, 1e6, 'N s/m',
                                            'viscous damping between bearing node and housing, '
                                            'per axis (not in Table 1)')

    @property
    def radial_clearance_m(self) -> float:
        """Radial clearance, half the diametral clearance the diameters imply [m].

        Table 1 gives 77.706 - 52.291 - 2 x 12.7 = 0.015 mm = 15 um *diametral*; its label
        "radial clearance 15 um" is read as that diametral value (docs/dynamics.md).
        """
        return 0.5 * self.diametral_clearance_m

    @property
    def cage_ratio(self) -> float:
        """Cage speed over shaft speed, (1 - d/D_p cos alpha) / 2 (outer race fixed) [1]."""
        return 0.5 * (1.0 - self.ball_diameter_m / self.pitch_diameter_m
                      * math.cos(self.contact_angle_rad))

    @property
    def pitch_diameter_m(self) -> float:
        """Ball pitch (cage) diameter [m]."""
        return 0.5 * (self.outer_race_diameter_m + self.inner_race_diameter_m)

    @property
    def diametral_clearance_m(self) -> float:
        """Diametral clearance implied by the race and ball diameters [m]."""
        return (self.outer_race_diameter_m - self.inner_race_diameter_m
                - 2.0 * self.ball_diameter_m)


@dataclass(frozen=True)
class DynamicParams:
    """Masses, inertias, stiffness and damping of the 19-dof model (Table 1)."""

    gear_mass_kg: float = spec(1e-3, 1e3, 'kg', 'mass of each gear')
    gear_inertia_kg_m2: float = spec(1e-8, 1e2, 'kg m^2', 'polar inertia of each gear')
    bearing_mass_kg: float = spec(1e-3, 1e3, 'kg', 'mass of each bearing node')
    bearing_inertia_kg_m2: float = spec(1e-8, 1e2, 'kg m^2',
                                        'polar inertia of each bearing node (not in Table 1)')
    output_inertia_kg_m2: float = spec(1e-8, 1e2, 'kg m^2', 'output (load) inertia')
    shaft_bending_stiffness_n_per_m: float = spec(1e3, 1e12, 'N/m',
                                                  'shaft flexural stiffness, gear to bearing')
    shaft_bending_damping_n_s_per_m: float = spec(0.0, 1e6, 'N s/m', 'shaft flexural damping')
    shaft_torsional_stiffness_n_m_per_rad: float = spec(1e0, 1e9, 'N m/rad',
                                                        'shaft torsional stiffness')
    shaft_torsional_damping_n_m_s_per_rad: float = spec(0.0, 1e4, 'N m s/rad',
                                                        'shaft torsional damping')
    coupling_stiffness_n_m_per_rad: float = spec(1e0, 1e9, 'N m/rad',
                                                 'output coupling torsional stiffness')
    coupling_damping_n_m_s_per_rad: float = spec(0.0, 1e4, 'N m s/rad',
                                                 'output coupling torsional damping')


@dataclass(frozen=True)
class OperatingParams:
    """Operating point: prescribed input speed and the torque on the output inertia."""

    output_torque_n_m: float = spec(0.0, 1000.0, 'N m', 'load torque on the output inertia')
    input_speed_rad_s: float = spec(-2000.0, 2000.0, 'rad/s',
                                    'prescribed input shaft speed (sign = direction)')


@dataclass(frozen=True)
class GearFaultParams:
    """Index (pitch) error by eq. 3 plus optional per-tooth tables, and run-out by eq. 4.

    Index errors are distances along the pitch circle [m]; positive advances the tooth in the
    direction of positive gear rotation. Per-tooth tables, when given, hold one value per tooth
    (tooth 1 first) and add to the harmonic part; an empty table means none.
    """

    index_error_amplitudes_m: tuple[float, ...] = spec(
        -1e-3, 1e-3, 'm', 'eq. 3 harmonic amplitudes A_1..A_N (empty: none)', n_max=64)
    index_error_reference_tooth: int = spec(1, 400, '1', 'tooth whose index error is zero')
    index_error_phase_rad: float = spec(-2 * math.pi, 2 * math.pi, 'rad',
                                        'phase added to the eq. 3 harmonics')
    index_error_left_table_m: tuple[float, ...] = spec(
        -1e-3, 1e-3, 'm', 'extra per-tooth error of the left flanks (empty: none)', n_max=400)
    index_error_right_table_m: tuple[float, ...] = spec(
        -1e-3, 1e-3, 'm', 'extra per-tooth error of the right flanks (empty: none)', n_max=400)
    runout_eccentricity_m: float = spec(0.0, 1e-3, 'm', 'eccentricity e_i of eq. 4')
    runout_angle_rad: float = spec(-2 * math.pi, 2 * math.pi, 'rad', 'angle theta_ei of eq. 4')


@dataclass(frozen=True)
class FaultParams:
    """Injected faults of both gears."""

    gear_1: GearFaultParams
    gear_2: GearFaultParams


@dataclass(frozen=True)
class SimulationParams:
    """Numerical settings of the dynamic simulation (not physical: choices of this model)."""

    output_sample_rate_hz: float = spec(1e3, 1e6, 'Hz', 'output sample rate (paper: 75 kHz)')
    integrator: str = spec(0, 0, '-', 'time integrator, one of: ode3 (Bogacki-Shampine, three '
                                      'right-hand sides per step), verlet (one), verlet_mm '
                                      '(one, modified mass: smaller period error)')
    substeps_per_sample: int = spec(1, 256, '1', 'integration steps per output sample')
    mesh_damping_ratio: float = spec(0.0, 0.5, '1',
                                     'viscous damping ratio of each tooth contact, on its '
                                     'stiffness and the torsional equivalent mass')
    mesh_damping_ramp_m: float = spec(0.0, 1e-4, 'm',
                                      'overlap over which the damping of a tooth contact rises '
                                      'from 0 (cubic step; 0: the damping jumps in at contact '
                                      'onset)')
    mesh_table_refinement: int = spec(1, 64, '1',
                                      'the mesh tables are read on a grid this many times finer '
                                      '(C1 monotone cubic between their nodes; 1: linear)')
    mesh_antialias: str = spec(0, 0, '-', 'reading of the mesh tables per right-hand side, one '
                                          'of: point (the value at the point), step_average '
                                          '(each contact force averaged over the mesh angle '
                                          'the step sweeps: anti-aliasing of its corners)')
    ramp_duration_s: float = spec(1e-4, 10.0, 's',
                                  'duration of the smooth ramp of a torque or speed change')
    block_size_samples: int = spec(1, 100000, '1', 'samples per published/recorded block')
    seed: int = spec(0, 2**31 - 1, '1', 'seed of the sensor-noise generator')

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise ConfigError(f'simulation.integrator = {self.integrator!r} is not one of '
                              f'{", ".join(INTEGRATORS)}')
        if self.mesh_antialias not in MESH_ANTIALIAS:
            raise ConfigError(f'simulation.mesh_antialias = {self.mesh_antialias!r} is not one '
                              f'of {", ".join(MESH_ANTIALIAS)}')


@dataclass(frozen=True)
class SensorParams:
    """The sensors: housing accelerometers and their DAQ, encoders, tachometers.

    The housing is one 2nd-order resonator per axis; the rest is the measured chain of
    :mod:`gear_sim.dynamics.measurement` (defaults of a good laboratory rig in
    ``config/table1_rig.yaml``).
    """

    housing_mass_kg: float = spec(1e-3, 1e4, 'kg', 'modal mass of each housing, per axis')
    housing_natural_frequency_hz: float = spec(10.0, 1e5, 'Hz',
                                               'housing resonance seen by the accelerometer')
    housing_damping_ratio: float = spec(1e-4, 1.0, '1', 'damping ratio of that resonance')
    accelerometer_noise_m_s2: float = spec(0.0, 1e3, 'm/s^2',
                                           'RMS of the white Gaussian sensor noise per sample')
    # The measured chain (gear_sim.dynamics.measurement): DAQ, encoders, tachometers.
    accelerometer_range_m_s2: float = spec(1.0, 1e6, 'm/s^2',
                                           'measurement range +-; beyond it samples clip '
                                           '(flagged in the clipped channel)')
    adc_bits: int = spec(8, 32, '1', 'ADC resolution over the range (step 2 range / 2^bits)')
    anti_alias_cutoff_per_fs: float = spec(0.01, 0.49, '1',
                                           'DAQ anti-alias low-pass -3 dB frequency over the '
                                           'output sample rate (a DAQ scales it with fs)')
    anti_alias_order: int = spec(1, 16, '1', 'order of that Butterworth low-pass')
    encoder_lines_per_rev: int = spec(1, 1000000, '1',
                                      'encoder graduation lines per revolution (x4 quadrature)')
    encoder_graduation_error_rad: float = spec(0.0, 1e-2, 'rad',
                                               'RMS graduation error per line (seeded)')
    encoder_eccentricity_m: float = spec(0.0, 1e-3, 'm',
                                         'encoder disc eccentricity (once-per-revolution error)')
    encoder_radius_m: float = spec(1e-3, 1.0, 'm', 'radius of the encoder graduation')
    tachometer_timer_resolution_s: float = spec(0.0, 1e-3, 's',
                                                'counter period of the tachometer pulse times')
    tachometer_mark_angle_rad: float = spec(-2 * math.pi, 2 * math.pi, 'rad',
                                            'shaft angle of the once-per-revolution mark, in '
                                            'the direction of rotation')


@dataclass(frozen=True)
class RigConfig:
    """Everything that defines one simulated rig and its operating point."""

    gears: GearPairParams
    bearings: BearingParams
    dynamics: DynamicParams
    operating: OperatingParams
    faults: FaultParams
    simulation: SimulationParams
    sensors: SensorParams


# --------------------------------------------------------------------------------------------
# Strict loading
# --------------------------------------------------------------------------------------------

def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _range_text(f: dataclasses.Field) -> str:
    lo, hi = f.metadata['range']
    return f'[{lo:g}, {hi:g}] {f.metadata["unit"]}'


def _check_scalar(key: str, value: Any, tp: Any, f: dataclasses.Field) -> Any:
    lo, hi = f.metadata['range']
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f'{key} must be an integer in {_range_text(f)}, '
                              f'got {_short(value)}')
        out: Any = int(value)
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{key} must be a number in {_range_text(f)}, got {_short(value)}')
        try:
            out = float(value)
        except OverflowError:    # an integer beyond the double range (1e308)
            raise ConfigError(f'{key} = {_short(value)} is out of range '
                              f'{_range_text(f)}') from None
        if not math.isfinite(out):
            raise ConfigError(f'{key} must be finite, in {_range_text(f)}, got {_short(value)}')
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(f'{key} must be a string, got {_short(value)}')
        return value
    elif tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f'{key} must be true or false, got {_short(value)}')
        return value
    else:  # pragma: no cover - a programming error in the dataclass definitions
        raise TypeError(f'unsupported parameter type {tp!r} for {key}')
    if not lo <= out <= hi:
        raise ConfigError(f'{key} = {_short(value)} is out of range {_range_text(f)}')
    return out


def _build(cls: type, data: Any, prefix: str) -> Any:
    where = prefix.rstrip('.') or 'ros__parameters'
    if not isinstance(data, Mapping):
        raise ConfigError(f'{where} must be a mapping of parameters, got {_short(data)}')
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields), key=str)   # YAML keys need not be strings
    if unknown:
        raise ConfigError(f'unknown parameter {prefix}{_short(str(unknown[0])).strip(chr(39))} '
                          f'(allowed in {where}: '
                          f'{", ".join(fields)})')
    kwargs = {}
    for name, f in fields.items():
        key = prefix + name
        if name not in data:
            if _is_dataclass_type(hints[name]):
                raise ConfigError(f'missing parameter group {key}')
            raise ConfigError(f'missing parameter {key} (allowed range {_range_text(f)}: '
                              f'{f.metadata["doc"]})')
        value = data[name]
        tp = hints[name]
        if _is_dataclass_type(tp):
            kwargs[name] = _build(tp, value, key + '.')
        elif typing.get_origin(tp) is tuple:
            elem = typing.get_args(tp)[0]
            if value is None:
                value = []
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f'{key} must be a list of numbers in {_range_text(f)}, '
                                  f'got {_short(value)}')
            n_max = f.metadata['n_max']
            if n_max is not None and len(value) > n_max:
                raise ConfigError(f'{key} has {len(value)} values, at most {n_max} allowed')
            kwargs[name] = tuple(_check_scalar(f'{key}[{i}]', v, elem, f)
                                 for i, v in enumerate(value))
        else:
            kwargs[name] = _check_scalar(key, value, tp, f)
    return cls(**kwargs)


def _deep_merge(base: dict, overlay: Mapping, prefix: str = '') -> dict:
    out = dict(base)
    for k, v in overlay.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _deep_merge(out[k], v, f'{prefix}{k}.')
        else:
            out[k] = v
    return out


def _read_text(path: str) -> str:
    """Text of a rig file: a regular file, at most MAX_CONFIG_BYTES, UTF-8 (ConfigError if not)."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ConfigError(f'cannot read config {path}: {exc.strerror}') from exc
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f'cannot read config {path}: not a regular file')
    if st.st_size > MAX_CONFIG_BYTES:
        raise ConfigError(f'{path}: {st.st_size} bytes is too large for a parameter file '
                          f'(at most {MAX_CONFIG_BYTES} bytes)')
    try:
        with open(path, 'rb') as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f'cannot read config {path}: {exc.strerror}') from exc
    if raw[:2] in (b'\xff\xfe', b'\xfe\xff'):
        raise ConfigError(f'{path}: the file is UTF-16 text; save it as UTF-8')
    if b'\x00' in raw:
        raise ConfigError(f'{path}: binary data (NUL bytes), not a YAML text file')
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b'\n') + 1
        raise ConfigError(f'{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line});'
                          ' save it as UTF-8') from None
    return text.removeprefix('\ufeff')


def read_parameter_file(path: str | os.PathLike, node_name: str = SIM_NODE_NAME,
                        _seen: tuple[str, ...] = ()) -> dict:
    """Read the ``ros__parameters`` mapping of ``node_name``, resolving ``extends`` chains.

    Other nodes' sections in the same file are left alone (they belong to those nodes).
    The file must be UTF-8 text of at most :data:`MAX_CONFIG_BYTES`, without duplicate keys,
    nested at most :data:`MAX_NESTING_DEPTH` deep; an ``extends`` chain may be at most
    :data:`MAX_EXTENDS_DEPTH` files long. Anything else is a :class:`ConfigError`.
    """
    path = os.path.abspath(os.fspath(path))
    if path in _seen:
        raise ConfigError(f'{path}: circular "extends" chain')
    if len(_seen) >= MAX_EXTENDS_DEPTH:
        raise ConfigError(f'{path}: "extends" chain longer than {MAX_EXTENDS_DEPTH} files '
                          f'(starting at {_seen[0]})')
    text = _read_text(path)
    try:
        doc = yaml_load(text)
    except yaml.YAMLError as exc:
        detail = ' '.join(str(exc).split())
        raise ConfigError(f'{path}: invalid YAML: {detail}') from None
    if _nesting_depth(doc, MAX_NESTING_DEPTH) > MAX_NESTING_DEPTH:
        raise ConfigError(f'{path}: nested more than {MAX_NESTING_DEPTH} levels deep')
    if not isinstance(doc, Mapping) or node_name not in doc:
        raise ConfigError(f'{path}: no "{node_name}:" section (the file must use the ROS 2 '
                          f'layout "{node_name}: ros__parameters: ...")')
    section = doc[node_name]
    if not isinstance(section, Mapping) or set(section) != {'ros__parameters'}:
        raise ConfigError(f'{path}: "{node_name}" must hold exactly one key, ros__parameters')
    params = section['ros__parameters'] or {}
    if not isinstance(params, Mapping):
        raise ConfigError(f'{path}: {node_name}.ros__parameters must be a mapping of '
                          f'parameters, got {_short(params)}')
    params = dict(params)
    base_ref = params.pop('extends', None)
    if base_ref is None:
        return params
    if not isinstance(base_ref, str) or not base_ref.strip():
        raise ConfigError(f'{path}: extends must be a file path, got {_short(base_ref)}')
    base_path = os.path.join(os.path.dirname(path), base_ref)
    base = read_parameter_file(base_path, node_name, _seen + (path,))
    return _deep_merge(base, params)


_KEY_PART = re.compile(r'^[A-Za-z_][A-Za-z0-9_]*$')


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one ``--set key=value`` (value in YAML syntax: ``7e-6``, ``[7e-6, 0]``, ``true``).

    The key is dotted names (``gears.module_m``); an empty or malformed part is an error.
    """
    if '=' not in text:
        raise ConfigError(f'--set expects key=value, got {_short(text)}')
    key, raw = text.split('=', 1)
    key = key.strip()
    parts = key.split('.')
    bad = [p for p in parts if not _KEY_PART.match(p)]
    if bad:
        raise ConfigError(f'--set {_short(key)}: malformed key (dotted names such as '
                          f'gears.module_m, got part {_short(bad[0])})')
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f'--set {_clip(key)}: value longer than {MAX_CONFIG_BYTES} characters')
    try:
        value = yaml_load(raw)
    except yaml.YAMLError as exc:
        detail = ' '.join(str(exc).split())
        raise ConfigError(f'--set {_clip(key)}: cannot parse value {_short(raw)}: '
                          f'{detail}') from None
    if _nesting_depth(value, MAX_NESTING_DEPTH) > MAX_NESTING_DEPTH:
        raise ConfigError(f'--set {_clip(key)}: value nested more than {MAX_NESTING_DEPTH} levels')
    return key, value


def apply_overrides(params: dict, overrides: Sequence[str]) -> dict:
    """Set dotted keys (``gears.module_m=3e-3``) in a nested parameter mapping.

    The key must already exist (a typo is an error, not a new parameter).
    """
    out = _deep_merge({}, params)
    for text in overrides:
        key, value = parse_override(text)
        shown = _clip(key)
        node = out
        parts = key.split('.')
        for i, part in enumerate(parts):
            if not isinstance(node, dict):
                raise ConfigError(f'--set {shown}: {_clip(".".join(parts[:i]))} is a value, not a '
                                  'parameter group')
            if part not in node:
                raise ConfigError(f'--set {shown}: unknown parameter '
                                  f'{_clip(".".join(parts[:i + 1]))}')
            if i == len(parts) - 1:
                if isinstance(node[part], Mapping):
                    raise ConfigError(f'--set {shown}: is a parameter group, not a value')
                node[part] = value
            else:
                if isinstance(node[part], Mapping):
                    node[part] = dict(node[part])
                node = node[part]
    return out


def config_from_dict(cls: type, params: Mapping) -> Any:
    """Build a (nested) parameter dataclass strictly from a mapping."""
    return _build(cls, params, '')


def load_config(path: str | os.PathLike, overrides: Sequence[str] = (), *,
                cls: type = RigConfig, node_name: str = SIM_NODE_NAME,
                check_validity: bool = True) -> Any:
    """Load a parameter file (and its ``extends`` chain), apply ``--set`` overrides, validate.

    A :class:`RigConfig` is then checked for physical validity
    (:func:`gear_sim.validity.check_rig`: geometry that the rack can generate and that meshes,
    bearings whose balls fit, faults the backlash can take, a load the model can carry, a
    sample rate that resolves the mesh) unless ``check_validity`` is false.

    Parameters
    ----------
    path : path-like
        YAML file in the ROS 2 parameter layout.
    overrides : sequence of str
        ``key=value`` strings, dotted keys, YAML values.
    cls : type
        The dataclass to build; :class:`RigConfig` by default.
    node_name : str
        Node section to read.
    check_validity : bool
        Run :func:`gear_sim.validity.check_rig` on a :class:`RigConfig` (default).

    Raises
    ------
    ConfigError
        Naming the offending key and its allowed range.
    """
    params = read_parameter_file(path, node_name)
    params = apply_overrides(params, overrides)
    cfg = config_from_dict(cls, params)
    if check_validity and isinstance(cfg, RigConfig):
        from gear_sim.validity import check_rig

        check_rig(cfg)
    return cfg


def config_to_dict(cfg: Any) -> dict:
    """Nested plain-Python mapping of a parameter dataclass (tuples become lists)."""
    out = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = config_to_dict(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out


def flat_parameters(cls: type, prefix: str = '') -> list[tuple[str, Any, dataclasses.Field]]:
    """Every leaf of a parameter dataclass type as ``(dotted_name, type, field)``.

    Used to declare ROS parameters with descriptors (description, unit, range).
    """
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if _is_dataclass_type(tp):
            out.extend(flat_parameters(tp, prefix + f.name + '.'))
        else:
            out.append((prefix + f.name, tp, f))
    return out
