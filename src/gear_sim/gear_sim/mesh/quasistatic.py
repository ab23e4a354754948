"""Quasi-static loaded mesh: LTE, contact forces, load sharing, pressure angle, mesh stiffness.

Procedure (the paper, section 3): rigid bearings, only the gear rotations free. Gear 2 (output)
is held at its kinematic angle ``theta_2 = -(Z1/Z2) theta_1n`` (it turns clockwise when gear 1
turns counter-clockwise) and gear 1 is turned by ``delta`` until the contact forces, found from
the generated profiles at the actual (run-out) centres and with the index errors of every flank
(:mod:`gear_sim.mesh.contacts`, :mod:`gear_sim.mesh.load_sharing`), balance the output torque.
Then by eq. 5
``LTE = theta_1 - (Z2/Z1) theta_2 = delta`` with both angles counted in their direction of
motion; along the line of action ``LTE_loa = rb1 LTE``. The contact geometry is re-evaluated at
the solved rotation (second pass), so tip-rounding contacts, whose separation is not linear in the
rotation, are exact too.

Reference position and directions: at input angle 0 the loaded flanks of tooth 1 of gear 1 and
tooth 1 of gear 2 touch at the pitch point (the paper's start position). Gear 1 drives; with
``operating.input_speed_rad_s >= 0`` it turns counter-clockwise and the left flanks are loaded,
otherwise clockwise with the right flanks loaded (solved as the mirror image). Angles in the
results are counted in the direction of motion.

Pair numbering: the pair that reaches the pitch point at input angle ``n theta_p1`` is pair
``n``: gear-1 tooth ``1 + (-n mod Z1)`` with gear-2 tooth ``1 + (n mod Z2)`` on the loaded
flanks (counter-clockwise case); the back (unloaded) flanks of gear-1 tooth ``1 + (-n mod Z1)``
face gear-2 tooth ``1 + (n + 1 mod Z2)``. Results store pair ``n`` in column ``n mod W``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gear_sim.dynamics._jit_cache import njit
from gear_sim.mesh.compliance import hertz_log_coefficient, tooth_compliance_table
from gear_sim.mesh.contacts import _contact_compliance, _pair_contact, gear_vector
from gear_sim.faults import tooth_index_errors
from gear_sim.mesh.geometry import PairGeometry, pair_geometry
from gear_sim.mesh.load_sharing import _solve_equilibrium
from gear_sim.mesh.tables import MeshTables
from gear_sim.params import GearFaultParams, GearPairParams, RigConfig

#: Reference force floor for the secant stiffness of unloaded contacts in the tables [N].
MIN_REFERENCE_FORCE_N = 10.0
#: Candidate contacts separated by more than this many modules (plus twice the backlash) are
#: dropped: they cannot close under any load the model is meant for.
MAX_GAP_PER_MODULE = 0.1


@dataclass(frozen=True)
class QuasiStaticResult:
    """Quasi-static sweep of a loaded pair (arrays over ``n`` input positions).

    Attributes
    ----------
    input_angle_rad : ndarray (n,)
        Kinematic (error-free, rigid) rotation of gear 1 from the reference position, counted in
        its direction of motion [rad].
    lte_rad : ndarray (n,)
        Loaded transmission error by eq. 5 [rad] (positive: gear 1 ahead).
    lte_loa_m : ndarray (n,)
        ``rb1 * lte_rad``: LTE along the line of action [m].
    nlte_rad : ndarray (n,)
        No-load (rigid, errors included) transmission error: rotation at first contact [rad].
    contact_forces_n : ndarray (n, W)
        Loaded-flank contact force of pair ``n`` in column ``n mod W`` [N].
    back_contact_forces_n : ndarray (n, W)
        Back-flank contact forces [N] (zero unless the backlash closes).
    contact_gear1_tooth, contact_gear2_tooth : ndarray (n, W) int
        Tooth numbers (1-based) of each column's loaded-flank pair.
    contact_kind : ndarray (n, W) int
        -1 none, 0 involute-involute, 1 tip rounding of gear 1, 2 of gear 2, 3 tip-tip.
    contact_normal_angle_rad : ndarray (n, W)
        Angle of each loaded contact normal from the nominal line of action [rad].
    load_sharing_ratio : ndarray (n, W)
        Contact force over the sum of loaded-flank forces [1].
    pressure_angle_rad : ndarray (n,)
        Effective pressure angle: angle of the resultant mesh force on gear 2 from the normal to
        the line of the shaft centres [rad].
    mesh_stiffness_n_per_m : ndarray (n,)
        Tangent mesh stiffness along the line of action ``dF/dLTE_loa`` with ``F = T / rb2``
        [N/m].
    mesh_secant_stiffness_n_per_m : ndarray (n,)
        ``F / (LTE_loa - NLTE_loa)`` [N/m].
    input_torque_n_m : ndarray (n,)
        Torque on gear 1 balancing the mesh forces [N m].
    torque_n_m : float
        Output torque [N m].
    contact_ratio : float
        Transverse contact ratio [1].
    base_radius_1_m, base_pitch_m : float
        Base radius of gear 1 and base pitch [m].
    positions_per_mesh_cycle : int
        Angular resolution [1].
    direction : int
        +1 gear 1 counter-clockwise (left flanks loaded), -1 clockwise.
    """

    input_angle_rad: np.ndarray
    lte_rad: np.ndarray
    lte_loa_m: np.ndarray
    nlte_rad: np.ndarray
    contact_forces_n: np.ndarray
    back_contact_forces_n: np.ndarray
    contact_gear1_tooth: np.ndarray
    contact_gear2_tooth: np.ndarray
    contact_kind: np.ndarray
    contact_normal_angle_rad: np.ndarray
    load_sharing_ratio: np.ndarray
    pressure_angle_rad: np.ndarray
    mesh_stiffness_n_per_m: np.ndarray
    mesh_secant_stiffness_n_per_m: np.ndarray
    input_torque_n_m: np.ndarray
    torque_n_m: float
    contact_ratio: float
    base_radius_1_m: float
    base_pitch_m: float
    positions_per_mesh_cycle: int
    direction: int

    def arrays(self) -> dict:
        """Everything as a mapping of arrays (for ``np.savez``)."""
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


# --------------------------------------------------------------------------------------------
# Kernel
# --------------------------------------------------------------------------------------------

@njit(cache=True)
def _centre(sx, sy, ecc, ecc_ang, theta):
    return sx + ecc * math.cos(theta + ecc_ang), sy + ecc * math.sin(theta + ecc_ang)


@njit(cache=True)
def _sweep_kernel(theta1, torque, z1, z2, gear1, gear2, ref1, ref2, off1, off2, ecc,
                  centre_distance, alpha_w, scal1, mom1, area1, scal2, mom2, area2, nu, c_log,
                  half_window, max_gap, n_pass, out_delta, out_first, out_dtau, out_force,
                  out_gap0, out_overlap, out_cconst, out_kind, out_nang, out_res):
    """Solve every position (counter-clockwise drive, left flanks loaded).

    Per-pair outputs have shape (n, 2, W): index 1 = 0 loaded (left) flanks, 1 back (right).
    ``out_res[p] = (Fx, Fy, input torque)`` of the resultant force on gear 2.
    """
    n_pos = theta1.shape[0]
    w = 2 * half_window + 1
    m = 2 * w
    tp1 = 2.0 * math.pi / z1
    tp2 = 2.0 * math.pi / z2
    ratio = z1 / z2
    gaps = np.empty(m)
    lev1 = np.empty(m)
    lev2 = np.empty(m)
    cc = np.empty(m)
    nxs = np.empty(m)
    nys = np.empty(m)
    kinds = np.empty(m, dtype=np.int64)
    forces = np.empty(m)
    d0x = math.sin(alpha_w)
    d0y = math.cos(alpha_w)
    for p in range(n_pos):
        th1n = theta1[p]
        th2 = -ratio * th1n
        n0 = int(math.floor(th1n / tp1 + 0.5))
        delta = 0.0
        dtau = 0.0
        first = 0.0
        for ipass in range(n_pass):
            t1 = th1n + delta
            o1x, o1y = _centre(0.0, 0.0, ecc[0], ecc[1], t1)
            o2x, o2y = _centre(centre_distance, 0.0, ecc[2], ecc[3], th2)
            for j in range(w):
                n = n0 - half_window + j
                k1 = (-n) % z1
                for s in range(2):
                    side = 1.0 if s == 0 else -1.0
                    k2 = n % z2 if s == 0 else (n + 1) % z2
                    a1 = t1 + ref1 + k1 * tp1 + off1[s, k1]
                    a2 = th2 + ref2 + k2 * tp2 + off2[s, k2]
                    q = s * w + j
                    gap, nx, ny, px, py, r1, r2, kind = _pair_contact(
                        o1x, o1y, o2x, o2y, a1, a2, gear1, gear2, side, max_gap)
                    gaps[q] = gap
                    kinds[q] = kind
                    nxs[q] = nx
                    nys[q] = ny
                    if kind < 0:
                        lev1[q] = 0.0
                        lev2[q] = 0.0
                        cc[q] = 1.0
                        continue
                    # moment arms about the rotation (shaft) centres
                    lev1[q] = px * ny - py * nx
                    lev2[q] = -((px - centre_distance) * ny - py * nx)
                    cc[q] = _contact_compliance(px, py, nx, ny, r1, r2, o1x, o1y, o2x, o2y,
                                                a1, a2, side, scal1, mom1, area1, scal2, mom2,
                                                area2, nu)
                    if ipass == 0:
                        col = n % w
                        out_gap0[p, s, col] = gap
                        out_cconst[p, s, col] = cc[q]
            step, dtau, first_step = _solve_equilibrium(gaps, lev1, lev2, cc, c_log, m, torque,
                                                        forces)
            if ipass == 0:
                first = first_step
            delta += step
        fx = 0.0
        fy = 0.0
        tin = 0.0
        for j in range(w):
            n = n0 - half_window + j
            col = n % w
            for s in range(2):
                q = s * w + j
                out_force[p, s, col] = forces[q]
                out_kind[p, s, col] = kinds[q]
                # overlap measured from the rigid (pass 0) position
                out_overlap[p, s, col] = lev1[q] * step - gaps[q] if kinds[q] >= 0 \
                    else -math.inf
                dx = d0x
                dy = d0y if s == 0 else -d0y
                out_nang[p, s, col] = math.atan2(dx * nys[q] - dy * nxs[q],
                                                 dx * nxs[q] + dy * nys[q]) \
                    if kinds[q] >= 0 else math.nan
                fx += forces[q] * nxs[q]
                fy += forces[q] * nys[q]
                tin += forces[q] * lev1[q]
        out_delta[p] = delta
        out_first[p] = first
        out_dtau[p] = dtau
        out_res[p, 0] = fx
        out_res[p, 1] = fy
        out_res[p, 2] = tin


# --------------------------------------------------------------------------------------------
# Model set-up
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Model:
    pair: PairGeometry
    gear1: np.ndarray
    gear2: np.ndarray
    tables: tuple
    ref1: float
    ref2: float
    c_log: float
    half_window: int
    max_gap: float


_MODEL_CACHE: dict = {}


def _model(gears: GearPairParams) -> _Model:
    key = gears
    if key in _MODEL_CACHE:
        return _MODEL_CACHE[key]
    pg = pair_geometry(gears)
    tabs = []
    for g in (pg.gear_1, pg.gear_2):
        t = tooth_compliance_table(g, face_width_m=gears.face_width_m,
                                   youngs_modulus_pa=gears.youngs_modulus_pa,
                                   poisson_ratio=gears.poisson_ratio)
        tabs.append((t.packed(), np.ascontiguousarray(t.inv_inertia_moments),
                     np.ascontiguousarray(t.inv_area_integral)))
    g1, g2 = pg.gear_1, pg.gear_2
    ref1 = -float(g1.involute_half_angle_rad(g1.operating_pitch_radius_m))
    ref2 = math.pi - float(g2.involute_half_angle_rad(g2.operating_pitch_radius_m))
    half_window = int(math.ceil(0.5 * pg.contact_ratio + 0.5)) + 1
    model = _Model(pg, gear_vector(g1), gear_vector(g2), tuple(tabs), ref1, ref2,
                   hertz_log_coefficient(gears.youngs_modulus_pa, gears.poisson_ratio,
                                         gears.face_width_m), half_window,
                   MAX_GAP_PER_MODULE * gears.module_m + 2.0 * gears.backlash_m)
    if len(_MODEL_CACHE) > 16:
        _MODEL_CACHE.clear()
    _MODEL_CACHE[key] = model
    return model


def _offsets(fault: GearFaultParams, n_teeth: int, pitch_radius_m: float, direction: int):
    """Angular flank offsets (2, Z) [rad] in the (possibly mirrored) solving frame."""
    left, right = tooth_index_errors(fault, n_teeth)
    off = np.empty((2, n_teeth))
    if direction > 0:
        off[0] = left / pitch_radius_m
        off[1] = right / pitch_radius_m
    else:
        # Mirror image: tooth k -> (-k) mod Z, left <-> right, counter-clockwise <-> clockwise.
        idx = np.mod(-np.arange(n_teeth), n_teeth)
        off[0, idx] = -right / pitch_radius_m
        off[1, idx] = -left / pitch_radius_m
    return off


def _run(model: _Model, theta1: np.ndarray, torque: float, off1, off2, ecc, n_pass: int = 2):
    pg = model.pair
    w = 2 * model.half_window + 1
    n = theta1.size
    out = {
        'delta': np.zeros(n), 'first': np.zeros(n), 'dtau': np.zeros(n),
        'force': np.zeros((n, 2, w)), 'gap0': np.full((n, 2, w), np.inf),
        'overlap': np.full((n, 2, w), -np.inf), 'cconst': np.ones((n, 2, w)),
        'kind': np.full((n, 2, w), -1, dtype=np.int64), 'nang': np.full((n, 2, w), np.nan),
        'res': np.zeros((n, 3)),
    }
    (s1, m1, a1), (s2, m2, a2) = model.tables
    _sweep_kernel(np.ascontiguousarray(theta1, dtype=np.float64), float(torque),
                  pg.gear_1.n_teeth, pg.gear_2.n_teeth, model.gear1, model.gear2, model.ref1,
                  model.ref2, np.ascontiguousarray(off1), np.ascontiguousarray(off2),
                  np.ascontiguousarray(ecc, dtype=np.float64), pg.centre_distance_m,
                  pg.operating_pressure_angle_rad, s1, m1, a1, s2, m2, a2, pg.poisson_ratio,
                  model.c_log, model.half_window, model.max_gap, n_pass, out['delta'],
                  out['first'], out['dtau'], out['force'], out['gap0'], out['overlap'],
                  out['cconst'], out['kind'], out['nang'], out['res'])
    return out


def hunting_mesh_cycles(n_teeth_1: int, n_teeth_2: int) -> int:
    """Mesh cycles until the same tooth pair meets again: ``lcm(Z1, Z2)`` [1]."""
    return n_teeth_1 * n_teeth_2 // math.gcd(n_teeth_1, n_teeth_2)


def solve_quasistatic(cfg: RigConfig, torque_n_m: float, *, positions_per_mesh_cycle: int = 64,
                      n_mesh_cycles: int | None = None, with_errors: bool = True
                      ) -> QuasiStaticResult:
    """Quasi-static sweep over the hunting period (a full revolution when Z1 = Z2).

    Parameters
    ----------
    cfg : RigConfig
        Rig; ``gears``, ``faults`` and the sign of ``operating.input_speed_rad_s`` are used.
    torque_n_m : float
        Output torque [N m] (>= 0).
    positions_per_mesh_cycle : int
        Input positions per angular pitch of gear 1.
    n_mesh_cycles : int, optional
        Number of mesh cycles to sweep; default ``lcm(Z1, Z2)`` (the hunting period).
    with_errors : bool
        Apply the index and run-out errors of ``cfg.faults`` (default) or solve healthy.

    Returns
    -------
    QuasiStaticResult
    """
    if torque_n_m < 0.0 or not math.isfinite(torque_n_m):
        raise ValueError('torque_n_m must be finite and >= 0.')
    if positions_per_mesh_cycle < 2:
        raise ValueError('positions_per_mesh_cycle must be >= 2.')
    gp = cfg.gears
    model = _model(gp)
    pg = model.pair
    z1, z2 = gp.n_teeth_1, gp.n_teeth_2
    n_cyc = hunting_mesh_cycles(z1, z2) if n_mesh_cycles is None else int(n_mesh_cycles)
    direction = 1 if cfg.operating.input_speed_rad_s >= 0.0 else -1
    theta1 = np.arange(n_cyc * positions_per_mesh_cycle) * (
        pg.pitch_angle_1_rad / positions_per_mesh_cycle)
    f1, f2 = cfg.faults.gear_1, cfg.faults.gear_2
    if with_errors:
        off1 = _offsets(f1, z1, pg.gear_1.pitch_radius_m, direction)
        off2 = _offsets(f2, z2, pg.gear_2.pitch_radius_m, direction)
        ecc = np.array([f1.runout_eccentricity_m, direction * f1.runout_angle_rad,
                        f2.runout_eccentricity_m, direction * f2.runout_angle_rad])
    else:
        off1, off2, ecc = np.zeros((2, z1)), np.zeros((2, z2)), np.zeros(4)
    out = _run(model, theta1, torque_n_m, off1, off2, ecc)
    w = 2 * model.half_window + 1
    force = out['force'][:, 0, :]
    total = force.sum(axis=1)
    lsr = np.divide(force, total[:, None], out=np.zeros_like(force), where=total[:, None] > 0)
    n0 = np.floor(theta1 / pg.pitch_angle_1_rad + 0.5).astype(np.int64)
    cols = np.arange(w)
    # pair number n held in column c: n = n0 - hw + ((c - (n0 - hw)) mod W)
    n_pair = (n0 - model.half_window)[:, None] + np.mod(
        cols[None, :] - (n0 - model.half_window)[:, None], w)
    k1 = np.mod(-n_pair, z1)
    k2 = np.mod(n_pair, z2)
    if direction < 0:
        k1 = np.mod(-k1, z1)
        k2 = np.mod(-k2, z2)
    rb1, rb2 = pg.gear_1.base_radius_m, pg.gear_2.base_radius_m
    fx, fy = out['res'][:, 0], out['res'][:, 1]
    press = np.where(total > 0, np.arctan2(fx, fy), np.nan)
    f_loa = torque_n_m / rb2
    k_tan = out['dtau'] / (rb1 * rb2)
    with np.errstate(divide='ignore', invalid='ignore'):
        k_sec = np.where(out['delta'] > out['first'],
                         f_loa / (rb1 * (out['delta'] - out['first'])), np.nan)
    return QuasiStaticResult(
        input_angle_rad=theta1, lte_rad=out['delta'], lte_loa_m=rb1 * out['delta'],
        nlte_rad=out['first'], contact_forces_n=force,
        back_contact_forces_n=out['force'][:, 1, :], contact_gear1_tooth=k1 + 1,
        contact_gear2_tooth=k2 + 1, contact_kind=out['kind'][:, 0, :],
        contact_normal_angle_rad=out['nang'][:, 0, :], load_sharing_ratio=lsr,
        pressure_angle_rad=press, mesh_stiffness_n_per_m=k_tan,
        mesh_secant_stiffness_n_per_m=k_sec, input_torque_n_m=out['res'][:, 2],
        torque_n_m=float(torque_n_m), contact_ratio=pg.contact_ratio, base_radius_1_m=rb1,
        base_pitch_m=pg.base_pitch_m, positions_per_mesh_cycle=int(positions_per_mesh_cycle),
        direction=direction)


# --------------------------------------------------------------------------------------------
# Stiffness tables for the dynamics
# --------------------------------------------------------------------------------------------

def contact_roll_range(gears: GearPairParams, *, n_scan: int = 2001) -> tuple[float, float]:
    """Range of the mesh-progress angle over which a drive or back pair can touch [rad]."""
    model = _model(gears)
    pg = model.pair
    tp = pg.pitch_angle_1_rad
    span = (model.half_window - 0.5) * tp
    psi = np.linspace(-span, span, n_scan)
    z1, z2 = gears.n_teeth_1, gears.n_teeth_2
    out = _run(model, psi, 0.0, np.zeros((2, z1)), np.zeros((2, z2)), np.zeros(4), n_pass=1)
    finite = np.isfinite(out['gap0'][:, :, 0]).any(axis=1)
    if not finite.any():  # pragma: no cover - pair_geometry guarantees contact
        raise RuntimeError('no contact found along the mesh cycle')
    return float(psi[finite].min()), float(psi[finite].max())


def build_mesh_tables(cfg: RigConfig, torques_n_m: Sequence[float], *,
                      n_roll: int = 257) -> MeshTables:
    """Per-contact secant stiffness, gaps and normal deviations along one engagement.

    Healthy geometry at nominal centres (the dynamics applies index errors and run-out itself).
    For each torque and each mesh-progress angle ``psi`` the quasi-static problem is solved with
    gear 1 at ``psi`` (pair 0 at that progress) and pair 0's loaded-flank force ``F`` and normal
    overlap ``e`` (from the rigid position) give ``k = F / e``. Where pair 0 carries no load at
    that torque (outside its loaded zone, and on the back flanks), ``k`` is the secant of the
    contact's own load-deflection law at ``max(T / rb2, MIN_REFERENCE_FORCE_N)``; where the
    profiles cannot touch ``k = 0`` and the gap is ``inf``.

    The back tables belong to the right flank of the same gear-1 tooth (``1 + (-n mod Z1)``)
    against gear-2 tooth ``1 + (n + 1 mod Z2)``, indexed by the same ``psi`` (the back contact
    passes the back pitch point near ``psi = theta_p / 2``); ``back_gap_m`` includes the backlash.
    """
    torques = np.asarray(sorted(float(t) for t in torques_n_m))
    if torques.size < 1 or np.any(torques < 0.0) or np.any(np.diff(torques) <= 0.0):
        raise ValueError('torques_n_m must be distinct, non-negative values.')
    gp = cfg.gears
    model = _model(gp)
    pg = model.pair
    tp = pg.pitch_angle_1_rad
    lo, hi = contact_roll_range(gp)
    margin = 0.05 * tp
    psi = np.linspace(lo - margin, hi + margin, n_roll)
    z1, z2 = gp.n_teeth_1, gp.n_teeth_2
    zeros1, zeros2, ecc = np.zeros((2, z1)), np.zeros((2, z2)), np.zeros(4)
    rb2 = pg.gear_2.base_radius_m
    k_drive = np.zeros((torques.size, n_roll))
    k_back = np.zeros((torques.size, n_roll))
    gap = nang = None
    for it, torque in enumerate(torques):
        out = _run(model, psi, torque, zeros1, zeros2, ecc)
        if gap is None:
            gap = out['gap0'][:, :, 0].copy()
            nang = out['nang'][:, :, 0].copy()
        f_ref = max(torque / rb2, MIN_REFERENCE_FORCE_N)
        for s, dest in ((0, k_drive), (1, k_back)):
            finite = np.isfinite(out['gap0'][:, s, 0])
            c0 = out['cconst'][:, s, 0]
            k_ref = 1.0 / (c0 - model.c_log * math.log(f_ref))
            force = out['force'][:, s, 0]
            overlap = out['overlap'][:, s, 0]
            loaded = (force > 0.0) & (overlap > 0.0)
            k = np.where(loaded, np.divide(force, overlap, out=np.zeros_like(force),
                                           where=loaded), k_ref)
            dest[it] = np.where(finite, k, 0.0)
    # Normal angles of the rigid contact; nan (no contact) -> 0 for a finite table.
    nang = np.where(np.isfinite(nang), nang, 0.0)
    return MeshTables(
        torque_n_m=torques, pair_roll_rad=psi, drive_stiffness_n_per_m=k_drive,
        drive_gap_m=gap[:, 0], drive_normal_angle_rad=nang[:, 0],
        back_stiffness_n_per_m=k_back, back_gap_m=gap[:, 1], back_normal_angle_rad=nang[:, 1],
        base_radius_1_m=pg.gear_1.base_radius_m, base_radius_2_m=rb2,
        centre_distance_m=pg.centre_distance_m,
        operating_pressure_angle_rad=pg.operating_pressure_angle_rad,
        pitch_angle_1_rad=tp, contact_ratio=pg.contact_ratio, backlash_m=pg.backlash_m)
