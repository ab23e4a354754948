"""Physical validity of a rig, checked right after strict loading and before any work.

:func:`gear_sim.params.load_config` builds the dataclasses (types and ranges, key by key);
:func:`check_rig` then rejects combinations of in-range values that cannot work, each with the
key to change and the reason:

* gears: the pair geometry must be one the rack generates and that meshes
  (:func:`gear_sim.mesh.geometry.pair_geometry`: no undercut, no pointed tooth, no
  interference, contact ratio >= 1, bore below the root; plus a generated profile that is
  finite everywhere);
* bearings: the balls must fit (non-negative clearance, grooves at least as wide as the ball,
  balls that do not overlap around the pitch circle, an inner race that clears the shaft);
* faults: per-tooth tables of the right length, a reference tooth that exists, and index errors
  plus run-out that the backlash can take (otherwise the teeth jam: both flanks in contact);
* load: the operating torque must deflect the mesh by less than the contact-search window of
  the mesh model (:data:`gear_sim.mesh.quasistatic.MAX_GAP_PER_MODULE` modules);
* sampling: at least :data:`MIN_SAMPLES_PER_MESH_CYCLE` output samples per mesh cycle.

:func:`quasistatic_cost` estimates the memory and time of a quasi-static sweep before it
allocates anything (``gear-sim quasistatic`` refuses sweeps over its ``--max-memory-gib``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_sim.params import ConfigError, GearPairParams, RigConfig

#: ISO 6336-1 mesh stiffness of steel spur gears, c_gamma ~ 20 N/(mm um) per mm of face width,
#: in SI [N/m per m of face width]; scaled by E / E_STEEL for other materials.
MESH_STIFFNESS_PER_FACE_N_PER_M2 = 20.0 / (1e-3 * 1e-6)
#: Young modulus ISO 6336-1 takes for steel [Pa].
E_STEEL_PA = 206e9
#: Output samples per mesh cycle needed so that the 2nd mesh harmonic (the one the diagnosis
#: demodulates) lies below the Nyquist frequency with margin [1].
MIN_SAMPLES_PER_MESH_CYCLE = 6.0
#: The mesh model's contact-search window in modules: the value of
#: ``gear_sim.mesh.quasistatic.MAX_GAP_PER_MODULE`` (equal by test), held here so that checking a
#: rig file does not import the quasi-static solver (about 45 ms of a simulator's start).
MAX_GAP_PER_MODULE = 0.1
#: Bytes one quasi-static position costs per contact-window column, all arrays of the kernel
#: outputs and the post-processing together (counted from quasistatic._run and
#: solve_quasistatic: 6 (n, 2, W) float/int arrays plus about 8 (n, W) derived ones) [B];
#: conservative: 1.8x the measured growth of the peak RSS (docs: badinput "Measured").
QUASISTATIC_BYTES_PER_POSITION_COLUMN = 8 * (12 + 8)
#: What to change when the model finds no static equilibrium at start-up (3 balls, say): the
#: one hint ``gear-sim simulate`` (exit 3) and the simulator node (FATAL, exit 2) give.
EQUILIBRIUM_HINT = ('change what carries the load: more bearings.n_balls, a stiffer '
                    'bearings.contact_stiffness_n_per_m1p5 or shaft, less clearance, or a '
                    'smaller operating.output_torque_n_m; config/table1_rig.yaml solves')
#: Quasi-static positions solved per second on one core, measured on Table 1 with 101/100 teeth
#: (docs: badinput "Measured", 2026-12-16; only for the time estimate in messages) [1/s].
QUASISTATIC_POSITIONS_PER_S = 1.75e4


def check_rig(cfg: RigConfig) -> None:
    """Raise :class:`ConfigError` if the rig cannot work physically or cannot be modelled.

    Parameters
    ----------
    cfg : RigConfig
        A configuration that passed the strict per-key loading.

    Raises
    ------
    ConfigError
        Naming the key to change, the reason and, where there is one, the limit.
    """
    pg = check_gears(cfg.gears)
    check_bearings(cfg)
    check_faults(cfg, pg)
    check_load(cfg, cfg.operating.output_torque_n_m, pg)
    check_sampling(cfg)


def check_gears(gears: GearPairParams):
    """Generate the pair; every failure of the generation becomes a :class:`ConfigError`.

    Returns
    -------
    PairGeometry
    """
    from gear_sim.mesh.geometry import pair_geometry

    try:
        with np.errstate(divide='raise', over='raise', invalid='raise'):
            pg = pair_geometry(gears)
    except ConfigError:
        raise
    except (ArithmeticError, ValueError, TypeError) as exc:
        # a math domain error, a complex root or a 0/0 in the rack envelope: the values lie at
        # or beyond a limit of the generation that the explicit checks did not name
        raise ConfigError(f'gears: the rack cannot generate this pair (profile shifts '
                          f'{gears.profile_shift_1:g}/{gears.profile_shift_2:g}, '
                          f'{gears.n_teeth_1}/{gears.n_teeth_2} teeth): {exc}; move the '
                          'profile shifts or the rack proportions towards the standard '
                          'rack (shift 0, addendum 1.25, dedendum 1.0)') from None
    for which, g in ((1, pg.gear_1), (2, pg.gear_2)):
        if not (np.all(np.isfinite(g.profile_radius_m))
                and np.all(np.isfinite(g.profile_angle_rad))):
            raise ConfigError(f'gears.profile_shift_{which} = {g.profile_shift:g}: the generated '
                              f'profile of gear {which} is degenerate (non-finite points); '
                              'move the shift towards 0')
    return pg


def check_bearings(cfg: RigConfig) -> None:
    """Balls that fit their races and grooves, around the pitch circle and over the shaft."""
    b = cfg.bearings
    d = b.ball_diameter_m
    if b.outer_race_diameter_m <= b.inner_race_diameter_m:
        raise ConfigError(f'bearings.outer_race_diameter_m = {b.outer_race_diameter_m:g} m must '
                          f'exceed bearings.inner_race_diameter_m = {b.inner_race_diameter_m:g} m')
    clearance = b.diametral_clearance_m
    if clearance < 0.0:
        raise ConfigError(f'bearings.ball_diameter_m = {d:g} m: the balls do not fit between the '
                          f'races (diametral clearance {clearance * 1e6:.3g} um < 0; at most '
                          f'{0.5 * (b.outer_race_diameter_m - b.inner_race_diameter_m):g} m)')
    if clearance > 0.1 * d:
        raise ConfigError(f'bearings: diametral clearance {clearance * 1e3:.4g} mm is more than a '
                          f'tenth of the ball diameter {d * 1e3:.4g} mm: the races do not hold '
                          'the balls (raise bearings.ball_diameter_m or bring the races closer)')
    for name in ('inner_groove_radius_m', 'outer_groove_radius_m'):
        r = getattr(b, name)
        if r < 0.5 * d:
            raise ConfigError(f'bearings.{name} = {r:g} m is below the ball radius {0.5 * d:g} m: '
                              'the ball does not fit the groove (conformity r/d must be >= 0.5)')
    pitch = b.pitch_diameter_m
    n_max = int(math.floor(math.pi / math.asin(min(1.0, d / pitch))))
    if b.n_balls > n_max:
        raise ConfigError(f'bearings.n_balls = {b.n_balls}: at most {n_max} balls of '
                          f'{d * 1e3:.4g} mm fit around the {pitch * 1e3:.4g} mm pitch circle')
    shaft_d = 2.0 * cfg.gears.shaft_radius_m
    if b.inner_race_diameter_m <= shaft_d:
        # the inner ring sits on the shaft: its raceway must lie outside the shaft
        raise ConfigError(f'bearings.inner_race_diameter_m = {b.inner_race_diameter_m:g} m is not '
                          f'larger than the {shaft_d:g} m shaft (2 gears.shaft_radius_m) it sits '
                          'on')


def flank_errors(cfg: RigConfig) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Left and right flank index errors of both gears [m], with the keys in the errors."""
    from gear_sim.faults import tooth_index_errors

    out = []
    for which, fault, z in ((1, cfg.faults.gear_1, cfg.gears.n_teeth_1),
                            (2, cfg.faults.gear_2, cfg.gears.n_teeth_2)):
        try:
            out.append(tooth_index_errors(fault, z))
        except ConfigError as exc:
            raise ConfigError(f'faults.gear_{which}.{exc}') from None
    return tuple(out)


