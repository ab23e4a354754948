"""Right-hand side of eq. 1 and its fixed-step integrators (ODE3, Verlet, verlet_mm), in Numba.

Layers (stumpy's): private ``@njit`` kernels over caller-allocated float64 arrays
(:func:`_forces`, :func:`_deriv`, the per-lane steps :func:`step` / :func:`begin`, the block
loop :func:`_advance`), and a public wrapper :func:`advance` that validates, allocates and
returns an :class:`AdvanceResult`.

RHS contract: ``_deriv(t, u, du, km, prof, gear_f, slots, bear_f, aux, direct, damped)`` with
``u = (q, dq/dt)`` of length 38 (dof order and names of :mod:`gear_sim.dynamics.model`), ``du``
written in place; ``km`` is the packed :class:`~gear_sim.dynamics.model.KernelModel`, ``prof``
the :class:`~gear_sim.dynamics.model.OperatingProfile`; ``gear_f`` (6), ``slots``
(2 n_slots + 2) and ``bear_f`` (8) receive the mesh, slot and bearing forces of the evaluation.
The prescribed input angle and the load torque follow the profile's smooth ramps
(:func:`input_kinematics`, :func:`load_torque`); the RHS takes the prescribed dof from them,
whatever ``u`` holds there.

Integrators (``simulation.integrator``):

* ``ode3``: the Bogacki-Shampine pair used as a fixed-step method (Bogacki & Shampine, Appl.
  Math. Lett. 2 (1989) 321; the paper's Simulink solver "ode3"): third order, three new
  evaluations per step thanks to first-same-as-last.
* ``verlet``: velocity Verlet, i.e. the explicit Newmark method (beta = 0, gamma = 1/2;
  Newmark, J. Eng. Mech. Div. ASCE 85 (1959) 67), with the constant viscous damping ``C v``
  implicit as in Newmark's own form: ``(M + h/2 C) v_n+1 = M (v_n+1/2 + h/2 M^-1 F_n+1)``
  with ``F`` every other force, solved with the precomputed matrix of
  :func:`gear_sim.dynamics.model.damping_solve`. One evaluation per step, second order; for
  gamma = 1/2 viscous damping leaves the stability limit at ``omega h = 2`` (Hughes, *The
  Finite Element Method*, 1987, sec. 9.1, eq. 9.1.36), whereas an explicit damping term
  lowers it (heavily damped output coupling: ``h c / I = 0.57`` at 75 kHz). The velocity in
  the contact damping of the mesh (nonlinear, not in C) is the second-order predictor
  ``v_n + h a_n`` (the modified velocity Verlet of Groot & Warren, J. Chem. Phys. 107 (1997)
  4423, with lambda = 1); the lagged ``v_n+1/2`` (lambda = 1/2) costs a first-order error in
  that damping.
* ``verlet_mm``: the same step with the modified mass ``M + h^2/12 K`` (the accelerations
  ``(I - B) M^-1 F``, ``B = h^2/12 M^-1 K``; :func:`gear_sim.dynamics.model.modified_mass_solve`,
  ``K`` from :func:`force_stiffness`): fourth-order phase by derivation (measured in free
  vibration: 0.33-0.49 of Verlet's period error), one evaluation per step. Verlet's
  period error ``(omega h)^2 / 24`` on the 4.8 kHz mesh mode is what made it miss GMF 3 at
  10 N m / 3000 rpm (docs/dynamics.md).

Mesh reading (``simulation.mesh_antialias``): with ``step_average`` every evaluation inside a
step (the three ODE3 stages, Verlet's one) reads each contact force averaged over the mesh angle
one step sweeps (:mod:`gear_sim.dynamics.mesh_forces`, "Anti-aliased reading"); the steps store
their ``h`` in the auxiliary vector (``A_H``) for it. :func:`begin` (the first derivative of a
block started afresh) and :func:`rhs` without ``step_s`` read the point values.

Each Verlet step is five phases, each a small inline function callable per lane: per-dof kick
and drift (:func:`_verlet_kick_drift`), the one RHS (:func:`_verlet_evaluate`), the per-dof
vector with ``verlet_mm``'s sparse correction (:func:`_verlet_rhs_vector`), the sparse damping
rows (:func:`_verlet_rows`), per-dof finish (:func:`_verlet_finish`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_sim.dynamics._jit_cache import literal_unroll, njit
from gear_sim.dynamics import model as md
from gear_sim.dynamics.bearings import _bearing_forces4, _rotate_small
from gear_sim.dynamics.mesh_forces import (G_COSW, G_NSLOT, G_RB1, G_RB2, G_SINW, G_Z1, G_Z2,
                                           _mesh_forces, pressure_angle)

# Output columns per sample (the mesh slots follow at O_MESH).
O_TH1, O_TH2, O_THOUT, O_LTE, O_LTE_LOA = range(5)
O_BEAR = 5                 # 4 bearings x (x, y, loa) of the force on the housing
O_MESH = O_BEAR + 12       # drive slots, back slots, pressure angle, total


def n_outputs(n_slots: int) -> int:
    """Output columns for ``n_slots`` contact slots per flank side."""
    return O_MESH + 2 * n_slots + 2


#: integrators of ``simulation.integrator`` (index = the kernels' method code)
INTEGRATORS = ('ode3', 'verlet', 'verlet_mm')
M_ODE3, M_VERLET, M_VERLET_MM = range(3)
#: right-hand-side evaluations per step
EVALUATIONS_PER_STEP = {'ode3': 3, 'verlet': 1, 'verlet_mm': 1}

# Divergence codes returned by _advance in status[0].
ST_OK, ST_NONFINITE, ST_DISPLACEMENT, ST_TWIST, ST_VELOCITY = range(5)
MAX_DISPLACEMENT_M = 1e-3      # 130 times the bearing clearance: nothing physical goes there
MAX_TWIST_RAD = 0.2            # elastic twist of a shaft segment or coupling
MAX_SPEED_M_S = 50.0           # translational speed of a node

# Rows of the kernels' work array (work_shape): forces of the last evaluation, the stages
# (W_K1 always holds du/dt at the current state), a stage state, the auxiliary vector.
W_GEAR, W_SLOTS, W_BEAR, W_K1, W_K2, W_K3, W_Y, W_AUX = range(8)
N_WORK_ROWS = 8


@njit(cache=True, inline='always', error_model='numpy')
def _smooth_step(x):
    """C1 ramp 3x^2 - 2x^3 on [0, 1], its integral and its derivative."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, x - 0.5, 0.0
    return x * x * (3.0 - 2.0 * x), x * x * x * (1.0 - 0.5 * x), 6.0 * x * (1.0 - x)


