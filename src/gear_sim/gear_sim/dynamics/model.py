"""The 19-dof model of the paper's Fig. 1 / eq. 1: layout, linear matrices, packed parameters.

Degrees of freedom (``q``, SI units; translations are displacements from the nominal centres,
angles are absolute, CCW positive)::

    0-2   q_1b1 = x, y, theta of bearing 1 of shaft 1 (input side; theta PRESCRIBED)
    3-5   q_1R1 = x, y, theta of gear 1 (pinion, shaft 1 at the origin)
    6-8   q_1b2 = bearing 2 of shaft 1 (free end)
    9-11  q_2b1 = bearing 1 of shaft 2 (free end)
    12-14 q_2R1 = gear 2 (shaft 2 at (a, 0))
    15-17 q_2b2 = bearing 2 of shaft 2 (output side, coupled to the output inertia)
    18    theta_out = output inertia (the external load torque acts here)

Choices the paper leaves open (see README.md ("Dynamic simulator")):

* Each shaft is two beam segments, bearing - gear - bearing; each segment has Table 1's flexural
  stiffness and damping in x and in y (no x-y coupling, no tilt) and Table 1's torsional
  stiffness and damping.
* The prescribed input angle acts on the input-side bearing node of shaft 1 (``theta_1b1``): the
  drive motor's coupling sits there. The output coupling joins ``theta_2b2`` and ``theta_out``.
* The bearing nodes carry the bearing mass and a polar inertia ``bearing_inertia_kg_m2``.
* Bearings join their nodes to the fixed housing (:mod:`gear_sim.dynamics.bearings`); the mesh
  joins the
  gear nodes (:mod:`gear_sim.dynamics.mesh_forces`). Gravity is left out (horizontal rig, loads >>
  weight).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_sim.dynamics import mesh_forces as mf
from gear_sim.mesh.tables import MeshTables
from gear_sim.params import RigConfig

N_DOF = 19
N_STATE = 2 * N_DOF
BEARING_NAMES = ('1b1', '1b2', '2b1', '2b2')
#: first dof (x) of each bearing node, in BEARING_NAMES order
BEARING_DOF = (0, 6, 9, 15)
GEAR_DOF = (3, 12)
SHAFT_NODES = ((0, 3, 6), (9, 12, 15))
PRESCRIBED_DOF = 2
OUTPUT_DOF = 18
COUPLED_DOF = 17
DOF_NAMES = tuple(f'{c}_{n}' for n in ('1b1', '1R1', '1b2', '2b1', '2R1', '2b2')
                  for c in ('x', 'y', 'theta')) + ('theta_out',)

# Indices into the packed parameter vector ``par``.
(P_KB, P_CB, P_KT, P_CT, P_KC, P_CC, P_KH, P_CLR, P_NB, P_CAGE, P_CH, P_COSS, P_SINS,
 P_A, P_S) = range(15)
P_MASS = 15                  # 19 entries: diagonal of M
N_PAR = P_MASS + N_DOF

# Indices into the operating-profile vector ``prof`` (smooth ramps, see integrator).
(R_SP_T0, R_SP_DUR, R_SP_W0, R_SP_W1, R_SP_TH0, R_TQ_T0, R_TQ_DUR, R_TQ_0, R_TQ_1) = range(9)
N_PROF = 9


def mass_diagonal(cfg: RigConfig) -> np.ndarray:
    """Diagonal of the mass matrix M [kg, kg m^2] in the dof order of this module."""
    d = cfg.dynamics
    m = np.empty(N_DOF)
    for b in BEARING_DOF:
        m[b:b + 2] = d.bearing_mass_kg
        m[b + 2] = d.bearing_inertia_kg_m2
    for g in GEAR_DOF:
        m[g:g + 2] = d.gear_mass_kg
        m[g + 2] = d.gear_inertia_kg_m2
    m[OUTPUT_DOF] = d.output_inertia_kg_m2
    return m


def linear_matrices(cfg: RigConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Constant M, C, K of eq. 1 (shafts, coupling, bearing housing damping) [SI].

    The bearings' Hertzian forces and the mesh forces are the nonlinear ``f_b`` and ``f_R``;
    the housing dampers of the bearings are linear and sit in C.
    """
    d = cfg.dynamics
    m = np.diag(mass_diagonal(cfg))
    k = np.zeros((N_DOF, N_DOF))
    c = np.zeros((N_DOF, N_DOF))

    def link(i: int, j: int, kk: float, cc: float) -> None:
        for mat, v in ((k, kk), (c, cc)):
            mat[i, i] += v
            mat[j, j] += v
            mat[i, j] -= v
            mat[j, i] -= v

    for b1, g, b2 in SHAFT_NODES:
        for b in (b1, b2):
            for ax in range(2):
                link(b + ax, g + ax, d.shaft_bending_stiffness_n_per_m,
                     d.shaft_bending_damping_n_s_per_m)
            link(b + 2, g + 2, d.shaft_torsional_stiffness_n_m_per_rad,
                 d.shaft_torsional_damping_n_m_s_per_rad)
    link(COUPLED_DOF, OUTPUT_DOF, d.coupling_stiffness_n_m_per_rad,
         d.coupling_damping_n_m_s_per_rad)
    for b in BEARING_DOF:
        c[b, b] += cfg.bearings.housing_damping_n_s_per_m
        c[b + 1, b + 1] += cfg.bearings.housing_damping_n_s_per_m
    return m, c, k


