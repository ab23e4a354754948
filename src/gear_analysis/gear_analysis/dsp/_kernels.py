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


@njit(cache=True)
def spline_solve(y, m, inv_diag):
    """:func:`spline_moments` with the pivots ``inv_diag`` (length >= n) already formed."""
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
    for i in range(edge):
        for c in range(nc):
            buf[i, c] = 2.0 * x[0, c] - x[edge - i, c]
            buf[edge + n + i, c] = 2.0 * x[n - 1, c] - x[n - 2 - i, c]
    finite = True
    for i in range(n):
        for c in range(nc):
            v = x[i, c]
            if not v - v == 0.0:           # NaN for a NaN or an infinite sample
                finite = False
            buf[edge + i, c] = v
    if not finite:
        return False
    z0 = np.empty((ns, nc))
    z1 = np.empty((ns, nc))
    for s in range(ns):
        for c in range(nc):
            z0[s, c] = zi[s, 0] * buf[0, c]
            z1[s, c] = zi[s, 1] * buf[0, c]
    for i in range(m):
        _sos_sample(sos, buf, i, z0, z1)
    for s in range(ns):
        for c in range(nc):
            z0[s, c] = zi[s, 0] * buf[m - 1, c]
            z1[s, c] = zi[s, 1] * buf[m - 1, c]
    for i in range(m - 1, -1, -1):
        _sos_sample(sos, buf, i, z0, z1)
    return True
