"""Lane-major ODE3 kernel of the lane batches: the lanes are the innermost loop of every phase.

:class:`gear_sim.dynamics.batched.BatchedStepper` advances its ``ode3`` lanes with
:func:`advance_ode3` (the Verlet methods keep the per-lane kernel
``batched._advance_lanes``). The state and everything the right-hand side computes lives in
lane-major scratch, one row per quantity with the lanes contiguous (``a[row * LW + lane]``,
flat arrays with the constant row length :data:`LW`, so that rows of one array are provably
disjoint), and each evaluation of eq. 1 runs as phases that each loop over the lanes
innermost:

1. the prescribed input and the load torque of each lane's profile
   (:func:`_lanes_kinematics`; ``integrator._smooth_step`` by selects);
2. the mesh (:func:`_mesh_lanes`): a short scalar pass per lane for what needs library
   trigonometry or a search (run-out centres and roll, the torque weights:
   :func:`_mesh_prepare`), the pair range (:func:`_mesh_range`), then the point reading of
   the contact forces with the lanes innermost (:func:`_mesh_head`, :func:`_mesh_pairs`:
   table reads become gathers, a ``continue`` of the single run a mask that adds exactly 0,
   :func:`_mesh_tail`). Lanes read with ``simulation.mesh_antialias: step_average`` and lanes
   with more than :data:`KMAX` pairs per side take the single run's
   :func:`gear_sim.dynamics.mesh_forces._mesh_forces` instead, lane by lane;
3. the cage angles (:func:`_lanes_cage`: the series of ``bearings._rotate_small`` for every
   lane, its library branch in a scalar pass when a lane needs it; the direct cosines and
   sines of the step's last stage lane by lane);
4. bearings, shaft links and du/dt (:func:`_lanes_rest`): every ball of every bearing over
   the lanes (a ball no lane touches is skipped; ``max(0, delta)`` by a select), the linear
   springs and dampers, the coupling and the load;
5. the ODE3 stage updates over dofs and lanes (:func:`_advance_ode3`).

Each lane performs the very floating-point operations of the single run in the same order
(no ``fastmath``; the masks only add zeros), so its results equal the single-run kernel's bit
for bit on the same machine (the tests require 1e-12 relative). The kernel is compiled with
Numba's ``noalias`` flag (:func:`gear_sim.dynamics._jit_cache.numba_options`): its array
arguments never overlap, which lets LLVM vectorise the lane loops (4 doubles per ``ymm``
register here; the gathers of the table reads are ``vgatherqpd``) without run-time checks.
Divergence is checked per lane between samples as in the single run; a lane that fails
stops with its own status, the vector phases go on computing it (its results are dropped)
and the others go on. The first derivative of a block (``integrator.begin_separate``) and
each sample's check and recording (``integrator.check``, ``integrator.record``) are the
single run's functions, lane by lane.
"""
from __future__ import annotations

import math

import numpy as np

from gear_sim.dynamics._jit_cache import njit
from gear_sim.dynamics import integrator as it
from gear_sim.dynamics import mesh_forces as mf
from gear_sim.dynamics import model as md
from gear_sim.dynamics.bearings import _rotate_small
from gear_sim.dynamics.mesh_forces import _cos_sin, _mesh_forces

N = md.N_DOF
PD = md.PRESCRIBED_DOF
#: lanes per kernel call: the row length of the lane-major scratch (a constant, so that rows
#: of one array are provably disjoint and the lane loops vectorise without alias checks)
LW = 64
#: tooth pairs per flank side the lane-major mesh handles (a lane with more: scalar mesh)
KMAX = 16
#: narrowest batch that :class:`gear_sim.dynamics.batched.BatchedStepper` runs on this kernel
#: (narrower: the per-lane kernel, faster there; docs/datasets.md, "Lane-major kernel")
MIN_LANES = 8

# rows of the float scratch mw (per lane)
(R_EX1, R_EY1, R_EX2, R_EY2, R_WT, R_QA0, R_QB0, R_SS0, R_SP0, R_QA1, R_QB1, R_SS1, R_SP1,
 R_CG, R_SG, R_CAL, R_SAL, R_CT, R_RT, R_RR, R_DVX, R_DVY, R_F2X, R_F2Y, R_FS0, R_FS1,
 R_TX0, R_TY0, R_TX1, R_TY1, R_AR0, R_AR1, R_ARATE0, R_ARATE1, R_FORCE, R_ANG, R_CA, R_SA,
 R_OKF, R_MARGIN) = range(40)
N_MW = 40
# rows of the int scratch mi
(I_IT, I_COUNT, I_K1, I_K2, I_SLOT, I_NLO, I_VEC, I_USE0, I_USE1, I_GOOD, I_K1F, I_K2F,
 I_SLF, I_OVER) = range(14)
N_MI = 14