def speed_sign(input_speed_rad_s: float) -> int:
    """Direction of the mesh progression: +1 for gear 1 CCW (and at rest), -1 for CW."""
    return -1 if input_speed_rad_s < 0.0 else 1


@dataclass(frozen=True)
class SimModel:
    """Everything the Numba right-hand side needs, packed into contiguous float64 arrays.

    Attributes
    ----------
    par : ndarray, shape (N_PAR,)
        Linear and bearing parameters, masses (indices ``P_*``).
    geo : ndarray, shape (mesh_forces.N_GEO,)
        Mesh geometry, run-out, damping and table grid (indices ``mesh_forces.G_*``).
    torques : ndarray, shape (n_torque,)
        Torque grid of the mesh tables [N m].
    k_tab : ndarray, shape (2, n_torque, n_roll)
        Secant stiffness, drive (0) and back (1) flanks [N/m].
    gap_tab, ang_tab : ndarray, shape (2, n_roll)
        No-load gaps [m] (``+inf`` kept: no contact there) and normal angles [rad], drive, back.
    e1, e2 : ndarray, shape (2, Z)
        Index error per tooth of gear 1 and gear 2 along the pitch circle [m], left (0) and
        right (1) flanks (tooth 1 first; CCW positive).
    n_slots : int
        Potential-contact slots per flank side.
    sign : int
        ``speed_sign`` of the run (flanks loaded).
    """

    par: np.ndarray
    geo: np.ndarray
    torques: np.ndarray
    k_tab: np.ndarray
    gap_tab: np.ndarray
    ang_tab: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    n_slots: int
    sign: int
    tables: MeshTables

    def kernel_args(self) -> tuple:
        """The arrays in the order the kernels take them (after ``par``, ``prof``)."""
        return (self.geo, self.torques, self.k_tab, self.gap_tab, self.ang_tab, self.e1,
                self.e2)


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64))


