"""Dynamic mesh forces from the quasi-static stiffness tables and the rigid-body overlaps.

Conventions are those of :mod:`gear_sim.mesh.tables` and :mod:`gear_sim.faults`: gear 1 at the
origin, gear 2 at ``(a, 0)``, angles counter-clockwise (CCW) positive, tooth ``k`` (0-based, tooth
``k + 1`` of the per-tooth tables) at angle ``theta + k * 2 pi / Z`` in the gear frame; at
``theta_1 = theta_2 = 0`` tooth 1 of both gears sits on the pitch point (drive flanks in conjugate
contact). ``s = sign(input speed)``: ``s = +1`` (gear 1 CCW) loads the left flanks (facing CCW),
``s = -1`` the right ones.

Rigid-body approach of a flank side ``sigma`` (+1 left, -1 right), exact for involutes with both
geometric centres ``c_1, c_2`` anywhere (run-out of eq. 4 included)::

    A_sigma = -(r_b1 + r_b2) (inv alpha' - inv alpha_w) + sigma [r_b1 (theta_1 - gamma)
                                                            + r_b2 (theta_2 - gamma)]

with ``d = |c_2 - c_1|``, ``gamma`` its direction, ``cos alpha' = (r_b1 + r_b2) / d`` the working
pressure angle and ``inv`` the involute function (Litvin & Fuentes, *Gear Geometry and Applied
Theory*, ch. 10). All pairs of involute teeth share it (equal base pitches). The line of action
of side ``sigma`` is ``t = R(gamma) (sin alpha', sigma cos alpha')``; run-out therefore tilts it
and changes ``alpha'`` once per turn.

Contact position on the line of action (run-out). The tables are tabulated against the
mesh-progress angle, i.e. the gear-1 roll of the pair at nominal centres. The contact of a flank
lies on the line of action at ``r_b1 rho_1`` from gear 1's tangent point ``T1``, whose direction
is ``gamma - sigma alpha'``, so the gear-1 roll is ``rho_1 = sigma (beta_1 - gamma) + alpha'``
(``beta_1`` the flank's base-point angle): a turn of the line of centres and a change of the
working pressure angle move the contact like a rotation of gear 1 (Velex & Maatar, J. Sound
Vib. 191 (1996) 629-660: contact positions on the displaced base plane; Litvin & Fuentes ch. 10).
In mesh-progress units (``rho_1 = sigma s psi + const``) the roll of pair ``n`` is::

    u_n = p_n + du,  p_n = s theta_1 - n theta_p1,  du = -s gamma_e + sigma s (alpha'_e - alpha_w)

The contact-path ends: the one on gear 1's tip circle is a fixed gear-1 roll (``tan alpha_a1``),
so it stays at ``u = end_1`` of the table; the one on gear 2's tip circle lies ``r_b2 tan
alpha_a2`` from ``T2``, i.e. at gear-1 roll ``(T1T2 - r_b2 tan alpha_a2) / r_b1`` with ``T1T2 =
(r_b1 + r_b2) tan alpha'``: it moves by ``d_2 = sigma s (r_b1 + r_b2)(tan alpha'_e - tan
alpha_w) / r_b1`` in ``u``. The single-``psi`` tables honour both by a linear stretch between the
two ends (``end_1``, ``end_2``: last / first finite gap of the drive table, first / last of the
back one, :func:`pack_contact_path`)::

    psi_read = u_n - d_2 (end_1 - u_n) / (end_1 - end_2)

exact at both ends and first order in ``e / r_b`` between them (the tabulated gap near an end is
that gear's tip modification; between, the involute flanks' gap is 0 and the stiffness varies
smoothly). Its rate ``d psi_read / dt`` (run-out centre velocities ``w x e``) enters the gap rate
of the damping. ``gamma_e``, ``alpha'_e`` are those of the run-out offsets alone (eq. 4 at zero
bearing displacement): the tables are the quasi-static solution at the nominal bearing seats, and
a healthy rig (``e = 0``) reads them exactly as before (bit for bit; the bearing displacements,
a few micrometres of static deflection under load, move ``A_sigma`` and ``t`` but not the
roll). For 28/28 at 20 deg the mean shift of the two ends is about ``-s gamma_e - 0.13 sigma s
(alpha'_e - alpha_w)``, which gives the phase modulation ``~0.5 h Z e / r_b`` at mesh harmonic
``h`` that the quasi-static contact solver finds with the displaced centres. Cost: one sqrt and
series (no library trig) per call, and one multiply-add per pair, only when ``e != 0``.

Overlap of tooth pair ``n`` (mesh-progress angle ``psi_n = s theta_1 - n theta_p1``, read at
``psi_read`` above under run-out; gear-1 tooth
``k_1 = -s n mod Z_1`` with gear-2 tooth ``k_2 = s n mod Z_2`` on the drive side and ``s (n + 1)
mod Z_2`` on the back side)::

    overlap = A_sigma - gap(psi_n) + sigma cos(alpha_0) (e_1,sigma[k_1] + e_2,sigma[k_2])

(eq. 2: a tooth displaced CCW along the pitch circle by ``e`` moves its left flank by ``e cos
alpha_0`` along its normal, towards the mate, and its right flank away). Force of the contact::

    F = max(0, k(psi, T) overlap + c dot(overlap)),   c = 2 zeta sqrt(k m_e)   (overlap > 0 only)

``m_e = I_1 I_2 / (I_1 r_b2^2 + I_2 r_b1^2)`` is the torsional equivalent mass of the pair: a
damping ratio ``zeta`` per contact, acting only in contact (a common mesh-damping model, e.g.
Kahraman & Singh, J. Sound Vib. 142 (1990)). Optional damping ramp (``geo[G_DRAMP] = d`` > 0,
``simulation.mesh_damping_ramp_m``): ``c`` times ``3 x^2 - 2 x^3``, ``x = overlap / d``, for
``overlap < d``, so that the force is continuous and smooth at contact onset instead of jumping
by ``c dot(overlap)`` (damping proportional to the penetration near onset: Hunt & Crossley,
J. Appl. Mech. 42 (1975) 440-445; the saturating cubic step as in the ``IMPACT`` contact of
multibody codes); one comparison per contact when ``d = 0``. The tables are read linearly on
their grid, which ``model.build_model`` makes C1 and finer (``gear_sim.mesh.tables.
refine_tables``; docs/dynamics.md, "Mesh tables between their nodes").

The force acts on gear 2 along ``t`` tilted by the tabulated normal angle (tip-rounding
contacts), on gear 1 opposite; torques use the involute arms ``r_b`` about the geometric
centres plus the moment of the run-out offset about the shaft axis.

Anti-aliased reading (``simulation.mesh_antialias: step_average``, ``geo[G_AA]``). The contact
force of a pair is a piecewise-smooth function of its mesh progress with corners where the pair
enters and leaves contact (the clip at zero overlap, the ends of the tables). A fixed-step
integrator that evaluates it once per step samples it at the step rate, and its harmonics near
and above that rate fold onto low modulation orders (``tests/test_dyn_step_alias.py``). The
step-averaged reading replaces each pair's elastic force by its mean over the mesh angle the
step sweeps, centred on the pair's own progress, at the state's approach::

    F_el = (1 / W) int_{psi - W/2}^{psi + W/2} k(psi') max(0, A - gap(psi')) dpsi',
    W = h |d psi / dt|

(``A``: rigid approach plus index errors, held over the window; ``h`` the integration step).
It is the first-order antiderivative anti-aliasing of virtual-analogue audio (Parker,
Zavalishin & Le Bivic, "Reducing the aliasing of nonlinear waveshaping using continuous-time
convolution", DAFx-16, 2016; Bilbao, Esqueda, Parker & Valimaki, "Antiderivative antialiasing
for memoryless nonlinearities", IEEE Signal Process. Lett. 24 (2017) 1049-1053): the box
kernel of one step, evaluated through the antiderivative, whose transfer ``sinc(f / f_step)``
vanishes at every multiple of the step rate, i.e. on exactly the harmonics that fold onto
order 0 and its neighbours. Centred (rather than over the last step, as in those papers) it
adds no delay, so the reading differs from the point value by ``W^2 / 24`` times the second
derivative (second order in ``h``) and is exact for a force linear in ``psi``. The window
follows the speed (``W`` from the state's own rate of mesh progress, the run-out roll's
included), so speed profiles need nothing more. On the linearly read (refined) tables the
integral is closed-form: per cell the overlap is linear and ``k o`` quadratic, integrated where
the overlap is positive (midpoint form, no cancellation); whole cells in contact come from
running integrals of ``k``, ``k gap`` and ``gap`` stored with the tables
(:func:`stack_tables`). A window whose ends both touch takes that path and one whose ends both
miss is skipped, which is exact when the gap has no interior maximum (resp. minimum) crossing
``A`` within one window: true for the valley-shaped gap of the tables (tip relief at the ends);
a window in which contact begins or ends is integrated cell by cell. The damping uses the
window's contact part: ``c = 2 zeta sqrt(k_mean m_e)`` on its mean stiffness, the ramp on its
mean overlap, times the fraction of the window in contact, with the mean gap slope over that
part in the gap rate. The normal angle is read at the point. A window under
:data:`AA_MIN_CELLS` of a cell (standing gears, ``step_s = 0``: the start of a run and
:func:`gear_sim.dynamics.integrator.rhs`) reads the point values, bit for bit.

Slots: pair ``n`` is reported in slot ``n mod n_slots`` (``drive_j``, ``back_j``), so a slot
follows one pair through the mesh and is reused ``n_slots`` pitches later.
"""
from __future__ import annotations