@njit(cache=True, inline='always', error_model='numpy')
def _mesh_prepare(ln, src, torque, km, mw, mi):
    """One lane (scalar): run-out centres, run-out roll and its margin, torque weights.

    The same operations as the head of ``mesh_forces._mesh_forces`` (library trigonometry
    and the torque search stay scalar), into the lane's column of ``mw`` and ``mi``.
    """
    geo = km.geo
    torques = km.torques
    th1 = src[5 * LW + ln]
    th2 = src[14 * LW + ln]
    w1 = src[(N + 5) * LW + ln]
    w2 = src[(N + 14) * LW + ln]
    rb1 = geo[mf.G_RB1]
    rsum = rb1 + geo[mf.G_RB2]
    s = int(geo[mf.G_S])
    dpsi = geo[mf.G_DPSI]
    n_roll = int(geo[mf.G_NROLL])
    ex1 = 0.0
    ey1 = 0.0
    ex2 = 0.0
    ey2 = 0.0
    if geo[mf.G_E1] != 0.0:
        ex1 = geo[mf.G_E1] * math.cos(th1 + geo[mf.G_TE1])
        ey1 = geo[mf.G_E1] * math.sin(th1 + geo[mf.G_TE1])
    if geo[mf.G_E2] != 0.0:
        ex2 = geo[mf.G_E2] * math.cos(th2 + geo[mf.G_TE2])
        ey2 = geo[mf.G_E2] * math.sin(th2 + geo[mf.G_TE2])
    mw[R_EX1 * LW + ln] = ex1
    mw[R_EY1 * LW + ln] = ey1
    mw[R_EX2 * LW + ln] = ex2
    mw[R_EY2 * LW + ln] = ey2
    qa_d = 0.0
    qb_d = 0.0
    kd_d = 0.0
    sl_d = s * w1
    qa_b = 0.0
    qb_b = 0.0
    kd_b = 0.0
    sl_b = s * w1
    margin = 0.0
    if geo[mf.G_E1] != 0.0 or geo[mf.G_E2] != 0.0:
        ux = geo[mf.G_A] + ex2 - ex1
        uy = ey2 - ey1
        uvx = ey1 * w1 - ey2 * w2
        uvy = ex2 * w2 - ex1 * w1
        inv_de = 1.0 / math.sqrt(ux * ux + uy * uy)
        re = uy / ux
        re2 = re * re
        g_e = re * (1.0 - re2 * (1.0 / 3.0 - re2 * (0.2 - re2 * (1.0 / 7.0 - re2 / 9.0))))
        cal_e = rsum * inv_de
        sal_e = math.sqrt(1.0 - cal_e * cal_e)
        inv_sal = 1.0 / sal_e
        ye = sal_e * geo[mf.G_COSW] - cal_e * geo[mf.G_SINW]
        ye2 = ye * ye
        da_e = ye * (1.0 + ye2 * (1.0 / 6.0 + ye2 * (3.0 / 40.0 + ye2 * (5.0 / 112.0
                                                                       + ye2 * 35.0 / 1152.0))))
        dd_r = (ux * uvx + uy * uvy) * inv_de
        g_r = (ux * uvy - uy * uvx) * inv_de * inv_de
        da_r = cal_e * dd_r * inv_de * inv_sal
        inv_rb1 = 1.0 / rb1
        dl = (sal_e / inv_de - geo[mf.G_A] * geo[mf.G_SINW]) * inv_rb1
        dl_r = dd_r * inv_sal * inv_rb1
        p_max = max(abs(geo[mf.G_PSI0]), abs(geo[mf.G_PSI0] + (n_roll - 1) * dpsi))
        for side in range(2):
            ss = 1.0 if side == 0 else -1.0
            e1end = geo[mf.G_END1_DRIVE + 2 * side]
            inv_span = geo[mf.G_ISPAN_DRIVE + 2 * side]
            du = -s * g_e + ss * da_e
            du_r = -s * g_r + ss * da_r
            q_a = ss * dl * inv_span
            kd = ss * dl_r * inv_span
            q_b = du * (1.0 + q_a) - q_a * e1end
            sl = (s * w1 + du_r) * (1.0 + q_a) + kd * (du - e1end)
            margin = max(margin, abs(q_a) * p_max + abs(q_b))
            if side == 0:
                qa_d, qb_d, kd_d, sl_d = q_a, q_b, kd, sl
            else:
                qa_b, qb_b, kd_b, sl_b = q_a, q_b, kd, sl
    inv_dpsi = 1.0 / dpsi
    mw[R_QA0 * LW + ln] = qa_d
    mw[R_QB0 * LW + ln] = qb_d
    mw[R_SS0 * LW + ln] = sl_d * inv_dpsi
    mw[R_SP0 * LW + ln] = kd_d * inv_dpsi
    mw[R_QA1 * LW + ln] = qa_b
    mw[R_QB1 * LW + ln] = qb_b
    mw[R_SS1 * LW + ln] = sl_b * inv_dpsi
    mw[R_SP1 * LW + ln] = kd_b * inv_dpsi
    n_t = torques.shape[0]
    itq = 0
    wt = 0.0
    if n_t > 1:
        if torque <= torques[0]:
            itq = 0
            wt = 0.0
        elif torque >= torques[n_t - 1]:
            itq = n_t - 2
            wt = 1.0
        else:
            while torques[itq + 1] < torque:
                itq += 1
            wt = (torque - torques[itq]) / (torques[itq + 1] - torques[itq])
    mi[I_IT * LW + ln] = itq
    mw[R_WT * LW + ln] = wt
    mw[R_MARGIN * LW + ln] = margin


@njit(cache=True, inline='always', error_model='numpy')
def _mesh_range(nl, src, gt, mw, mi):
    """Lane-major: each lane's pair range and first tooth numbers; count of too-long ranges."""
    n_over = 0
    for ln in range(nl):
        th1 = src[5 * LW + ln]
        s = int(gt[mf.G_S * LW + ln])
        thp = gt[mf.G_THP * LW + ln]
        psi0 = gt[mf.G_PSI0 * LW + ln]
        n_roll = int(gt[mf.G_NROLL * LW + ln])
        psi_max = psi0 + (n_roll - 1) * gt[mf.G_DPSI * LW + ln]
        margin = mw[R_MARGIN * LW + ln]
        z1 = int(gt[mf.G_Z1 * LW + ln])
        z2 = int(gt[mf.G_Z2 * LW + ln])
        n_slots = int(gt[mf.G_NSLOT * LW + ln])
        s_th1 = s * th1
        fin = th1 - th1 == 0.0
        n_lo = int(math.ceil((s_th1 - psi_max - margin) / thp)) if fin else 0
        n_hi = int(math.floor((s_th1 - psi0 + margin) / thp)) if fin else -1
        count = n_hi - n_lo + 1
        over = (mi[I_VEC * LW + ln] != 0) & (count > KMAX)
        n_over += over
        mi[I_COUNT * LW + ln] = max(count, 0) if not over else 0
        mi[I_NLO * LW + ln] = n_lo
        m1 = float(-s * (n_lo - 1))
        mi[I_K1F * LW + ln] = int(m1 - z1 * math.floor(m1 / z1))
        m2 = float(s * (n_lo - 1))
        mi[I_K2F * LW + ln] = int(m2 - z2 * math.floor(m2 / z2))
        m3 = float(n_lo - 1)
        mi[I_SLF * LW + ln] = int(m3 - n_slots * math.floor(m3 / n_slots))
        mi[I_OVER * LW + ln] = over
    return n_over