@njit(cache=True, inline='always', error_model='numpy')
def input_kinematics(t, prof):
    """Prescribed input angle [rad], speed [rad/s] and acceleration [rad/s^2] at time t [s].

    ``prof`` is an :class:`~gear_sim.dynamics.model.OperatingProfile`.
    """
    dur = prof.speed_ramp_s
    tau = t - prof.speed_t0_s
    dw = prof.speed_end_rad_s - prof.speed_start_rad_s
    step, integral, slope = _smooth_step(tau / dur)
    theta = prof.angle_t0_rad + prof.speed_start_rad_s * tau + dw * dur * integral
    return theta, prof.speed_start_rad_s + dw * step, dw * slope / dur


@njit(cache=True, inline='always', error_model='numpy')
def load_torque(t, prof):
    """Load torque magnitude [N m] at time t [s] (smooth ramp of the profile)."""
    step, _, _ = _smooth_step((t - prof.torque_t0_s) / prof.torque_ramp_s)
    return prof.torque_start_n_m + (prof.torque_end_n_m - prof.torque_start_n_m) * step


@njit(cache=True, inline='always', error_model='numpy')
def _forces(t, u, km, prof, gear_f, slots, bear_f, aux, direct, damped):
    """Generalised forces (19-tuple) of eq. 1; the bearing forces on the nodes go to bear_f (8).

    With ``damped`` false the constant viscous damping ``-C v`` is left out (shaft, coupling
    and housing dampers; the Verlet step treats it implicitly), the contact damping of the
    mesh stays in.

    ``aux`` is the scratch of :func:`_prepare_aux`. Its cage part holds a reference
    ``(theta_1b1, cos, sin, theta_2b2, cos, sin)`` of the two shafts' cage angles. ``direct``
    is one of ``CAGE_DIRECT`` (the cosines and sines computed by the library and stored
    there), ``CAGE_ROTATE`` (rotated from the reference by the small difference of angle,
    :func:`gear_sim.dynamics.bearings._rotate_small`: ODE3's stages lie within a step of its
    reference, computed directly at every step's end) or ``CAGE_CHAIN`` (rotated, and stored as
    the next reference: Verlet's one evaluation per step, refreshed directly every
    :data:`CAGE_REFRESH_STEPS` steps so that rounding cannot accumulate).

    Written with scalar locals: every state component is read once before anything is stored
    (no array of the caller can then alias a later load) and the forces are summed in
    registers.
    """
    n = md.N_DOF
    # locals numbered by dof (md.X_1B1 = 0 ... md.TH_OUT = 18; see the model's docstring)
    q0, q1, q2 = u[md.X_1B1], u[md.Y_1B1], u[md.TH_1B1]
    q3, q4, q5 = u[md.X_1R1], u[md.Y_1R1], u[md.TH_1R1]
    q6, q7, q8 = u[md.X_1B2], u[md.Y_1B2], u[md.TH_1B2]
    q9, q10, q11 = u[md.X_2B1], u[md.Y_2B1], u[md.TH_2B1]
    q12, q13, q14 = u[md.X_2R1], u[md.Y_2R1], u[md.TH_2R1]
    q15, q16, q17 = u[md.X_2B2], u[md.Y_2B2], u[md.TH_2B2]
    q18 = u[md.TH_OUT]
    v0, v1, v2 = u[n + md.X_1B1], u[n + md.Y_1B1], u[n + md.TH_1B1]
    v3, v4, v5 = u[n + md.X_1R1], u[n + md.Y_1R1], u[n + md.TH_1R1]
    v6, v7, v8 = u[n + md.X_1B2], u[n + md.Y_1B2], u[n + md.TH_1B2]
    v9, v10, v11 = u[n + md.X_2B1], u[n + md.Y_2B1], u[n + md.TH_2B1]
    v12, v13, v14 = u[n + md.X_2R1], u[n + md.Y_2R1], u[n + md.TH_2R1]
    v15, v16, v17 = u[n + md.X_2B2], u[n + md.Y_2B2], u[n + md.TH_2B2]
    v18 = u[n + md.TH_OUT]
    par = km.par
    kb = par[md.P_KB]
    kt = par[md.P_KT]
    cb = 0.0
    ct = 0.0
    cc = 0.0
    ch = 0.0
    if damped:
        cb = par[md.P_CB]
        ct = par[md.P_CT]
        cc = par[md.P_CC]
        ch = par[md.P_CH]
    # shafts: bearing - gear - bearing, x and y bending, torsion; l = force of the link on
    # the gear (the bearing node gets -l)
    l0x = kb * (q0 - q3) + cb * (v0 - v3)
    l0y = kb * (q1 - q4) + cb * (v1 - v4)
    l0t = kt * (q2 - q5) + ct * (v2 - v5)
    l6x = kb * (q6 - q3) + cb * (v6 - v3)
    l6y = kb * (q7 - q4) + cb * (v7 - v4)
    l6t = kt * (q8 - q5) + ct * (v8 - v5)
    l9x = kb * (q9 - q12) + cb * (v9 - v12)
    l9y = kb * (q10 - q13) + cb * (v10 - v13)
    l9t = kt * (q11 - q14) + ct * (v11 - v14)
    l15x = kb * (q15 - q12) + cb * (v15 - v12)
    l15y = kb * (q16 - q13) + cb * (v16 - v13)
    l15t = kt * (q17 - q14) + ct * (v17 - v14)
    lc = par[md.P_KC] * (q17 - q18) + cc * (v17 - v18)
    # mesh (first: its long chain of dependent square roots and divisions then overlaps the
    # independent bearing work that follows)
    torque = load_torque(t, prof)
    _mesh_forces(q3, q4, q5, v3, v4, v5, q12, q13, q14, v12, v13, v14,
                 torque, km, gear_f, slots, aux[A_H])
    # bearings: balls at the cage angle of the node's own rotation (one sine/cosine per shaft)
    kappa = par[md.P_CAGE]
    if direct == CAGE_DIRECT:
        c_a = math.cos(kappa * q2)
        s_a = math.sin(kappa * q2)
        c_d = math.cos(kappa * q17)
        s_d = math.sin(kappa * q17)
        aux[A_CAGE] = q2
        aux[A_CAGE + 1] = c_a
        aux[A_CAGE + 2] = s_a
        aux[A_CAGE + 3] = q17
        aux[A_CAGE + 4] = c_d
        aux[A_CAGE + 5] = s_d
    else:
        c_a, s_a = _rotate_small(aux[A_CAGE + 1], aux[A_CAGE + 2], kappa * (q2 - aux[A_CAGE]))
        c_d, s_d = _rotate_small(aux[A_CAGE + 4], aux[A_CAGE + 5],
                                 kappa * (q17 - aux[A_CAGE + 3]))
        if direct == CAGE_CHAIN:
            aux[A_CAGE] = q2
            aux[A_CAGE + 1] = c_a
            aux[A_CAGE + 2] = s_a
            aux[A_CAGE + 3] = q17
            aux[A_CAGE + 4] = c_d
            aux[A_CAGE + 5] = s_d
    c_b, s_b = _rotate_small(c_a, s_a, kappa * (q8 - q2))
    n_b = int(par[md.P_NB])
    c_c, s_c = _rotate_small(c_d, s_d, kappa * (q11 - q17))
    fx0, fy0, fx6, fy6, fx9, fy9, fx15, fy15 = _bearing_forces4(
        q0, q1, c_a, s_a, q6, q7, c_b, s_b, q9, q10, c_c, s_c, q15, q16, c_d, s_d,
        par[md.P_KH], par[md.P_CLR], n_b, aux[A_BALL:A_BALL + n_b],
        aux[A_BALL + n_b:A_BALL + 2 * n_b])
    fx0 -= ch * v0
    fy0 -= ch * v1
    fx6 -= ch * v6
    fy6 -= ch * v7
    fx9 -= ch * v9
    fy9 -= ch * v10
    fx15 -= ch * v15
    fy15 -= ch * v16
    bear_f[0] = fx0
    bear_f[1] = fy0
    bear_f[2] = fx6
    bear_f[3] = fy6
    bear_f[4] = fx9
    bear_f[5] = fy9
    bear_f[6] = fx15
    bear_f[7] = fy15
    # the load torque opposes the output's rotation, which is opposite to gear 1's (sign s)
    return (fx0 - l0x, fy0 - l0y, -l0t,
            l0x + l6x + gear_f[0], l0y + l6y + gear_f[1], l0t + l6t + gear_f[2],
            fx6 - l6x, fy6 - l6y, -l6t,
            fx9 - l9x, fy9 - l9y, -l9t,
            l9x + l15x + gear_f[3], l9y + l15y + gear_f[4], l9t + l15t + gear_f[5],
            fx15 - l15x, fy15 - l15y, -l15t - lc,
            lc + par[md.P_S] * torque)


