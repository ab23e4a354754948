"""Right-hand side of eq. 1 and the fixed-step Bogacki-Shampine (ODE3) integrator, in Numba.

RHS contract: ``_rhs(t, u, du, par, prof, geo, <tables>, <index errors>, gear_f, slots)`` with
``u = (q, dq/dt)`` of length 38 (dof order of :mod:`gear_sim.dynamics.model`), ``du`` written in
place;
``gear_f`` (6) and ``slots`` (2 n_slots + 2) are scratch arrays for the mesh kernel.
The prescribed input angle (dof 2) and the load torque follow smooth ramps described by ``prof``
(:func:`_input_kinematics`, :func:`_load_torque`); the RHS takes the prescribed dof from them,
whatever ``u`` holds there.

ODE3 is the Bogacki-Shampine pair used as a fixed-step method (Bogacki & Shampine, Appl. Math.
Lett. 2 (1989) 321; the paper's Simulink solver "ode3"): third order, three new evaluations per
step thanks to first-same-as-last.
"""
from __future__ import annotations

import math

import numpy as np
from numba import literal_unroll, njit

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


# Divergence codes returned by _advance in status[0].
ST_OK, ST_NONFINITE, ST_DISPLACEMENT, ST_TWIST, ST_VELOCITY = range(5)
MAX_DISPLACEMENT_M = 1e-3      # 130 times the bearing clearance: nothing physical goes there
MAX_TWIST_RAD = 0.2            # elastic twist of a shaft segment or coupling
MAX_SPEED_M_S = 50.0           # translational speed of a node


