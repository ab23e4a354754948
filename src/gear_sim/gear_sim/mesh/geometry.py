"""Spur-gear tooth geometry as a rack generates it, and the geometry of the pair.

Each gear is cut by the basic rack of :class:`gear_sim.params.GearPairParams` (straight flanks at
the pressure angle, tip rounding of radius ``rack_tip_radius_per_module * m``, addendum
``rack_addendum_per_module * m`` which cuts the gear dedendum), optionally shifted radially by the
profile-shift coefficient. The gear blank has tip radius ``r + (rack_dedendum + x) m`` and its tip
corners are rounded by circles of radius ``gear_tip_radius_per_module * m`` tangent to the flank
and to the tip circle. Backlash is made by thinning both gears equally (a tangential rack offset,
i.e. a rotation of each generated flank towards the tooth centreline).

The flank is *generated*, not assumed: :func:`generate_half_profile` evaluates the envelope of the
rack in rolling motion (Litvin & Fuentes, *Gear Geometry and Applied Theory*, 2nd ed. 2004, ch. 6
and 10; equation of meshing: the common normal passes through the instantaneous centre, the pitch
point). The straight rack flank envelopes the involute, the rack tip rounding envelopes the
trochoidal fillet. The contact routines use the involute in closed form (tested against the
envelope) and the tip-rounding arcs analytically.

Conventions
-----------
* Tooth frame: polar radius ``R`` and angle ``omega`` from the tooth centreline towards the flank
  in question (each flank is the mirror of the other). ``omega_flank(R) = psi_b - inv(alpha_R)``
  on the involute, with ``psi_b`` the half angular thickness at the base circle (thinning
  included) and ``inv(a) = tan(a) - a``.
* World frame and flank names: see :mod:`gear_sim.mesh.tables`. The *left* flank of a tooth faces
  counter-clockwise; teeth are numbered 1..Z counter-clockwise.
* All lengths in m, angles in rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_sim.params import ConfigError, GearPairParams


def involute_function(alpha_rad):
    """``inv(alpha) = tan(alpha) - alpha`` [rad]."""
    return np.tan(alpha_rad) - alpha_rad


def _inverse_involute(value: float) -> float:
    """Solve ``inv(a) = value`` for ``a`` in (0, pi/2) by Newton's method."""
    a = (3.0 * value) ** (1.0 / 3.0)  # series start: inv(a) ~ a^3 / 3
    for _ in range(60):
        f = math.tan(a) - a - value
        a_new = a - f / (math.tan(a) ** 2)
        if abs(a_new - a) < 1e-15:
            return a_new
        a = a_new
    return a