@njit(cache=True, inline='always', error_model='numpy')
def _deriv(t, u, du, km, prof, gear_f, slots, bear_f, aux, direct, damped):
    """du/dt of eq. 1 (see :func:`_rhs`).

    ``aux`` comes from :func:`_prepare_aux`; ``direct`` and ``damped`` are as in
    :func:`_forces`.
    """
    n = md.N_DOF
    th, w, acc = input_kinematics(t, prof)
    u[md.PRESCRIBED_DOF] = th
    u[n + md.PRESCRIBED_DOF] = w
    f = _forces(t, u, km, prof, gear_f, slots, bear_f, aux, direct, damped)
    for i in range(n):
        du[i] = u[n + i]
    for i in literal_unroll(_DOF_INDEX):
        du[n + i] = f[i] * aux[A_INVM + i]
    du[md.PRESCRIBED_DOF] = w
    du[n + md.PRESCRIBED_DOF] = acc


# Layout of the kernels' auxiliary vector: reciprocal masses, cage-angle reference (see
# _forces), cosines then sines of the ball positions 2 pi j / Z_b relative to ball 0.
A_INVM = 0
A_CAGE = md.N_DOF
A_CNT = A_CAGE + 6          # Verlet steps since the last direct cage-angle evaluation
A_H = A_CNT + 1             # step [s] of the mesh's anti-aliased reading (0: point values)
A_BALL = A_H + 1
# cage-angle modes of _forces
CAGE_ROTATE, CAGE_DIRECT, CAGE_CHAIN = range(3)
CAGE_REFRESH_STEPS = 64
_DOF_INDEX = tuple(range(md.N_DOF))


def aux_size(n_balls: int) -> int:
    """Length of the auxiliary vector of :func:`_prepare_aux`."""
    return A_BALL + 2 * int(n_balls)


