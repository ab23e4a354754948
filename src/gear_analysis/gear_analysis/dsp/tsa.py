"""Time-synchronous averaging (TSA) by computed order tracking; regular, residual, difference.

Method (computed order tracking, Fyfe & Munck 1997; McFadden 1987 for the averaging):

1. The encoder angle of the shaft, unwrapped, is taken in the direction of rotation
   (``phi = sign * theta`` so that it increases); it must increase strictly.
2. Anti-aliasing: the signal is low-passed (Butterworth, second-order sections, zero phase with
   :func:`scipy.signal.sosfiltfilt`) at ``antialias_fraction * n_per_rev / 2`` shaft orders, taken
   at the *lowest* shaft speed in the stretch, so no order at or above the angular Nyquist order
   ``n_per_rev / 2`` survives anywhere in the record. It is skipped when that cut-off lies above
   0.45 fs (resampling then raises the sample rate and cannot alias).
3. The time of every target angle ``2 pi (k + j / n_per_rev)`` is found by linear interpolation of
   the sample index against the (smooth, densely sampled) angle, and the signal is evaluated there
   with a natural cubic spline (interpolation error O(h^4); a Numba kernel).
4. Complete revolutions only, counted from the encoder zero (absolute angle multiples of 2 pi), are
   averaged, so the TSA's angle axis is the shaft's own angle. Revolutions never span a gap:
   every contiguous stretch (``segments``) is tracked on its own.

Asynchronous components fall as 1/sqrt(N_rev) in amplitude (random) or as the Dirichlet kernel of
N_rev for a steady non-integer order.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal as sps

from gear_analysis.dsp import _kernels

from gear_analysis.errors import AnalysisError, InsufficientDataError, NonFiniteSampleError
from gear_analysis.errors import NonMonotonicAngleError

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class TsaResult:
    """One-revolution synchronous average.

    Attributes
    ----------
    average : ndarray, shape (n_per_rev,) or (n_per_rev, n_channels)
        The TSA record, sample ``j`` at shaft angle ``angle_rad[j]`` [unit of the signal].
    angle_rad : ndarray, shape (n_per_rev,)
        Shaft angle of each sample in the direction of rotation, ``2 pi j / n_per_rev`` [rad].
    revolutions : ndarray, shape (n_revolutions, n_per_rev[, n_channels])
        The resampled revolutions that were averaged [unit of the signal].
    revolution_index : ndarray of int, shape (n_revolutions,)
        Absolute revolution number of each (``floor(phi / 2 pi)`` at its start) [1].
    direction : int
        +1 when the encoder angle increases, -1 when it decreases.
    mean_shaft_frequency_hz : float
        Mean shaft rotation frequency over the averaged revolutions [Hz].
    """

    average: np.ndarray
    angle_rad: np.ndarray
    revolutions: np.ndarray
    revolution_index: np.ndarray
    direction: int
    mean_shaft_frequency_hz: float

    @property
    def n_revolutions(self) -> int:
        """Number of revolutions averaged [1]."""
        return int(self.revolutions.shape[0])


@dataclass(frozen=True)
class TsaComponents:
    """Regular, residual and difference signals of a TSA record (Stewart 1977; Lebold 2000).

    Attributes
    ----------
    regular : ndarray
        Mean + shaft orders 1..n_shaft_harmonics + every mesh order m Z [unit of the signal].
    residual : ndarray
        TSA minus regular.
    difference : ndarray
        Residual minus the sidebands m Z +- 1..n_sidebands of every mesh order.
    """

    regular: np.ndarray
    residual: np.ndarray
    difference: np.ndarray


def check_angle(angle_rad: np.ndarray, name: str = 'angle') -> int:
    """Return the direction (+1/-1) of a strictly monotonic encoder angle, else raise.

    Raises
    ------
    NonFiniteSampleError, NonMonotonicAngleError
    """
    return _angle_steps(np.asarray(angle_rad, dtype=float), name)[0]


def _angle_steps(angle_rad: np.ndarray, name: str) -> tuple[int, np.ndarray]:
    """:func:`check_angle` and the sample-to-sample steps ``np.diff(angle_rad)`` it formed.

    Fast path: finite end points and every step of the direction's sign imply every sample
    finite (a non-finite sample inside makes a step NaN or of the wrong sign); the full checks
    (and their messages) only where that fails.
    """
    if angle_rad.size >= 2:
        step = np.diff(angle_rad)
        direction = 1 if angle_rad[-1] >= angle_rad[0] else -1
        if (math.isfinite(angle_rad[0]) and math.isfinite(angle_rad[-1])
                and (step.min() > 0.0 if direction == 1 else step.max() < 0.0)):
            return direction, step
    if not np.all(np.isfinite(angle_rad)):
        bad = int(np.flatnonzero(~np.isfinite(angle_rad))[0])
        raise NonFiniteSampleError(f'{name} has a non-finite sample at index {bad}')
    if angle_rad.size < 2:
        raise AnalysisError(f'{name} needs at least 2 samples.')
    step = np.diff(angle_rad)
    direction = 1 if angle_rad[-1] >= angle_rad[0] else -1
    bad = np.flatnonzero(direction * step <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise NonMonotonicAngleError(
            f'{name} is not strictly monotonic: it goes from {angle_rad[i]:.9g} to '
            f'{angle_rad[i + 1]:.9g} rad at sample {i} (is it wrapped, or the shaft stopped?); '
            f'{bad.size} such steps in total')
    return direction, step


def tsa(x, angle_rad, *, fs: float, n_per_rev: int = 1024, segments=None,
        n_revolutions: int | None = None, antialias_fraction: float = 0.8,
        filter_order: int = 8, check_finite: bool = True) -> TsaResult:
    """Time-synchronous average by computed order tracking (see the module docstring).

    Parameters
    ----------
    x : array_like, shape (n,) or (n, n_channels)
        Uniformly sampled signal(s) [any unit].
    angle_rad : array_like, shape (n,)
        Unwrapped encoder angle of the shaft to average on, sampled with ``x`` [rad].
    fs : float
        Sample rate [Hz].
    n_per_rev : int
        Samples per revolution of the TSA record (even) [1].
    segments : sequence of (start, stop), optional
        Contiguous stretches of samples (gap-free); revolutions never span two. Default: one.
    n_revolutions : int, optional
        Use only the last ``n_revolutions`` complete revolutions; raise
        :class:`InsufficientDataError` if fewer exist. Default: all.
    antialias_fraction : float
        Anti-alias cut-off as a fraction of the angular Nyquist order ``n_per_rev / 2``.
    filter_order : int
        Butterworth order of the anti-alias low-pass (applied forward and backward).
    check_finite : bool
        Check that every sample of ``x`` is finite (raise :class:`NonFiniteSampleError`);
        False only where the caller has checked ``x`` already.

    Returns
    -------
    TsaResult
    """
    x = np.asarray(x, dtype=float)
    angle_rad = np.asarray(angle_rad, dtype=float)
    if x.shape[0] != angle_rad.shape[0] or angle_rad.ndim != 1:
        raise AnalysisError('x and angle_rad must have the same number of samples.')
    if not fs > 0:
        raise AnalysisError('fs must be positive.')
    if n_per_rev < 16 or n_per_rev % 2:
        raise AnalysisError('n_per_rev must be an even integer >= 16.')
    segments = [(0, x.shape[0])] if segments is None else list(segments)
    direction, step_all = _angle_steps(angle_rad, 'encoder angle')
    phi_all = direction * angle_rad

    revs, rev_index, rev_time_s = [], [], []
    if check_finite and not _covers(segments, x.shape[0]):
        # Where the anti-alias filter runs, its kernel checks the samples as it copies them in
        # (one pass over the signal less); the samples of no stretch are checked here.
        covered = np.zeros(x.shape[0], dtype=bool)
        for start, stop in segments:
            if stop - start >= 4:
                covered[start:stop] = True
        if not covered.all() and not np.all(np.isfinite(x[~covered])):
            _raise_non_finite(x)
    for start, stop in segments:
        if stop - start < 4:
            continue
        phi = phi_all[start:stop]
        xs = x[start:stop]
        # Lowest shaft speed in the stretch, from block averages of the angle rate (robust to
        # encoder noise): the anti-alias cut-off must hold at that speed.
        # np.diff(phi) * fs: the steps are formed already (negating is exact)
        step = step_all[start:stop - 1]
        speed_rad_s = (step if direction == 1 else -step) * fs
        f_min_hz = float(np.min(_block_means(speed_rad_s, max(1, speed_rad_s.size // 64)))
                         ) / TWO_PI
        cutoff_hz = antialias_fraction * 0.5 * n_per_rev * f_min_hz
        guard = 0
        if cutoff_hz < 0.45 * fs:
            # Round the cut-off down onto a 1 % grid so the design can be cached across calls.
            cutoff_hz = float(np.exp(np.floor(np.log(cutoff_hz) * 100.0) / 100.0))
            xs = _filtfilt(_lowpass_sos(filter_order, cutoff_hz, float(fs)), xs)
            if xs is None:                     # the kernel met a non-finite sample
                _raise_non_finite(x)
            # The zero-phase filter's start-up and run-out transients (about 2e-4 of a unit
            # sine at the edges) decay within ~10 periods of the cut-off: no revolution may use
            # samples that close to a segment edge.
            guard = min(phi.size // 2 - 1, int(np.ceil(10.0 * fs / cutoff_hz)))
        elif check_finite and not np.all(np.isfinite(xs)):
            _raise_non_finite(x)
        k0 = int(np.ceil(phi[guard] / TWO_PI))
        k1 = int(np.floor(phi[-1 - guard] / TWO_PI))
        if k1 <= k0:
            continue
        target = TWO_PI * (k0 + np.arange((k1 - k0) * n_per_rev) / n_per_rev)
        sample_pos = np.interp(target, phi, np.arange(phi.size, dtype=float))
        resampled = _spline_resample(xs, sample_pos)
        revs.append(resampled.reshape((k1 - k0, n_per_rev) + x.shape[1:]))
        rev_index.append(np.arange(k0, k1))
        rev_time_s.append(np.diff(np.interp(TWO_PI * np.arange(k0, k1 + 1), phi,
                                            np.arange(phi.size, dtype=float))) / fs)
    available = int(sum(r.shape[0] for r in revs))
    need = 1 if n_revolutions is None else int(n_revolutions)
    if available < need:
        raise InsufficientDataError(
            need, available, f'{len(segments)} contiguous segment(s), revolutions counted '
            f'from encoder zero and never across a gap')
    revolutions = np.concatenate(revs, axis=0)
    revolution_index = np.concatenate(rev_index)
    if n_revolutions is not None:
        revolutions = revolutions[-need:]
        revolution_index = revolution_index[-need:]
    rev_time_s = np.concatenate(rev_time_s)[-revolutions.shape[0]:]
    mean_f = rev_time_s.size / float(np.sum(rev_time_s))
    return TsaResult(average=revolutions.mean(axis=0),
                     angle_rad=TWO_PI * np.arange(n_per_rev) / n_per_rev,
                     revolutions=revolutions, revolution_index=revolution_index,
                     direction=direction, mean_shaft_frequency_hz=float(mean_f))


def _covers(segments, n: int) -> bool:
    """True when the stretches (each of 4 samples or more) tile ``0 .. n`` in order."""
    pos = 0
    for start, stop in segments:
        if start != pos or stop - start < 4:
            return False
        pos = stop
    return pos == n


@functools.lru_cache(maxsize=64)
def _lowpass_sos(order: int, cutoff_hz: float, fs: float) -> np.ndarray:
    return sps.butter(order, cutoff_hz, btype='low', output='sos', fs=fs)


def _raise_non_finite(x: np.ndarray):
    flat = np.isfinite(x).reshape(x.shape[0], -1).all(axis=1)
    raise NonFiniteSampleError(f'signal has a non-finite sample at index '
                               f'{int(np.flatnonzero(~flat)[0])}')


def _filtfilt(sos: np.ndarray, xs: np.ndarray) -> np.ndarray | None:
    """``scipy.signal.sosfiltfilt(sos, xs, axis=0)``, every channel at once in a Numba kernel.

    Odd padding of scipy's default length; :func:`gear_analysis.dsp._kernels.sos_filtfilt` does
    the same operations in the same order (equal to scipy's to the last bit in the tests).
    None when ``xs`` has a non-finite sample (found by the kernel as it copies ``xs`` in).
    """
    n_sections = sos.shape[0]
    ntaps = 2 * n_sections + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    edge = 3 * ntaps
    if xs.shape[0] <= edge:
        if not np.all(np.isfinite(xs)):
            return None
        return sps.sosfiltfilt(sos, xs, axis=0)        # scipy's own error for a short record
    y = np.ascontiguousarray(xs.reshape(xs.shape[0], -1), dtype=np.float64)
    buf = np.empty((y.shape[0] + 2 * edge, y.shape[1]))
    if not _kernels.sos_filtfilt(np.ascontiguousarray(sos, dtype=np.float64), _sos_zi(sos), y,
                                 edge, buf):
        return None
    return buf[edge:edge + y.shape[0]].reshape(xs.shape)     # a C-contiguous view


def _sos_zi(sos: np.ndarray) -> np.ndarray:
    key = sos.tobytes()
    zi = _ZI_CACHE.get(key)
    if zi is None:
        zi = np.ascontiguousarray(sps.sosfilt_zi(sos), dtype=np.float64)
        if len(_ZI_CACHE) >= 64:
            _ZI_CACHE.clear()
        _ZI_CACHE[key] = zi
    return zi


#: steady-state initial conditions per filter design (the designs are cached, so few)
_ZI_CACHE: dict = {}


def _spline_resample(xs: np.ndarray, sample_pos: np.ndarray) -> np.ndarray:
    """Natural cubic spline through every channel of ``xs`` (unit spacing), at ``sample_pos``.

    ``sample_pos`` ascending (the TSA's are): solved and evaluated in one kernel
    (:func:`gear_analysis.dsp._kernels.spline_solve_eval`).
    """
    y = np.ascontiguousarray(xs.reshape(xs.shape[0], -1), dtype=np.float64)
    m = np.empty_like(y)
    out = np.empty((sample_pos.size, y.shape[1]))
    _kernels.spline_solve_eval(y, m, _spline_pivots(y.shape[0]),
                               np.ascontiguousarray(sample_pos, dtype=np.float64), out)
    return out.reshape((sample_pos.size,) + xs.shape[1:])


def _spline_pivots(n: int) -> np.ndarray:
    """The spline's reciprocal pivots for a system of ``n`` knots (or more), formed once.

    :func:`gear_analysis.dsp._kernels.spline_pivots`: each pivot depends on its index alone, so
    the cached array only grows (the same values, bit for bit, as forming them per call).
    """
    global _PIVOTS
    pivots = _PIVOTS
    if pivots.size < n:
        pivots = np.empty(max(n, 2 * pivots.size))
        _kernels.spline_pivots(pivots)
        _PIVOTS = pivots                   # filled before it is shared (threads)
    return pivots


#: reciprocal pivots of the natural spline (:func:`_spline_pivots`)
_PIVOTS = np.empty(0)


def _block_means(v: np.ndarray, block: int) -> np.ndarray:
    n = (v.size // block) * block
    if n == 0:
        return np.array([np.mean(v)])
    return v[:n].reshape(-1, block).mean(axis=1)


def mesh_order_mask(n_bins: int, *, n_teeth: int, n_shaft_harmonics: int, n_sidebands: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks over rfft bins: (regular orders, first-sideband orders)."""
    orders = np.arange(n_bins)
    regular = (orders <= n_shaft_harmonics) | ((orders % n_teeth) == 0)
    side = np.zeros(n_bins, dtype=bool)
    for m in range(1, (n_bins - 1) // n_teeth + 2):
        for s in range(1, n_sidebands + 1):
            for k in (m * n_teeth - s, m * n_teeth + s):
                if 0 < k < n_bins:
                    side[k] = True
    return regular, side & ~regular


def decompose(record, *, n_teeth: int, n_shaft_harmonics: int = 2, n_sidebands: int = 1
              ) -> TsaComponents:
    """Regular, residual and difference signals of a one-revolution TSA record.

    Parameters
    ----------
    record : array_like, shape (N,)
        TSA record [any unit].
    n_teeth : int
        Teeth of the gear on the averaged shaft: its mesh orders are multiples of it [1].
    n_shaft_harmonics : int
        Shaft orders 1..n counted as regular (the "shaft frequency and harmonics") [1].
    n_sidebands : int
        Sidebands m Z +- 1..n removed from the residual to form the difference signal [1].
    """
    record = np.asarray(record, dtype=float)
    spec = np.fft.rfft(record)
    regular_mask, side_mask = mesh_order_mask(spec.size, n_teeth=n_teeth,
                                              n_shaft_harmonics=n_shaft_harmonics,
                                              n_sidebands=n_sidebands)
    regular = np.fft.irfft(np.where(regular_mask, spec, 0.0), n=record.size)
    residual = record - regular
    difference = residual - np.fft.irfft(np.where(side_mask, spec, 0.0), n=record.size)
    return TsaComponents(regular=regular, residual=residual, difference=difference)
