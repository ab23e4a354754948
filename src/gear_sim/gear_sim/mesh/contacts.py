"""Potential contacts between two generated spur gears at given centres and rotations.

Each flank is held as parametric segments: the involute in closed form and the tip-rounding arc
analytically (the fillet never meets the mate, which :func:`gear_sim.mesh.geometry.pair_geometry`
guarantees by its interference check). For a tooth pair and one flank side three kinds of
contact are tried and the closest valid one is kept:

* involute-involute: the common normal is the internal common tangent of the two base circles
  *of the actual centres*; the separation is ``T1T2 - s1 - s2`` with ``s_i = rb_i t_i`` the roll
  lengths (closed form, exact for any centre position, so run-out changes the line of action);
* tip-rounding arc of one gear against the involute of the other: the distance from the arc
  centre to an involute along its normal (a tangent of the base circle) is ``rb (omega -
  omega_flank(R))``, exact; the contact normal is then tilted from the line of action (the
  paper's pressure-angle spikes);
* arc against arc (corner contact).

A candidate is valid when its foot lies on the involute segment (form radius to start of tip
rounding) and, for arcs, when the normal falls inside the arc's angular span.

Sign conventions: ``side = +1`` pairs the left (counter-clockwise facing) flanks, which carry the
load when gear 1 turns counter-clockwise and drives; ``side = -1`` pairs the right flanks. The
returned normal is the direction of the force that gear 1 applies to gear 2; a positive
separation is a gap, a negative one an overlap. Lengths in m, angles in rad.

Gear vector layout (``gear_vector``): ``[rb, psi_b, r_form, r_end, rho_t, r_c, omega_c, r_a]``.
"""
from __future__ import annotations

import math

import numpy as np

from gear_sim.dynamics._jit_cache import njit
from gear_sim.mesh.compliance import _hertz_constant, _tooth_compliance
from gear_sim.mesh.geometry import GearGeometry

CONTACT_NONE = -1
CONTACT_INVOLUTE = 0
CONTACT_TIP_1 = 1      # tip rounding of gear 1 on the involute of gear 2
CONTACT_TIP_2 = 2      # tip rounding of gear 2 on the involute of gear 1
CONTACT_TIP_TIP = 3


def gear_vector(g: GearGeometry) -> np.ndarray:
    """Scalars of a gear for the kernels (layout in the module docstring)."""
    return np.array([g.base_radius_m, g.base_half_angle_rad, g.form_radius_m,
                     g.tip_round_start_radius_m, g.tip_round_radius_m,
                     g.tip_round_centre_radius_m, g.tip_round_centre_angle_rad, g.tip_radius_m])


@njit(cache=True)
def _wrap(a):
    """Angle wrapped to (-pi, pi]."""
    # np.floor, not math.floor: NaN stays NaN in plain Python too (math.floor raises), as
    # in the compiled kernel; both give the same answers with NUMBA_DISABLE_JIT=1
    return a - 2.0 * math.pi * np.floor((a + math.pi) / (2.0 * math.pi))


@njit(cache=True, inline='always')
def _sqrt_or_nan(x):
    """``sqrt(x)``, NaN for ``x < 0``: what compiled ``math.sqrt`` gives, also in plain Python."""
    return math.sqrt(x) if x >= 0.0 else math.nan


@njit(cache=True)
def _point_to_flank(px, py, ox, oy, rb, theta_c, psi_b, side):
    """Signed normal distance from a point to an (extended) involute flank.

    Returns ``(d, nx, ny, roll_foot)``: ``d > 0`` outside the tooth, ``n`` the outward unit normal
    of the flank at the foot (pointing from the base-circle tangent point to the point) and the
    roll length of the foot ``sqrt(R_foot^2 - rb^2)``. ``d`` is ``nan`` inside the base circle.
    """
    dx = px - ox
    dy = py - oy
    rr = math.hypot(dx, dy)
    if rr <= rb:
        return math.nan, 0.0, 0.0, 0.0
    theta = math.atan2(dy, dx)
    omega = _wrap(side * (theta - theta_c))
    alpha = math.acos(rb / rr)
    lp = math.sqrt(rr * rr - rb * rb)
    d = rb * (omega - psi_b + math.tan(alpha) - alpha)
    th_b = theta - side * alpha
    nx = (px - ox - rb * math.cos(th_b)) / lp
    ny = (py - oy - rb * math.sin(th_b)) / lp
    return d, nx, ny, lp - d


@njit(cache=True)
def _in_span(ax, ay, bx, by, vx, vy):
    """True when direction ``v`` lies between directions ``a`` and ``b`` (span < pi)."""
    s = ax * by - ay * bx
    return (ax * vy - ay * vx) * s >= -1e-12 and (vx * by - vy * bx) * s >= -1e-12