import math

import numpy as np

from gear_sim.dynamics._jit_cache import njit

# Indices into the geometry vector ``geo`` of :func:`_mesh_forces`.
G_RB1, G_RB2, G_A, G_ALW, G_THP, G_Z1, G_Z2, G_COSA0 = range(8)
G_E1, G_TE1, G_E2, G_TE2, G_ME, G_ZETA, G_S, G_NSLOT = range(8, 16)
G_PSI0, G_DPSI, G_NROLL, G_INVW = range(16, 20)
# smallest finite gap of each side and a bound of the index-error term: a side whose rigid
# approach stays below gap_min - err_max cannot touch and is skipped
G_GMIN_DRIVE, G_GMIN_BACK, G_EMAX = range(20, 23)
G_COSW, G_SINW = range(23, 25)    # cos, sin of the operating pressure angle
# contact path of each side on the tabulated mesh-progress grid, for the run-out roll
# correction (:func:`pack_contact_path`): the end set by gear 1's tip circle [rad] and
# 1 / (that end - the end set by gear 2's tip circle) [1/rad]
G_END1_DRIVE, G_ISPAN_DRIVE, G_END1_BACK, G_ISPAN_BACK = range(25, 29)
# contact-damping ramp: the overlap over which the damping of a contact rises from 0 to its
# full value [m]; 0: no ramp (Kelvin-Voigt: the damping force jumps in at contact onset)
G_DRAMP = 29
# anti-aliased reading of the tables (``simulation.mesh_antialias``): 1.0 step_average, 0.0 point
G_AA = 30
N_GEO = 31
#: a window shorter than this fraction of a table cell reads the point value (the fallback)
AA_MIN_CELLS = 1e-6
#: rows of the stacked tables: ``k_tab`` holds k (0, 1), its running integral over the cells
#: (2, 3) and that of k * gap (4, 5); ``gap_tab`` the gap (0, 1), its running integral (2, 3)
#: and the running count of cells with a non-finite node (4, 5); drive then back in each pair
#: (:func:`stack_tables`)
K_CUM, KG_CUM, G_CUM, G_BAD = 2, 4, 2, 4