@dataclass(frozen=True)
class GearGeometry:
    """Geometry of one generated gear. Lengths [m], angles [rad].

    Attributes
    ----------
    n_teeth : int
        Number of teeth.
    module_m, profile_shift : float
        Module [m] and profile-shift coefficient [1].
    pitch_radius_m : float
        Reference (generating) pitch radius ``z m / 2`` [m].
    base_radius_m : float
        Base circle radius [m].
    operating_pitch_radius_m : float
        Pitch radius at the operating centre distance [m].
    tip_radius_m, root_radius_m : float
        Tip (outside) and root circle radii [m].
    form_radius_m : float
        Radius where the generated involute starts (junction with the trochoidal fillet) [m].
    tip_round_start_radius_m : float
        Radius where the involute ends and the tip-rounding arc begins [m].
    tip_round_radius_m : float
        Gear tip rounding radius [m].
    tip_round_centre_radius_m, tip_round_centre_angle_rad : float
        Polar position of the tip-rounding arc centre in the tooth frame [m], [rad].
    base_half_angle_rad : float
        ``psi_b``: half angular tooth thickness at the base circle, thinning included [rad].
    thinning_half_angle_rad : float
        Angle by which each flank is turned towards the centreline for backlash [rad].
    reference_thickness_m : float
        Circular tooth thickness on the reference pitch circle, thinning included [m].
    operating_thickness_m : float
        Circular tooth thickness on the operating pitch circle, thinning included [m].
    root_half_angle_rad : float
        Angle from the centreline to the fillet / root-circle junction (Sainsot's theta_f) [rad].
    start_active_profile_radius_m : float
        Lowest radius reached by involute contact with the mate (start of active profile) [m].
    shaft_radius_m : float
        Bore radius [m].
    profile_radius_m, profile_angle_rad : ndarray
        Generated half profile (fillet, involute, tip arc, tip land), from the root junction to
        the tip centreline, as polar radius [m] and angle from the centreline [rad].
    """

    n_teeth: int
    module_m: float
    profile_shift: float
    pitch_radius_m: float
    base_radius_m: float
    operating_pitch_radius_m: float
    tip_radius_m: float
    root_radius_m: float
    form_radius_m: float
    tip_round_start_radius_m: float
    tip_round_radius_m: float
    tip_round_centre_radius_m: float
    tip_round_centre_angle_rad: float
    base_half_angle_rad: float
    thinning_half_angle_rad: float
    reference_thickness_m: float
    operating_thickness_m: float
    root_half_angle_rad: float
    start_active_profile_radius_m: float
    shaft_radius_m: float
    profile_radius_m: np.ndarray
    profile_angle_rad: np.ndarray

    @property
    def pitch_angle_rad(self) -> float:
        """Angular pitch ``2 pi / Z`` [rad]."""
        return 2.0 * math.pi / self.n_teeth

    def involute_half_angle_rad(self, radius_m):
        """Angle of the involute flank from the tooth centreline at radius ``R`` [rad]."""
        radius = np.asarray(radius_m, dtype=float)
        alpha = np.arccos(np.clip(self.base_radius_m / radius, -1.0, 1.0))
        return self.base_half_angle_rad - involute_function(alpha)

    def chordal_half_thickness_m(self, radius_m):
        """Half chordal thickness ``R sin(omega_flank(R))`` on the involute [m]."""
        radius = np.asarray(radius_m, dtype=float)
        return radius * np.sin(self.involute_half_angle_rad(radius))


@dataclass(frozen=True)
class PairGeometry:
    """Geometry of a spur pair at its nominal operating centre distance.

    Attributes
    ----------
    gear_1, gear_2 : GearGeometry
        The input (1) and output (2) gears.
    centre_distance_m : float
        Operating centre distance (zero-backlash centre distance of the un-thinned gears) [m].
    operating_pressure_angle_rad : float
        Working pressure angle ``acos((rb1 + rb2) / a)`` [rad].
    base_pitch_m : float
        Base pitch ``2 pi rb / Z`` [m] (the same for both gears).
    line_of_action_length_m : float
        Length of the common tangent between the base circles ``T1 T2`` [m].
    contact_ratio : float
        Transverse contact ratio from the tip circles (ISO 21771 definition) [1].
    involute_contact_ratio : float
        Contact ratio of the involute-involute action only (tip rounding excluded) [1].
    backlash_m : float
        Circumferential backlash on the operating pitch circle [m].
    normal_backlash_m : float
        Backlash along the line of action ``j cos(alpha_w)`` [m].
    face_width_m, youngs_modulus_pa, poisson_ratio : float
        Face width [m], Young modulus [Pa] and Poisson ratio [1].
    """

    gear_1: GearGeometry
    gear_2: GearGeometry
    centre_distance_m: float
    operating_pressure_angle_rad: float
    base_pitch_m: float
    line_of_action_length_m: float
    contact_ratio: float
    involute_contact_ratio: float
    backlash_m: float
    normal_backlash_m: float
    face_width_m: float
    youngs_modulus_pa: float
    poisson_ratio: float

    @property
    def pitch_angle_1_rad(self) -> float:
        """Angular pitch of gear 1 [rad]."""
        return self.gear_1.pitch_angle_rad


# --------------------------------------------------------------------------------------------
# Rack generation
# --------------------------------------------------------------------------------------------