@njit(cache=True, inline='always', error_model='numpy')
def _prepare_aux(par, aux):
    """Fill the invariant parts of ``aux``: 1 / diag(M) and the ball table.

    The ball table follows the rotation recurrence by the ball spacing from ``(1, 0)``
    (the very values :func:`gear_sim.dynamics.bearings._bearing_force` generates ball by ball).
    """
    for i in range(md.N_DOF):
        aux[A_INVM + i] = 1.0 / par[md.P_MASS + i]
    aux[A_H] = 0.0
    n_b = int(par[md.P_NB])
    cs = par[md.P_COSS]
    ss = par[md.P_SINS]
    c = 1.0
    s = 0.0
    for j in range(n_b):
        aux[A_BALL + j] = c
        aux[A_BALL + n_b + j] = s
        c, s = c * cs - s * ss, s * cs + c * ss


@njit(cache=True, error_model='numpy')
def _rhs(t, u, du, km, prof):
    """du/dt of eq. 1 with the prescribed input dof; u is read with that dof replaced.

    The entry for tests, the equilibrium solve and scipy (allocates its scratch);
    :func:`_advance` runs the same :func:`_deriv` with its work array prepared once per block.
    """
    aux = np.empty(A_BALL + 2 * int(km.par[md.P_NB]))
    _prepare_aux(km.par, aux)
    _deriv(t, u, du, km, prof, np.empty(6), np.empty(2 * int(km.geo[G_NSLOT]) + 2),
           np.empty(8), aux, CAGE_DIRECT, True)


@njit(cache=True, error_model='numpy')
def _rhs_step(t, u, du, km, prof, step_s):
    """:func:`_rhs` with the mesh read as a step ``step_s`` [s] reads it (JIT only: tests)."""
    aux = np.empty(A_BALL + 2 * int(km.par[md.P_NB]))
    _prepare_aux(km.par, aux)
    aux[A_H] = step_s
    _deriv(t, u, du, km, prof, np.empty(6), np.empty(2 * int(km.geo[G_NSLOT]) + 2),
           np.empty(8), aux, CAGE_DIRECT, True)


@njit(cache=True, inline='always', error_model='numpy')
def _record(u, km, gear_f, slots, bear_f, enc, te, bear, mesh, r):
    """Row ``r`` of the four topic arrays from a state and the forces evaluated on it.

    Columns: ``enc`` (theta_1, theta_2, theta_out), ``te`` (lte, lte_loa), ``bear`` (x, y, loa of
    the force on each housing), ``mesh`` (drive slots, back slots, pressure angle, total); their
    concatenation is the O_* layout. Returns the first non-finite column of that layout, or -1.
    """
    geo = km.geo
    th1 = u[md.TH_1R1]
    th2 = u[md.TH_2R1]
    enc[r, 0] = th1
    enc[r, 1] = th2
    enc[r, 2] = u[md.OUTPUT_DOF]
    # eq. 5 with each gear's angle counted in its own direction of rotation
    te[r, 0] = th1 + geo[G_Z2] / geo[G_Z1] * th2
    te[r, 1] = geo[G_RB1] * th1 + geo[G_RB2] * th2
    nx = geo[G_SINW]
    ny = km.par[md.P_S] * geo[G_COSW]
    for ib in range(4):
        hx = -bear_f[2 * ib]
        hy = -bear_f[2 * ib + 1]
        bear[r, 3 * ib] = hx
        bear[r, 3 * ib + 1] = hy
        bear[r, 3 * ib + 2] = hx * nx + hy * ny
    n_slots = int(geo[G_NSLOT])
    for i in range(2 * n_slots):
        mesh[r, i] = slots[i]
    angle, total = pressure_angle(gear_f[3], gear_f[4])
    mesh[r, 2 * n_slots] = angle
    mesh[r, 2 * n_slots + 1] = total
    for i in range(3):
        if not math.isfinite(enc[r, i]):
            return O_TH1 + i
    for i in range(2):
        if not math.isfinite(te[r, i]):
            return O_LTE + i
    for i in range(12):
        if not math.isfinite(bear[r, i]):
            return O_BEAR + i
    for i in range(2 * n_slots + 2):
        if not math.isfinite(mesh[r, i]):
            return O_MESH + i
    return -1


_TRANSLATIONS = md.TRANSLATION_DOFS
_TWISTS = md.TWIST_PAIRS


@njit(cache=True, error_model='numpy')
def _check(u, status, sample):
    """Divergence check of a state; fills status = (code, sample, dof) and returns the code."""
    n = md.N_DOF
    for i in range(2 * n):
        if not math.isfinite(u[i]):
            status[0] = ST_NONFINITE
            status[1] = sample
            status[2] = i
            return ST_NONFINITE
    for i in _TRANSLATIONS:
        if abs(u[i]) > MAX_DISPLACEMENT_M:
            status[0] = ST_DISPLACEMENT
            status[1] = sample
            status[2] = i
            return ST_DISPLACEMENT
        if abs(u[n + i]) > MAX_SPEED_M_S:
            status[0] = ST_VELOCITY
            status[1] = sample
            status[2] = n + i
            return ST_VELOCITY
    for i, j in _TWISTS:
        if abs(u[i] - u[j]) > MAX_TWIST_RAD:
            status[0] = ST_TWIST
            status[1] = sample
            status[2] = i
            return ST_TWIST
    return ST_OK


# --------------------------------------------------------------------------------------------
# per-lane steps: pure functions over caller-allocated arrays (also the data-set lanes' kernel)
# --------------------------------------------------------------------------------------------