@njit(cache=True, inline='always', error_model='numpy')
def _mesh_head(src, kin, gt, torques, k_tab, gap_tab, ang_tab, e1, e2, mw, mi, pf, ps, gf,
               work):
    """Lane-major: centre distance, working pressure angle, rigid approach and rate per side."""
    nl = work.shape[0]
    # head: centre distance, working pressure angle, rigid approach per side
    for ln in range(nl):
        ex1 = mw[R_EX1 * LW + ln]
        ey1 = mw[R_EY1 * LW + ln]
        ex2 = mw[R_EX2 * LW + ln]
        ey2 = mw[R_EY2 * LW + ln]
        x1 = src[3 * LW + ln]
        y1 = src[4 * LW + ln]
        th1 = src[5 * LW + ln]
        vx1 = src[(N + 3) * LW + ln]
        vy1 = src[(N + 4) * LW + ln]
        w1 = src[(N + 5) * LW + ln]
        x2 = src[12 * LW + ln]
        y2 = src[13 * LW + ln]
        th2 = src[14 * LW + ln]
        vx2 = src[(N + 12) * LW + ln]
        vy2 = src[(N + 13) * LW + ln]
        w2 = src[(N + 14) * LW + ln]
        rb1 = gt[mf.G_RB1 * LW + ln]
        rb2 = gt[mf.G_RB2 * LW + ln]
        rsum = rb1 + rb2
        dx = gt[mf.G_A * LW + ln] + x2 + ex2 - x1 - ex1
        dy = y2 + ey2 - y1 - ey1
        dvx = vx2 - ey2 * w2 - vx1 + ey1 * w1
        dvy = vy2 + ex2 * w2 - vy1 - ex1 * w1
        d = math.sqrt(dx * dx + dy * dy)
        ok = (d >= rsum) & (dx != 0.0) & (th1 - th1 == 0.0)
        cg = dx / d
        sg = dy / d
        r = dy / dx
        r2 = r * r
        gamma = r * (1.0 - r2 * (1.0 / 3.0 - r2 * (0.2 - r2 * (1.0 / 7.0 - r2 / 9.0))))
        cal = rsum / d
        sal = math.sqrt(1.0 - cal * cal)
        y = sal * gt[mf.G_COSW * LW + ln] - cal * gt[mf.G_SINW * LW + ln]
        y2_ = y * y
        dalpha = y * (1.0 + y2_ * (1.0 / 6.0 + y2_ * (3.0 / 40.0 + y2_ * (5.0 / 112.0
                                                                       + y2_ * 35.0 / 1152.0))))
        centre_term = -rsum * (sal / cal - dalpha - gt[mf.G_ALW * LW + ln]
                               - gt[mf.G_INVW * LW + ln])
        roll_term = rb1 * (th1 - gamma) + rb2 * (th2 - gamma)
        roll_rate = rb1 * w1 + rb2 * w2
        s = gt[mf.G_S * LW + ln]
        vec = int(mi[I_VEC * LW + ln] != 0) * int(ok)
        sigma = s
        tx = cg * sal - sg * sigma * cal
        ty = sg * sal + cg * sigma * cal
        a_rigid = centre_term + sigma * roll_term
        mw[(R_TX0 + 0) * LW + ln] = tx
        mw[(R_TY0 + 0) * LW + ln] = ty
        mw[(R_AR0 + 0) * LW + ln] = a_rigid
        mw[(R_ARATE0 + 0) * LW + ln] = dvx * (-tx) + dvy * (-ty) + sigma * roll_rate
        mi[(I_USE0 + 0) * LW + ln] = vec * int(a_rigid + gt[mf.G_EMAX * LW + ln]
                                              > gt[(mf.G_GMIN_DRIVE + 0) * LW + ln])
        sigma = -s
        tx = cg * sal - sg * sigma * cal
        ty = sg * sal + cg * sigma * cal
        a_rigid = centre_term + sigma * roll_term
        mw[(R_TX0 + 2) * LW + ln] = tx
        mw[(R_TY0 + 2) * LW + ln] = ty
        mw[(R_AR0 + 1) * LW + ln] = a_rigid
        mw[(R_ARATE0 + 1) * LW + ln] = dvx * (-tx) + dvy * (-ty) + sigma * roll_rate
        mi[(I_USE0 + 1) * LW + ln] = vec * int(a_rigid + gt[mf.G_EMAX * LW + ln]
                                              > gt[(mf.G_GMIN_DRIVE + 1) * LW + ln])
        mw[R_OKF * LW + ln] = 1.0 * int(ok)
        mw[R_F2X * LW + ln] = 0.0
        mw[R_F2Y * LW + ln] = 0.0
        mw[R_FS0 * LW + ln] = 0.0
        mw[R_FS1 * LW + ln] = 0.0