def _rack_corner(gp: GearPairParams, n_teeth: int, shift: float):
    """Rack flank constant and tip-rounding centre in the generation frame.

    Generation frame: gear centre at the origin, tooth centred on +y, rolling (pitch) line
    ``y = r``; the rack tooth to the right of the gear tooth has its centre at ``x = pi m / 2``.
    Its left flank is ``x cos(a) + y sin(a) = K``; returns ``(r, K, x_c, y_c, rho)``.
    """
    m = gp.module_m
    a = gp.pressure_angle_rad
    r = 0.5 * n_teeth * m
    rho = gp.rack_tip_radius_per_module * m
    k_flank = (0.25 * math.pi * m + (r + shift * m) * math.tan(a)) * math.cos(a)
    y_c = r + shift * m - gp.rack_addendum_per_module * m + rho
    x_c = (rho + k_flank - y_c * math.sin(a)) / math.cos(a)
    return r, k_flank, x_c, y_c, rho


def generate_half_profile(gp: GearPairParams, n_teeth: int, shift: float, *,
                          n_fillet: int = 120, n_flank: int = 200):
    """Envelope of the basic rack: trochoidal fillet and involute of one (un-thinned) flank.

    The gear turns by ``phi`` counter-clockwise while the rack translates by ``-r phi`` (rolling
    without slip on the pitch circle). The generated point is where the rack normal passes
    through the pitch point ``P = (0, r)`` (Litvin & Fuentes 2004, eq. of meshing), taken on the
    rack side away from ``P``; it is turned back by ``-phi`` into the gear frame.

    Parameters
    ----------
    gp : GearPairParams
        Rack and gear data.
    n_teeth : int
        Number of teeth of the gear being cut.
    shift : float
        Profile-shift coefficient [1].
    n_fillet, n_flank : int
        Number of envelope points on the fillet and on the flank.

    Returns
    -------
    fillet_radius_m, fillet_angle_rad, flank_radius_m, flank_angle_rad : ndarray
        Polar coordinates in the tooth frame (angle from the centreline), radius ascending.
    """
    r, k_flank, x_c, y_c, rho = _rack_corner(gp, n_teeth, shift)
    a = gp.pressure_angle_rad
    p_pt = np.array([0.0, r])
    # Fillet: the rack-tip arc, from its lowest point (root circle) to its flank tangent point.
    phi_a = x_c / r
    phi_b = (x_c + (r - y_c) / math.tan(a)) / r
    s = np.linspace(0.0, 1.0, n_fillet)
    phi = phi_a + (phi_b - phi_a) * s ** 1.5   # denser near the root, where curvature is high
    cx = x_c - r * phi
    dx = p_pt[0] - cx
    dy = p_pt[1] - y_c
    dist = np.hypot(dx, dy)
    qx = cx - rho * dx / dist
    qy = y_c - rho * dy / dist
    fx, fy = _rotate(qx, qy, -phi)
    # Flank: the straight rack flank from its tangent point with the tip arc up to beyond the
    # gear tip; the generated point is the foot of the normal from P onto the moved flank line.
    ra = r + (gp.rack_dedendum_per_module + shift) * gp.module_m
    rb = r * math.cos(a)
    s_form = r * math.sin(a) - (r - (y_c - rho * math.sin(a))) / math.sin(a)
    s_tip = math.sqrt(max(ra ** 2 - rb ** 2, 0.0)) * 1.02
    roll = np.linspace(max(s_form, 0.0), s_tip, n_flank)
    # Along the generating line of action, distance from P is (r sin(a) - roll).
    dist_from_p = r * math.sin(a) - roll
    # Rack offset for which the foot of the normal from P lies that far below P.
    phi_f = (k_flank - r * math.sin(a) + dist_from_p) / (r * math.cos(a))
    f_val = r * phi_f * math.cos(a) + r * math.sin(a) - k_flank
    gx = 0.0 - f_val * math.cos(a)
    gy = r - f_val * math.sin(a)
    ix, iy = _rotate(gx, gy, -phi_f)
    return np.hypot(fx, fy), np.arctan2(fx, fy), np.hypot(ix, iy), np.arctan2(ix, iy)