@njit(cache=True, inline='always', error_model='numpy')
def _smooth_step(x):
    """C1 ramp 3x^2 - 2x^3 on [0, 1], its integral and its derivative."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, x - 0.5, 0.0
    return x * x * (3.0 - 2.0 * x), x * x * x * (1.0 - 0.5 * x), 6.0 * x * (1.0 - x)


@njit(cache=True, inline='always', error_model='numpy')
def _input_kinematics(t, prof):
    """Prescribed input angle [rad], speed [rad/s] and acceleration [rad/s^2] at time t [s]."""
    dur = prof[md.R_SP_DUR]
    tau = t - prof[md.R_SP_T0]
    dw = prof[md.R_SP_W1] - prof[md.R_SP_W0]
    step, integral, slope = _smooth_step(tau / dur)
    theta = prof[md.R_SP_TH0] + prof[md.R_SP_W0] * tau + dw * dur * integral
    return theta, prof[md.R_SP_W0] + dw * step, dw * slope / dur


@njit(cache=True, inline='always', error_model='numpy')
def _load_torque(t, prof):
    """Load torque magnitude [N m] at time t [s] (smooth ramp)."""
    step, _, _ = _smooth_step((t - prof[md.R_TQ_T0]) / prof[md.R_TQ_DUR])
    return prof[md.R_TQ_0] + (prof[md.R_TQ_1] - prof[md.R_TQ_0]) * step


@njit(cache=True, inline='always', error_model='numpy')
def _forces(t, u, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots,
            bear_f, aux, direct):
    """Generalised forces (19-tuple) of eq. 1; the bearing forces on the nodes go to bear_f (8).

    ``aux`` is the scratch of :func:`_prepare_aux`. Its cage part holds a reference
    ``(theta_1b1, cos, sin, theta_2b2, cos, sin)`` of the two shafts' cage angles: with
    ``direct`` the cosines and sines are computed by the library and stored there, otherwise
    they are rotated from it by the small difference of angle
    (:func:`gear_sim.dynamics.bearings._rotate_small`; the stages of a step lie within a step of
    the
    reference, computed directly at each output sample).

    Written with scalar locals: every state component is read once before anything is stored
    (no array of the caller can then alias a later load) and the forces are summed in
    registers.
    """
    n = md.N_DOF
    q0, q1, q2, q3, q4, q5 = u[0], u[1], u[2], u[3], u[4], u[5]
    q6, q7, q8, q9, q10, q11 = u[6], u[7], u[8], u[9], u[10], u[11]
    q12, q13, q14, q15, q16, q17, q18 = u[12], u[13], u[14], u[15], u[16], u[17], u[18]
    v0, v1, v2, v3, v4, v5 = u[n], u[n + 1], u[n + 2], u[n + 3], u[n + 4], u[n + 5]
    v6, v7, v8, v9, v10 = u[n + 6], u[n + 7], u[n + 8], u[n + 9], u[n + 10]
    v11, v12, v13, v14 = u[n + 11], u[n + 12], u[n + 13], u[n + 14]
    v15, v16, v17, v18 = u[n + 15], u[n + 16], u[n + 17], u[n + 18]
    kb = par[md.P_KB]
    cb = par[md.P_CB]
    kt = par[md.P_KT]
    ct = par[md.P_CT]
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
    lc = par[md.P_KC] * (q17 - q18) + par[md.P_CC] * (v17 - v18)
    # mesh (first: its long chain of dependent square roots and divisions then overlaps the
    # independent bearing work that follows)
    torque = _load_torque(t, prof)
    _mesh_forces(q3, q4, q5, v3, v4, v5, q12, q13, q14, v12, v13, v14,
                 torque, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots)
    # bearings: balls at the cage angle of the node's own rotation (one sine/cosine per shaft)
    kappa = par[md.P_CAGE]
    if direct:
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
    c_b, s_b = _rotate_small(c_a, s_a, kappa * (q8 - q2))
    n_b = int(par[md.P_NB])
    c_c, s_c = _rotate_small(c_d, s_d, kappa * (q11 - q17))
    fx0, fy0, fx6, fy6, fx9, fy9, fx15, fy15 = _bearing_forces4(
        q0, q1, c_a, s_a, q6, q7, c_b, s_b, q9, q10, c_c, s_c, q15, q16, c_d, s_d,
        par[md.P_KH], par[md.P_CLR], n_b, aux[A_BALL:A_BALL + n_b],
        aux[A_BALL + n_b:A_BALL + 2 * n_b])
    ch = par[md.P_CH]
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
def _deriv(t, u, du, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots,
           bear_f, aux, direct):
    """du/dt of eq. 1 (see :func:`_rhs`).

    ``aux`` comes from :func:`_prepare_aux`; ``direct`` is as in :func:`_forces`.
    """
    n = md.N_DOF
    th, w, acc = _input_kinematics(t, prof)
    u[md.PRESCRIBED_DOF] = th
    u[n + md.PRESCRIBED_DOF] = w
    f = _forces(t, u, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots,
                bear_f, aux, direct)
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
A_BALL = A_CAGE + 6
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
def _rhs(t, u, du, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots, f,
         bear_f):
    """du/dt of eq. 1 with the prescribed input dof; u is read with that dof replaced.

    The entry for tests, the equilibrium solve and scipy (``f``, 19, is unused scratch, kept
    for the callers); :func:`_advance` runs the same :func:`_deriv` with its auxiliary vector
    prepared once per block.
    """
    aux = np.empty(A_BALL + 2 * int(par[md.P_NB]))
    _prepare_aux(par, aux)
    _deriv(t, u, du, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots,
           bear_f, aux, True)


@njit(cache=True, inline='always', error_model='numpy')
def _record(u, par, geo, gear_f, slots, bear_f, enc, te, bear, mesh, r):
    """Row ``r`` of the four topic arrays from a state and the forces evaluated on it.

    Columns: ``enc`` (theta_1, theta_2, theta_out), ``te`` (lte, lte_loa), ``bear`` (x, y, loa of
    the force on each housing), ``mesh`` (drive slots, back slots, pressure angle, total); their
    concatenation is the O_* layout. Returns the first non-finite column of that layout, or -1.
    """
    th1 = u[5]
    th2 = u[14]
    enc[r, 0] = th1
    enc[r, 1] = th2
    enc[r, 2] = u[md.OUTPUT_DOF]
    # eq. 5 with each gear's angle counted in its own direction of rotation
    te[r, 0] = th1 + geo[G_Z2] / geo[G_Z1] * th2
    te[r, 1] = geo[G_RB1] * th1 + geo[G_RB2] * th2
    nx = geo[G_SINW]
    ny = par[md.P_S] * geo[G_COSW]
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
    for i in range(n - 1):
        if i % 3 != 2:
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
    for i, j in ((2, 5), (8, 5), (11, 14), (17, 14), (18, 17)):
        if abs(u[i] - u[j]) > MAX_TWIST_RAD:
            status[0] = ST_TWIST
            status[1] = sample
            status[2] = i
            return ST_TWIST
    return ST_OK


@njit(cache=True, error_model='numpy', _nrt=False)
def _advance(u, first_sample, fs, n_sub, n_samples, par, prof, geo, torques, k_tab, gap_tab,
             ang_tab, e1, e2, enc, te, bear, mesh, status, work):
    """Record ``n_samples`` output rows and integrate ``u`` in place from sample to sample.

    The rows go to the four topic arrays of :func:`_record` (``enc (n, 3)``, ``te (n, 2)``,
    ``bear (n, 12)``, ``mesh (n, 2 n_slots + 2)``, C-contiguous: the blocks' data as they are).
    Sample ``i`` of the stream is the state at ``t = i / fs`` [s]; row ``r`` is
    stream sample ``first_sample + r``, and on return ``u`` holds the state of sample
    ``first_sample + n_samples``. ``n_sub`` ODE3 steps of ``h = 1 / (fs n_sub)`` lie between
    samples. Stops at the first sample whose state fails :func:`_check` (status[0] != 0);
    rows from that one on are left untouched. ``work`` is caller-allocated scratch, shape
    :func:`work_shape` (no allocation inside: compiled without the Numba runtime).
    """
    n = u.shape[0]
    gear_f = work[0, :6]
    slots = work[1, :]
    bear_f = work[3, :8]
    k1 = work[4, :n]
    k2 = work[5, :n]
    k3 = work[6, :n]
    y = work[7, :n]
    aux = work[8, :A_BALL + 2 * int(par[md.P_NB])]
    _prepare_aux(par, aux)
    h = 1.0 / (fs * n_sub)
    status[0] = ST_OK
    t0 = first_sample / fs
    _deriv(t0, u, k1, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots,
           bear_f, aux, True)
    for r in range(n_samples):
        sample = first_sample + r
        if _check(u, status, r) != ST_OK:
            return
        # the forces of the last evaluation (FSAL) belong to this very state
        bad = _record(u, par, geo, gear_f, slots, bear_f, enc, te, bear, mesh, r)
        if bad >= 0:
            status[0] = ST_NONFINITE
            status[1] = r
            status[2] = -1 - bad
            return
        for j in range(n_sub):
            ts = (sample + j / n_sub) / fs
            # the three new stages of a step in one loop around one inlined RHS (no call with
            # a hundred scalar arguments per evaluation); the last is the FSAL evaluation at
            # the new point, the next step's first stage, with its cage angles computed
            # directly (the reference of the next step's stages)
            for stage in range(3):
                if stage == 0:
                    for i in range(n):
                        y[i] = u[i] + 0.5 * h * k1[i]
                    tt = ts + 0.5 * h
                    src = y
                    dst = k2
                elif stage == 1:
                    for i in range(n):
                        y[i] = u[i] + 0.75 * h * k2[i]
                    tt = ts + 0.75 * h
                    src = y
                    dst = k3
                else:
                    for i in range(n):
                        u[i] += h * (2.0 / 9.0 * k1[i] + 1.0 / 3.0 * k2[i] + 4.0 / 9.0 * k3[i])
                    tt = (sample + (j + 1) / n_sub) / fs
                    src = u
                    dst = k1
                _deriv(tt, src, dst, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2,
                       gear_f, slots, bear_f, aux, stage == 2)
    t_end = (first_sample + n_samples) / fs
    if _check(u, status, n_samples) != ST_OK:
        return
    th, w, _ = _input_kinematics(t_end, prof)
    u[md.PRESCRIBED_DOF] = th
    u[md.N_DOF + md.PRESCRIBED_DOF] = w


def work_shape(n_slots: int, n_balls: int = 40) -> tuple[int, int]:
    """Shape of the scratch array of :func:`_advance` (``n_balls``: balls per bearing)."""
    return (9, max(md.N_STATE, 2 * n_slots + 2, aux_size(n_balls)))


def rhs(model: md.SimModel, t_s: float, u: np.ndarray, prof: np.ndarray) -> np.ndarray:
    """Python-callable du/dt (for scipy solvers and tests); ``u`` is not modified."""
    uu = np.array(u, dtype=np.float64)
    du = np.empty_like(uu)
    _rhs(float(t_s), uu, du, model.par, prof, *model.kernel_args(), np.empty(6),
         np.empty(2 * model.n_slots + 2), np.empty(md.N_DOF), np.empty(8))
    return du