@njit(cache=True, inline='always', error_model='numpy')
def _mesh_pairs(src, kin, gt, torques, k_tab, gap_tab, ang_tab, e1, e2, mw, mi, pf, ps, gf,
                work):
    """Lane-major: the tooth pairs of both flank sides, pair by pair with the lanes innermost.

    Per pair the operations of the point reading in ``mesh_forces._mesh_forces`` (tooth and
    slot numbers stepped as there, table reads as gathers, ``continue`` as a mask: a masked
    pair adds exactly 0); the contact forces are stored per pair for the slots. Normal angles
    beyond the Taylor range of ``_cos_sin`` (0.3 rad) take its library branch in a scalar
    pass, only when a lane has one.
    """
    nl = work.shape[0]
    n_t = torques.shape[0]
    kmax = KMAX
    for side in range(2):
        n_k = 0
        for ln in range(nl):
            c = mi[I_COUNT * LW + ln] if mi[(I_USE0 + side) * LW + ln] != 0 else 0
            n_k = max(n_k, c)
            mi[I_K1 * LW + ln] = mi[I_K1F * LW + ln]
            mi[I_SLOT * LW + ln] = mi[I_SLF * LW + ln]
            k2 = mi[I_K2F * LW + ln]
            if side == 1:
                k2 += int(gt[mf.G_S * LW + ln])
                z2 = int(gt[mf.G_Z2 * LW + ln])
                k2 = k2 + z2 if k2 < 0 else (k2 - z2 if k2 >= z2 else k2)
            mi[I_K2 * LW + ln] = k2
        for kk in range(min(n_k, kmax)):
            n_big = 0
            for ln in range(nl):
                s = int(gt[mf.G_S * LW + ln])
                z1 = int(gt[mf.G_Z1 * LW + ln])
                z2 = int(gt[mf.G_Z2 * LW + ln])
                ns = int(gt[mf.G_NSLOT * LW + ln])
                k1 = mi[I_K1 * LW + ln] - s
                k1 = k1 + z1 if k1 < 0 else (k1 - z1 if k1 >= z1 else k1)
                k2 = mi[I_K2 * LW + ln] + s
                k2 = k2 + z2 if k2 < 0 else (k2 - z2 if k2 >= z2 else k2)
                slot = mi[I_SLOT * LW + ln] + 1
                slot = 0 if slot == ns else slot
                use = (mi[(I_USE0 + side) * LW + ln] != 0) & (kk < mi[I_COUNT * LW + ln])
                if use:
                    mi[I_K1 * LW + ln] = k1
                    mi[I_K2 * LW + ln] = k2
                    mi[I_SLOT * LW + ln] = slot
                ps[(side * KMAX + kk) * LW + ln] = slot
                n = mi[I_NLO * LW + ln] + kk
                thp = gt[mf.G_THP * LW + ln]
                p_n = s * src[5 * LW + ln] - n * thp
                psi = p_n + (p_n * mw[(R_QA0 + 4 * side) * LW + ln]
                             + mw[(R_QB0 + 4 * side) * LW + ln])
                xr = (psi - gt[mf.G_PSI0 * LW + ln]) * (1.0 / gt[mf.G_DPSI * LW + ln])
                n_roll = int(gt[mf.G_NROLL * LW + ln])
                inr = (xr >= 0.0) & (xr < n_roll - 1)
                ir = int(xr) if inr else 0
                g0 = gap_tab[side, ir]
                g1 = gap_tab[side, ir + 1]
                fin = math.isfinite(g0) & math.isfinite(g1)
                wr = xr - ir
                sigma = s if side == 0 else -s
                fl = 0 if sigma > 0 else 1
                overlap = (mw[(R_AR0 + side) * LW + ln] - (g0 + (g1 - g0) * wr)
                           + sigma * gt[mf.G_COSA0 * LW + ln] * (e1[ln, fl, k1] + e2[ln, fl, k2]))
                itq = mi[I_IT * LW + ln]
                if n_t > 1:
                    ka = (k_tab[side, itq, ir]
                          + (k_tab[side, itq, ir + 1] - k_tab[side, itq, ir]) * wr)
                    kb = (k_tab[side, itq + 1, ir]
                          + (k_tab[side, itq + 1, ir + 1] - k_tab[side, itq + 1, ir]) * wr)
                    k = ka + (kb - ka) * mw[R_WT * LW + ln]
                else:
                    k = k_tab[side, 0, ir] + (k_tab[side, 0, ir + 1] - k_tab[side, 0, ir]) * wr
                rate = mw[(R_ARATE0 + side) * LW + ln] - (g1 - g0) * (
                    mw[(R_SS0 + 4 * side) * LW + ln] + mw[(R_SP0 + 4 * side) * LW + ln] * p_n)
                c = 2.0 * gt[mf.G_ZETA * LW + ln] * math.sqrt(k * gt[mf.G_ME * LW + ln])
                dramp = gt[mf.G_DRAMP * LW + ln]
                xd = overlap / dramp
                c = c * (xd * xd * (3.0 - 2.0 * xd)) if overlap < dramp else c
                force = k * overlap + c * rate
                good = use & inr & fin & (overlap > 0.0) & (force > 0.0)
                ang = s * (ang_tab[side, ir] + (ang_tab[side, ir + 1] - ang_tab[side, ir]) * wr)
                x2 = ang * ang
                ca = 1.0 - x2 * (1.0 / 2.0 - x2 * (1.0 / 24.0 - x2 * (1.0 / 720.0 - x2 * (
                    1.0 / 40320.0 - x2 * (1.0 / 3628800.0 - x2 * (1.0 / 479001600.0
                                                                - x2 / 87178291200.0))))))
                sa = ang * (1.0 - x2 * (1.0 / 6.0 - x2 * (1.0 / 120.0 - x2 * (1.0 / 5040.0 - x2 * (
                    1.0 / 362880.0 - x2 * (1.0 / 39916800.0 - x2 * (1.0 / 6227020800.0
                                                                  - x2 / 1307674368000.0)))))))
                mw[R_FORCE * LW + ln] = force if good else 0.0
                mw[R_ANG * LW + ln] = ang
                mw[R_CA * LW + ln] = ca
                mw[R_SA * LW + ln] = sa
                mi[I_GOOD * LW + ln] = good
                n_big += good & (abs(ang) > 0.3)
            if n_big > 0:
                for ln in range(nl):
                    if mi[I_GOOD * LW + ln] != 0 and abs(mw[R_ANG * LW + ln]) > 0.3:
                        ca, sa = _cos_sin(mw[R_ANG * LW + ln])
                        mw[R_CA * LW + ln] = ca
                        mw[R_SA * LW + ln] = sa
            for ln in range(nl):
                force = mw[R_FORCE * LW + ln]
                tx = mw[(R_TX0 + 2 * side) * LW + ln]
                ty = mw[(R_TY0 + 2 * side) * LW + ln]
                ca = mw[R_CA * LW + ln]
                sa = mw[R_SA * LW + ln]
                good = mi[I_GOOD * LW + ln] != 0
                mw[R_F2X * LW + ln] += force * (tx * ca - ty * sa) if good else 0.0
                mw[R_F2Y * LW + ln] += force * (tx * sa + ty * ca) if good else 0.0
                mw[(R_FS0 + side) * LW + ln] += force
                pf[(side * KMAX + kk) * LW + ln] = force


@njit(cache=True, inline='always', error_model='numpy')
def _mesh_tail(src, kin, gt, torques, k_tab, gap_tab, ang_tab, e1, e2, mw, mi, pf, ps, gf,
               work):
    """Torques with the run-out moments, the gear forces (NaN without mesh geometry), slots."""
    nl = work.shape[0]
    kmax = KMAX
    for ln in range(nl):
        s = gt[mf.G_S * LW + ln]
        rb1 = gt[mf.G_RB1 * LW + ln]
        rb2 = gt[mf.G_RB2 * LW + ln]
        f2x = mw[R_F2X * LW + ln]
        f2y = mw[R_F2Y * LW + ln]
        tz1 = 0.0
        tz2 = 0.0
        tz1 -= s * rb1 * mw[R_FS0 * LW + ln]
        tz2 -= s * rb2 * mw[R_FS0 * LW + ln]
        tz1 -= -s * rb1 * mw[R_FS1 * LW + ln]
        tz2 -= -s * rb2 * mw[R_FS1 * LW + ln]
        tz1 += mw[R_EX1 * LW + ln] * (-f2y) - mw[R_EY1 * LW + ln] * (-f2x)
        tz2 += mw[R_EX2 * LW + ln] * f2y - mw[R_EY2 * LW + ln] * f2x
        okf = mw[R_OKF * LW + ln]
        vec = mi[I_VEC * LW + ln] != 0
        nan = math.nan
        if vec:
            gf[0 * LW + ln] = -f2x if okf != 0.0 else nan
            gf[1 * LW + ln] = -f2y if okf != 0.0 else nan
            gf[2 * LW + ln] = tz1 if okf != 0.0 else nan
            gf[3 * LW + ln] = f2x if okf != 0.0 else nan
            gf[4 * LW + ln] = f2y if okf != 0.0 else nan
            gf[5 * LW + ln] = tz2 if okf != 0.0 else nan
    # slots and the recorded gear forces (scalar per lane)
    for ln in range(nl):
        if mi[I_VEC * LW + ln] == 0:
            continue
        wl = work[ln]
        ns = int(gt[mf.G_NSLOT * LW + ln])
        for i in range(2 * ns):
            wl[it.W_SLOTS, i] = 0.0
        for i in range(6):
            wl[it.W_GEAR, i] = gf[i * LW + ln]
        for side in range(2):
            if mi[(I_USE0 + side) * LW + ln] == 0:
                continue
            for kk in range(min(mi[I_COUNT * LW + ln], kmax)):
                if pf[(side * KMAX + kk) * LW + ln] > 0.0:
                    at = (side * KMAX + kk) * LW + ln
                    wl[it.W_SLOTS, side * ns + ps[at]] = pf[at]