def _rotate(x, y, ang):
    c, s = np.cos(ang), np.sin(ang)
    return c * x - s * y, s * x + c * y


# --------------------------------------------------------------------------------------------
# Gear and pair
# --------------------------------------------------------------------------------------------

def _gear(gp: GearPairParams, which: int, r_w: float, thinning: float) -> GearGeometry:
    n_teeth = gp.n_teeth_1 if which == 1 else gp.n_teeth_2
    shift = gp.profile_shift_1 if which == 1 else gp.profile_shift_2
    key_z = f'gears.n_teeth_{which}'
    key_x = f'gears.profile_shift_{which}'
    m = gp.module_m
    a = gp.pressure_angle_rad
    r = 0.5 * n_teeth * m
    rb = r * math.cos(a)
    ra = r + (gp.rack_dedendum_per_module + shift) * m
    rf = r + (shift - gp.rack_addendum_per_module) * m
    _, _, x_c, y_c, rho = _rack_corner(gp, n_teeth, shift)
    if x_c > 0.5 * math.pi * m:
        raise ConfigError('gears.rack_tip_radius_per_module = '
                          f'{gp.rack_tip_radius_per_module:g}: the rack tip roundings of one '
                          'rack tooth overlap (no flat rack tip left); reduce it')
    if y_c >= r - 1e-12 * m and rho > 0.0:
        # The rack tip-rounding centre on (or above) the rolling line: every normal of the tip
        # arc passes through the pitch point at one instant, so the trochoidal fillet collapses
        # to a point and the envelope is undefined.
        x_max = gp.rack_addendum_per_module - gp.rack_tip_radius_per_module
        raise ConfigError(f'{key_x} = {shift:g}: the rack tip-rounding centre reaches the rolling '
                          f'line, so the rack generates no fillet; use {key_x} < {x_max:.3f} '
                          '(rack_addendum_per_module - rack_tip_radius_per_module)')
    # Undercut (ISO 21771): the lowest point of the straight rack flank must not go below the
    # interference point of the generating line of action, i.e. the involute must start at a
    # non-negative roll length.
    s_form = r * math.sin(a) - (r - (y_c - rho * math.sin(a))) / math.sin(a)
    if s_form < 0.0:
        x_min = ((gp.rack_addendum_per_module * m - gp.rack_tip_radius_per_module * m
                  * (1.0 - math.sin(a))) - r * math.sin(a) ** 2) / m
        raise ConfigError(f'{key_z} = {n_teeth}: the rack undercuts the teeth (involute would '
                          f'start below the base circle); use {key_x} >= {x_min:.3f}')
    r_form = math.hypot(rb, s_form)
    if rf <= gp.shaft_radius_m:
        raise ConfigError(f'gears.shaft_radius_m = {gp.shaft_radius_m:g} m is not below the root '
                          f'radius {rf:g} m of gear {which}')
    # Half angular thickness at the base circle (thinned by the backlash share).
    s_ref = m * (0.5 * math.pi + 2.0 * shift * math.tan(a))
    psi_b = s_ref / (2.0 * r) + float(involute_function(a)) - thinning
    # Tip rounding: arc of radius rho_t tangent to the tip circle and to the involute.
    rho_t = gp.gear_tip_radius_per_module * m
    r_c = ra - rho_t
    if r_c <= rb:
        raise ConfigError(f'gears.gear_tip_radius_per_module = {gp.gear_tip_radius_per_module:g}'
                          f': tip rounding of gear {which} reaches the base circle')
    omega_flank_c = psi_b - float(involute_function(math.acos(rb / r_c)))
    omega_c = omega_flank_c - rho_t / rb
    if omega_c <= 0.0:
        raise ConfigError(f'{key_x} = {shift:g}: the teeth of gear {which} are pointed (no tip '
                          f'land left beside the {rho_t:g} m tip rounding); reduce the shift or '
                          'gears.rack_dedendum_per_module')
    l_end = math.sqrt(r_c ** 2 - rb ** 2) + rho_t
    r_end = math.hypot(rb, l_end)
    if r_end <= r_form:
        raise ConfigError(f'{key_z} = {n_teeth}: no involute left between the fillet and the tip '
                          'rounding')
    # Half profile: generated fillet + involute (closed form, identical to the envelope), tip
    # arc and tip land.
    fil_r, fil_w, _, _ = generate_half_profile(gp, n_teeth, shift)
    fil_w = fil_w - thinning
    inv_r = np.linspace(r_form, r_end, 160)[1:]
    inv_w = psi_b - involute_function(np.arccos(rb / inv_r))
    # Arc from the involute tangent point to the tip circle, about its centre.
    cx, cy = r_c * math.sin(omega_c), r_c * math.cos(omega_c)
    ex = r_end * math.sin(psi_b - float(involute_function(math.acos(rb / r_end))))
    ey = r_end * math.cos(psi_b - float(involute_function(math.acos(rb / r_end))))
    ang0 = math.atan2(ey - cy, ex - cx)
    ang1 = math.atan2(math.cos(omega_c), math.sin(omega_c))   # radial direction of the centre
    if ang1 < ang0:
        ang1 += 2.0 * math.pi
    arc_t = np.linspace(ang0, ang1, 40)[1:]
    ax = cx + rho_t * np.cos(arc_t)
    ay = cy + rho_t * np.sin(arc_t)
    land_w = np.linspace(omega_c, 0.0, 20)[1:]
    prof_r = np.concatenate([fil_r, inv_r, np.hypot(ax, ay), np.full(land_w.size, ra)])
    prof_w = np.concatenate([fil_w, inv_w, np.arctan2(ax, ay), land_w])
    theta_f = float(fil_w[0])
    op_thick = 2.0 * r_w * (psi_b - float(involute_function(math.acos(rb / r_w))))
    return GearGeometry(
        n_teeth=n_teeth, module_m=m, profile_shift=shift, pitch_radius_m=r, base_radius_m=rb,
        operating_pitch_radius_m=r_w, tip_radius_m=ra, root_radius_m=rf, form_radius_m=r_form,
        tip_round_start_radius_m=r_end, tip_round_radius_m=rho_t, tip_round_centre_radius_m=r_c,
        tip_round_centre_angle_rad=omega_c, base_half_angle_rad=psi_b,
        thinning_half_angle_rad=thinning,
        reference_thickness_m=2.0 * r * (psi_b - float(involute_function(a))),
        operating_thickness_m=op_thick, root_half_angle_rad=theta_f,
        start_active_profile_radius_m=float('nan'), shaft_radius_m=gp.shaft_radius_m,
        profile_radius_m=prof_r, profile_angle_rad=prof_w)


