"""Band filtering around the gear-mesh harmonics, with the band width given in shaft orders.

Two forms with the same band definition, orders ``m Z - B .. m Z + B`` of the shaft:

* :func:`order_band` acts on a one-revolution TSA record: an ideal (brick-wall) mask on its
  Fourier series, exact because the record is periodic. This is what demodulation uses.
* :func:`mesh_band_filter` acts on a time signal at (nearly) constant speed: a Butterworth
  band-pass in second-order sections, applied forward and backward (zero phase), with band edges
  ``(m Z +- B) f_shaft`` in Hz.
"""
from __future__ import annotations

import numpy as np
from scipy import signal as sps

from gear_analysis.errors import AnalysisError, NonFiniteSampleError


def _band_orders(n_teeth: int, harmonic: int, half_width_orders: float) -> tuple[float, float]:
    if n_teeth < 1 or harmonic < 1:
        raise AnalysisError('n_teeth and harmonic must be positive integers.')
    if not 0 < half_width_orders < n_teeth * harmonic:
        raise AnalysisError('half_width_orders must lie in (0, harmonic * n_teeth).')
    centre = n_teeth * harmonic
    return centre - half_width_orders, centre + half_width_orders


def order_band(record, *, n_teeth: int, harmonic: int, half_width_orders: float) -> np.ndarray:
    """Keep only shaft orders ``m Z - B .. m Z + B`` (inclusive) of a one-revolution record.

    Parameters
    ----------
    record : array_like, shape (N,)
        One revolution at N equally spaced shaft angles [any unit].
    n_teeth : int
        Teeth Z of the gear on the averaged shaft [1].
    harmonic : int
        Mesh harmonic m [1].
    half_width_orders : float
        Half band width B [shaft orders].

    Returns
    -------
    ndarray, shape (N,)
        The band-limited record (real).
    """
    record = np.asarray(record, dtype=float)
    if not np.all(np.isfinite(record)):
        raise NonFiniteSampleError('record has non-finite samples.')
    lo, hi = _band_orders(n_teeth, harmonic, half_width_orders)
    if hi >= record.size / 2:
        raise AnalysisError(f"band reaches order {hi:g}, above the record's Nyquist order "
                            f'{record.size // 2}: use more samples per revolution.')
    spec = np.fft.rfft(record)
    orders = np.arange(spec.size)
    spec[(orders < lo) | (orders > hi)] = 0.0
    return np.fft.irfft(spec, n=record.size)


def mesh_band_filter(x, *, fs: float, shaft_frequency_hz: float, n_teeth: int, harmonic: int,
                     half_width_orders: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth band-pass around ``m`` x GMF of a time signal.

    Parameters
    ----------
    x : array_like, shape (n,) or (n, n_channels)
        Signal [any unit], sampled at ``fs``.
    fs : float
        Sample rate [Hz].
    shaft_frequency_hz : float
        Rotation frequency of the shaft carrying the gear [Hz].
    n_teeth, harmonic : int
        Teeth Z and mesh harmonic m: the band centre is ``m Z shaft_frequency_hz`` [Hz].
    half_width_orders : float
        Half band width B [shaft orders]: edges at ``(m Z +- B) shaft_frequency_hz``.
    order : int
        Butterworth prototype order (the band-pass has twice this many poles, and the forward-
        backward pass squares its magnitude response).

    Returns
    -------
    ndarray
        The filtered signal, same shape as ``x``.
    """
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise NonFiniteSampleError('x has non-finite samples.')
    if not (fs > 0 and shaft_frequency_hz > 0):
        raise AnalysisError('fs and shaft_frequency_hz must be positive.')
    lo, hi = _band_orders(n_teeth, harmonic, half_width_orders)
    edges_hz = (lo * shaft_frequency_hz, hi * shaft_frequency_hz)
    if edges_hz[1] >= 0.5 * fs:
        raise AnalysisError(f'upper band edge {edges_hz[1]:g} Hz is not below fs/2.')
    sos = sps.butter(order, edges_hz, btype='bandpass', output='sos', fs=fs)
    return sps.sosfiltfilt(sos, x, axis=0)