@njit(cache=True, inline='always', error_model='numpy')
def begin(t, u, km, prof, work):
    """Prepare ``work`` for stepping from state ``u`` at time ``t`` [s] (either integrator).

    Fills the auxiliary row and evaluates du/dt at ``(t, u)`` into ``work[W_K1]`` (all damping
    explicit: a true derivative), the forces of that state into the force rows; sets the
    prescribed dof of ``u``.
    """
    n = u.shape[0]
    aux = work[W_AUX, :A_BALL + 2 * int(km.par[md.P_NB])]
    _prepare_aux(km.par, aux)
    aux[A_CNT] = 0.0
    _deriv(t, u, work[W_K1, :n], km, prof, work[W_GEAR, :6], work[W_SLOTS, :],
           work[W_BEAR, :8], aux, CAGE_DIRECT, True)


@njit(cache=True, inline='always', error_model='numpy')
def _step_ode3(t, h, u, km, prof, work):
    n = u.shape[0]
    gear_f = work[W_GEAR, :6]
    slots = work[W_SLOTS, :]
    bear_f = work[W_BEAR, :8]
    k1 = work[W_K1, :n]
    k2 = work[W_K2, :n]
    k3 = work[W_K3, :n]
    y = work[W_Y, :n]
    aux = work[W_AUX, :A_BALL + 2 * int(km.par[md.P_NB])]
    aux[A_H] = h
    # the three new stages of a step in one loop around one inlined RHS (no call with a
    # hundred scalar arguments per evaluation); the last is the FSAL evaluation at the new
    # point, the next step's first stage, with its cage angles computed directly (the
    # reference of the next step's stages)
    for stage in range(3):
        if stage == 0:
            for i in range(n):
                y[i] = u[i] + 0.5 * h * k1[i]
            tt = t + 0.5 * h
            src = y
            dst = k2
        elif stage == 1:
            for i in range(n):
                y[i] = u[i] + 0.75 * h * k2[i]
            tt = t + 0.75 * h
            src = y
            dst = k3
        else:
            for i in range(n):
                u[i] += h * (2.0 / 9.0 * k1[i] + 1.0 / 3.0 * k2[i] + 4.0 / 9.0 * k3[i])
            tt = t + h
            src = u
            dst = k1
        # (mode by arithmetic: Numba's literal typing rejects a variable bound to two
        # different integer constants)
        mode = CAGE_ROTATE + (CAGE_DIRECT - CAGE_ROTATE) * int(stage == 2)
        _deriv(tt, src, dst, km, prof, gear_f, slots, bear_f, aux, mode, True)


@njit(cache=True, inline='always', error_model='numpy')
def _verlet_kick_drift(h, u, k1, y):
    """Per-dof phase 1 of both Verlet steps: kick and drift with ``a_n`` (``k1``).

    ``u`` becomes ``(q_n+1, v_n+1/2)``; ``y`` the point of the evaluation: ``q_n+1`` with the
    predictor ``v_n + h a_n`` for the velocity-dependent forces.
    """
    nd = md.N_DOF
    for i in range(nd):
        a = k1[nd + i]
        vh = u[nd + i] + 0.5 * h * a
        y[nd + i] = u[nd + i] + h * a
        u[nd + i] = vh
        u[i] += h * vh
        y[i] = u[i]


@njit(cache=True, inline='always', error_model='numpy')
def _verlet_evaluate(t, y, k1, km, prof, work, aux):
    """Phase 2 of both Verlet steps: the one RHS at ``(t, y)`` without ``C v`` into ``k1``."""
    # forces at the new positions without the constant viscous damping: k1 = (., M^-1 F)
    count = aux[A_CNT] + 1.0
    refresh = count >= CAGE_REFRESH_STEPS
    if refresh:
        count = 0.0
    aux[A_CNT] = count
    mode = CAGE_CHAIN + (CAGE_DIRECT - CAGE_CHAIN) * int(refresh)
    _deriv(t, y, k1, km, prof, work[W_GEAR, :6], work[W_SLOTS, :], work[W_BEAR, :8], aux, mode,
           False)


@njit(cache=True, inline='always', error_model='numpy')
def _verlet_rhs_vector(h, u, k1, y, s, dsolve, modified):
    """Phase 3: the vector the step rows multiply, ``s = v_n+1/2 + h/2 M^-1 F``.

    The prescribed row holds its speed. For ``verlet_mm`` (``modified``) the accelerations
    are first corrected to ``(I - B) M^-1 F`` with the sparse rows 19-37 of
    :func:`gear_sim.dynamics.model.modified_mass_solve` (a short sparse product per dof).
    """
    nd = md.N_DOF
    if modified:
        row_start = dsolve.row_start
        col = dsolve.col
        val = dsolve.val
        for i in range(nd):
            corr = 0.0
            for k in range(row_start[nd + i], row_start[nd + i + 1]):
                corr += val[k] * k1[nd + col[k]]
            s[i] = u[nd + i] + 0.5 * h * (k1[nd + i] - corr)
    else:
        for i in range(nd):
            s[i] = u[nd + i] + 0.5 * h * k1[nd + i]
    s[md.PRESCRIBED_DOF] = y[nd + md.PRESCRIBED_DOF]


@njit(cache=True, inline='always', error_model='numpy')
def _verlet_rows(h, u, k1, s, dsolve):
    """Phase 4 (sparse rows): ``v_n+1 = G s`` and the kick it makes, ``a_n+1``, into ``k1``."""
    nd = md.N_DOF
    row_start = dsolve.row_start
    col = dsolve.col
    val = dsolve.val
    for i in range(nd):
        acc = 0.0
        for k in range(row_start[i], row_start[i + 1]):
            acc += val[k] * s[col[k]]
        # a_n+1 from the kick it makes (M a = F - C v_new exactly)
        k1[nd + i] = 2.0 / h * (acc - u[nd + i])
        k1[i] = acc
        u[nd + i] = acc


@njit(cache=True, inline='always', error_model='numpy')
def _verlet_finish(u, y, km, bear_f):
    """Per-dof phase 5: the prescribed angle, the housing dampers of the recorded forces."""
    nd = md.N_DOF
    u[md.PRESCRIBED_DOF] = y[md.PRESCRIBED_DOF]
    # housing dampers on the final velocities, for the recorded bearing forces
    ch = km.par[md.P_CH]
    for ib in range(4):
        b = md.BEARING_DOF[ib]
        bear_f[2 * ib] -= ch * u[nd + b]
        bear_f[2 * ib + 1] -= ch * u[nd + b + 1]