@njit(cache=True, inline='always', error_model='numpy')
def _cos_sin(x):
    """``(cos x, sin x)`` by Taylor polynomials for ``|x| <= 0.3``, library calls beyond.

    The small range covers the tabulated normal angles of tip-rounding contacts; the
    truncation error there is below 1e-19.
    """
    if abs(x) <= 0.3:
        x2 = x * x
        c = 1.0 - x2 * (1.0 / 2.0 - x2 * (1.0 / 24.0 - x2 * (1.0 / 720.0 - x2 * (
            1.0 / 40320.0 - x2 * (1.0 / 3628800.0 - x2 * (1.0 / 479001600.0
                                                        - x2 / 87178291200.0))))))
        s = x * (1.0 - x2 * (1.0 / 6.0 - x2 * (1.0 / 120.0 - x2 * (1.0 / 5040.0 - x2 * (
            1.0 / 362880.0 - x2 * (1.0 / 39916800.0 - x2 * (1.0 / 6227020800.0
                                                          - x2 / 1307674368000.0)))))))
        return c, s
    return math.cos(x), math.sin(x)


@njit(cache=True, inline='always', error_model='numpy')
def _k_node(k_tab, row, it, wt, n_t, i):
    """Row ``row`` of ``k_tab`` at node ``i``, interpolated to the torque weights ``(it, wt)``."""
    if n_t > 1:
        return k_tab[row, it, i] + (k_tab[row, it + 1, i] - k_tab[row, it, i]) * wt
    return k_tab[row, 0, i]


@njit(cache=True, inline='always', error_model='numpy')
def _piece(k0, dk, g0, dg, a_eff, wa, wb, clip):
    """Integrals over ``wa <= w <= wb`` of one table cell, where the overlap is positive.

    On the cell the stiffness is ``k0 + dk w`` and the gap ``g0 + dg w`` (linear reading,
    ``w`` the fraction of the cell), the overlap ``a_eff - gap``. Returns, in cell units,
    ``(int k o, int k, int o, the change of the gap, the length)`` over the part with positive
    overlap (one interval: the overlap is linear). Midpoint form, exact for the quadratic
    ``k o`` (``int = L (k o)(w_m) - dk dg L^3 / 12``) and free of the cancellation of a
    difference of antiderivatives on a short window. ``clip`` false: the overlap is known to
    be positive on the whole piece (no search for its zero).
    """
    o0 = a_eff - g0
    if clip:
        if dg > 0.0:
            wb = min(wb, o0 / dg)
        elif dg < 0.0:
            wa = max(wa, o0 / dg)
        elif o0 <= 0.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0
        if wb <= wa:
            return 0.0, 0.0, 0.0, 0.0, 0.0
    ln = wb - wa
    wm = 0.5 * (wa + wb)
    km = k0 + dk * wm
    om = o0 - dg * wm
    return ln * (km * om - dk * dg * ln * ln / 12.0), ln * km, ln * om, dg * ln, ln


