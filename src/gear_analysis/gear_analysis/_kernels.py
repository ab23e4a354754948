"""Private Numba kernels: a natural cubic spline on a uniform grid (unit spacing).

Pure functions over float64 contiguous arrays that the caller allocates (``tsa.py`` validates
and allocates). ``tests/test_analysis_tsa.py`` compares them with ``scipy.interpolate``.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def spline_moments(y, m, work):
    """Second derivatives ``m`` of the natural cubic spline through ``y`` at x = 0, 1, 2, ...

    Tridiagonal system ``m[i-1] + 4 m[i] + m[i+1] = 6 (y[i+1] - 2 y[i] + y[i-1])`` with
    ``m[0] = m[n-1] = 0``, solved by the Thomas algorithm; ``work`` has ``y``'s length.
    """
    n = y.shape[0]
    m[0] = 0.0
    m[n - 1] = 0.0
    if n < 3:
        return
    # Forward sweep (diagonal 4, off-diagonals 1).
    work[1] = 4.0
    m[1] = 6.0 * (y[2] - 2.0 * y[1] + y[0])
    for i in range(2, n - 1):
        w = 1.0 / work[i - 1]
        work[i] = 4.0 - w
        m[i] = 6.0 * (y[i + 1] - 2.0 * y[i] + y[i - 1]) - w * m[i - 1]
    m[n - 2] = m[n - 2] / work[n - 2]
    for i in range(n - 3, 0, -1):
        m[i] = (m[i] - m[i + 1]) / work[i]


@njit(cache=True)
def spline_eval(y, m, pos, out):
    """Evaluate the spline (``y``, moments ``m``) at fractional positions ``pos`` into ``out``."""
    n = y.shape[0]
    for k in range(pos.shape[0]):
        p = pos[k]
        i = int(np.floor(p))
        if i < 0:
            i = 0
        elif i > n - 2:
            i = n - 2
        t = p - i
        u = 1.0 - t
        out[k] = (u * y[i] + t * y[i + 1]
                  + ((u * u * u - u) * m[i] + (t * t * t - t) * m[i + 1]) / 6.0)