@njit(cache=True, inline='always', error_model='numpy')
def _mesh_lanes(src, kin, gt, torques, k_tab, gap_tab, ang_tab, e1, e2, mw, mi, pf, ps, gf,
                work):
    """The lane-major mesh forces of the lanes with ``mi[I_VEC]`` set, into ``gf`` and ``work``.

    The point reading of :func:`gear_sim.dynamics.mesh_forces._mesh_forces` after
    :func:`_mesh_prepare` and :func:`_mesh_range`: the same operations per lane.
    """
    _mesh_head(src, kin, gt, torques, k_tab, gap_tab, ang_tab, e1, e2, mw, mi, pf, ps, gf, work)
    _mesh_pairs(src, kin, gt, torques, k_tab, gap_tab, ang_tab, e1, e2, mw, mi, pf, ps, gf, work)
    _mesh_tail(src, kin, gt, torques, k_tab, gap_tab, ang_tab, e1, e2, mw, mi, pf, ps, gf, work)


@njit(cache=True, inline='always', error_model='numpy')
def _smooth_sel(x):
    """integrator._smooth_step by selects (the same values)."""
    lo = x <= 0.0
    hi = x >= 1.0
    st = 0.0 if lo else (1.0 if hi else x * x * (3.0 - 2.0 * x))
    ig = 0.0 if lo else (x - 0.5 if hi else x * x * x * (1.0 - 0.5 * x))
    sl = 0.0 if lo else (0.0 if hi else 6.0 * x * (1.0 - x))
    return st, ig, sl


@njit(cache=True, inline='always', error_model='numpy')
def _lanes_kinematics(nl, tt, src, pr, kin):
    """Lane-major: input_kinematics and load_torque of every lane (pr: profile rows)."""
    for ln in range(nl):
        dur = pr[1 * LW + ln]
        tau = tt - pr[0 * LW + ln]
        dw = pr[3 * LW + ln] - pr[2 * LW + ln]
        step, integral, slope = _smooth_sel(tau / dur)
        theta = pr[4 * LW + ln] + pr[2 * LW + ln] * tau + dw * dur * integral
        w = pr[2 * LW + ln] + dw * step
        src[PD * LW + ln] = theta
        src[(N + PD) * LW + ln] = w
        kin[0 * LW + ln] = w
        kin[1 * LW + ln] = dw * slope / dur
        st2, _, _ = _smooth_sel((tt - pr[5 * LW + ln]) / pr[6 * LW + ln])
        kin[2 * LW + ln] = pr[7 * LW + ln] + (pr[8 * LW + ln] - pr[7 * LW + ln]) * st2


@njit(cache=True, inline='always', error_model='numpy')
def _rot_series(c, s, delta):
    """The series branch of bearings._rotate_small."""
    d2 = delta * delta
    cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 / 720.0))
    sd = delta * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 / 5040.0)))
    return c * cd - s * sd, s * cd + c * sd


@njit(cache=True, inline='always', error_model='numpy')
def _lanes_cage(nl, src, pt, cage, cs, direct):
    """Lane-major cage angles of the four bearings (integrator._forces' cage part)."""
    if direct:
        for ln in range(nl):
            kappa = pt[md.P_CAGE * LW + ln]
            q2 = src[2 * LW + ln]
            q17 = src[17 * LW + ln]
            cs[0 * LW + ln] = math.cos(kappa * q2)
            cs[1 * LW + ln] = math.sin(kappa * q2)
            cs[6 * LW + ln] = math.cos(kappa * q17)
            cs[7 * LW + ln] = math.sin(kappa * q17)
            cage[0 * LW + ln] = q2
            cage[1 * LW + ln] = cs[0 * LW + ln]
            cage[2 * LW + ln] = cs[1 * LW + ln]
            cage[3 * LW + ln] = q17
            cage[4 * LW + ln] = cs[6 * LW + ln]
            cage[5 * LW + ln] = cs[7 * LW + ln]
    else:
        n_big = 0
        for ln in range(nl):
            kappa = pt[md.P_CAGE * LW + ln]
            da = kappa * (src[2 * LW + ln] - cage[0 * LW + ln])
            dd = kappa * (src[17 * LW + ln] - cage[3 * LW + ln])
            c_a, s_a = _rot_series(cage[1 * LW + ln], cage[2 * LW + ln], da)
            c_d, s_d = _rot_series(cage[4 * LW + ln], cage[5 * LW + ln], dd)
            cs[0 * LW + ln] = c_a
            cs[1 * LW + ln] = s_a
            cs[6 * LW + ln] = c_d
            cs[7 * LW + ln] = s_d
            n_big += (not (abs(da) < 0.01)) | (not (abs(dd) < 0.01))
        if n_big > 0:
            for ln in range(nl):
                kappa = pt[md.P_CAGE * LW + ln]
                c_a, s_a = _rotate_small(cage[1 * LW + ln], cage[2 * LW + ln],
                                         kappa * (src[2 * LW + ln] - cage[0 * LW + ln]))
                c_d, s_d = _rotate_small(cage[4 * LW + ln], cage[5 * LW + ln],
                                         kappa * (src[17 * LW + ln] - cage[3 * LW + ln]))
                cs[0 * LW + ln] = c_a
                cs[1 * LW + ln] = s_a
                cs[6 * LW + ln] = c_d
                cs[7 * LW + ln] = s_d
    n_big = 0
    for ln in range(nl):
        kappa = pt[md.P_CAGE * LW + ln]
        db = kappa * (src[8 * LW + ln] - src[2 * LW + ln])
        dc = kappa * (src[11 * LW + ln] - src[17 * LW + ln])
        c_b, s_b = _rot_series(cs[0 * LW + ln], cs[1 * LW + ln], db)
        c_c, s_c = _rot_series(cs[6 * LW + ln], cs[7 * LW + ln], dc)
        cs[2 * LW + ln] = c_b
        cs[3 * LW + ln] = s_b
        cs[4 * LW + ln] = c_c
        cs[5 * LW + ln] = s_c
        n_big += (not (abs(db) < 0.01)) | (not (abs(dc) < 0.01))
    if n_big > 0:
        for ln in range(nl):
            kappa = pt[md.P_CAGE * LW + ln]
            c_b, s_b = _rotate_small(cs[0 * LW + ln], cs[1 * LW + ln],
                                     kappa * (src[8 * LW + ln] - src[2 * LW + ln]))
            c_c, s_c = _rotate_small(cs[6 * LW + ln], cs[7 * LW + ln],
                                     kappa * (src[11 * LW + ln] - src[17 * LW + ln]))
            cs[2 * LW + ln] = c_b
            cs[3 * LW + ln] = s_b
            cs[4 * LW + ln] = c_c
            cs[5 * LW + ln] = s_c