@njit(cache=True, inline='always', error_model='numpy')
def _step_verlet(t, h, u, km, prof, dsolve, work, modified):
    """One Verlet (``modified`` false) or modified-mass Verlet step: phases 1-5.

    Per-dof updates (:func:`_verlet_kick_drift`, :func:`_verlet_rhs_vector`,
    :func:`_verlet_finish`) around the one RHS (:func:`_verlet_evaluate`) and one sparse
    product (:func:`_verlet_rows`); the two methods differ only in the correction of the
    accelerations in phase 3 (``verlet_mm``: the rows 19-37 of ``dsolve``).
    """
    nd = md.N_DOF
    k1 = work[W_K1, :2 * nd]
    s = work[W_K2, :nd]
    y = work[W_Y, :2 * nd]
    aux = work[W_AUX, :A_BALL + 2 * int(km.par[md.P_NB])]
    aux[A_H] = h
    _verlet_kick_drift(h, u, k1, y)
    _verlet_evaluate(t + h, y, k1, km, prof, work, aux)
    _verlet_rhs_vector(h, u, k1, y, s, dsolve, modified)
    _verlet_rows(h, u, k1, s, dsolve)
    _verlet_finish(u, y, km, work[W_BEAR, :8])


# Each of these inlines one copy of the right-hand side and is compiled on its own; the
# single-run kernel and the lane kernel call them (through begin_separate and step). A call
# boundary does not change the floating-point results (no fast-math). Inlined into the
# callers instead (begin and the three branches of step), the one function with four copies
# of the RHS took about 240 CPU seconds to compile cold, the separate functions about 130
# together, shared by both kernels (docs/measurements.md, suitetime5 and the lead's
# fifth-session section).

@njit(cache=True, error_model='numpy', _nrt=False)
def begin_separate(t, u, km, prof, work):
    """:func:`begin`, compiled on its own."""
    begin(t, u, km, prof, work)


@njit(cache=True, error_model='numpy', _nrt=False)
def step_ode3_separate(t, h, u, km, prof, work):
    """The ODE3 branch of :func:`step`, compiled on its own."""
    _step_ode3(t, h, u, km, prof, work)


@njit(cache=True, error_model='numpy', _nrt=False)
def step_verlet_separate(t, h, u, km, prof, dsolve, work, modified):
    """The Verlet branches of :func:`step` (``modified``: verlet_mm), compiled on their own."""
    _step_verlet(t, h, u, km, prof, dsolve, work, modified)


@njit(cache=True, inline='always', error_model='numpy')
def step(method, t, h, u, km, prof, dsolve, work):
    """Advance state ``u`` in place by one step ``h`` [s] from time ``t`` [s].

    Parameters
    ----------
    method : int
        ``M_ODE3``, ``M_VERLET`` or ``M_VERLET_MM`` (index into :data:`INTEGRATORS`).
    t, h : float
        Time of ``u`` and step [s].
    u : ndarray, shape (38,)
        State ``(q, dq/dt)``, updated in place.
    km : KernelModel
        The packed model.
    prof : OperatingProfile
        Prescribed speed and load torque.
    dsolve : DampingSolve
        ``model.damping_solve(h)`` (sparse rows; read by the Verlet methods only, built for
        the model's own integrator).
    work : ndarray, shape :func:`work_shape`
        Prepared by :func:`begin` at the first state; afterwards ``work[W_K1]`` holds du/dt and
        the rows ``W_GEAR``, ``W_SLOTS``, ``W_BEAR`` the forces of the new state (what
        :func:`_record` reads).
    """
    if method == M_ODE3:
        step_ode3_separate(t, h, u, km, prof, work)
    else:
        step_verlet_separate(t, h, u, km, prof, dsolve, work, method == M_VERLET_MM)


@njit(cache=True, inline='always', error_model='numpy')
def record(u, km, work, enc, te, bear, mesh, r):
    """Row ``r`` of the output arrays from state ``u`` and the force rows of ``work``.

    Valid right after :func:`begin` or :func:`step` produced ``u`` (see :func:`_record`);
    returns the first non-finite output column or -1.
    """
    return _record(u, km, work[W_GEAR, :6], work[W_SLOTS, :], work[W_BEAR, :8], enc, te, bear,
                   mesh, r)


#: divergence check of a state for lane drivers: ``check(u, status, sample) -> code``
check = _check


@njit(cache=True, error_model='numpy', _nrt=False)
def _advance(u, first_sample, fs, n_sub, n_samples, method, km, prof, dsolve, enc, te, bear,
             mesh, status, work, resume):
    """Record ``n_samples`` output rows and integrate ``u`` in place from sample to sample.

    The rows go to the four topic arrays of :func:`_record` (``enc (n, 3)``, ``te (n, 2)``,
    ``bear (n, 12)``, ``mesh (n, 2 n_slots + 2)``, C-contiguous: the blocks' data as they are).
    Sample ``i`` of the stream is the state at ``t = i / fs`` [s]; row ``r`` is
    stream sample ``first_sample + r``, and on return ``u`` holds the state of sample
    ``first_sample + n_samples``. ``n_sub`` steps of ``h = 1 / (fs n_sub)`` of integrator
    ``method`` lie between samples. Stops at the first sample whose state fails :func:`_check`
    (status[0] != 0); rows from that one on are left untouched. ``work`` is caller-allocated
    scratch, shape :func:`work_shape` (no allocation inside: compiled without the Numba
    runtime). With ``resume`` true, ``work`` is the scratch a previous call left at this very
    state (``u`` its final state) and is used as it is instead of :func:`begin`: the step then
    continues exactly as within one block (Verlet carries its ``a_n`` and cage-angle reference
    there, which :func:`begin` would recompute differently).
    """
    h = 1.0 / (fs * n_sub)
    status[0] = ST_OK
    if not resume:
        begin_separate(first_sample / fs, u, km, prof, work)
    for r in range(n_samples):
        sample = first_sample + r
        if _check(u, status, r) != ST_OK:
            return
        # the forces of the last evaluation belong to this very state
        bad = record(u, km, work, enc, te, bear, mesh, r)
        if bad >= 0:
            status[0] = ST_NONFINITE
            status[1] = r
            status[2] = -1 - bad
            return
        for j in range(n_sub):
            step(method, (sample + j / n_sub) / fs, h, u, km, prof, dsolve, work)
    t_end = (first_sample + n_samples) / fs
    if _check(u, status, n_samples) != ST_OK:
        return
    th, w, _ = input_kinematics(t_end, prof)
    u[md.PRESCRIBED_DOF] = th
    u[md.N_DOF + md.PRESCRIBED_DOF] = w


