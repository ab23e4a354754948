"""The contract between the quasi-static mesh model and the dynamic simulator.

The paper (section 2) removes the mesh nonlinearity from the dynamic equations by a quasi-static
calculation of the stiffness of every contact point along a mesh cycle under a given torque; the
dynamic model then computes each contact force from that stiffness and the contact's geometric
overlap. :class:`MeshTables` is that stored result, produced by the mesh model
(``gear_sim.mesh.quasistatic.build_mesh_tables``) and consumed by the dynamic mesh-force kernel.

Conventions (used by both sides)
--------------------------------
* Frame: gear 1 (input shaft) centre at the origin, gear 2 centre at ``(centre_distance_m, 0)``;
  angles positive counter-clockwise about +z; forces in N, displacements in m.
* "Drive" flanks carry the load when gear 1 drives gear 2 against the output torque; "back" flanks
  are the opposite flanks, which touch only across the backlash (contact loss, rattle).
* ``pair_roll_rad`` is the *mesh-progress angle* of one tooth pair: the rotation of gear 1, counted
  positive in the direction the mesh progresses (whatever the sign of the speed), from the instant
  at which that pair's nominal (involute, rigid, error-free) contact is at the pitch point. A pair
  with ``pair_roll_rad = psi`` is followed by the next pair at ``psi - pitch_angle_1_rad``.
* Gaps are no-load separations along the contact normal at nominal centres, *in excess of* perfect
  conjugate involute action: zero on the involute flanks, positive where tip rounding or the
  fillet bends the profile away, ``+inf`` where the two profiles cannot touch at all.
  The dynamic overlap of a pair is then::

      overlap = (rigid-body approach along the line of action, from both gears' rotations and
                 centre displacements, run-out included) - gap(psi) - index errors of both teeth

  and its force is ``stiffness(psi, torque) * max(overlap, 0)`` (plus mesh damping).
* Stiffness is the *secant* stiffness of each contact in the load-shared quasi-static solution at
  that torque (force / overlap); it therefore contains the Hertzian nonlinearity and the coupling
  between simultaneous contacts at that load. Between tabulated torques it is interpolated
  linearly in torque.

As produced by ``build_mesh_tables`` (details in docs/mesh.md):

* Pair ``n`` (the pair at the pitch point when gear 1 has progressed by ``n`` pitches) is gear-1
  tooth ``-n mod Z1`` with gear-2 tooth ``n mod Z2`` on the drive flanks (0-based, gear 1
  counter-clockwise; mirrored for clockwise). The *back* entries at ``psi`` belong to the back
  flank of the same gear-1 tooth against gear-2 tooth ``n + 1 mod Z2``, indexed by the same
  ``psi``; the back contact passes its own pitch point near ``psi = pitch_angle_1_rad / 2``.
* The overlap used for the secant is the closure along the contact's own normal from the rigid
  position (``rb1 * LTE - gap`` on the involute, where the normal is the line of action).
  Where the pair carries no load at that torque (outside its loaded zone, all back entries) the
  stiffness is the secant of the contact's own load-deflection law (tooth + body + Weber-
  Banaschek) at ``max(T / rb2, 10 N)``; where the profiles cannot touch it is 0 and the gap inf.
* ``drive_normal_angle_rad`` is signed counter-clockwise from the nominal drive line of action
  ``(sin(alpha_w), cos(alpha_w))``, ``back_normal_angle_rad`` from ``(sin(alpha_w),
  -cos(alpha_w))``; 0 where there is no contact.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class MeshTables:
    """Per-contact mesh data along one engagement, at a grid of torques.

    Attributes
    ----------
    torque_n_m : ndarray, shape (n_torque,)
        Ascending output torques [N m] at which the stiffness was computed.
    pair_roll_rad : ndarray, shape (n_roll,)
        Uniform grid of the mesh-progress angle of a tooth pair [rad] (see module docstring),
        covering every angle at which the pair can touch, with margin.
    drive_stiffness_n_per_m : ndarray, shape (n_torque, n_roll)
        Secant stiffness of a drive-flank contact [N/m].
    drive_gap_m : ndarray, shape (n_roll,)
        No-load drive-flank separation beyond conjugate involute action [m] (inf: no contact).
    drive_normal_angle_rad : ndarray, shape (n_roll,)
        Angle of the drive contact normal from the drive line of action [rad] (0 on involutes;
        tip-rounding contacts tilt it: the paper's pressure-angle spikes).
    back_stiffness_n_per_m, back_gap_m, back_normal_angle_rad : ndarray
        The same for the back flanks; ``back_gap_m`` includes the backlash.
    base_radius_1_m, base_radius_2_m : float
        Base circle radii [m].
    centre_distance_m : float
        Nominal operating centre distance [m].
    operating_pressure_angle_rad : float
        Working pressure angle at the nominal centre distance [rad].
    pitch_angle_1_rad : float
        Angular pitch of gear 1, 2 pi / n_teeth_1 [rad].
    contact_ratio : float
        Transverse contact ratio [1].
    backlash_m : float
        Circumferential backlash on the pitch circle [m].
    """

    torque_n_m: np.ndarray
    pair_roll_rad: np.ndarray
    drive_stiffness_n_per_m: np.ndarray
    drive_gap_m: np.ndarray
    drive_normal_angle_rad: np.ndarray
    back_stiffness_n_per_m: np.ndarray
    back_gap_m: np.ndarray
    back_normal_angle_rad: np.ndarray
    base_radius_1_m: float
    base_radius_2_m: float
    centre_distance_m: float
    operating_pressure_angle_rad: float
    pitch_angle_1_rad: float
    contact_ratio: float
    backlash_m: float

    def __post_init__(self) -> None:
        n_t = self.torque_n_m.shape[0]
        n_r = self.pair_roll_rad.shape[0]
        if self.torque_n_m.ndim != 1 or n_t < 1 or np.any(np.diff(self.torque_n_m) <= 0):
            raise ValueError('torque_n_m must be a non-empty ascending 1-D array.')
        if self.pair_roll_rad.ndim != 1 or n_r < 2:
            raise ValueError('pair_roll_rad must be a 1-D grid of at least 2 angles.')
        steps = np.diff(self.pair_roll_rad)
        if np.any(steps <= 0) or not np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
            raise ValueError('pair_roll_rad must be uniform and ascending.')
        for name in ('drive_stiffness_n_per_m', 'back_stiffness_n_per_m'):
            arr = getattr(self, name)
            if arr.shape != (n_t, n_r) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ValueError(f'{name} must be finite, >= 0, shape {(n_t, n_r)}.')
        for name in ('drive_gap_m', 'back_gap_m', 'drive_normal_angle_rad',
                     'back_normal_angle_rad'):
            if getattr(self, name).shape != (n_r,):
                raise ValueError(f'{name} must have shape {(n_r,)}.')


def _pchip_refine(y: np.ndarray, factor: int) -> np.ndarray:
    """``y`` on a uniform grid, at ``factor`` times its resolution, by monotone cubic Hermite.

    Fritsch & Carlson, SIAM J. Numer. Anal. 17 (1980) 238-246 (the slopes of
    ``scipy.interpolate.PchipInterpolator`` on a uniform grid: the harmonic mean of the
    neighbouring secants, 0 at a local extremum, three-point one-sided at the ends): C1, and no
    overshoot, so a stiffness stays >= 0 and a gap keeps its sign. Returns ``(n - 1) factor + 1``
    values; every ``factor``-th one is ``y`` itself.
    """
    n = y.shape[-1]
    delta = np.diff(y, axis=-1)                                  # secants x h
    d = np.zeros_like(y)
    if n > 2:
        a, b = delta[..., :-1], delta[..., 1:]
        same = a * b > 0.0
        with np.errstate(divide='ignore', invalid='ignore'):
            d[..., 1:-1] = np.where(same, 2.0 * a * b / np.where(same, a + b, 1.0), 0.0)
        for end, (d0, d1) in ((0, (delta[..., 0], delta[..., 1])),
                              (-1, (delta[..., -1], delta[..., -2]))):
            s = 0.5 * (3.0 * d0 - d1)
            s = np.where(np.sign(s) != np.sign(d0), 0.0, s)
            s = np.where((np.sign(d0) != np.sign(d1)) & (np.abs(s) > np.abs(3.0 * d0)),
                         3.0 * d0, s)
            d[..., end] = s
    else:
        d[...] = delta[..., :1]
    w = np.arange(factor) / factor
    w2, w3 = w * w, w * w * w
    h00, h10, h01, h11 = 2 * w3 - 3 * w2 + 1, w3 - 2 * w2 + w, 3 * w2 - 2 * w3, w3 - w2
    y0, y1, d0, d1 = (v[..., None] for v in (y[..., :-1], y[..., 1:], d[..., :-1], d[..., 1:]))
    fine = (h00 * y0 + h10 * d0 + h01 * y1 + h11 * d1).reshape(y.shape[:-1] + (-1,))
    return np.concatenate([fine, y[..., -1:]], axis=-1)


def refine_tables(tables: MeshTables, factor: int) -> MeshTables:
    """The tables on a grid ``factor`` times finer, by C1 monotone cubic interpolation.

    Why (docs/dynamics.md, "Mesh tables between their nodes"): the kernels read the tables by
    linear interpolation, so the gap rate (and the damping force on it) jumps at every node and
    the stiffness kinks there; with about 85 nodes per mesh pitch those jumps put the mesh force's
    content near mesh harmonic 85-100, which the fixed integration step folds onto low
    modulation orders. The C1 interpolant (:func:`_pchip_refine`, Fritsch & Carlson) sampled
    ``factor`` times finer and read linearly has ``factor`` times smaller jumps at the same cost
    per call. Stiffness rows and the finite run of each gap are refined (a gap stays inf where
    the profiles cannot touch); the normal angles keep their piecewise-linear function. ``factor``
    1 returns ``tables`` itself.
    """
    if factor == 1:
        return tables
    roll = np.asarray(tables.pair_roll_rad, dtype=float)
    n = roll.shape[0]
    # the grid the kernels assume: first angle + i x step (the coarse grid's nodes to rounding)
    fine_roll = roll[0] + np.arange((n - 1) * factor + 1) * ((roll[1] - roll[0]) / factor)
    out = {'pair_roll_rad': fine_roll}
    for side in ('drive', 'back'):
        gap = np.asarray(getattr(tables, f'{side}_gap_m'), dtype=float)
        fine_gap = np.full(fine_roll.shape, np.inf)
        idx = np.flatnonzero(np.isfinite(gap))
        if idx.size:
            i0, i1 = int(idx[0]), int(idx[-1])
            if idx.size != i1 - i0 + 1:
                raise ValueError(f'{side}_gap_m must be finite on one run of nodes.')
            if i1 > i0:
                fine_gap[i0 * factor:i1 * factor + 1] = _pchip_refine(gap[i0:i1 + 1], factor)
            else:
                fine_gap[i0 * factor] = gap[i0]
        out[f'{side}_gap_m'] = fine_gap
        out[f'{side}_stiffness_n_per_m'] = _pchip_refine(
            np.asarray(getattr(tables, f'{side}_stiffness_n_per_m'), dtype=float), factor)
        ang = np.asarray(getattr(tables, f'{side}_normal_angle_rad'), dtype=float)
        out[f'{side}_normal_angle_rad'] = np.interp(fine_roll, roll, ang)
    return replace(tables, **out)