def check_faults(cfg: RigConfig, pg) -> None:
    """Index errors and run-out must leave backlash: otherwise the teeth jam.

    With gear 1 driving, the back flank of a pair closes by the lead of the loaded flank over
    the back flank; over all teeth this is at most the peak-to-peak of every flank error of a
    gear. A run-out ``e`` brings the centres closer by up to ``e``, which takes
    ``2 e tan(alpha_w)`` of circumferential backlash (ISO/TR 10064-2, backlash and centre
    distance). The sum over both gears must not exceed the backlash ``j``.
    """
    (l1, r1), (l2, r2) = flank_errors(cfg)
    spread = [float(np.ptp(np.concatenate([l1, r1]))), float(np.ptp(np.concatenate([l2, r2])))]
    ecc = (cfg.faults.gear_1.runout_eccentricity_m, cfg.faults.gear_2.runout_eccentricity_m)
    tan_w = math.tan(pg.operating_pressure_angle_rad)
    runout = 2.0 * (ecc[0] + ecc[1]) * tan_w
    total = spread[0] + spread[1] + runout
    j = cfg.gears.backlash_m
    if total > j * (1.0 + 1e-9):
        ecc_key = f'faults.gear_{1 if ecc[0] >= ecc[1] else 2}.runout_eccentricity_m'
        worst = max((spread[0], 'faults.gear_1 index errors'), (spread[1],
                    'faults.gear_2 index errors'), (runout, ecc_key))
        raise ConfigError(
            f'{worst[1]}: the errors take {total * 1e6:.4g} um of circumferential play '
            f'(index peak-to-peak {spread[0] * 1e6:.4g} + {spread[1] * 1e6:.4g} um, run-out '
            f'2 (e1 + e2) tan(alpha_w) = {runout * 1e6:.4g} um) but gears.backlash_m is only '
            f'{j * 1e6:.4g} um: the teeth would jam; reduce the errors or raise the backlash')