@njit(cache=True, inline='always', error_model='numpy')
def _lanes_contacts(nl, tt, src, active, par, geo, gt, pt, pr, torques, k_tab, gap_tab,
                    ang_tab, e1, e2, direct, cage, cs, gf, kin, work, step_s, mw, mi, pf, ps):
    """Kinematics, mesh (lane-major, scalar per lane where needed) and cage angles."""
    _lanes_kinematics(nl, tt, src, pr, kin)
    for ln in range(nl):
        vec = active[ln] and (geo[ln, mf.G_AA] == 0.0 or step_s == 0.0)
        mi[I_VEC * LW + ln] = vec
        if vec:
            km = md.KernelModel(par[ln], geo[ln], torques, k_tab, gap_tab, ang_tab, e1[ln], e2[ln])
            _mesh_prepare(ln, src, kin[2 * LW + ln], km, mw, mi)
    if _mesh_range(nl, src, gt, mw, mi) > 0:
        for ln in range(nl):
            if mi[I_OVER * LW + ln] != 0:
                mi[I_VEC * LW + ln] = 0
    for ln in range(nl):
        if mi[I_VEC * LW + ln] != 0:
            continue
        if not active[ln]:
            for i in range(6):
                gf[i * LW + ln] = 0.0
            continue
        km = md.KernelModel(par[ln], geo[ln], torques, k_tab, gap_tab, ang_tab, e1[ln], e2[ln])
        wl = work[ln]
        gear_f = wl[it.W_GEAR, :6]
        _mesh_forces(src[3 * LW + ln], src[4 * LW + ln], src[5 * LW + ln],
                     src[(N + 3) * LW + ln], src[(N + 4) * LW + ln], src[(N + 5) * LW + ln],
                     src[12 * LW + ln], src[13 * LW + ln], src[14 * LW + ln],
                     src[(N + 12) * LW + ln], src[(N + 13) * LW + ln], src[(N + 14) * LW + ln],
                     kin[2 * LW + ln], km, gear_f, wl[it.W_SLOTS, :], step_s)
        for i in range(6):
            gf[i * LW + ln] = gear_f[i]
    _mesh_lanes(src, kin, gt, torques, k_tab, gap_tab, ang_tab, e1, e2, mw, mi, pf, ps, gf,
                  work)
    _lanes_cage(nl, src, pt, cage, cs, direct)


BEAR_XS = (0, 6, 9, 15)   # x dof of each bearing node (y = x + 1)