def build_model(cfg: RigConfig, tables: MeshTables, index_errors: tuple, *, sign: int,
                mesh_damping_ratio: float | None = None) -> SimModel:
    """Pack a configuration, its mesh tables and per-tooth index errors for the kernels.

    Parameters
    ----------
    cfg : RigConfig
        The rig.
    tables : MeshTables
        Stiffness, gap and normal-angle tables (``gear_sim.mesh.quasistatic.build_mesh_tables``).
    index_errors : tuple of 4 arrays
        ``(gear1_left, gear1_right, gear2_left, gear2_right)`` [m] per tooth.
    sign : int
        +1 or -1, the direction of gear 1 (see :func:`speed_sign`).
    mesh_damping_ratio : float, optional
        Overrides ``cfg.simulation.mesh_damping_ratio``.
    """
    if sign not in (1, -1):
        raise ValueError('sign must be +1 or -1.')
    g = cfg.gears
    b = cfg.bearings
    d = cfg.dynamics
    z1, z2 = g.n_teeth_1, g.n_teeth_2
    e1l, e1r, e2l, e2r = (_f64(e) for e in index_errors)
    for arr, z, name in ((e1l, z1, 'gear 1 left'), (e1r, z1, 'gear 1 right'),
                         (e2l, z2, 'gear 2 left'), (e2r, z2, 'gear 2 right')):
        if arr.shape != (z,) or not np.all(np.isfinite(arr)):
            raise ValueError(f'{name} index errors must be {z} finite values.')
    par = np.zeros(N_PAR)
    par[P_KB] = d.shaft_bending_stiffness_n_per_m
    par[P_CB] = d.shaft_bending_damping_n_s_per_m
    par[P_KT] = d.shaft_torsional_stiffness_n_m_per_rad
    par[P_CT] = d.shaft_torsional_damping_n_m_s_per_rad
    par[P_KC] = d.coupling_stiffness_n_m_per_rad
    par[P_CC] = d.coupling_damping_n_m_s_per_rad
    par[P_KH] = b.contact_stiffness_n_per_m1p5
    par[P_CLR] = b.radial_clearance_m
    par[P_NB] = b.n_balls
    par[P_CAGE] = b.cage_ratio
    par[P_CH] = b.housing_damping_n_s_per_m
    par[P_COSS] = math.cos(2.0 * math.pi / b.n_balls)
    par[P_SINS] = math.sin(2.0 * math.pi / b.n_balls)
    par[P_A] = tables.centre_distance_m
    par[P_S] = sign
    par[P_MASS:P_MASS + N_DOF] = mass_diagonal(cfg)

    rb1, rb2 = tables.base_radius_1_m, tables.base_radius_2_m
    i1 = i2 = d.gear_inertia_kg_m2
    n_slots = mf.n_contact_slots(tables.pair_roll_rad, tables.pitch_angle_1_rad)
    zeta = cfg.simulation.mesh_damping_ratio if mesh_damping_ratio is None else mesh_damping_ratio
    alw = tables.operating_pressure_angle_rad
    geo = np.zeros(mf.N_GEO)
    geo[mf.G_RB1] = rb1
    geo[mf.G_RB2] = rb2
    geo[mf.G_A] = tables.centre_distance_m
    geo[mf.G_ALW] = alw
    geo[mf.G_THP] = tables.pitch_angle_1_rad
    geo[mf.G_Z1] = z1
    geo[mf.G_Z2] = z2
    geo[mf.G_COSA0] = math.cos(g.pressure_angle_rad)
    f1, f2 = cfg.faults.gear_1, cfg.faults.gear_2
    geo[mf.G_E1] = f1.runout_eccentricity_m
    geo[mf.G_TE1] = f1.runout_angle_rad
    geo[mf.G_E2] = f2.runout_eccentricity_m
    geo[mf.G_TE2] = f2.runout_angle_rad
    geo[mf.G_ME] = i1 * i2 / (i1 * rb2 ** 2 + i2 * rb1 ** 2)
    geo[mf.G_ZETA] = zeta
    geo[mf.G_S] = sign
    geo[mf.G_NSLOT] = n_slots
    geo[mf.G_PSI0] = tables.pair_roll_rad[0]
    geo[mf.G_DPSI] = tables.pair_roll_rad[1] - tables.pair_roll_rad[0]
    geo[mf.G_NROLL] = tables.pair_roll_rad.shape[0]
    geo[mf.G_INVW] = math.tan(alw) - alw
    geo[mf.G_COSW] = math.cos(alw)
    geo[mf.G_SINW] = math.sin(alw)
    for idx, gap in ((mf.G_GMIN_DRIVE, tables.drive_gap_m), (mf.G_GMIN_BACK, tables.back_gap_m)):
        finite = np.asarray(gap)[np.isfinite(gap)]
        geo[idx] = float(finite.min()) if finite.size else math.inf
    geo[mf.G_EMAX] = 1.000001 * math.cos(g.pressure_angle_rad) * (
        max(np.max(np.abs(e1l)), np.max(np.abs(e1r))) + max(np.max(np.abs(e2l)),
                                                            np.max(np.abs(e2r))))
    return SimModel(par=par, geo=geo, torques=_f64(tables.torque_n_m),
                    k_tab=_f64(np.stack([tables.drive_stiffness_n_per_m,
                                         tables.back_stiffness_n_per_m])),
                    gap_tab=_f64(np.stack([tables.drive_gap_m, tables.back_gap_m])),
                    ang_tab=_f64(np.nan_to_num(np.stack([tables.drive_normal_angle_rad,
                                                         tables.back_normal_angle_rad]),
                                               nan=0.0, posinf=0.0, neginf=0.0)),
                    e1=_f64(np.stack([e1l, e1r])), e2=_f64(np.stack([e2l, e2r])),
                    n_slots=n_slots, sign=sign, tables=tables)
