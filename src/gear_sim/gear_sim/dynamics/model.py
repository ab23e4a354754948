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

Choices the paper leaves open (see docs/dynamics.md):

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
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from gear_sim.dynamics import mesh_forces as mf
from gear_sim.mesh.tables import MeshTables, refine_tables
from gear_sim.params import RigConfig

N_DOF = 19
N_STATE = 2 * N_DOF
# Named degrees of freedom (indices into q; the velocity of dof i is u[N_DOF + i]).
(X_1B1, Y_1B1, TH_1B1, X_1R1, Y_1R1, TH_1R1, X_1B2, Y_1B2, TH_1B2,
 X_2B1, Y_2B1, TH_2B1, X_2R1, Y_2R1, TH_2R1, X_2B2, Y_2B2, TH_2B2, TH_OUT) = range(N_DOF)
BEARING_NAMES = ('1b1', '1b2', '2b1', '2b2')
#: first dof (x) of each bearing node, in BEARING_NAMES order
BEARING_DOF = (X_1B1, X_1B2, X_2B1, X_2B2)
GEAR_DOF = (X_1R1, X_2R1)
SHAFT_NODES = ((X_1B1, X_1R1, X_1B2), (X_2B1, X_2R1, X_2B2))
PRESCRIBED_DOF = TH_1B1
OUTPUT_DOF = TH_OUT
COUPLED_DOF = TH_2B2
#: rotation dofs of shaft 1 and of shaft 2 with the output (a rigid rotation moves them alike)
SHAFT_1_ANGLES = (TH_1B1, TH_1R1, TH_1B2)
SHAFT_2_ANGLES = (TH_2B1, TH_2R1, TH_2B2, TH_OUT)
ANGLE_DOFS = SHAFT_1_ANGLES + SHAFT_2_ANGLES
TRANSLATION_DOFS = tuple(i for i in range(N_DOF) if i not in ANGLE_DOFS)
#: (dof, reference dof) of every elastic twist: shaft segments and the output coupling
TWIST_PAIRS = ((TH_1B1, TH_1R1), (TH_1B2, TH_1R1), (TH_2B1, TH_2R1), (TH_2B2, TH_2R1),
               (TH_OUT, TH_2B2))
DOF_NAMES = tuple(f'{c}_{n}' for n in ('1b1', '1R1', '1b2', '2b1', '2R1', '2b2')
                  for c in ('x', 'y', 'theta')) + ('theta_out',)

# Indices into the packed parameter vector ``par``.
(P_KB, P_CB, P_KT, P_CT, P_KC, P_CC, P_KH, P_CLR, P_NB, P_CAGE, P_CH, P_COSS, P_SINS,
 P_A, P_S) = range(15)
P_MASS = 15                  # 19 entries: diagonal of M
N_PAR = P_MASS + N_DOF



class OperatingProfile(NamedTuple):
    """Prescribed input speed and load torque as two smooth ramps (C1 cubic, ``3x^2 - 2x^3``).

    The packed type the kernels take (a Numba named tuple of floats): the input speed ramps
    from ``speed_start_rad_s`` at ``speed_t0_s`` to ``speed_end_rad_s`` over ``speed_ramp_s``,
    the input angle is ``angle_t0_rad`` at ``speed_t0_s``; the load torque ramps from
    ``torque_start_n_m`` at ``torque_t0_s`` to ``torque_end_n_m`` over ``torque_ramp_s``.
    Before a ramp the start value holds, after it the end value
    (:func:`gear_sim.dynamics.integrator.input_kinematics`,
    :func:`gear_sim.dynamics.integrator.load_torque`).
    """

    speed_t0_s: float
    speed_ramp_s: float
    speed_start_rad_s: float
    speed_end_rad_s: float
    angle_t0_rad: float
    torque_t0_s: float
    torque_ramp_s: float
    torque_start_n_m: float
    torque_end_n_m: float

    @classmethod
    def steady(cls, speed_rad_s: float, torque_n_m: float, ramp_s: float) -> OperatingProfile:
        """Constant speed and torque from t = 0 (angle 0 at t = 0)."""
        return cls(0.0, float(ramp_s), float(speed_rad_s), float(speed_rad_s), 0.0, 0.0,
                   float(ramp_s), float(torque_n_m), float(torque_n_m))

    @classmethod
    def ramp(cls, t_s: float, angle_rad: float, speed_rad_s: float, target_speed_rad_s: float,
             torque_n_m: float, target_torque_n_m: float, ramp_s: float) -> OperatingProfile:
        """Ramps from the present angle, speed and torque at ``t_s`` to the targets."""
        return cls(float(t_s), float(ramp_s), float(speed_rad_s), float(target_speed_rad_s),
                   float(angle_rad), float(t_s), float(ramp_s), float(torque_n_m),
                   float(target_torque_n_m))

    def with_torque(self, torque_n_m: float) -> OperatingProfile:
        """The same speed profile under a constant torque (continuation of the equilibrium)."""
        return self._replace(torque_start_n_m=float(torque_n_m),
                             torque_end_n_m=float(torque_n_m))