@njit(cache=True, inline='always', error_model='numpy')
def _lanes_rest(nl, src, dst, pt, invm, cs, gf, kin, bf, ab, acc, ballc, balls):
    """Lane-major (lanes innermost): bearings, shaft springs and dampers, du/dt."""
    nb = ballc.shape[0] // LW
    # bearing frames
    for k in range(4):
        ix = BEAR_XS[k]
        for ln in range(nl):
            x = src[ix * LW + ln]
            y = src[(ix + 1) * LW + ln]
            c = cs[(2 * k) * LW + ln]
            s = cs[(2 * k + 1) * LW + ln]
            ab[(2 * k) * LW + ln] = x * c + y * s
            ab[(2 * k + 1) * LW + ln] = y * c - x * s
            acc[(2 * k) * LW + ln] = 0.0
            acc[(2 * k + 1) * LW + ln] = 0.0
    dl = acc[8 * LW:]
    for k in range(4):
        for j in range(nb):
            touching = 0
            for ln in range(nl):
                delta = (ab[(2 * k) * LW + ln] * ballc[j * LW + ln]
                         + ab[(2 * k + 1) * LW + ln] * balls[j * LW + ln] - pt[md.P_CLR * LW + ln])
                dl[ln] = delta
                touching += delta > 0.0
            if touching == 0:
                continue
            for ln in range(nl):
                cj = ballc[j * LW + ln]
                sj = balls[j * LW + ln]
                d = dl[ln] if dl[ln] > 0.0 else 0.0
                load = pt[md.P_KH * LW + ln] * d * math.sqrt(d)
                acc[(2 * k) * LW + ln] += load * cj
                acc[(2 * k + 1) * LW + ln] += load * sj
    for k in range(4):
        ix = BEAR_XS[k]
        for ln in range(nl):
            c = cs[(2 * k) * LW + ln]
            s = cs[(2 * k + 1) * LW + ln]
            pc = acc[(2 * k) * LW + ln]
            ps = acc[(2 * k + 1) * LW + ln]
            ch = pt[md.P_CH * LW + ln]
            bf[(2 * k) * LW + ln] = -(pc * c - ps * s) - ch * src[(N + ix) * LW + ln]
            bf[(2 * k + 1) * LW + ln] = -(pc * s + ps * c) - ch * src[(N + ix + 1) * LW + ln]
    for ln in range(nl):
        kb = pt[md.P_KB * LW + ln]
        kt = pt[md.P_KT * LW + ln]
        cb = pt[md.P_CB * LW + ln]
        ct = pt[md.P_CT * LW + ln]
        cc = pt[md.P_CC * LW + ln]
        q0, q1, q2 = src[0 * LW + ln], src[1 * LW + ln], src[2 * LW + ln]
        q3, q4, q5 = src[3 * LW + ln], src[4 * LW + ln], src[5 * LW + ln]
        q6, q7, q8 = src[6 * LW + ln], src[7 * LW + ln], src[8 * LW + ln]
        q9, q10, q11 = src[9 * LW + ln], src[10 * LW + ln], src[11 * LW + ln]
        q12, q13, q14 = src[12 * LW + ln], src[13 * LW + ln], src[14 * LW + ln]
        q15, q16, q17 = src[15 * LW + ln], src[16 * LW + ln], src[17 * LW + ln]
        q18 = src[18 * LW + ln]
        v0, v1, v2 = src[(N + 0) * LW + ln], src[(N + 1) * LW + ln], src[(N + 2) * LW + ln]
        v3, v4, v5 = src[(N + 3) * LW + ln], src[(N + 4) * LW + ln], src[(N + 5) * LW + ln]
        v6, v7, v8 = src[(N + 6) * LW + ln], src[(N + 7) * LW + ln], src[(N + 8) * LW + ln]
        v9, v10, v11 = src[(N + 9) * LW + ln], src[(N + 10) * LW + ln], src[(N + 11) * LW + ln]
        v12, v13, v14 = src[(N + 12) * LW + ln], src[(N + 13) * LW + ln], src[(N + 14) * LW + ln]
        v15, v16, v17 = src[(N + 15) * LW + ln], src[(N + 16) * LW + ln], src[(N + 17) * LW + ln]
        v18 = src[(N + 18) * LW + ln]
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
        lc = pt[md.P_KC * LW + ln] * (q17 - q18) + cc * (v17 - v18)
        for i in range(N):
            dst[i * LW + ln] = src[(N + i) * LW + ln]
        dst[(N + 0) * LW + ln] = (bf[0 * LW + ln] - l0x) * invm[0 * LW + ln]
        dst[(N + 1) * LW + ln] = (bf[1 * LW + ln] - l0y) * invm[1 * LW + ln]
        dst[(N + 2) * LW + ln] = (-l0t) * invm[2 * LW + ln]
        dst[(N + 3) * LW + ln] = (l0x + l6x + gf[0 * LW + ln]) * invm[3 * LW + ln]
        dst[(N + 4) * LW + ln] = (l0y + l6y + gf[1 * LW + ln]) * invm[4 * LW + ln]
        dst[(N + 5) * LW + ln] = (l0t + l6t + gf[2 * LW + ln]) * invm[5 * LW + ln]
        dst[(N + 6) * LW + ln] = (bf[2 * LW + ln] - l6x) * invm[6 * LW + ln]
        dst[(N + 7) * LW + ln] = (bf[3 * LW + ln] - l6y) * invm[7 * LW + ln]
        dst[(N + 8) * LW + ln] = (-l6t) * invm[8 * LW + ln]
        dst[(N + 9) * LW + ln] = (bf[4 * LW + ln] - l9x) * invm[9 * LW + ln]
        dst[(N + 10) * LW + ln] = (bf[5 * LW + ln] - l9y) * invm[10 * LW + ln]
        dst[(N + 11) * LW + ln] = (-l9t) * invm[11 * LW + ln]
        dst[(N + 12) * LW + ln] = (l9x + l15x + gf[3 * LW + ln]) * invm[12 * LW + ln]
        dst[(N + 13) * LW + ln] = (l9y + l15y + gf[4 * LW + ln]) * invm[13 * LW + ln]
        dst[(N + 14) * LW + ln] = (l9t + l15t + gf[5 * LW + ln]) * invm[14 * LW + ln]
        dst[(N + 15) * LW + ln] = (bf[6 * LW + ln] - l15x) * invm[15 * LW + ln]
        dst[(N + 16) * LW + ln] = (bf[7 * LW + ln] - l15y) * invm[16 * LW + ln]
        dst[(N + 17) * LW + ln] = (-l15t - lc) * invm[17 * LW + ln]
        dst[(N + 18) * LW + ln] = ((lc + pt[md.P_S * LW + ln] * kin[2 * LW + ln])
                                   * invm[18 * LW + ln])
        dst[PD * LW + ln] = kin[0 * LW + ln]
        dst[(N + PD) * LW + ln] = kin[1 * LW + ln]