def work_shape(n_slots: int, n_balls: int) -> tuple[int, int]:
    """Shape of the scratch array of :func:`begin`, :func:`step`, :func:`_advance`."""
    return (N_WORK_ROWS, max(md.N_STATE, 2 * n_slots + 2, aux_size(n_balls)))


# --------------------------------------------------------------------------------------------
# public wrappers: validate, allocate, return typed results
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class AdvanceResult:
    """Outcome of :func:`advance`.

    Attributes
    ----------
    state : ndarray, shape (38,)
        State after the last good sample (the input state if the first one failed).
    encoders, transmission_error, bearing_forces, mesh_forces : ndarray
        The rows of every sample (columns as in :func:`_record`); on failure only the rows
        before ``failed_row`` hold data.
    status : int
        ``ST_OK`` or the divergence code (``ST_*``).
    failed_row : int
        Row of the failing sample (``n_samples`` if only the final state failed).
    failed_index : int
        State index (0..37) that failed, or ``-1 - column`` of a non-finite output column.
    work : ndarray
        The kernels' scratch at ``state`` (forces, du/dt, cage-angle reference): pass it as
        ``advance(..., work=)`` with that state to continue exactly as one long block. Only
        meaningful when :attr:`ok`.
    """

    state: np.ndarray
    encoders: np.ndarray
    transmission_error: np.ndarray
    bearing_forces: np.ndarray
    mesh_forces: np.ndarray
    status: int
    failed_row: int
    failed_index: int
    work: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        """Whether every sample was good."""
        return self.status == ST_OK


def integrator_code(name: str) -> int:
    """Kernel method code of an integrator name (one of :data:`INTEGRATORS`)."""
    if name not in INTEGRATORS:
        raise ValueError(f'integrator must be one of {", ".join(INTEGRATORS)}, got {name!r}')
    return INTEGRATORS.index(name)


def advance(model: md.SimModel, state: np.ndarray, first_sample: int, n_samples: int,
            profile: md.OperatingProfile, *, sample_rate_hz: float, substeps: int,
            integrator: str, work: np.ndarray | None = None,
            kernels=None) -> AdvanceResult:
    """Integrate ``n_samples`` output samples of the 19-dof model from ``state``.

    Parameters
    ----------
    model : SimModel
        The packed model (:func:`gear_sim.dynamics.model.build_model`).
    state : ndarray, shape (38,)
        State ``(q, dq/dt)`` of stream sample ``first_sample``; not modified.
    first_sample : int
        Stream index of the first row (its time is ``first_sample / sample_rate_hz``).
    n_samples : int
        Rows to record (at least 1).
    profile : OperatingProfile
        Prescribed input speed and load torque.
    sample_rate_hz : float
        Output sample rate [Hz].
    substeps : int
        Integration steps per output sample (at least 1).
    integrator : str
        One of :data:`INTEGRATORS`.
    work : ndarray, optional
        ``AdvanceResult.work`` of the call that ended at ``state`` with the same model,
        profile, rate, sub-steps and integrator: the integration continues exactly (blocks join
        bit-identically for every integrator). Not modified. Without it the step starts afresh
        from ``state`` (:func:`begin`).
    kernels : optional
        Entry points of :mod:`gear_sim.dynamics._aot` (its ``AotKernels`` or ``JIT``) that run
        the block kernel; default: :func:`_advance` itself (JIT).

    Raises
    ------
    ValueError
        For a state of the wrong shape or non-finite, a bad count, rate or integrator.
    """
    method = integrator_code(integrator)
    u = np.array(state, dtype=np.float64)
    if u.shape != (md.N_STATE,) or not np.all(np.isfinite(u)):
        raise ValueError(f'state must be {md.N_STATE} finite values.')
    n = int(n_samples)
    if n < 1 or int(first_sample) < 0:
        raise ValueError('n_samples must be at least 1 and first_sample non-negative.')
    fs = float(sample_rate_hz)
    n_sub = int(substeps)
    if not (math.isfinite(fs) and fs > 0.0) or n_sub < 1:
        raise ValueError('sample_rate_hz must be positive and substeps at least 1.')
    if not isinstance(profile, md.OperatingProfile):
        raise ValueError('profile must be an OperatingProfile.')
    prof = md.OperatingProfile(*(float(v) for v in profile))
    h = 1.0 / (fs * n_sub)
    enc = np.empty((n, O_LTE - O_TH1))
    te = np.empty((n, O_BEAR - O_LTE))
    bear = np.empty((n, O_MESH - O_BEAR))
    mesh = np.empty((n, n_outputs(model.n_slots) - O_MESH))
    status = np.zeros(3, dtype=np.int64)
    shape = work_shape(model.n_slots, int(model.par[md.P_NB]))
    resume = work is not None
    if resume:
        work = np.array(work, dtype=np.float64)
        if work.shape != shape:
            raise ValueError(f'work must have the shape {shape}, got {work.shape}.')
    else:
        work = np.zeros(shape)
    start = u.copy()
    block = _advance if kernels is None else kernels.advance
    block(u, int(first_sample), fs, n_sub, n, method, model.kernel, prof,
          model.damping_solve(h, integrator), enc, te, bear, mesh, status, work, resume)
    code, row, idx = (int(v) for v in status)
    return AdvanceResult(state=u if code == ST_OK else start, encoders=enc,
                         transmission_error=te, bearing_forces=bear, mesh_forces=mesh,
                         status=code, failed_row=row, failed_index=idx,
                         work=work if code == ST_OK else None)