@njit(cache=True, inline='always', error_model='numpy')
def _cell_piece(k_tab, gap_tab, side, it, wt, n_t, i, a_eff, wa, wb, clip):
    """:func:`_piece` of cell ``i`` of a side's tables (zeros where a node's gap is not finite)."""
    g0 = gap_tab[side, i]
    g1 = gap_tab[side, i + 1]
    if not (math.isfinite(g0) and math.isfinite(g1)):
        return 0.0, 0.0, 0.0, 0.0, 0.0
    k0 = _k_node(k_tab, side, it, wt, n_t, i)
    k1 = _k_node(k_tab, side, it, wt, n_t, i + 1)
    return _piece(k0, k1 - k0, g0, g1 - g0, a_eff, wa, wb, clip)


@njit(cache=True, inline='always', error_model='numpy')
def _window_force(xr, half, x_rate, a_eff, a_rate, side, it, wt, n_t, n_roll, k_tab, gap_tab,
                  zeta, m_e, dramp):
    """Contact force of one pair averaged over the step's window, with its point's cell.

    Module doc, "Anti-aliased reading"; the clamped cell and fraction of the point ``xr`` are
    for the normal angle.
    ``xr`` the pair's position on the table grid [cells], ``half`` half the window [cells],
    ``x_rate`` its rate [cells/s], ``a_eff`` the overlap without the gap (rigid approach and
    index errors) [m], ``a_rate`` its rate [m/s]. Returns ``(force [N], cell, fraction)``;
    a force <= 0 means no contact.
    """
    ir = min(max(int(math.floor(xr)), 0), n_roll - 2)
    wr = min(max(xr - ir, 0.0), 1.0)
    xa = xr - half
    xb = xr + half
    if xb <= 0.0 or xa >= n_roll - 1:
        return 0.0, ir, wr
    e_i = 0.0
    k_i = 0.0
    o_i = 0.0
    g_i = 0.0
    l_i = 0.0
    slow = True
    if xa >= 0.0 and xb < n_roll - 1:
        ia = int(xa)
        ib = int(xb)
        bad = gap_tab[G_BAD + side, ib + 1] - gap_tab[G_BAD + side, ia]
        if bad == ib + 1 - ia:
            return 0.0, ir, wr                       # every cell of the window non-finite
        if bad == 0.0:
            ga = gap_tab[side, ia] + (gap_tab[side, ia + 1] - gap_tab[side, ia]) * (xa - ia)
            gb = gap_tab[side, ib] + (gap_tab[side, ib + 1] - gap_tab[side, ib]) * (xb - ib)
            oa = a_eff - ga
            ob = a_eff - gb
            if oa <= 0.0 and ob <= 0.0:
                return 0.0, ir, wr                   # no contact at either end: none inside
            if oa > 0.0 and ob > 0.0:
                # in contact over the whole window: partial end cells by the midpoint form,
                # the whole cells between from the running integrals
                slow = False
                if ia == ib:
                    e_i, k_i, o_i, g_i, l_i = _cell_piece(k_tab, gap_tab, side, it, wt, n_t,
                                                          ia, a_eff, xa - ia, xb - ia, False)
                else:
                    e_a, k_a, o_a, g_a, l_a = _cell_piece(k_tab, gap_tab, side, it, wt, n_t,
                                                          ia, a_eff, xa - ia, 1.0, False)
                    e_b, k_b, o_b, g_b, l_b = _cell_piece(k_tab, gap_tab, side, it, wt, n_t,
                                                          ib, a_eff, 0.0, xb - ib, False)
                    k_m = (_k_node(k_tab, K_CUM + side, it, wt, n_t, ib)
                           - _k_node(k_tab, K_CUM + side, it, wt, n_t, ia + 1))
                    kg_m = (_k_node(k_tab, KG_CUM + side, it, wt, n_t, ib)
                            - _k_node(k_tab, KG_CUM + side, it, wt, n_t, ia + 1))
                    n_m = ib - ia - 1
                    g_m = gap_tab[G_CUM + side, ib] - gap_tab[G_CUM + side, ia + 1]
                    e_i = e_a + e_b + (a_eff * k_m - kg_m)
                    k_i = k_a + k_b + k_m
                    o_i = o_a + o_b + (a_eff * n_m - g_m)
                    g_i = g_a + g_b + (gap_tab[side, ib] - gap_tab[side, ia + 1])
                    l_i = l_a + l_b + n_m
    if slow:
        # contact begins or ends inside the window, or it reaches a non-finite cell or the
        # table's end: cell by cell
        i_lo = max(int(math.floor(xa)), 0)
        i_hi = min(int(math.floor(xb)), n_roll - 2)
        for i in range(i_lo, i_hi + 1):
            e_c, k_c, o_c, g_c, l_c = _cell_piece(k_tab, gap_tab, side, it, wt, n_t, i, a_eff,
                                                  max(xa - i, 0.0), min(xb - i, 1.0), True)
            e_i += e_c
            k_i += k_c
            o_i += o_c
            g_i += g_c
            l_i += l_c
    if l_i <= 0.0 or k_i <= 0.0:
        return 0.0, ir, wr
    inv_w = 0.5 / half
    # in contact over the whole window its contact part is the window (l_i = 2 half)
    inv_l = 1.0 / l_i if slow else inv_w
    c = 2.0 * zeta * math.sqrt(k_i * inv_l * m_e)
    o_mean = o_i * inv_l
    if o_mean < 0.0:
        # a contact part whose mean overlap rounds below zero (a window that grazes contact):
        # no damping, as the point reading has none without overlap. Without this branch the
        # ramp's o_mean / dramp was -inf for the rig file's dramp = 0, the force not finite,
        # and verlet_mm x1 diverged at 0 N m, 2000 rad/s (int13, docs/measurements.md).
        c = 0.0
    elif o_mean < dramp:
        xd = o_mean / dramp
        c *= xd * xd * (3.0 - 2.0 * xd)
    rate = a_rate - g_i * inv_l * x_rate
    return e_i * inv_w + c * (l_i * inv_w) * rate, ir, wr