def pair_geometry(gears: GearPairParams) -> PairGeometry:
    """Generate both gears and the pair geometry; reject non-physical designs.

    The operating centre distance is the zero-backlash one of the un-thinned gears,
    ``inv(alpha_w) = inv(alpha) + 2 tan(alpha) (x1 + x2) / (z1 + z2)``,
    ``a = (r1 + r2) cos(alpha) / cos(alpha_w)`` (ISO 21771); the backlash ``j`` is then made by
    thinning each gear by ``j / 2`` on the operating pitch circle.

    Raises
    ------
    ConfigError
        Undercut, interference (the mate's tip circle reaches below the form circle), pointed
        teeth, a contact ratio below 1, or a bore above the root circle; the message names the
        parameter.
    """
    gp = gears
    z1, z2 = gp.n_teeth_1, gp.n_teeth_2
    a0 = gp.pressure_angle_rad
    m = gp.module_m
    inv_w = float(involute_function(a0)) + 2.0 * math.tan(a0) * (
        gp.profile_shift_1 + gp.profile_shift_2) / (z1 + z2)
    if inv_w <= 0.0:
        # inv(alpha_w) <= 0 has no working pressure angle: the negative shifts pull the centres
        # closer than the teeth allow (the series start of the inverse would go complex)
        x_sum_min = -float(involute_function(a0)) * (z1 + z2) / (2.0 * math.tan(a0))
        raise ConfigError(f'gears.profile_shift_1 + gears.profile_shift_2 = '
                          f'{gp.profile_shift_1 + gp.profile_shift_2:g} leaves no working '
                          f'pressure angle (inv(alpha_w) = {inv_w:.3g} <= 0); the sum must '
                          f'exceed {x_sum_min:.3f}')
    alpha_w = _inverse_involute(inv_w)
    r1, r2 = 0.5 * z1 * m, 0.5 * z2 * m
    centre = (r1 + r2) * math.cos(a0) / math.cos(alpha_w)
    rw1, rw2 = centre * z1 / (z1 + z2), centre * z2 / (z1 + z2)
    j = gp.backlash_m
    g1 = _gear(gp, 1, rw1, 0.25 * j / rw1)
    g2 = _gear(gp, 2, rw2, 0.25 * j / rw2)
    rb1, rb2 = g1.base_radius_m, g2.base_radius_m
    p_b = 2.0 * math.pi * rb1 / z1
    length = math.sqrt(centre ** 2 - (rb1 + rb2) ** 2)
    roll_tip1 = math.sqrt(g1.tip_radius_m ** 2 - rb1 ** 2)
    roll_tip2 = math.sqrt(g2.tip_radius_m ** 2 - rb2 ** 2)
    eps = (roll_tip1 + roll_tip2 - length) / p_b
    roll_end1 = math.sqrt(g1.tip_round_start_radius_m ** 2 - rb1 ** 2)
    roll_end2 = math.sqrt(g2.tip_round_start_radius_m ** 2 - rb2 ** 2)
    eps_inv = (roll_end1 + roll_end2 - length) / p_b
    # Interference: the mate's tip circle must stay on the involute (above the form circle).
    sap = []
    for which, g, roll_mate_tip, roll_mate_end in ((1, g1, roll_tip2, roll_end2),
                                                   (2, g2, roll_tip1, roll_end1)):
        roll_low = length - roll_mate_tip
        roll_form = math.sqrt(g.form_radius_m ** 2 - g.base_radius_m ** 2)
        if roll_low < roll_form:
            other = 2 if which == 1 else 1
            raise ConfigError(
                f'gears.n_teeth_{which}: tip interference - the tip circle of gear {other} '
                f'reaches below the form circle of gear {which} (roll {roll_low * 1e3:.3f} mm < '
                f'{roll_form * 1e3:.3f} mm); change gears.profile_shift_{which} or '
                f'gears.rack_addendum_per_module')
        sap.append(math.hypot(g.base_radius_m, length - roll_mate_end))
    if eps < 1.0:
        raise ConfigError(f'gears.rack_dedendum_per_module = {gp.rack_dedendum_per_module:g}: '
                          f'transverse contact ratio {eps:.3f} is below 1')
    g1 = _replace_sap(g1, sap[0])
    g2 = _replace_sap(g2, sap[1])
    return PairGeometry(
        gear_1=g1, gear_2=g2, centre_distance_m=centre, operating_pressure_angle_rad=alpha_w,
        base_pitch_m=p_b, line_of_action_length_m=length, contact_ratio=eps,
        involute_contact_ratio=eps_inv, backlash_m=j, normal_backlash_m=j * math.cos(alpha_w),
        face_width_m=gp.face_width_m, youngs_modulus_pa=gp.youngs_modulus_pa,
        poisson_ratio=gp.poisson_ratio)


def _replace_sap(g: GearGeometry, sap: float) -> GearGeometry:
    import dataclasses
    return dataclasses.replace(g, start_active_profile_radius_m=sap)