class KernelModel(NamedTuple):
    """The packed model arrays in one argument of the kernels (see :class:`SimModel`).

    The one list of the arrays: :class:`SimModel` holds one of these as ``kernel`` and reads
    each field through a property of the same name (``model.par is model.kernel.par``).
    """

    par: np.ndarray
    geo: np.ndarray
    torques: np.ndarray
    k_tab: np.ndarray
    gap_tab: np.ndarray
    ang_tab: np.ndarray
    e1: np.ndarray
    e2: np.ndarray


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

    The arrays are the fields of ``kernel`` (:class:`KernelModel`, what the kernels take), each
    also readable as an attribute of the model.

    Attributes
    ----------
    kernel : KernelModel
        The arrays below, in one named tuple.
    par : ndarray, shape (N_PAR,)
        Linear and bearing parameters, masses (indices ``P_*``).
    geo : ndarray, shape (mesh_forces.N_GEO,)
        Mesh geometry, run-out, damping and table grid (indices ``mesh_forces.G_*``).
    torques : ndarray, shape (n_torque,)
        Torque grid of the mesh tables [N m].
    k_tab : ndarray, shape (6, n_torque, n_roll)
        Secant stiffness, drive (0) and back (1) flanks [N/m]; rows 2-5 its running integrals
        for the anti-aliased reading (``mesh_forces.stack_tables``).
    gap_tab : ndarray, shape (6, n_roll)
        No-load gaps [m] (``+inf`` kept: no contact there), drive, back; rows 2-5 as for
        ``k_tab``.
    ang_tab : ndarray, shape (2, n_roll)
        Normal angles [rad], drive, back.
    e1, e2 : ndarray, shape (2, Z)
        Index error per tooth of gear 1 and gear 2 along the pitch circle [m], left (0) and
        right (1) flanks (tooth 1 first; CCW positive).
    n_slots : int
        Potential-contact slots per flank side.
    sign : int
        ``speed_sign`` of the run (flanks loaded).
    """

    kernel: KernelModel
    n_slots: int
    sign: int
    tables: MeshTables
    integrator: str = 'ode3'
    _solves: dict = field(default_factory=dict, repr=False, compare=False)
    _stiffness: dict = field(default_factory=dict, repr=False, compare=False)

    def damping_solve(self, step_s: float, integrator: str | None = None) -> DampingSolve:
        """The step matrix of an integrator (default: the model's own), step ``h`` (cached).

        ``verlet`` (and ``ode3``, which does not read it): ``(M + h/2 C)^-1 D`` of the implicit
        linear damping (:func:`damping_solve`); ``verlet_mm``: the modified-mass matrix of
        :func:`modified_mass_solve` with :attr:`step_stiffness`.
        """
        name = self.integrator if integrator is None else integrator
        key = (float(step_s), name == 'verlet_mm')
        if key not in self._solves:
            if name == 'verlet_mm':
                if not self.has_step_stiffness:
                    raise ValueError('verlet_mm needs the step stiffness of the model '
                                     '(SimModel.set_step_stiffness; RigStepper sets it for a '
                                     'rig with simulation.integrator: verlet_mm)')
                self._solves[key] = modified_mass_solve(self.par, key[0], self.step_stiffness)
            else:
                self._solves[key] = damping_solve(self.par, key[0])
        return self._solves[key]

    @property
    def step_stiffness(self) -> np.ndarray:
        """Stiffness K (19, 19) [SI] of the ``verlet_mm`` mass ``M + h^2/12 K`` (zeros unset)."""
        return self._stiffness.get('k', np.zeros((N_DOF, N_DOF)))

    @property
    def has_step_stiffness(self) -> bool:
        """Whether :meth:`set_step_stiffness` gave this model its ``verlet_mm`` stiffness."""
        return 'k' in self._stiffness

    def set_step_stiffness(self, k: np.ndarray) -> None:
        """Set the stiffness of the ``verlet_mm`` modified mass (drops the cached matrices).

        ``k`` (19, 19) [SI] is symmetrised; the prescribed dof's row and column are ignored.
        """
        k = np.array(k, dtype=np.float64)
        if k.shape != (N_DOF, N_DOF) or not np.all(np.isfinite(k)):
            raise ValueError(f'the step stiffness must be ({N_DOF}, {N_DOF}) finite values')
        self._stiffness['k'] = 0.5 * (k + k.T)
        self._solves.clear()


def _kernel_field(name: str) -> property:
    return property(lambda self: getattr(self.kernel, name), doc=f'``kernel.{name}``.')


for _name in KernelModel._fields:      # SimModel.par ... SimModel.e2, from the one list
    setattr(SimModel, _name, _kernel_field(_name))


def damping_matrix(par: np.ndarray) -> np.ndarray:
    """Constant viscous damping matrix C of eq. 1 [SI] from the packed parameters.

    The same C as :func:`linear_matrices` (shaft bending and torsion, output coupling, bearing
    housing dampers), assembled from ``par`` so that the kernels' inputs are its only source.
    """
    c = np.zeros((N_DOF, N_DOF))

    def link(i: int, j: int, v: float) -> None:
        c[i, i] += v
        c[j, j] += v
        c[i, j] -= v
        c[j, i] -= v

    for b1, g, b2 in SHAFT_NODES:
        for b in (b1, b2):
            link(b, g, par[P_CB])
            link(b + 1, g + 1, par[P_CB])
            link(b + 2, g + 2, par[P_CT])
    link(COUPLED_DOF, OUTPUT_DOF, par[P_CC])
    for b in BEARING_DOF:
        c[b, b] += par[P_CH]
        c[b + 1, b + 1] += par[P_CH]
    return c


class DampingSolve(NamedTuple):
    """Sparse rows (CSR) of the matrix ``G`` of :func:`damping_solve`.

    Row ``i`` holds ``val[row_start[i]:row_start[i + 1]]`` in the columns ``col[...]``.
    """

    row_start: np.ndarray
    col: np.ndarray
    val: np.ndarray

    def dense(self) -> np.ndarray:
        """The rows as a dense array: (19, 19), or (38, 19) with the modified-mass rows."""
        n = self.row_start.size - 1
        g = np.zeros((n, N_DOF))
        for i in range(n):
            sl = slice(self.row_start[i], self.row_start[i + 1])
            g[i, self.col[sl]] = self.val[sl]
        return g


def damping_solve(par: np.ndarray, step_s: float) -> DampingSolve:
    """Matrix ``G`` with ``v_new = G s`` for the implicit linear damping of a Verlet step.

    The step solves ``(M + h/2 C) v_new = M s`` for the free dofs, ``s = v_half + h/2 M^-1 F``
    (``F``: every force but ``-C v``), with the prescribed dof's row replaced by
    ``v_new = s`` (the kernel puts the prescribed speed there). ``G = A^-1 D`` with ``A`` that
    matrix and ``D = diag(M)`` except 1 in the prescribed row. C only couples the dofs of one
    shaft and axis (and the output coupling), so ``G`` is block-sparse (45 of 361 entries for
    Table 1); its exact zeros are dropped (CSR, :class:`DampingSolve`).
    """
    m = par[P_MASS:P_MASS + N_DOF]
    a = np.diag(m) + 0.5 * float(step_s) * damping_matrix(par)
    a[PRESCRIBED_DOF, :] = 0.0
    a[PRESCRIBED_DOF, PRESCRIBED_DOF] = 1.0
    d = m.copy()
    d[PRESCRIBED_DOF] = 1.0
    g = np.linalg.solve(a, np.diag(d))
    rows, cols = np.nonzero(g)
    start = np.searchsorted(rows, np.arange(N_DOF + 1)).astype(np.int64)
    return DampingSolve(row_start=start, col=cols.astype(np.int64),
                        val=np.ascontiguousarray(g[rows, cols]))


def modified_mass_solve(par: np.ndarray, step_s: float, stiffness: np.ndarray) -> DampingSolve:
    """The rows of a modified-mass Verlet step: ``G`` of :func:`damping_solve`, then ``B``.

    CSR over 38 rows: rows 0-18 are Verlet's ``G = (M + h/2 C)^-1 D`` (the same values),
    rows 19-37 the correction ``B = h^2/12 M^-1 K`` (prescribed row and column zero). The
    ``verlet_mm`` step is Verlet's with every force but ``-C v`` replaced by
    ``(I - B) M^-1 F`` (its accelerations), the first-order expansion of ``(M + h^2/12 K)^-1 F``:
    Verlet with the modified mass ``M + h^2/12 K``. For a linear system ``M a = -K q`` the
    discrete frequency of a mode then obeys ``2 - 2 cos(w~ h) = (w h)^2 (1 - (w h)^2 / 12)``,
    which matches the exact ``2 - 2 cos(w h)`` to ``O((w h)^6)``: the phase (period) error is
    of fourth order instead of Verlet's ``(w h)^2 / 24`` (the idea of Numerov's method,
    ``h^2/12`` times the second difference of the acceleration, here through the mass). The
    static equilibrium is untouched (``F = 0``), ``K = 0`` gives back Verlet, and a mode of K
    stays stable up to ``w h = sqrt(12)`` (Verlet: 2). ``K`` need only approximate the force's
    stiffness (a mismatch leaves part of Verlet's phase error): the stepper uses the Jacobian
    at the static equilibrium (:func:`gear_sim.dynamics.integrator.force_stiffness`). ``B``
    is as sparse as ``K`` (the springs, the mesh and the bearings: 80 of 361 entries for
    Table 1), so the correction costs one short sparse product per step.
    """
    h = float(step_s)
    m = par[P_MASS:P_MASS + N_DOF]
    k = np.array(stiffness, dtype=np.float64)
    k[PRESCRIBED_DOF, :] = 0.0
    k[:, PRESCRIBED_DOF] = 0.0
    g = damping_solve(par, h)
    b = (h * h / 12.0) * k / m[:, None]
    r, c = np.nonzero(b)
    start = np.concatenate([g.row_start[:-1], g.col.size
                            + np.searchsorted(r, np.arange(N_DOF + 1))]).astype(np.int64)
    return DampingSolve(row_start=start, col=np.concatenate([g.col, c]).astype(np.int64),
                        val=np.ascontiguousarray(np.concatenate([g.val, b[r, c]])))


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

    shipped_tables = tables
    tables = refine_tables(tables, cfg.simulation.mesh_table_refinement)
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
    geo[mf.G_DRAMP] = cfg.simulation.mesh_damping_ramp_m
    geo[mf.G_S] = sign
    geo[mf.G_NSLOT] = n_slots
    geo[mf.G_PSI0] = tables.pair_roll_rad[0]
    geo[mf.G_DPSI] = tables.pair_roll_rad[1] - tables.pair_roll_rad[0]
    geo[mf.G_NROLL] = tables.pair_roll_rad.shape[0]
    geo[mf.G_INVW] = math.tan(alw) - alw
    geo[mf.G_COSW] = math.cos(alw)
    geo[mf.G_SINW] = math.sin(alw)
    geo[mf.G_AA] = 1.0 if cfg.simulation.mesh_antialias == 'step_average' else 0.0
    mf.pack_contact_path(geo, tables)
    k_tab, gap_tab = mf.stack_tables(tables)
    for idx, gap in ((mf.G_GMIN_DRIVE, tables.drive_gap_m), (mf.G_GMIN_BACK, tables.back_gap_m)):
        finite = np.asarray(gap)[np.isfinite(gap)]
        geo[idx] = float(finite.min()) if finite.size else math.inf
    geo[mf.G_EMAX] = 1.000001 * math.cos(g.pressure_angle_rad) * (
        max(np.max(np.abs(e1l)), np.max(np.abs(e1r))) + max(np.max(np.abs(e2l)),
                                                            np.max(np.abs(e2r))))
    kernel = KernelModel(
        par=par, geo=geo, torques=_f64(tables.torque_n_m),
        k_tab=k_tab, gap_tab=gap_tab,
        ang_tab=_f64(np.nan_to_num(np.stack([tables.drive_normal_angle_rad,
                                             tables.back_normal_angle_rad]),
                                   nan=0.0, posinf=0.0, neginf=0.0)),
        e1=_f64(np.stack([e1l, e1r])), e2=_f64(np.stack([e2l, e2r])))
    return SimModel(kernel=kernel, n_slots=n_slots, sign=sign, tables=shipped_tables,
                    integrator=cfg.simulation.integrator)