@njit(cache=True, error_model='numpy', _nrt=False, noalias=True)
def _advance_ode3(u, first_sample, fs, n_sub, n_samples, par, pt, geo, torques, k_tab, gap_tab,
                  ang_tab, e1, e2, prof, enc, te, bear, mesh, status, work, active, restart,
                  finish, uu, k1, k2, k3, y, invm, cage, cs, gf, kin, bf, ab, acc, ballc, balls,
                  gt, mw, mi, pf, ps, prt):
    """Advance up to :data:`LW` ODE3 lanes by ``n_samples`` output samples.

    The per-sample structure of ``integrator._advance`` (check and record each sample, then
    the steps), the steps as the lane-major phases of the module doc. Arguments as
    ``batched._advance_lanes`` for ``u`` ... ``finish`` (the tables split out of the
    KernelModel); then the lane-major scratch (flat, rows of :data:`LW`): the state ``uu``,
    the stages ``k1`` (du/dt at the state), ``k2``, ``k3`` and the stage state ``y``
    (38 rows each), ``1 / diag(M)``, the cage-angle reference (6), the cage cosines and
    sines of the four bearings (8), the gear forces (6), the input speed, acceleration and
    load torque (3), the bearing forces (8), the bearings' ball-0 frames (8), their load sums
    and the ball deflections (9), the ball table (cosines, sines: ``n_balls`` each), the
    geometry ``gt`` and parameters ``pt`` transposed, the mesh scratch ``mw`` (:data:`N_MW`
    rows), ``mi`` (int, :data:`N_MI`), the pair forces ``pf`` and slots ``ps``
    (``2 KMAX`` rows) and the profiles ``prt`` (9 rows). ``work`` keeps the single run's
    layout at the call's ends (du/dt, cage reference, forces), so a lane's block may span
    calls exactly as in ``batched._advance_lanes``.
    """
    n_lanes = u.shape[0]
    n_state = u.shape[1]
    nb = ballc.shape[0] // LW
    h = 1.0 / (fs * n_sub)
    for ln in range(n_lanes):
        status[ln, 0] = it.ST_OK
        wl = work[ln]
        if active[ln] and restart[ln]:
            p = prof[ln]
            pr = md.OperatingProfile(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8])
            km = md.KernelModel(par[ln], geo[ln], torques, k_tab, gap_tab, ang_tab, e1[ln], e2[ln])
            it.begin_separate(first_sample / fs, u[ln], km, pr, wl)
        for i in range(n_state):
            uu[i * LW + ln] = u[ln, i]
            k1[i * LW + ln] = wl[it.W_K1, i]
        for i in range(N):
            invm[i * LW + ln] = wl[it.W_AUX, it.A_INVM + i]
        for i in range(6):
            cage[i * LW + ln] = wl[it.W_AUX, it.A_CAGE + i]
        for j in range(nb):
            ballc[j * LW + ln] = wl[it.W_AUX, it.A_BALL + j]
            balls[j * LW + ln] = wl[it.W_AUX, it.A_BALL + nb + j]
        for i in range(8):
            bf[i * LW + ln] = wl[it.W_BEAR, i]
    for r in range(n_samples):
        sample = first_sample + r
        for ln in range(n_lanes):
            if not active[ln]:
                continue
            ul = u[ln]
            for i in range(n_state):
                ul[i] = uu[i * LW + ln]
            if it.check(ul, status[ln], r) != it.ST_OK:
                active[ln] = False
                continue
            wl = work[ln]
            for i in range(8):
                wl[it.W_BEAR, i] = bf[i * LW + ln]
            km = md.KernelModel(par[ln], geo[ln], torques, k_tab, gap_tab, ang_tab, e1[ln], e2[ln])
            bad = it.record(ul, km, wl, enc[ln], te[ln], bear[ln], mesh[ln], r)
            if bad >= 0:
                status[ln, 0] = it.ST_NONFINITE
                status[ln, 1] = r
                status[ln, 2] = -1 - bad
                active[ln] = False
        for jsub in range(n_sub):
            t = (sample + jsub / n_sub) / fs
            for stage in range(3):
                if stage == 0:
                    for i in range(n_state):
                        for ln in range(n_lanes):
                            y[i * LW + ln] = uu[i * LW + ln] + 0.5 * h * k1[i * LW + ln]
                    tt = t + 0.5 * h
                    src = y
                    dst = k2
                elif stage == 1:
                    for i in range(n_state):
                        for ln in range(n_lanes):
                            y[i * LW + ln] = uu[i * LW + ln] + 0.75 * h * k2[i * LW + ln]
                    tt = t + 0.75 * h
                    src = y
                    dst = k3
                else:
                    for i in range(n_state):
                        for ln in range(n_lanes):
                            uu[i * LW + ln] += h * (2.0 / 9.0 * k1[i * LW + ln]
                                                    + 1.0 / 3.0 * k2[i * LW + ln]
                                                    + 4.0 / 9.0 * k3[i * LW + ln])
                    tt = t + h
                    src = uu
                    dst = k1
                _lanes_contacts(n_lanes, tt, src, active, par, geo, gt, pt, prt, torques, k_tab,
                                gap_tab, ang_tab, e1, e2, stage == 2, cage, cs, gf, kin, work,
                                h, mw, mi, pf, ps)
                _lanes_rest(n_lanes, src, dst, pt, invm, cs, gf, kin, bf, ab, acc, ballc, balls)
    t_end = (first_sample + n_samples) / fs
    for ln in range(n_lanes):
        wl = work[ln]
        for i in range(n_state):
            wl[it.W_K1, i] = k1[i * LW + ln]
        for i in range(6):
            wl[it.W_AUX, it.A_CAGE + i] = cage[i * LW + ln]
        for i in range(8):
            wl[it.W_BEAR, i] = bf[i * LW + ln]
        wl[it.W_AUX, it.A_H] = h
        if not active[ln]:
            continue
        ul = u[ln]
        for i in range(n_state):
            ul[i] = uu[i * LW + ln]
        if it.check(ul, status[ln], n_samples) != it.ST_OK:
            active[ln] = False
            continue
        if not finish[ln]:
            continue
        p = prof[ln]
        pr = md.OperatingProfile(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8])
        th, wv, _ = it.input_kinematics(t_end, pr)
        ul[md.PRESCRIBED_DOF] = th
        ul[md.N_DOF + md.PRESCRIBED_DOF] = wv


def advance_ode3(u, first_sample, fs, n_sub, n_samples, km, par, geo, e1, e2, prof, enc, te,
                 bear, mesh, status, work, active, restart, finish) -> None:
    """Advance ``L`` ODE3 lanes by ``n_samples`` output samples (:func:`_advance_ode3`).

    The arguments and their shapes are those of
    :func:`gear_sim.dynamics.batched._advance_lanes` (without the method and the damping
    solves, which ODE3 does not read); the lanes go to the kernel in groups of at most
    :data:`LW`, with the lane-major scratch allocated here (no two arguments overlap: the
    kernel is compiled with ``noalias``).
    """
    nb = int(par[0, md.P_NB])

    def rows(n, dtype=float):
        return np.zeros(n * LW, dtype=dtype)

    for c in range(0, u.shape[0], LW):
        g = slice(c, c + LW)
        nl = u[g].shape[0]
        gt = np.zeros((geo.shape[1], LW))
        gt[:, :nl] = geo[g].T
        pt = np.zeros((par.shape[1], LW))
        pt[:, :nl] = par[g].T
        prt = np.ones((prof.shape[1], LW))
        prt[:, :nl] = prof[g].T
        _advance_ode3(u[g], first_sample, fs, n_sub, n_samples, par[g], pt.ravel(), geo[g],
                      km.torques, km.k_tab, km.gap_tab, km.ang_tab, e1[g], e2[g], prof[g],
                      enc[g], te[g], bear[g], mesh[g], status[g], work[g], active[g],
                      restart[g], finish[g], rows(md.N_STATE), rows(md.N_STATE),
                      rows(md.N_STATE), rows(md.N_STATE), rows(md.N_STATE), rows(N), rows(6),
                      rows(8), rows(6), rows(3), rows(8), rows(8), rows(9), rows(nb), rows(nb),
                      gt.ravel(), rows(N_MW), rows(N_MI, np.int64), rows(2 * KMAX),
                      rows(2 * KMAX, np.int64), prt.ravel())