@njit(cache=True, inline='always', error_model='numpy')
def _mesh_forces(x1, y1, th1, vx1, vy1, w1, x2, y2, th2, vx2, vy2, w2, torque, km, gear_out,
                 slot_out, step_s):
    """Mesh forces on both gears and per contact.

    ``step_s`` [s] is the integration step whose swept mesh angle the anti-aliased reading
    averages over when ``geo[G_AA]`` is set (module doc, "Anti-aliased reading"); 0 reads
    the point values.

    ``km`` is the packed model (:class:`gear_sim.dynamics.model.KernelModel`, read by field
    name). Tables are stacked by flank side, index 0 drive and 1 back:
    ``k_tab (2, n_torque, n_roll)``, ``gap_tab``, ``ang_tab (2, n_roll)``; index errors by
    flank, 0 left and 1 right: ``e1 (2, Z1)``, ``e2 (2, Z2)`` (stacking avoids re-binding array
    variables in the loop, which costs reference counting).

    Writes ``gear_out[0:6] = (fx1, fy1, tz1, fx2, fy2, tz2)`` [N, N m] (torques about the shaft
    axes) and ``slot_out[:2 n_slots]`` = the force of each contact slot, drive then back [N].
    The effective pressure angle and the resultant follow from ``gear_out[3:5]``
    (:func:`pressure_angle`), once per output sample rather than once per stage.
    """
    geo = km.geo
    torques = km.torques
    k_tab = km.k_tab
    gap_tab = km.gap_tab
    ang_tab = km.ang_tab
    e1 = km.e1
    e2 = km.e2
    rb1 = geo[G_RB1]
    rb2 = geo[G_RB2]
    rsum = rb1 + rb2
    thp = geo[G_THP]
    z1 = int(geo[G_Z1])
    z2 = int(geo[G_Z2])
    cosa0 = geo[G_COSA0]
    s = int(geo[G_S])
    n_slots = int(geo[G_NSLOT])
    psi0 = geo[G_PSI0]
    dpsi = geo[G_DPSI]
    n_roll = int(geo[G_NROLL])
    m_e = geo[G_ME]
    zeta = geo[G_ZETA]
    dramp = geo[G_DRAMP]
    win_s = step_s * geo[G_AA]

    # geometric centres (eq. 4) and their velocities
    ex1 = 0.0
    ey1 = 0.0
    ex2 = 0.0
    ey2 = 0.0
    if geo[G_E1] != 0.0:
        ex1 = geo[G_E1] * math.cos(th1 + geo[G_TE1])
        ey1 = geo[G_E1] * math.sin(th1 + geo[G_TE1])
    if geo[G_E2] != 0.0:
        ex2 = geo[G_E2] * math.cos(th2 + geo[G_TE2])
        ey2 = geo[G_E2] * math.sin(th2 + geo[G_TE2])
    dx = geo[G_A] + x2 + ex2 - x1 - ex1
    dy = y2 + ey2 - y1 - ey1
    dvx = vx2 - ey2 * w2 - vx1 + ey1 * w1
    dvy = vy2 + ex2 * w2 - vy1 - ex1 * w1
    d = math.sqrt(dx * dx + dy * dy)
    if not (d >= rsum and dx != 0.0 and math.isfinite(th1)):
        # centres closer than the base circles, or a non-finite state: no mesh geometry. NaN
        # forces, as the compiled arithmetic gives there (sqrt of a negative), and the state is
        # reported as diverged; returning here also keeps plain Python (NUMBA_DISABLE_JIT=1)
        # from raising where the compiled code goes on, and the compiled loop below from
        # indexing the tables with int(NaN)
        for i in range(6):
            gear_out[i] = math.nan
        for i in range(2 * n_slots):
            slot_out[i] = 0.0
        return
    cg = dx / d
    sg = dy / d
    # The centres stay within a millimetre of nominal (divergence bound), so gamma and
    # alpha' - alpha_w are below 0.03 rad: odd power series of atan and asin replace the
    # library calls (truncation below 1e-15 rad; measured 3x cheaper than atan2 + acos + tan).
    r = dy / dx
    r2 = r * r
    gamma = r * (1.0 - r2 * (1.0 / 3.0 - r2 * (0.2 - r2 * (1.0 / 7.0 - r2 / 9.0))))
    cal = rsum / d
    sal = math.sqrt(1.0 - cal * cal)
    y = sal * geo[G_COSW] - cal * geo[G_SINW]          # sin(alpha' - alpha_w)
    y2 = y * y
    dalpha = y * (1.0 + y2 * (1.0 / 6.0 + y2 * (3.0 / 40.0 + y2 * (5.0 / 112.0
                                                                  + y2 * 35.0 / 1152.0))))
    centre_term = -rsum * (sal / cal - dalpha - geo[G_ALW] - geo[G_INVW])
    roll_term = rb1 * (th1 - gamma) + rb2 * (th2 - gamma)
    roll_rate = rb1 * w1 + rb2 * w2

    # run-out roll correction (module doc, "Contact position on the line of action"): the
    # tables are read at psi_read = p + p q_a + q_b (p = s theta_1 - n theta_p1) with side
    # constants from the run-out centres alone; all 0 for e = 0, which leaves psi and the gap
    # rate bit for bit as they were
    qa_d = 0.0
    qb_d = 0.0
    kd_d = 0.0
    sl_d = s * w1
    qa_b = 0.0
    qb_b = 0.0
    kd_b = 0.0
    sl_b = s * w1
    margin = 0.0
    if geo[G_E1] != 0.0 or geo[G_E2] != 0.0:
        # line of centres of the run-out offsets alone and its rate (c_dot = w x offset)
        ux = geo[G_A] + ex2 - ex1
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
        ye = sal_e * geo[G_COSW] - cal_e * geo[G_SINW]              # sin(alpha'_e - alpha_w)
        ye2 = ye * ye
        da_e = ye * (1.0 + ye2 * (1.0 / 6.0 + ye2 * (3.0 / 40.0 + ye2 * (5.0 / 112.0
                                                                       + ye2 * 35.0 / 1152.0))))
        dd_r = (ux * uvx + uy * uvy) * inv_de                        # d |c2 - c1| / dt
        g_r = (ux * uvy - uy * uvx) * inv_de * inv_de                # d gamma_e / dt
        da_r = cal_e * dd_r * inv_de * inv_sal                       # d alpha'_e / dt
        # gear-2 tip end: T1T2 = d sin alpha' (nominal a sin alpha_w) moves; in gear-1 roll
        inv_rb1 = 1.0 / rb1
        dl = (sal_e / inv_de - geo[G_A] * geo[G_SINW]) * inv_rb1
        dl_r = dd_r * inv_sal * inv_rb1
        p_max = max(abs(geo[G_PSI0]), abs(geo[G_PSI0] + (n_roll - 1) * dpsi))
        for side in range(2):
            ss = 1.0 if side == 0 else -1.0                          # sigma s
            e1end = geo[G_END1_DRIVE + 2 * side]
            inv_span = geo[G_ISPAN_DRIVE + 2 * side]
            du = -s * g_e + ss * da_e                                # gear-1 roll shift
            du_r = -s * g_r + ss * da_r
            q_a = ss * dl * inv_span                                  # gear-2 end shift / span
            kd = ss * dl_r * inv_span
            q_b = du * (1.0 + q_a) - q_a * e1end
            sl = (s * w1 + du_r) * (1.0 + q_a) + kd * (du - e1end)
            margin = max(margin, abs(q_a) * p_max + abs(q_b))
            if side == 0:
                qa_d, qb_d, kd_d, sl_d = q_a, q_b, kd, sl
            else:
                qa_b, qb_b, kd_b, sl_b = q_a, q_b, kd, sl

    # torque interpolation weights (clamped to the tabulated range)
    n_t = torques.shape[0]
    it = 0
    wt = 0.0
    if n_t > 1:
        if torque <= torques[0]:
            it = 0
            wt = 0.0
        elif torque >= torques[n_t - 1]:
            it = n_t - 2
            wt = 1.0
        else:
            while torques[it + 1] < torque:
                it += 1
            wt = (torque - torques[it]) / (torques[it + 1] - torques[it])

    for i in range(2 * n_slots):
        slot_out[i] = 0.0
    f2x = 0.0
    f2y = 0.0
    tz1 = 0.0
    tz2 = 0.0
    inv_dpsi = 1.0 / dpsi
    psi_max = psi0 + (n_roll - 1) * dpsi
    s_th1 = s * th1
    if win_s > 0.0:
        # the windows reach half a step's swept angle beyond a pair's own mesh progress
        p_abs = max(abs(psi0), abs(psi_max)) + margin
        margin += 0.5 * win_s * (max(abs(sl_d), abs(sl_b)) + max(abs(kd_d), abs(kd_b)) * p_abs)
    n_lo = int(math.ceil((s_th1 - psi_max - margin) / thp))
    n_hi = int(math.floor((s_th1 - psi0 + margin) / thp))
    # tooth numbers of the pair before the first one: gear 1 -s n mod Z1, gear 2 s n mod Z2
    # (drive side) and s (n + 1) mod Z2 (back side); they step by -s and +s per pair. The
    # non-negative remainders come from a floating-point division, exact here (|n| << 2^52,
    # a non-integer quotient is at least 1 / Z from an integer), instead of integer divisions.
    m1 = float(-s * (n_lo - 1))
    k1_first = int(m1 - z1 * math.floor(m1 / z1))
    m2 = float(s * (n_lo - 1))
    k2_first = int(m2 - z2 * math.floor(m2 / z2))
    m3 = float(n_lo - 1)
    slot_first = int(m3 - n_slots * math.floor(m3 / n_slots))        # (n_lo - 1) mod n_slots
    for side in range(2):
        sigma = s if side == 0 else -s
        if side == 0:
            q_a, q_b, slope_scale, slope_psi = qa_d, qb_d, sl_d * inv_dpsi, kd_d * inv_dpsi
        else:
            q_a, q_b, slope_scale, slope_psi = qa_b, qb_b, sl_b * inv_dpsi, kd_b * inv_dpsi
        fl = 0 if sigma > 0 else 1
        tx = cg * sal - sg * sigma * cal
        ty = sg * sal + cg * sigma * cal
        a_rigid = centre_term + sigma * roll_term
        if a_rigid + geo[G_EMAX] <= geo[G_GMIN_DRIVE + side]:
            continue
        a_rate = dvx * (-tx) + dvy * (-ty) + sigma * roll_rate
        err_scale = sigma * cosa0
        f_side = 0.0
        k1 = k1_first
        k2 = k2_first
        slot = slot_first
        if side == 1:
            k2 += s
            if k2 < 0:
                k2 += z2
            elif k2 >= z2:
                k2 -= z2
        for n in range(n_lo, n_hi + 1):
            k1 -= s
            if k1 < 0:
                k1 += z1
            elif k1 >= z1:
                k1 -= z1
            k2 += s
            if k2 < 0:
                k2 += z2
            elif k2 >= z2:
                k2 -= z2
            slot += 1
            if slot == n_slots:
                slot = 0
            p_n = s_th1 - n * thp
            psi = p_n + (p_n * q_a + q_b)
            xr = (psi - psi0) * inv_dpsi
            # swept table cells of the step, centred on the pair's mesh progress (the
            # anti-aliased reading), or the point value
            half = 0.0
            x_rate = 0.0
            if win_s > 0.0:
                x_rate = slope_scale + slope_psi * p_n                 # d xr / dt [1/s]
                half = 0.5 * win_s * abs(x_rate)
            if half > AA_MIN_CELLS:
                force, ir, wr = _window_force(
                    xr, half, x_rate, a_rigid + err_scale * (e1[fl, k1] + e2[fl, k2]),
                    a_rate, side, it, wt, n_t, n_roll, k_tab, gap_tab, zeta, m_e, dramp)
            else:
                if xr < 0.0 or xr >= n_roll - 1:
                    continue
                ir = int(xr)
                g0 = gap_tab[side, ir]
                g1 = gap_tab[side, ir + 1]
                if not (math.isfinite(g0) and math.isfinite(g1)):
                    continue
                wr = xr - ir
                overlap = (a_rigid - (g0 + (g1 - g0) * wr)
                           + err_scale * (e1[fl, k1] + e2[fl, k2]))
                if overlap <= 0.0:
                    continue
                if n_t > 1:
                    ka = (k_tab[side, it, ir]
                          + (k_tab[side, it, ir + 1] - k_tab[side, it, ir]) * wr)
                    kb = (k_tab[side, it + 1, ir]
                          + (k_tab[side, it + 1, ir + 1] - k_tab[side, it + 1, ir]) * wr)
                    k = ka + (kb - ka) * wt
                else:
                    k = k_tab[side, 0, ir] + (k_tab[side, 0, ir + 1] - k_tab[side, 0, ir]) * wr
                rate = a_rate - (g1 - g0) * (slope_scale + slope_psi * p_n)
                c = 2.0 * zeta * math.sqrt(k * m_e)
                # damping ramp (module doc): a cubic step of the overlap, so that the contact
                # force is continuous (and smooth) at contact onset
                if overlap < dramp:
                    xd = overlap / dramp
                    c *= xd * xd * (3.0 - 2.0 * xd)
                force = k * overlap + c * rate
            if force <= 0.0:
                continue
            # tabulated counter-clockwise for a counter-clockwise drive, on either flank side:
            # mirrored (s = -1) for a clockwise one
            ang = s * (ang_tab[side, ir] + (ang_tab[side, ir + 1] - ang_tab[side, ir]) * wr)
            if ang != 0.0:
                ca, sa = _cos_sin(ang)
                f2x += force * (tx * ca - ty * sa)
                f2y += force * (tx * sa + ty * ca)
            else:
                f2x += force * tx
                f2y += force * ty
            f_side += force
            slot_out[side * n_slots + slot] = force
        tz1 -= sigma * rb1 * f_side
        tz2 -= sigma * rb2 * f_side
    # moments of the run-out offsets about the shaft axes
    tz1 += ex1 * (-f2y) - ey1 * (-f2x)
    tz2 += ex2 * f2y - ey2 * f2x
    gear_out[0] = -f2x
    gear_out[1] = -f2y
    gear_out[2] = tz1
    gear_out[3] = f2x
    gear_out[4] = f2y
    gear_out[5] = tz2


