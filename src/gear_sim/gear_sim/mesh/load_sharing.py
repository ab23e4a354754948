"""Load sharing between simultaneous contacts (eq. 2) under rotational equilibrium.

At one mesh position, gear 2 held and gear 1 turned by ``delta`` from the position at which the
separations ``g_j`` were measured, contact ``j`` closes by ``lever_1_j * delta`` (the moment arm of
its normal about gear 1's rotation centre; ``rb1`` on the involute) and carries ``F_j``::

    w_j = u_j(F_j) - (lever_1_j delta - g_j) >= 0,   F_j >= 0,   F_j w_j = 0     (eq. 2)
    sum_j lever_2_j F_j = T                                                     (equilibrium)

with ``u_j(F) = F (C_j - c_log ln F)`` the deflection of the contact (global tooth and body
compliance of both teeth plus the Weber-Banaschek term, :mod:`gear_sim.mesh.compliance`). Given
``delta`` the complementarity problem separates per contact (``F_j = u_j^-1(max(overlap, 0))``),
and the transmitted torque is continuous and strictly increasing in ``delta`` once a contact is
closed, so the mixed complementarity problem has a unique solution found exactly by a
safeguarded Newton iteration on ``delta`` (bisection fallback). Back-flank contacts have a
negative ``lever_1`` and are handled by the same equations. The tests check it against a
brute-force enumeration of active sets solved by a general root finder.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_sim.dynamics._jit_cache import njit
from gear_sim.mesh.compliance import _force_from_overlap


@njit(cache=True)
def _torque(delta, gaps, lev1, lev2, cconst, c_log, n):
    tau = 0.0
    dtau = 0.0
    for j in range(n):
        if not math.isfinite(gaps[j]):
            continue
        f, slope = _force_from_overlap(lev1[j] * delta - gaps[j], cconst[j], c_log)
        tau += lev2[j] * f
        dtau += lev2[j] * lev1[j] * slope
    return tau, dtau


@njit(cache=True)
def _solve_equilibrium(gaps, lev1, lev2, cconst, c_log, n, torque, forces):
    """Solve eq. 2 with the torque balance; fills ``forces``.

    Returns ``(delta, d_torque/d_delta, delta_first)``: ``delta_first`` is the rotation at which
    the first drive contact closes (no-load transmission error); nan when no drive contact.
    """
    first = math.inf
    for j in range(n):
        if math.isfinite(gaps[j]) and lev1[j] > 0.0:
            first = min(first, gaps[j] / lev1[j])
    for j in range(n):
        forces[j] = 0.0
    if not math.isfinite(first):
        return math.nan, 0.0, math.nan
    if torque <= 0.0:
        return first, 0.0, first
    c_min = math.inf
    lev_ref = 1.0
    for j in range(n):
        if math.isfinite(gaps[j]) and lev1[j] > 0.0 and cconst[j] < c_min:
            c_min = cconst[j]
            lev_ref = lev1[j] * lev2[j]
    lo = first
    hi = first + 2.0 * torque * c_min / lev_ref + 1e-15
    for _ in range(200):
        tau, _ = _torque(hi, gaps, lev1, lev2, cconst, c_log, n)
        if tau >= torque:
            break
        lo = hi
        hi = first + 2.0 * (hi - first)
    x = hi
    dtau = 0.0
    for _ in range(100):
        tau, dtau = _torque(x, gaps, lev1, lev2, cconst, c_log, n)
        f = tau - torque
        if f > 0.0:
            hi = x
        else:
            lo = x
        if abs(f) <= 1e-12 * torque or hi - lo <= 1e-15 * abs(hi) + 1e-20:
            break
        x_new = x - f / dtau if dtau > 0.0 else 0.5 * (lo + hi)
        if not lo < x_new < hi:
            x_new = 0.5 * (lo + hi)
        x = x_new
    for j in range(n):
        if math.isfinite(gaps[j]):
            forces[j] = _force_from_overlap(lev1[j] * x - gaps[j], cconst[j], c_log)[0]
    return x, dtau, first


@dataclass(frozen=True)
class LoadSharingSolution:
    """Result of :func:`solve_load_sharing`.

    Attributes
    ----------
    rotation_rad : float
        Rotation ``delta`` of gear 1 at equilibrium [rad].
    forces_n : ndarray
        Contact forces [N].
    torsional_stiffness_n_m_per_rad : float
        ``d T / d delta`` at the solution [N m/rad].
    first_contact_rotation_rad : float
        Rotation at which the first drive contact closes [rad].
    """

    rotation_rad: float
    forces_n: np.ndarray
    torsional_stiffness_n_m_per_rad: float
    first_contact_rotation_rad: float


def solve_load_sharing(gaps_m, lever_1_m, lever_2_m, compliance_m_per_n, c_log_m_per_n: float,
                       torque_n_m: float) -> LoadSharingSolution:
    """Exact solution of eq. 2 with the torque balance (see module docstring).

    Parameters
    ----------
    gaps_m : array_like
        Separations of the potential contacts [m] (inf: cannot touch).
    lever_1_m, lever_2_m : array_like
        Moment arms of the contact normals about the rotation centres of gear 1 and gear 2 [m]
        (positive for drive contacts).
    compliance_m_per_n : array_like
        ``C_j`` [m/N]: deflection ``u_j(F) = F (C_j - c_log ln F)``.
    c_log_m_per_n : float
        Weber-Banaschek logarithmic coefficient [m/N].
    torque_n_m : float
        Output torque to balance [N m] (>= 0).
    """
    arrays = [np.ascontiguousarray(a, dtype=np.float64)
              for a in (gaps_m, lever_1_m, lever_2_m, compliance_m_per_n)]
    n = arrays[0].size
    if any(a.shape != (n,) for a in arrays):
        raise ValueError('gaps, levers and compliances must be 1-D arrays of one length.')
    if torque_n_m < 0.0:
        raise ValueError('torque_n_m must be >= 0.')
    forces = np.zeros(n)
    delta, dtau, first = _solve_equilibrium(*arrays, float(c_log_m_per_n), n,
                                            float(torque_n_m), forces)
    return LoadSharingSolution(delta, forces, dtau, first)
