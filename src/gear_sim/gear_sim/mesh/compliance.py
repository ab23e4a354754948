"""Tooth compliance: global (tooth + body) deflection and nonlinear Hertzian local contact.

Why analytical: the paper's group ([2] Fernandez del Rincon et al., Mech. Mach. Theory 61, 2013)
computes the global deflection with a finite-element model of the tooth and body and adds an
analytical nonlinear Hertzian term. A finite-element model per contact position is far too slow
for start-up tables and for a 1800-position sweep in under 2 s, so we use the established
analytical stand-in for the global part:

* **Potential-energy (cantilever) method** over the *generated* half profile (fillet + involute +
  tip rounding), clamped at the chord of the fillet / root-circle junctions: bending, shear and
  axial compression (Yang & Lin, ASME J. Mech. Trans. Autom. Des. 109, 1987; Tian, MSc thesis,
  Univ. Alberta, 2004; Chaari, Fakhfakh & Haddar, Eur. J. Mech. A 28, 2009)::

      1/k_b = int_0^d [(d - y) cos(b) - e sin(b)]^2 / (E I(y)) dy,   I = (2 h)^3 w / 12
      1/k_s = int_0^d 1.2 cos(b)^2 / (G A(y)) dy,                     A = 2 h w
      1/k_a = int_0^d sin(b)^2 / (E A(y)) dy

  with ``h(y)`` the half thickness of the generated profile at height ``y`` above the clamp,
  ``d`` and ``e`` the height and lateral offset of the load point and ``b`` the angle between
  the force and the perpendicular to the tooth centreline. The integrals are tabulated once as
  cumulative moments of ``1/I`` and ``1/A``, so any load point and any force direction (a tilted
  tip-rounding contact included) costs a few interpolations.
* **Fillet-foundation (body) term** of Sainsot, Velex & Duverger (ASME J. Mech. Des. 126, 2004)::

      1/k_f = cos(b)^2 / (E w) [L* (u_f/S_f)^2 + M* (u_f/S_f) + P* (1 + Q* tan(b)^2)]

  with their polynomial fits ``X*(h_fi, theta_f)`` (``h_fi = r_f / r_bore``).
* **Local contact**: Weber-Banaschek line-contact approach of two cylinders referred to points at
  depths ``h1, h2`` (the tooth half thicknesses at the contact), as used by Sainsot et al. 2004
  and Cornell (1981)::

      delta_H = 2 F (1 - nu^2) / (pi E w) [ln(2 h1 / a) + ln(2 h2 / a) - nu / (1 - nu)],
      a^2 = 8 F R_eq (1 - nu^2) / (pi E w)

  which is nonlinear in ``F`` (``delta_H / F`` falls as ``ln F`` grows).

Plane stress (``E``, not ``E / (1 - nu^2)``) is used for the beam and the foundation because the
Table 1 face width (6.35 mm) is of the order of the tooth thickness (narrow tooth).
All compliances in m/N, lengths in m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_sim.dynamics._jit_cache import njit
from gear_sim.mesh.geometry import GearGeometry

# Sainsot, Velex & Duverger (2004), table 1: rows L*, M*, P*, Q*; columns A..F of
# X* = A / theta_f^2 + B h_fi^2 + C h_fi / theta_f + D / theta_f + E h_fi + F.
_SAINSOT_COEFFICIENTS = np.array([
    [-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045],
    [60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086],
    [-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236],
    [-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904],
])

SHEAR_FACTOR = 1.2   # rectangular section (Timoshenko), as in Yang & Lin and Tian


@dataclass(frozen=True)
class ToothComplianceTable:
    """Cumulative potential-energy integrals of one tooth, for any load point and direction.

    Attributes
    ----------
    height_m : ndarray
        Heights ``y`` above the clamp chord along the centreline [m], ascending from 0.
    half_thickness_m : ndarray
        Half thickness ``h(y)`` of the generated profile [m].
    inv_inertia_moments : ndarray, shape (3, n)
        ``int_0^y eta^k * 12 / (w (2 h)^3) d eta`` for k = 0, 1, 2 [m^-4 m^(k+1)].
    inv_area_integral : ndarray
        ``int_0^y 1 / (2 h w) d eta`` [m^-1].
    clamp_radius_m : float
        Centreline coordinate of the clamp chord ``r_f cos(theta_f)`` [m].
    root_radius_m : float
        Root circle radius ``r_f`` [m].
    root_chord_m : float
        Sainsot's ``S_f = 2 r_f sin(theta_f)`` [m].
    sainsot_lmpq : ndarray, shape (4,)
        ``L*, M*, P*, Q*`` at this gear's ``h_fi`` and ``theta_f``.
    youngs_modulus_pa, shear_modulus_pa, face_width_m : float
        Material and width.
    """

    height_m: np.ndarray
    half_thickness_m: np.ndarray
    inv_inertia_moments: np.ndarray
    inv_area_integral: np.ndarray
    clamp_radius_m: float
    root_radius_m: float
    root_chord_m: float
    sainsot_lmpq: np.ndarray
    youngs_modulus_pa: float
    shear_modulus_pa: float
    face_width_m: float

    def packed(self) -> np.ndarray:
        """All scalars in one float64 vector for the Numba kernels (see ``_tooth_compliance``)."""
        return np.array([self.clamp_radius_m, self.root_radius_m, self.root_chord_m,
                         *self.sainsot_lmpq, self.youngs_modulus_pa, self.shear_modulus_pa,
                         self.face_width_m, self.height_m[1] - self.height_m[0]])


def sainsot_coefficients(root_radius_m: float, bore_radius_m: float,
                         root_half_angle_rad: float) -> np.ndarray:
    """``L*, M*, P*, Q*`` of Sainsot et al. (2004) for ``h_fi = r_f / r_bore`` and ``theta_f``."""
    h = root_radius_m / bore_radius_m
    t = root_half_angle_rad
    basis = np.array([1.0 / t ** 2, h ** 2, h / t, 1.0 / t, h, 1.0])
    return _SAINSOT_COEFFICIENTS @ basis


def tooth_compliance_table(gear: GearGeometry, *, face_width_m: float, youngs_modulus_pa: float,
                           poisson_ratio: float, n_grid: int = 2001) -> ToothComplianceTable:
    """Tabulate the potential-energy integrals over the generated half profile of ``gear``."""
    x = gear.profile_radius_m * np.sin(gear.profile_angle_rad)
    y = gear.profile_radius_m * np.cos(gear.profile_angle_rad)
    y_clamp = float(y[0])
    y_top = float(y[-1])
    eta = np.linspace(0.0, y_top - y_clamp, n_grid)
    # The half profile is monotonic in y (checked in the tests); the running max guards rounding.
    half = np.interp(eta + y_clamp, np.maximum.accumulate(y), x)
    half = np.maximum(half, 1e-3 * float(np.max(half)))   # the tip land closes at the centreline
    w = face_width_m
    inv_i = 12.0 / (w * (2.0 * half) ** 3)
    inv_a = 1.0 / (2.0 * half * w)
    moments = np.empty((3, n_grid))
    for k in range(3):
        moments[k] = _cumtrapz(eta ** k * inv_i, eta)
    g_mod = youngs_modulus_pa / (2.0 * (1.0 + poisson_ratio))
    theta_f = gear.root_half_angle_rad
    return ToothComplianceTable(
        height_m=eta, half_thickness_m=half, inv_inertia_moments=moments,
        inv_area_integral=_cumtrapz(inv_a, eta), clamp_radius_m=y_clamp,
        root_radius_m=gear.root_radius_m,
        root_chord_m=2.0 * gear.root_radius_m * math.sin(theta_f),
        sainsot_lmpq=sainsot_coefficients(gear.root_radius_m, gear.shaft_radius_m, theta_f),
        youngs_modulus_pa=youngs_modulus_pa, shear_modulus_pa=g_mod, face_width_m=w)


def _cumtrapz(f: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.zeros_like(f)
    out[1:] = np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(x))
    return out


@njit(cache=True)
def _interp_uniform(values, step, x):
    """Linear interpolation on a uniform grid starting at 0 (clamped at both ends)."""
    n = values.shape[0]
    s = x / step
    if s <= 0.0:
        return values[0]
    i = int(s)
    if i >= n - 1:
        return values[n - 1]
    t = s - i
    return values[i] * (1.0 - t) + values[i + 1] * t


@njit(cache=True)
def _tooth_compliance(scal, moments, inv_area, load_y, load_e, cos_b, sin_b):
    """Global compliance of one tooth [m/N] for a unit force at ``(load_y, load_e)``.

    ``scal`` is :meth:`ToothComplianceTable.packed`; ``load_y`` is the centreline coordinate of
    the load point (polar ``R cos(omega)``) [m], ``load_e`` its lateral offset ``R sin(omega)``
    [m]; ``cos_b`` / ``sin_b`` the components of the unit force perpendicular to the centreline
    (towards it) and along it (towards the root).
    """
    y_clamp = scal[0]
    r_f = scal[1]
    s_f = scal[2]
    e_mod = scal[7]
    g_mod = scal[8]
    width = scal[9]
    step = scal[10]
    d = load_y - y_clamp
    j0 = _interp_uniform(moments[0], step, d)
    j1 = _interp_uniform(moments[1], step, d)
    j2 = _interp_uniform(moments[2], step, d)
    ka = _interp_uniform(inv_area, step, d)
    bend = (cos_b * cos_b * (d * d * j0 - 2.0 * d * j1 + j2)
            - 2.0 * cos_b * sin_b * load_e * (d * j0 - j1)
            + load_e * load_e * sin_b * sin_b * j0) / e_mod
    shear = 1.2 * cos_b * cos_b * ka / g_mod
    axial = sin_b * sin_b * ka / e_mod
    # Sainsot et al. (2004): u_f from the root circle to where the load line crosses the axis.
    tan_b = sin_b / cos_b
    u_f = load_y - load_e * tan_b - r_f
    ratio = u_f / s_f
    found = cos_b * cos_b / (e_mod * width) * (
        scal[3] * ratio * ratio + scal[4] * ratio + scal[5] * (1.0 + scal[6] * tan_b * tan_b))
    return bend + shear + axial + found


@njit(cache=True)
def _hertz_constant(e_mod, nu, width, r_eq, h1, h2):
    """Load-independent part of the Weber-Banaschek compliance (see :func:`hertz_deflection`)."""
    cw = 2.0 * (1.0 - nu * nu) / (math.pi * e_mod * width)
    return cw * (math.log(4.0 * h1 * h2 * math.pi * e_mod * width
                          / (8.0 * r_eq * (1.0 - nu * nu))) - nu / (1.0 - nu))


@njit(cache=True)
def _deflection(force, c_const, c_log):
    """Contact-pair deflection ``F (C - c_log ln F)`` [m] (global + Weber-Banaschek)."""
    if force <= 0.0:
        return 0.0
    return force * (c_const - c_log * math.log(force))


@njit(cache=True)
def _force_from_overlap(overlap, c_const, c_log):
    """Invert :func:`_deflection`: the force [N] whose deflection equals ``overlap`` [m].

    Returns ``(force, d_force / d_overlap)``; Newton's method on ``ln F`` (the deflection is
    convex in ``ln F`` over the physical range, so it converges from the linear estimate).
    """
    if overlap <= 0.0:
        return 0.0, 0.0
    z = math.log(overlap / c_const)
    for _ in range(6):
        # fixed-point start: F = overlap / (C - c_log ln F)
        z = math.log(overlap / (c_const - c_log * z))
    for _ in range(50):
        f = math.exp(z)
        g = f * (c_const - c_log * z) - overlap
        dg = f * (c_const - c_log * z - c_log)
        dz = g / dg
        z -= dz
        if abs(dz) < 1e-13:
            break
    f = math.exp(z)
    slope = 1.0 / (c_const - c_log * z - c_log)
    return f, slope


def hertz_log_coefficient(youngs_modulus_pa: float, poisson_ratio: float,
                          face_width_m: float) -> float:
    """``c_log = 2 (1 - nu^2) / (pi E w)`` [m/N] of the Weber-Banaschek formula."""
    return 2.0 * (1.0 - poisson_ratio ** 2) / (math.pi * youngs_modulus_pa * face_width_m)


def hertz_deflection(force_n, *, youngs_modulus_pa: float, poisson_ratio: float,
                     face_width_m: float, radius_eq_m: float, depth_1_m: float,
                     depth_2_m: float):
    """Weber-Banaschek local approach of a line contact [m] (see module docstring).

    Parameters
    ----------
    force_n : float or ndarray
        Normal force [N] (> 0).
    radius_eq_m : float
        Equivalent radius of curvature ``R1 R2 / (R1 + R2)`` [m].
    depth_1_m, depth_2_m : float
        Depths of the reference points (tooth half thicknesses at the contact) [m].
    """
    f = np.asarray(force_n, dtype=float)
    nu, e, w = poisson_ratio, youngs_modulus_pa, face_width_m
    a = np.sqrt(8.0 * f * radius_eq_m * (1 - nu ** 2) / (math.pi * e * w))
    return 2.0 * f * (1 - nu ** 2) / (math.pi * e * w) * (
        np.log(2.0 * depth_1_m / a) + np.log(2.0 * depth_2_m / a) - nu / (1 - nu))