@njit(cache=True, inline='always', error_model='numpy')
def pressure_angle(f2x, f2y):
    """Effective pressure angle [rad] and magnitude [N] of the mesh resultant on gear 2.

    The angle is measured from the normal to the nominal line of centres (0 when no tooth
    touches).
    """
    total = math.sqrt(f2x * f2x + f2y * f2y)
    if total > 0.0:
        return math.atan2(f2x, abs(f2y)), total
    return 0.0, total


def stack_tables(tables) -> tuple[np.ndarray, np.ndarray]:
    """The kernels' ``k_tab (6, n_torque, n_roll)`` and ``gap_tab (6, n_roll)`` of mesh tables.

    Rows 0, 1 (drive, back) are the tables; ``K_CUM + side`` the running integral of the
    linearly read stiffness over the cells before each node, ``KG_CUM + side`` that of
    stiffness times gap (exact for the product of two linear readings: per cell
    ``k0 g0 + (k0 dg + dk g0) / 2 + dk dg / 3``), ``G_CUM + side`` that of the gap and
    ``G_BAD + side`` the count of cells with a non-finite gap node; cell units (multiply by
    the grid step for radians). Cells with a non-finite node add nothing. Pure NumPy, at
    model build.
    """
    k = np.stack([tables.drive_stiffness_n_per_m, tables.back_stiffness_n_per_m]).astype(float)
    g = np.stack([tables.drive_gap_m, tables.back_gap_m]).astype(float)
    ok = np.isfinite(g[:, :-1]) & np.isfinite(g[:, 1:])                  # (2, cells)
    gz = np.where(np.isfinite(g), g, 0.0)
    g0, dg = gz[:, :-1], gz[:, 1:] - gz[:, :-1]
    k0, dk = k[:, :, :-1], k[:, :, 1:] - k[:, :, :-1]

    def running(cells):
        # summed in extended precision and rounded once: a window's whole cells are the
        # difference of two of these, so their rounding stays that of the table's total
        out = np.zeros(cells.shape[:-1] + (cells.shape[-1] + 1,), dtype=np.longdouble)
        out[..., 1:] = np.cumsum(cells.astype(np.longdouble), axis=-1)
        return out.astype(float)

    okk = ok[:, None, :]
    ck = running(np.where(okk, k0 + 0.5 * dk, 0.0))
    ckg = running(np.where(okk, k0 * g0[:, None] + 0.5 * (k0 * dg[:, None] + dk * g0[:, None])
                           + dk * dg[:, None] / 3.0, 0.0))
    cg = running(np.where(ok, g0 + 0.5 * dg, 0.0))
    bad = running((~ok).astype(float))
    return (np.ascontiguousarray(np.concatenate([k, ck, ckg])),
            np.ascontiguousarray(np.concatenate([g, cg, bad])))


