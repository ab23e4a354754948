"""Manufacturing errors of one gear: index (pitch) errors (eq. 3) and run-out (eq. 4).

Conventions, fixed project-wide
-------------------------------
* Teeth are numbered 1..Z counter-clockwise (positive theta): tooth ``k`` sits ``(k - 1)``
  angular pitches counter-clockwise of tooth 1. At gear angle 0 tooth 1 of each gear is the one
  in contact at the pitch point (see :mod:`gear_sim.mesh.quasistatic`).
* Index errors are distances along the reference pitch circle [m]; a positive error displaces the
  flank counter-clockwise. The *left* flank of a tooth faces counter-clockwise.
* Eq. 3 of the paper, ``e(theta) = sum_n A_n sin(n floor(theta / theta_p) theta_p)``, is evaluated
  with ``theta`` measured counter-clockwise from the reference tooth, so
  ``floor(theta / theta_p) = (k - k_ref) mod Z`` is the number of pitches from the reference tooth
  ``k_ref`` to tooth ``k``. The phase ``phi`` is added to every harmonic and the constant that this
  puts on the reference tooth is removed (a uniform offset of all teeth is a rigid rotation, not an
  index error), so the reference tooth has zero error for any phase::

      e_k = sum_n A_n [sin(n m_k theta_p + phi) - sin(phi)],   m_k = (k - k_ref) mod Z

  With ``phi = -pi`` (the paper's 180 deg delay of gear 2) this is ``-sum A_n sin(n m_k theta_p)``.
  The harmonic part moves the whole tooth (both flanks); the per-flank tables add to it.
* Run-out (eq. 4): the geometric centre of gear ``i`` is at
  ``(x_i + e_i cos(theta_i + theta_ei), y_i + e_i sin(theta_i + theta_ei))`` with ``theta_i`` the
  gear's rotation angle (counter-clockwise positive, 0 at the reference position) and
  ``theta_ei`` measured from the line of centres (from gear 1 towards gear 2).
"""
from __future__ import annotations

import math

import numpy as np

from gear_sim.params import ConfigError, GearFaultParams


def tooth_index_errors(fault: GearFaultParams, n_teeth: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-tooth index errors of the left and right flanks [m], tooth 1 first.

    Parameters
    ----------
    fault : GearFaultParams
        Eq. 3 harmonics (``index_error_amplitudes_m`` = A_1..A_N, reference tooth, phase) and the
        optional per-tooth tables (one value per tooth, tooth 1 first, or empty).
    n_teeth : int
        Number of teeth Z.

    Returns
    -------
    left_m, right_m : ndarray, shape (Z,)
        Error of each tooth's left and right flank along the pitch circle [m] (positive:
        counter-clockwise).

    Raises
    ------
    ConfigError
        A table whose length is not Z, or a reference tooth beyond Z.
    """
    if not 1 <= fault.index_error_reference_tooth <= n_teeth:
        raise ConfigError(f'index_error_reference_tooth = {fault.index_error_reference_tooth} is '
                          f'not a tooth of a {n_teeth}-tooth gear')
    k = np.arange(1, n_teeth + 1)
    m_k = np.mod(k - fault.index_error_reference_tooth, n_teeth)
    theta_p = 2.0 * math.pi / n_teeth
    phase = fault.index_error_phase_rad
    harmonic = np.zeros(n_teeth)
    for n, amp in enumerate(fault.index_error_amplitudes_m, start=1):
        harmonic += amp * (np.sin(n * m_k * theta_p + phase) - math.sin(phase))
    out = []
    for name in ('index_error_left_table_m', 'index_error_right_table_m'):
        table = getattr(fault, name)
        if len(table) not in (0, n_teeth):
            raise ConfigError(f'{name} has {len(table)} values; it must be empty or hold one '
                              f'value per tooth ({n_teeth})')
        out.append(harmonic + (np.asarray(table, dtype=float) if table else 0.0))
    return out[0], out[1]


def runout_centre_offset(fault: GearFaultParams, gear_angle_rad):
    """Offset of the geometric centre from the rotation centre by eq. 4 [m].

    Parameters
    ----------
    fault : GearFaultParams
        ``runout_eccentricity_m`` (e_i) and ``runout_angle_rad`` (theta_ei).
    gear_angle_rad : float or ndarray
        Rotation angle theta_i of the gear [rad] (counter-clockwise positive).

    Returns
    -------
    dx_m, dy_m : float or ndarray
        ``e cos(theta + theta_e)``, ``e sin(theta + theta_e)`` [m].
    """
    ang = np.asarray(gear_angle_rad, dtype=float) + fault.runout_angle_rad
    e = fault.runout_eccentricity_m
    dx, dy = e * np.cos(ang), e * np.sin(ang)
    if np.ndim(dx) == 0:
        return float(dx), float(dy)
    return dx, dy
