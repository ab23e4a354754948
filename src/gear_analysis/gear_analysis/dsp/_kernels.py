"""Private Numba kernels: a natural cubic spline on a uniform grid (unit spacing).

Pure functions over float64 C-contiguous arrays that the caller allocates (``tsa.py`` validates
and allocates); ``tests/test_analysis_tsa.py`` compares them with ``scipy.interpolate``.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def spline_moments(y, m, inv_diag):
    """Second derivatives ``m`` (n, c) of the natural cubic splines through the columns of ``y``.

    Knots at x = 0, 1, 2, ...: the tridiagonal system
    ``m[i-1] + 4 m[i] + m[i+1] = 6 (y[i+1] - 2 y[i] + y[i-1])``, ``m[0] = m[n-1] = 0``, solved by
    the Thomas algorithm. The pivots do not depend on the data, so their reciprocals
    (``inv_diag``, length n, scratch) are formed once and every channel's sweep only multiplies.
    """
    n, nc = y.shape
    for c in range(nc):
        m[0, c] = 0.0
        m[n - 1, c] = 0.0
    if n < 3:
        return
    inv_diag[1] = 0.25
    for i in range(2, n - 1):
        inv_diag[i] = 1.0 / (4.0 - inv_diag[i - 1])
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