def pack_contact_path(geo: np.ndarray, tables) -> None:
    """Write the contact path of both sides into ``geo`` (``G_END1_*``, ``G_ISPAN_*``).

    The ends are the first and last tabulated mesh-progress angles [rad] with a finite gap (the
    profiles can touch). On the drive flanks the mesh begins on gear 2's tip circle (low
    ``psi``) and ends on gear 1's; on the back flanks, whose gear-1 roll falls as the mesh
    progresses, the other way round. A side that never touches gets 0 (no stretch).
    """
    roll = np.asarray(tables.pair_roll_rad, dtype=float)
    for side, gap in enumerate((tables.drive_gap_m, tables.back_gap_m)):
        idx = np.flatnonzero(np.isfinite(np.asarray(gap, dtype=float)))
        lo, hi = (float(roll[idx[0]]), float(roll[idx[-1]])) if idx.size else (0.0, 0.0)
        end1, end2 = (hi, lo) if side == 0 else (lo, hi)
        geo[G_END1_DRIVE + 2 * side] = end1
        geo[G_ISPAN_DRIVE + 2 * side] = 1.0 / (end1 - end2) if end1 != end2 else 0.0


def n_contact_slots(pair_roll_rad: np.ndarray, pitch_angle_1_rad: float) -> int:
    """Slots needed so that the pairs inside the tabulated roll range never share one [1]."""
    span = float(pair_roll_rad[-1] - pair_roll_rad[0])
    return int(math.floor(span / pitch_angle_1_rad)) + 1