#: mesh phases over one pitch at which :func:`force_stiffness` averages the Jacobian
STIFFNESS_PHASES = 4
#: relative size below which :func:`force_stiffness` drops an entry as rounding
STIFFNESS_NOISE = 1e-6


def force_stiffness(model: md.SimModel, t_s: float, u: np.ndarray, profile: md.OperatingProfile,
                    *, n_phases: int = STIFFNESS_PHASES, kernels=None) -> np.ndarray:
    """``K = -dF/dq`` (19, 19) [SI] of every force at state ``u``, averaged over mesh phases.

    Central differences (1e-9 m, 1e-8 rad) of ``M du/dt`` over the 18 free dofs at the
    velocities of ``u``, at ``n_phases`` rigid rotations of both shafts by fractions of one
    pitch (the profile's steady input speed sets the time of each, so the prescribed dof
    follows), symmetrised, entries under :data:`STIFFNESS_NOISE` dropped; the prescribed row
    and column are zero. The stiffness of the
    ``verlet_mm`` modified mass (:func:`gear_sim.dynamics.model.modified_mass_solve`): the
    mesh stiffness varies over a pitch, and its mean is what the mesh modes see. ``kernels``:
    as for :func:`rhs`.
    """
    z1, z2 = model.geo[G_Z1], model.geo[G_Z2]
    pitch = 2.0 * math.pi / z1
    speed = float(profile.speed_start_rad_s)
    m = model.par[md.P_MASS:md.P_MASS + md.N_DOF]
    free = [j for j in range(md.N_DOF) if j != md.PRESCRIBED_DOF]
    k = np.zeros((md.N_DOF, md.N_DOF))
    for p in range(int(n_phases)):
        phi = pitch * p / n_phases
        base = np.array(u, dtype=np.float64)
        for i in md.SHAFT_1_ANGLES:
            base[i] += phi
        for i in md.SHAFT_2_ANGLES:
            base[i] -= z1 / z2 * phi
        t = float(t_s) + (phi / speed if speed != 0.0 else 0.0)
        for j in free:
            d = 1e-8 if j in md.ANGLE_DOFS else 1e-9
            up = base.copy()
            up[j] += d
            um = base.copy()
            um[j] -= d
            fp = rhs(model, t, up, profile, kernels=kernels)[md.N_DOF:] * m
            fm = rhs(model, t, um, profile, kernels=kernels)[md.N_DOF:] * m
            k[:, j] -= (fp - fm) / (2.0 * d * n_phases)
    k[md.PRESCRIBED_DOF, :] = 0.0
    k[:, md.PRESCRIBED_DOF] = 0.0
    k = 0.5 * (k + k.T)
    # entries below STIFFNESS_NOISE of the geometric mean of their diagonal are the
    # differences' rounding (exact zeros of dofs nothing couples), not stiffness
    d = np.sqrt(np.abs(np.diag(k)))
    k[np.abs(k) <= STIFFNESS_NOISE * np.outer(d, d)] = 0.0
    return k


def rhs(model: md.SimModel, t_s: float, u: np.ndarray, profile: md.OperatingProfile, *,
        kernels=None, step_s: float = 0.0) -> np.ndarray:
    """Python-callable du/dt (for scipy solvers and tests); ``u`` is not modified.

    ``kernels``: entry points of :mod:`gear_sim.dynamics._aot` to run it on (default: the JIT
    :func:`_rhs`). ``step_s`` [s] > 0: the mesh read as a step of that length reads it within
    :func:`step` (``simulation.mesh_antialias``; JIT only); 0 reads the point values, as
    the start of a run (:func:`begin`) does.
    """
    uu = np.array(u, dtype=np.float64)
    du = np.empty_like(uu)
    if step_s > 0.0:
        if kernels is not None:
            raise ValueError('rhs with step_s > 0 runs on the JIT kernels only.')
        _rhs_step(float(t_s), uu, du, model.kernel, profile, float(step_s))
        return du
    (_rhs if kernels is None else kernels.rhs)(float(t_s), uu, du, model.kernel, profile)
    return du


def mesh_and_bearing_forces(model: md.SimModel, t_s: float, u: np.ndarray,
                            profile: md.OperatingProfile) -> tuple[np.ndarray, np.ndarray]:
    """Slot forces (2 n_slots) [N] and bearing forces on the nodes (8) [N] of a state."""
    km = model.kernel
    aux = np.empty(aux_size(int(model.par[md.P_NB])))
    _prepare_aux(model.par, aux)
    slots = np.zeros(2 * model.n_slots + 2)
    bear_f = np.empty(8)
    _deriv_py(float(t_s), np.array(u, dtype=np.float64), np.empty(md.N_STATE), km, profile,
              np.empty(6), slots, bear_f, aux)
    return slots[:2 * model.n_slots], bear_f


@njit(cache=True, error_model='numpy')
def _deriv_py(t, u, du, km, prof, gear_f, slots, bear_f, aux):
    _deriv(t, u, du, km, prof, gear_f, slots, bear_f, aux, CAGE_DIRECT, True)
