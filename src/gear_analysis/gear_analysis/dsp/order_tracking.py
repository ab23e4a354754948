"""Shaft angle for order tracking from what a rig measures: tachometer pulses or encoder counts.

* :func:`angle_from_tach`: a once-per-revolution keyphasor gives the times ``t_k`` at which the
  shaft passed its mark; the angle of every sample is interpolated between them,
  ``phi(t) = 2 pi (k + (t - t_k) / (t_{k+1} - t_k))`` (linear in time within a revolution: the
  speed is taken constant over one turn, the usual computed-order-tracking assumption, Fyfe &
  Munck 1997). The angle increases in the direction of rotation and is 0 at the mark of pulse 0.
* :func:`angle_from_counts`: a quantised encoder angle (x4 quadrature counts) repeats a value
  while the shaft is inside one count; the samples where the count changes are edges, placed
  half a sample before the sample that first shows the new count, and the angle is interpolated
  linearly between the edges. A strictly monotonic record (more than one count per sample) is
  returned unchanged.
"""
from __future__ import annotations

import numpy as np

from gear_analysis.errors import AnalysisError, InsufficientDataError

TWO_PI = 2.0 * np.pi


def angle_from_tach(time_s, pulse_times_s, pulse_index=None) -> tuple[np.ndarray, np.ndarray]:
    """Shaft angle at ``time_s`` from once-per-revolution pulse times.

    Parameters
    ----------
    time_s : array_like, shape (n,)
        Sample times [s].
    pulse_times_s : array_like, shape (k,)
        Pulse times, ascending [s].
    pulse_index : array_like of int, optional
        Revolution number of each pulse (a jump is a missing pulse); default ``0 .. k-1``.

    Returns
    -------
    angle_rad : ndarray, shape (n,)
        Angle in the direction of rotation, ``2 pi pulse_index`` at each pulse [rad]; NaN
        outside the pulse span.
    valid : ndarray of bool, shape (n,)
        Samples inside ``[pulse_times_s[0], pulse_times_s[-1]]``.
    """
    t = np.asarray(time_s, dtype=float)
    tp = np.asarray(pulse_times_s, dtype=float)
    if tp.size < 2:
        raise InsufficientDataError(1, max(0, tp.size - 1), 'fewer than two tachometer pulses')
    if not np.all(np.isfinite(tp)) or np.any(np.diff(tp) <= 0.0):
        raise AnalysisError('tachometer pulse times must be finite and strictly increasing.')
    k = (np.arange(tp.size, dtype=float) if pulse_index is None
         else np.asarray(pulse_index, dtype=float))
    valid = (t >= tp[0]) & (t <= tp[-1])
    angle = np.full(t.shape, np.nan)
    inside = _as_slice(valid) if t.ndim == 1 else None
    if inside is None:
        angle[valid] = TWO_PI * np.interp(t[valid], tp, k)
    else:                    # one unbroken stretch (ascending times): slices, not masks
        angle[inside] = TWO_PI * np.interp(t[inside], tp, k)
    return angle, valid


def _as_slice(mask: np.ndarray) -> slice | None:
    """``mask`` (1-D) as the slice of its True samples when they are one unbroken stretch."""
    on = np.flatnonzero(mask)
    if on.size == 0 or int(on[-1]) - int(on[0]) + 1 != on.size:
        return None
    return slice(int(on[0]), int(on[-1]) + 1)


def angle_from_counts(angle_rad) -> np.ndarray:
    """Strictly monotonic angle from a quantised (count-wise constant) encoder angle [rad].

    Edges (a change of the count between samples ``i-1`` and ``i``) are placed at ``i - 1/2``
    with the mean of the two readings (the count boundary, for readings at count centres);
    samples are interpolated linearly between edges (extrapolated at the ends with the
    neighbouring edge slope).
    """
    a = np.asarray(angle_rad, dtype=float)
    if a.size < 3:
        return a
    d = np.diff(a)
    if np.all(d > 0) or np.all(d < 0):
        return a
    edges = np.flatnonzero(d != 0.0)
    if edges.size < 2:
        raise AnalysisError('the encoder angle barely moves: fewer than two count changes.')
    pos = edges + 0.5
    val = 0.5 * (a[edges] + a[edges + 1])
    i = np.arange(a.size, dtype=float)
    out = np.interp(i, pos, val)
    lo, hi = i < pos[0], i > pos[-1]
    out[lo] = val[0] + (i[lo] - pos[0]) * (val[1] - val[0]) / (pos[1] - pos[0])
    out[hi] = val[-1] + (i[hi] - pos[-1]) * (val[-1] - val[-2]) / (pos[-1] - pos[-2])
    return out