def mesh_deflection_m(gears: GearPairParams, torque_n_m: float, pg) -> float:
    """Estimated mesh deflection along the line of action at an output torque [m].

    ``F / (c_gamma b)`` with ``F = T / rb2`` and the ISO 6336-1 mesh stiffness scaled by the
    Young modulus.
    """
    force = torque_n_m / pg.gear_2.base_radius_m
    k = (MESH_STIFFNESS_PER_FACE_N_PER_M2 * gears.youngs_modulus_pa / E_STEEL_PA
         * gears.face_width_m)
    return force / k


def check_load(cfg: RigConfig, torque_n_m: float, pg=None, *, key: str =
               'operating.output_torque_n_m') -> None:
    """The torque must deflect the mesh less than the model's contact-search window.

    The mesh model drops candidate contacts separated by more than
    ``MAX_GAP_PER_MODULE * module + 2 backlash`` (they cannot close under the loads it is meant
    for); a load that deflects the teeth further would close contacts the model does not see.
    """
    gp = cfg.gears
    if pg is None:
        pg = check_gears(gp)
    window = MAX_GAP_PER_MODULE * gp.module_m
    defl = mesh_deflection_m(gp, torque_n_m, pg)
    if defl > window:
        t_max = torque_n_m * window / defl
        raise ConfigError(
            f'{key} = {torque_n_m:g} N m: estimated mesh deflection {defl * 1e6:.4g} um exceeds '
            f'the {window * 1e6:.4g} um ({MAX_GAP_PER_MODULE:g} module) the mesh model covers; '
            f'use at most {t_max:.4g} N m, or a larger gears.face_width_m or gears.module_m')


def check_sampling(cfg: RigConfig) -> None:
    """At least :data:`MIN_SAMPLES_PER_MESH_CYCLE` samples per mesh cycle at the input speed."""
    f_mesh = cfg.gears.n_teeth_1 * abs(cfg.operating.input_speed_rad_s) / (2.0 * math.pi)
    need = MIN_SAMPLES_PER_MESH_CYCLE * f_mesh
    fs = cfg.simulation.output_sample_rate_hz
    if fs < need:
        raise ConfigError(
            f'simulation.output_sample_rate_hz = {fs:g} Hz is too low for the mesh frequency '
            f'{f_mesh:.4g} Hz: at least {MIN_SAMPLES_PER_MESH_CYCLE:g} samples per mesh cycle '
            f'({need:.4g} Hz) are needed')


@dataclass(frozen=True)
class SweepCost:
    """Size of a quasi-static sweep, estimated before it runs.

    Attributes
    ----------
    n_positions : int
        Input positions per torque (and per healthy/faulty run) [1].
    peak_bytes : float
        Estimated peak memory of the arrays [B].
    seconds : float
        Estimated solve time on one core [s].
    """

    n_positions: int
    peak_bytes: float
    seconds: float


def quasistatic_cost(gears: GearPairParams, n_torques: int, positions_per_mesh_cycle: int,
                     n_mesh_cycles: int, contact_ratio: float) -> SweepCost:
    """Memory and time of ``gear-sim quasistatic`` (faulty + healthy runs at every torque).

    Every torque keeps its faulty and healthy results until the npz is written, and one run's
    kernel arrays are alive while it solves: ``(2 n_torques + 1)`` results of
    ``n_positions x W`` columns, ``W = 2 ceil(eps / 2 + 1/2) + 3`` (the contact window).
    """
    n_pos = int(n_mesh_cycles) * int(positions_per_mesh_cycle)
    w = 2 * (int(math.ceil(0.5 * contact_ratio + 0.5)) + 1) + 1
    per = QUASISTATIC_BYTES_PER_POSITION_COLUMN * w
    peak = float(n_pos) * per * (2 * n_torques + 1)
    seconds = 2.0 * n_torques * n_pos / QUASISTATIC_POSITIONS_PER_S
    return SweepCost(n_pos, peak, seconds)
