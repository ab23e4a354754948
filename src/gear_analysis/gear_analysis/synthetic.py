"""Physics-based synthetic rig signals: a quasi-static load-sharing model of a spur pair.

Used by the tests and as the fallback calibration set while no simulator data exist. It is *not*
the project's simulator (``gear_sim``); it keeps only what sets the two faults apart:

* the mesh: tooth pair ``p`` enters contact when the gear-1 roll along the line of action,
  ``s = phi r_b + u(phi)``, reaches ``p p_b``, and leaves it a contact ratio later; its stiffness
  varies along the path (``k0 (0.75 + 0.25 sin(pi s_p / (eps p_b)))``);
* index error (paper eq. 3): tooth ``i`` of gear ``g`` sits ``e_g[i]`` ahead along the line of
  action (a per-tooth constant), so its pair's geometric gap is ``-(e_1[i1] + e_2[i2])``;
* run-out (eq. 4): the gear centre moves by ``u(phi) = e cos(phi + theta_e)`` along the line of
  action: the whole approach and the mesh progress shift smoothly, once per turn;
* load sharing: the transmitted force ``F = T / r_b`` is carried by the pairs in contact,
  ``F = sum_p k_p max(0, x - g_p)``, solved exactly for the approach ``x`` (two pairs at most
  for a contact ratio below 2);
* LTE (eq. 5) = ``(x + u) / r_b`` [rad]; a bearing-force proxy = ``k_mean (x - mean x)`` [N];
* a non-synchronous modulation of the stiffness (the bearings' varying compliance, about 3.6
  orders for the 209 bearing) and seeded white sensor noise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SyntheticPair:
    """Geometry and stiffness of the synthetic pair (defaults: Table 1 rig, 28:28, m 3.175 mm).

    Attributes
    ----------
    n_teeth_1, n_teeth_2 : int
        Teeth [1].
    base_radius_1_m : float
        Base radius of gear 1 [m].
    contact_ratio : float
        Transverse contact ratio [1] (below 2).
    pair_stiffness_n_per_m : float
        Peak single-pair stiffness [N/m] (ISO 6336 c' 14 N/(mm um) x 6.35 mm).
    """

    n_teeth_1: int = 28
    n_teeth_2: int = 28
    base_radius_1_m: float = 0.5 * 3.175e-3 * 28 * np.cos(np.deg2rad(20.0))
    contact_ratio: float = 1.6
    pair_stiffness_n_per_m: float = 8.9e7

    @property
    def base_pitch_m(self) -> float:
        """Base pitch ``2 pi r_b1 / Z_1`` [m]."""
        return 2.0 * np.pi * self.base_radius_1_m / self.n_teeth_1


def eq3_index_error(n_teeth: int, amplitudes_m, *, reference_tooth: int = 1,
                    phase_rad: float = 0.0) -> np.ndarray:
    """Per-tooth index error of the paper's eq. 3 (tooth 1 first) [m].

    ``e(i) = sum_n A_n sin(n (i - i_ref) theta_p + phase)``, zero at the reference tooth when the
    phase is zero, with ``theta_p = 2 pi / Z``.
    """
    i = np.arange(n_teeth) - (reference_tooth - 1)
    theta_p = 2.0 * np.pi / n_teeth
    out = np.zeros(n_teeth)
    for n, amp in enumerate(np.atleast_1d(amplitudes_m), start=1):
        out += amp * np.sin(n * i * theta_p + phase_rad)
    return out


def quasi_static_signals(phi_rad, *, torque_n_m: float, pair: SyntheticPair = SyntheticPair(),
                         index_error_1_m=None, index_error_2_m=None,
                         runout_m: float = 0.0, runout_angle_rad: float = 0.0,
                         modulation: float = 0.0, modulation_order: float = 3.6,
                         lte_noise_rad: float = 0.0, force_noise_n: float = 0.0,
                         seed: int = 0) -> dict:
    """LTE and a bearing-force proxy of the synthetic pair at gear-1 angles ``phi_rad``.

    Parameters
    ----------
    phi_rad : array_like
        Gear-1 angle in the direction of rotation, increasing [rad].
    torque_n_m : float or array_like
        Transmitted torque on gear 1 [N m], constant or per sample (quasi-static).
    index_error_1_m, index_error_2_m : array_like, optional
        Per-tooth index errors along the line of action [m] (tooth 1 first).
    runout_m, runout_angle_rad : float
        Run-out of gear 1 along the line of action: ``e cos(phi + theta_e)`` [m], [rad].
    modulation, modulation_order : float
        Relative stiffness modulation [1] at a non-synchronous order [1].
    lte_noise_rad, force_noise_n : float
        Standard deviations of white noise added to LTE [rad] and force [N].
    seed : int
        Seed of the noise generator.

    Returns
    -------
    dict
        ``lte_rad``, ``force_n``, ``theta_2_rad`` (gear-2 angle, increasing) arrays.
    """
    phi = np.asarray(phi_rad, dtype=float)
    z1, z2 = pair.n_teeth_1, pair.n_teeth_2
    e1 = np.zeros(z1) if index_error_1_m is None else np.asarray(index_error_1_m, float)
    e2 = np.zeros(z2) if index_error_2_m is None else np.asarray(index_error_2_m, float)
    rb, pb, eps = pair.base_radius_1_m, pair.base_pitch_m, pair.contact_ratio
    u = runout_m * np.cos(phi + runout_angle_rad)
    s = phi * rb + u
    p0 = np.floor(s / pb).astype(np.int64)
    force = np.asarray(torque_n_m, dtype=float) / rb
    kmod = 1.0 + modulation * np.cos(modulation_order * phi + 0.7)

    def pair_state(p):
        sp = s - p * pb
        k = pair.pair_stiffness_n_per_m * (0.75 + 0.25 * np.sin(np.pi * sp / (eps * pb))) * kmod
        gap = -(e1[np.mod(p, z1)] + e2[np.mod(p, z2)])
        return sp, k, gap

    _, ka, ga = pair_state(p0)
    sb, kb, gb = pair_state(p0 - 1)
    b_on = sb < eps * pb
    x_both = (force + ka * ga + kb * gb) / (ka + kb)
    x_a = ga + force / ka
    x_b = gb + force / kb
    both_ok = b_on & (x_both >= np.maximum(ga, gb))
    single_b = b_on & ~both_ok & (gb < ga)
    x = np.where(both_ok, x_both, np.where(single_b, x_b, x_a))
    rng = np.random.default_rng(seed)
    lte = (x + u) / rb + lte_noise_rad * rng.standard_normal(phi.size)
    k_mean = pair.pair_stiffness_n_per_m * eps * 0.9
    f = k_mean * (x - np.mean(x)) + force_noise_n * rng.standard_normal(phi.size)
    # The output gear lags by the LTE: theta_2 = (theta_1 - LTE) Z1 / Z2 (eq. 5).
    theta_2 = (phi - lte) * z1 / z2
    return {'lte_rad': lte, 'force_n': f, 'theta_2_rad': theta_2}
