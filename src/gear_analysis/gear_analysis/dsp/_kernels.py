"""Private Numba kernels: a natural cubic spline (unit spacing) and a zero-phase biquad cascade.

The cascade is the TSA's anti-alias filter.

Pure functions over float64 C-contiguous arrays that the caller allocates (``tsa.py`` validates
and allocates); ``tests/test_analysis_tsa.py`` compares them with ``scipy.interpolate`` and
``scipy.signal.sosfiltfilt``.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def spline_pivots(inv_diag):
    """Reciprocal pivots of the natural spline's tridiagonal system, into ``inv_diag`` (n,).

    ``inv_diag[1] = 1/4``, ``inv_diag[i] = 1 / (4 - inv_diag[i-1])``: each depends on ``i``
    alone (not on the length of the system), so one long array serves every shorter one.
    ``inv_diag[0]`` is not used.
    """
    n = inv_diag.shape[0]
    if n < 2:
        return
    inv_diag[0] = 0.0
    inv_diag[1] = 0.25
    for i in range(2, n):
        inv_diag[i] = 1.0 / (4.0 - inv_diag[i - 1])


@njit(cache=True, inline='always')
def _spline_forward(y, m, inv_diag):
    """The natural end moments and the forward elimination of :func:`spline_solve` (in ``m``).

    Leaves ``m[n - 2]`` final and ``m[1..n - 3]`` awaiting the back substitution; nothing more
    for ``n < 3``.
    """
    n, nc = y.shape
    for c in range(nc):
        m[0, c] = 0.0
        m[n - 1, c] = 0.0
    if n < 3:
        return
    for c in range(nc):
        m[1, c] = 6.0 * (y[2, c] - 2.0 * y[1, c] + y[0, c])
    for i in range(2, n - 1):
        w = inv_diag[i - 1]
        for c in range(nc):
            m[i, c] = 6.0 * (y[i + 1, c] - 2.0 * y[i, c] + y[i - 1, c]) - w * m[i - 1, c]
    for c in range(nc):
        m[n - 2, c] = m[n - 2, c] * inv_diag[n - 2]


@njit(cache=True)
def spline_solve(y, m, inv_diag):
    """:func:`spline_moments` with the pivots ``inv_diag`` (length >= n) already formed."""
    n, nc = y.shape
    _spline_forward(y, m, inv_diag)
    if n < 3:
        return
    for i in range(n - 3, 0, -1):
        d = inv_diag[i]
        for c in range(nc):
            m[i, c] = (m[i, c] - m[i + 1, c]) * d


@njit(cache=True)
def spline_moments(y, m, inv_diag):
    """Second derivatives ``m`` (n, c) of the natural cubic splines through the columns of ``y``.

    Knots at x = 0, 1, 2, ...: the tridiagonal system
    ``m[i-1] + 4 m[i] + m[i+1] = 6 (y[i+1] - 2 y[i] + y[i-1])``, ``m[0] = m[n-1] = 0``, solved by
    the Thomas algorithm. The pivots do not depend on the data, so their reciprocals
    (``inv_diag``, length n, scratch: :func:`spline_pivots`) are formed once and every
    channel's sweep only multiplies (:func:`spline_solve`).
    """
    if y.shape[0] >= 3:
        spline_pivots(inv_diag[:y.shape[0] - 1])
    spline_solve(y, m, inv_diag)


@njit(cache=True)
def spline_eval(y, m, pos, out):
    """Evaluate the splines (``y``, moments ``m``, both (n, c)) at ``pos`` into ``out`` (k, c)."""
    n, nc = y.shape
    for k in range(pos.shape[0]):
        p = pos[k]
        i = int(np.floor(p))
        if i < 0:
            i = 0
        elif i > n - 2:
            i = n - 2
        t = p - i
        u = 1.0 - t
        a = (u * u * u - u) / 6.0
        b = (t * t * t - t) / 6.0
        for c in range(nc):
            out[k, c] = u * y[i, c] + t * y[i + 1, c] + a * m[i, c] + b * m[i + 1, c]


@njit(cache=True, inline='always')
def _sos_sample(sos, buf, i, z0, z1):
    """Row ``i`` of ``buf`` through every biquad (transposed direct form II), in place."""
    for s in range(sos.shape[0]):
        b0, b1, b2 = sos[s, 0], sos[s, 1], sos[s, 2]
        a1, a2 = sos[s, 4], sos[s, 5]
        for c in range(buf.shape[1]):
            v = buf[i, c]
            y = b0 * v + z0[s, c]
            z0[s, c] = b1 * v - a1 * y + z1[s, c]
            z1[s, c] = b2 * v - a2 * y
            buf[i, c] = y


@njit(cache=True)
def sos_filtfilt(sos, zi, x, edge, buf):
    """Zero-phase cascade of biquads over the columns of ``x`` (n, c), as ``sosfiltfilt``.

    The result is ``buf[edge:edge + n]`` of the work array ``buf`` (n + 2 edge, c) that the
    caller allocates (no copy out). Returns True when every sample of ``x`` is finite (checked
    while ``x`` is copied in, so the caller need not scan it once more); False: ``buf`` is not
    meaningful.

    The same steps as :func:`scipy.signal.sosfiltfilt` with ``padtype='odd'``: odd extension by
    ``edge`` samples at both ends, a forward pass from the steady state ``zi x[0]`` (``zi`` of
    :func:`scipy.signal.sosfilt_zi`, shape (sections, 2)), a backward pass from ``zi y[-1]``,
    each section in transposed direct form II. The channels are the inner loop (one sample of
    every channel per step), where scipy filters one strided channel at a time.
    """
    n, nc = x.shape
    ns = sos.shape[0]
    m = n + 2 * edge
    z0 = np.empty((ns, nc))
    z1 = np.empty((ns, nc))
    # the forward pass reads the odd extension and the samples straight from x (one pass over
    # the work array less than copying them in first); the same values, in the same order
    for c in range(nc):
        first = 2.0 * x[0, c] - x[edge, c]
        for s in range(ns):
            z0[s, c] = zi[s, 0] * first
            z1[s, c] = zi[s, 1] * first
    finite = True
    for i in range(m):
        if i < edge:
            for c in range(nc):
                buf[i, c] = 2.0 * x[0, c] - x[edge - i, c]
        elif i < edge + n:
            for c in range(nc):
                v = x[i - edge, c]
                if not v - v == 0.0:       # NaN for a NaN or an infinite sample
                    finite = False
                buf[i, c] = v
        else:
            for c in range(nc):
                buf[i, c] = 2.0 * x[n - 1, c] - x[n - 2 - (i - edge - n), c]
        _sos_sample(sos, buf, i, z0, z1)
    if not finite:
        return False
    for s in range(ns):
        for c in range(nc):
            z0[s, c] = zi[s, 0] * buf[m - 1, c]
            z1[s, c] = zi[s, 1] * buf[m - 1, c]
    for i in range(m - 1, -1, -1):
        _sos_sample(sos, buf, i, z0, z1)
    return True


@njit(cache=True)
def spline_solve_eval(y, m, inv_diag, pos, out):
    """:func:`spline_solve` and :func:`spline_eval` in one: ``out`` (k, c) at ``pos`` (ascending).

    Each point is evaluated as soon as the back substitution has made the two moments it needs
    final (one pass over ``y`` and ``m`` less than solving first); the same operations on the
    same values as the two kernels, so the same result bit for bit. ``pos`` must be ascending
    (the TSA's target angles are).
    """
    n, nc = y.shape
    k = pos.shape[0] - 1
    _spline_forward(y, m, inv_diag)
    # interval n - 2 (the last; points beyond the knots use it too): moments n - 2, n - 1
    k = _eval_down_to(y, m, pos, out, k, n - 2)
    # back substitution in blocks of rows (still in cache when their points are evaluated)
    hi = n - 3
    while hi >= 1:
        lo = max(1, hi - _EVAL_BLOCK + 1)
        for i in range(hi, lo - 1, -1):
            d = inv_diag[i]
            for c in range(nc):
                m[i, c] = (m[i, c] - m[i + 1, c]) * d
        k = _eval_down_to(y, m, pos, out, k, lo)       # interval i needs moments i, i + 1
        hi = lo - 1
    if n >= 2:
        _eval_down_to(y, m, pos, out, k, -1)           # interval 0 (and points before it)


#: rows of :func:`spline_solve_eval`'s back substitution between two evaluations
_EVAL_BLOCK = 256


@njit(cache=True)
def _eval_down_to(y, m, pos, out, k, i):
    """Evaluate ``pos[k], pos[k-1], ...`` while they lie in interval ``i`` or above.

    The intervals clamped as :func:`spline_eval` clamps them; ``i = -1``: all that are left.
    Returns the next ``k``.
    """
    n, nc = y.shape
    while k >= 0:
        p = pos[k]
        j = int(np.floor(p))
        if j < 0:
            j = 0
        elif j > n - 2:
            j = n - 2
        if j < i:
            break
        t = p - j
        u = 1.0 - t
        a = (u * u * u - u) / 6.0
        b = (t * t * t - t) / 6.0
        for c in range(nc):
            out[k, c] = u * y[j, c] + t * y[j + 1, c] + a * m[j, c] + b * m[j + 1, c]
        k -= 1
    return k