@njit(cache=True)
def _arc_frame(ox, oy, gear, theta_c, side):
    """Arc centre, outward normal at the involute junction and radial direction at the centre."""
    rb = gear[0]
    psi_b = gear[1]
    r_end = gear[3]
    rho = gear[4]
    r_c = gear[5]
    om_c = gear[6]
    ang_c = theta_c + side * om_c
    cx = ox + r_c * math.cos(ang_c)
    cy = oy + r_c * math.sin(ang_c)
    a_end = math.acos(rb / r_end)
    ang_e = theta_c + side * (psi_b - (math.tan(a_end) - a_end))
    ex = ox + r_end * math.cos(ang_e)
    ey = oy + r_end * math.sin(ang_e)
    return cx, cy, (ex - cx) / rho, (ey - cy) / rho, math.cos(ang_c), math.sin(ang_c)


@njit(cache=True)
def _pair_contact(o1x, o1y, o2x, o2y, th1, th2, gear1, gear2, side, max_gap):
    """Closest valid contact between one flank of a gear-1 tooth and one of a gear-2 tooth.

    ``th1``/``th2`` are the world angles of the two teeth's centrelines [rad]; ``o`` the
    geometric centres; separations above ``max_gap`` [m] count as no contact (such distant
    candidates cannot close). Returns ``(gap, nx, ny, px, py, r_curv_1, r_curv_2, kind)`` with the
    contact point ``p`` midway between the two surfaces, ``n`` the force direction on gear 2 and
    ``r_curv`` the radii of curvature of the two surfaces there (``kind = -1``: none, gap inf).
    """
    best = math.inf
    bnx = 0.0
    bny = 0.0
    bpx = 0.0
    bpy = 0.0
    br1 = 0.0
    br2 = 0.0
    kind = -1
    rb1 = gear1[0]
    rb2 = gear2[0]
    lf1 = math.sqrt(gear1[2] ** 2 - rb1 ** 2)
    le1 = math.sqrt(gear1[3] ** 2 - rb1 ** 2)
    lf2 = math.sqrt(gear2[2] ** 2 - rb2 ** 2)
    le2 = math.sqrt(gear2[3] ** 2 - rb2 ** 2)
    # --- involute / involute along the internal common tangent of the actual base circles
    ux = o2x - o1x
    uy = o2y - o1y
    dist = math.hypot(ux, uy)
    ux /= dist
    uy /= dist
    vx = -uy
    vy = ux
    cg = (rb1 + rb2) / dist
    sg = _sqrt_or_nan(1.0 - cg * cg)     # NaN when the base circles overlap (no tangent)
    t1x = o1x + rb1 * (cg * ux - side * sg * vx)
    t1y = o1y + rb1 * (cg * uy - side * sg * vy)
    dx = side * cg * vx + sg * ux
    dy = side * cg * vy + sg * uy
    length = dist * sg
    ang_t1 = math.atan2(t1y - o1y, t1x - o1x)
    ang_t2 = math.atan2(-(t1y - o1y), -(t1x - o1x))
    s1 = rb1 * _wrap(side * (th1 - ang_t1) + gear1[1])
    s2 = rb2 * _wrap(side * (th2 - ang_t2) + gear2[1])
    if lf1 <= s1 <= le1 and lf2 <= s2 <= le2:
        gap = length - s1 - s2
        best = gap
        bnx = dx
        bny = dy
        bpx = t1x + (s1 + 0.5 * gap) * dx
        bpy = t1y + (s1 + 0.5 * gap) * dy
        br1 = s1
        br2 = s2
        kind = 0
    rho1 = gear1[4]
    rho2 = gear2[4]
    c1x, c1y, e1x, e1y, q1x, q1y = _arc_frame(o1x, o1y, gear1, th1, side)
    c2x, c2y, e2x, e2y, q2x, q2y = _arc_frame(o2x, o2y, gear2, th2, side)
    # --- tip rounding of gear 1 on the involute of gear 2
    d, nx, ny, roll = _point_to_flank(c1x, c1y, o2x, o2y, rb2, th2, gear2[1], side)
    if d == d and lf2 <= roll <= le2 and _in_span(e1x, e1y, q1x, q1y, -nx, -ny):
        gap = d - rho1
        if gap < best:
            best = gap
            bnx = -nx
            bny = -ny
            bpx = c1x - 0.5 * (rho1 + d) * nx
            bpy = c1y - 0.5 * (rho1 + d) * ny
            br1 = rho1
            br2 = roll
            kind = 1
    # --- tip rounding of gear 2 on the involute of gear 1
    d, nx, ny, roll = _point_to_flank(c2x, c2y, o1x, o1y, rb1, th1, gear1[1], side)
    if d == d and lf1 <= roll <= le1 and _in_span(e2x, e2y, q2x, q2y, -nx, -ny):
        gap = d - rho2
        if gap < best:
            best = gap
            bnx = nx
            bny = ny
            bpx = c2x - 0.5 * (rho2 + d) * nx
            bpy = c2y - 0.5 * (rho2 + d) * ny
            br1 = roll
            br2 = rho2
            kind = 2
    # --- arc on arc (corner contact)
    wx = c2x - c1x
    wy = c2y - c1y
    wd = math.hypot(wx, wy)
    if wd > 0.0:
        wx /= wd
        wy /= wd
        if _in_span(e1x, e1y, q1x, q1y, wx, wy) and _in_span(e2x, e2y, q2x, q2y, -wx, -wy):
            gap = wd - rho1 - rho2
            if gap < best:
                best = gap
                bnx = wx
                bny = wy
                bpx = c1x + (rho1 + 0.5 * gap) * wx
                bpy = c1y + (rho1 + 0.5 * gap) * wy
                br1 = rho1
                br2 = rho2
                kind = 3
    if best > max_gap:
        return math.inf, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1
    return best, bnx, bny, bpx, bpy, br1, br2, kind


