"""Right-hand side of eq. 1 and the fixed-step Bogacki-Shampine (ODE3) integrator, in Numba.

RHS contract: ``_rhs(t, u, du, par, prof, geo, <tables>, <index errors>, gear_f, slots)`` with
``u = (q, dq/dt)`` of length 38 (dof order of :mod:`gear_sim.model`), ``du`` written in place;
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
from numba import njit

from gear_sim import model as md
from gear_sim.bearings import _bearing_force, _rotate_small
from gear_sim.mesh_forces import (G_COSW, G_NSLOT, G_RB1, G_RB2, G_SINW, G_Z1, G_Z2,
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
def _link(u, f, i, j, k, c):
    n = md.N_DOF
    force = k * (u[i] - u[j]) + c * (u[n + i] - u[n + j])
    f[i] -= force
    f[j] += force


@njit(cache=True, inline='always', error_model='numpy')
def _forces(t, u, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots, f,
            bear_f):
    """Generalised forces f (19) of eq. 1 and the bearing forces on the nodes bear_f (8)."""
    n = md.N_DOF
    for i in range(n):
        f[i] = 0.0
    kb = par[md.P_KB]
    cb = par[md.P_CB]
    kt = par[md.P_KT]
    ct = par[md.P_CT]
    # shafts: bearing - gear - bearing, x and y bending, torsion
    for g, b in ((3, 0), (3, 6), (12, 9), (12, 15)):
        _link(u, f, b, g, kb, cb)
        _link(u, f, b + 1, g + 1, kb, cb)
        _link(u, f, b + 2, g + 2, kt, ct)
    _link(u, f, md.COUPLED_DOF, md.OUTPUT_DOF, par[md.P_KC], par[md.P_CC])
    # bearings (balls at the cage angle of the node's own rotation)
    n_b = int(par[md.P_NB])
    kappa = par[md.P_CAGE]
    c_ref1 = math.cos(kappa * u[2])
    s_ref1 = math.sin(kappa * u[2])
    c_ref2 = math.cos(kappa * u[17])
    s_ref2 = math.sin(kappa * u[17])
    for ib in range(4):
        b = 0 if ib == 0 else (6 if ib == 1 else (9 if ib == 2 else 15))
        if ib < 2:
            cc, sc = _rotate_small(c_ref1, s_ref1, kappa * (u[b + 2] - u[2]))
        else:
            cc, sc = _rotate_small(c_ref2, s_ref2, kappa * (u[b + 2] - u[17]))
        fx, fy = _bearing_force(u[b], u[b + 1], u[n + b], u[n + b + 1], cc, sc, par[md.P_KH],
                                par[md.P_CLR], n_b, par[md.P_CH], par[md.P_COSS],
                                par[md.P_SINS])
        bear_f[2 * ib] = fx
        bear_f[2 * ib + 1] = fy
        f[b] += fx
        f[b + 1] += fy
    # mesh
    torque = _load_torque(t, prof)
    _mesh_forces(u[3], u[4], u[5], u[n + 3], u[n + 4], u[n + 5], u[12], u[13], u[14],
                 u[n + 12], u[n + 13], u[n + 14],
                 torque, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots)
    for i in range(3):
        f[3 + i] += gear_f[i]
        f[12 + i] += gear_f[3 + i]
    # load torque opposes the output's rotation, which is opposite to gear 1's (sign s)
    f[md.OUTPUT_DOF] += par[md.P_S] * torque


# _nrt=False: the RHS allocates nothing (every array comes from the caller), and without the
# Numba runtime it skips the reference-count updates of its 15 array arguments that the
# inlined force kernels otherwise cost on every call (measured: 0.80 -> 0.59 us per RHS).
@njit(cache=True, error_model='numpy', _nrt=False)
def _rhs(t, u, du, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots, f,
         bear_f):
    """du/dt of eq. 1 with the prescribed input dof; u is read with that dof replaced."""
    n = md.N_DOF
    th, w, acc = _input_kinematics(t, prof)
    u[md.PRESCRIBED_DOF] = th
    u[n + md.PRESCRIBED_DOF] = w
    _forces(t, u, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots, f,
            bear_f)
    for i in range(n):
        du[i] = u[n + i]
        du[n + i] = f[i] / par[md.P_MASS + i]
    du[md.PRESCRIBED_DOF] = w
    du[n + md.PRESCRIBED_DOF] = acc


@njit(cache=True, inline='always', error_model='numpy')
def _record(u, par, geo, gear_f, slots, bear_f, out, r):
    """One output row (see the O_* columns) from a state and the forces evaluated on it."""
    th1 = u[5]
    th2 = u[14]
    out[r, O_TH1] = th1
    out[r, O_TH2] = th2
    out[r, O_THOUT] = u[md.OUTPUT_DOF]
    # eq. 5 with each gear's angle counted in its own direction of rotation
    out[r, O_LTE] = th1 + geo[G_Z2] / geo[G_Z1] * th2
    out[r, O_LTE_LOA] = geo[G_RB1] * th1 + geo[G_RB2] * th2
    nx = geo[G_SINW]
    ny = par[md.P_S] * geo[G_COSW]
    for ib in range(4):
        hx = -bear_f[2 * ib]
        hy = -bear_f[2 * ib + 1]
        out[r, O_BEAR + 3 * ib] = hx
        out[r, O_BEAR + 3 * ib + 1] = hy
        out[r, O_BEAR + 3 * ib + 2] = hx * nx + hy * ny
    n_slots = int(geo[G_NSLOT])
    for i in range(2 * n_slots):
        out[r, O_MESH + i] = slots[i]
    angle, total = pressure_angle(gear_f[3], gear_f[4])
    out[r, O_MESH + 2 * n_slots] = angle
    out[r, O_MESH + 2 * n_slots + 1] = total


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
             ang_tab, e1, e2, out, status, work):
    """Record ``n_samples`` output rows and integrate ``u`` in place from sample to sample.

    Sample ``i`` of the stream is the state at ``t = i / fs`` [s]; row ``r`` of ``out`` is
    stream sample ``first_sample + r``, and on return ``u`` holds the state of sample
    ``first_sample + n_samples``. ``n_sub`` ODE3 steps of ``h = 1 / (fs n_sub)`` lie between
    samples. Stops at the first sample whose state fails :func:`_check` (status[0] != 0);
    rows from that one on are left untouched. ``work`` is caller-allocated scratch, shape
    :func:`work_shape` (no allocation inside: compiled without the Numba runtime).
    """
    n = u.shape[0]
    gear_f = work[0, :6]
    slots = work[1, :]
    f = work[2, :md.N_DOF]
    bear_f = work[3, :8]
    k1 = work[4, :n]
    k2 = work[5, :n]
    k3 = work[6, :n]
    y = work[7, :n]
    h = 1.0 / (fs * n_sub)
    status[0] = ST_OK
    t0 = first_sample / fs
    _rhs(t0, u, k1, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2, gear_f, slots, f,
         bear_f)
    for r in range(n_samples):
        sample = first_sample + r
        if _check(u, status, r) != ST_OK:
            return
        # the forces of the last evaluation (FSAL) belong to this very state
        _record(u, par, geo, gear_f, slots, bear_f, out, r)
        for i in range(out.shape[1]):
            if not math.isfinite(out[r, i]):
                status[0] = ST_NONFINITE
                status[1] = r
                status[2] = -1 - i
                return
        for j in range(n_sub):
            ts = (sample + j / n_sub) / fs
            for i in range(n):
                y[i] = u[i] + 0.5 * h * k1[i]
            _rhs(ts + 0.5 * h, y, k2, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2,
                 gear_f, slots, f, bear_f)
            for i in range(n):
                y[i] = u[i] + 0.75 * h * k2[i]
            _rhs(ts + 0.75 * h, y, k3, par, prof, geo, torques, k_tab, gap_tab, ang_tab, e1, e2,
                 gear_f, slots, f, bear_f)
            for i in range(n):
                u[i] += h * (2.0 / 9.0 * k1[i] + 1.0 / 3.0 * k2[i] + 4.0 / 9.0 * k3[i])
            # FSAL: the derivative at the new point is the next step's first stage
            _rhs((sample + (j + 1) / n_sub) / fs, u, k1, par, prof, geo, torques, k_tab, gap_tab,
                 ang_tab, e1, e2, gear_f,
                 slots, f, bear_f)
    t_end = (first_sample + n_samples) / fs
    if _check(u, status, n_samples) != ST_OK:
        return
    th, w, _ = _input_kinematics(t_end, prof)
    u[md.PRESCRIBED_DOF] = th
    u[md.N_DOF + md.PRESCRIBED_DOF] = w


def work_shape(n_slots: int) -> tuple[int, int]:
    """Shape of the scratch array of :func:`_advance`."""
    return (8, max(md.N_STATE, 2 * n_slots + 2))


def rhs(model: md.SimModel, t_s: float, u: np.ndarray, prof: np.ndarray) -> np.ndarray:
    """Python-callable du/dt (for scipy solvers and tests); ``u`` is not modified."""
    uu = np.array(u, dtype=np.float64)
    du = np.empty_like(uu)
    _rhs(float(t_s), uu, du, model.par, prof, *model.kernel_args(), np.empty(6),
         np.empty(2 * model.n_slots + 2), np.empty(md.N_DOF), np.empty(8))
    return du