@njit(cache=True)
def _load_frame(px, py, ox, oy, theta_c, side, fx, fy):
    """Load point and force components in a tooth frame (see ``_tooth_compliance``)."""
    cx = math.cos(theta_c)
    cy = math.sin(theta_c)
    lx = -side * cy
    ly = side * cx
    rx = px - ox
    ry = py - oy
    load_y = rx * cx + ry * cy
    load_e = rx * lx + ry * ly
    cos_b = -(fx * lx + fy * ly)
    sin_b = -(fx * cx + fy * cy)
    return load_y, load_e, cos_b, sin_b


@njit(cache=True)
def _contact_compliance(px, py, nx, ny, r1, r2, o1x, o1y, o2x, o2y, th1, th2, side,
                        scal1, mom1, area1, scal2, mom2, area2, nu):
    """Load-independent compliance constant ``C`` [m/N] of a contact.

    Global compliance of both teeth plus the constant part of Weber-Banaschek; the deflection is
    ``F (C - c_log ln F)``.
    """
    y1, e1, cb1, sb1 = _load_frame(px, py, o1x, o1y, th1, side, -nx, -ny)
    y2, e2, cb2, sb2 = _load_frame(px, py, o2x, o2y, th2, side, nx, ny)
    c_glob = (_tooth_compliance(scal1, mom1, area1, y1, e1, cb1, sb1)
              + _tooth_compliance(scal2, mom2, area2, y2, e2, cb2, sb2))
    r_eq = r1 * r2 / (r1 + r2)
    h1 = max(abs(e1), 1e-5)
    h2 = max(abs(e2), 1e-5)
    return c_glob + _hertz_constant(scal1[7], nu, scal1[9], r_eq, h1, h2)


def pair_contact(centre_1_m, centre_2_m, tooth_angle_1_rad: float, tooth_angle_2_rad: float,
                 gear_1: GearGeometry, gear_2: GearGeometry, side: int, *,
                 max_gap_m: float = math.inf) -> dict:
    """Python wrapper of the contact search for one tooth pair (for tests and inspection).

    Parameters
    ----------
    centre_1_m, centre_2_m : (float, float)
        Geometric centres of the gears [m].
    tooth_angle_1_rad, tooth_angle_2_rad : float
        World angles of the two teeth's centrelines [rad].
    gear_1, gear_2 : GearGeometry
        The gears.
    side : int
        +1 left flanks, -1 right flanks.
    max_gap_m : float
        Separations above this count as no contact [m].

    Returns
    -------
    dict
        ``gap_m`` (inf: no contact), ``normal`` (force direction on gear 2), ``point_m``,
        ``curvature_radii_m`` and ``kind`` (``CONTACT_*``).
    """
    if side not in (1, -1):
        raise ValueError('side must be +1 (left flanks) or -1 (right flanks).')
    out = _pair_contact(float(centre_1_m[0]), float(centre_1_m[1]), float(centre_2_m[0]),
                        float(centre_2_m[1]), float(tooth_angle_1_rad), float(tooth_angle_2_rad),
                        gear_vector(gear_1), gear_vector(gear_2), float(side),
                        float(max_gap_m))
    return {'gap_m': out[0], 'normal': np.array(out[1:3]), 'point_m': np.array(out[3:5]),
            'curvature_radii_m': np.array(out[5:7]), 'kind': int(out[7])}
