"""Amplitude-calibrated spectra (in Hz) and order spectra of one-revolution records.

Conventions follow ``scipy.signal``: the sample rate ``fs`` is explicit, in Hz. Amplitudes are
*peak* amplitudes: a sine ``A sin(2 pi f t)`` at a bin frequency gives a line of height ``A``
(the window's coherent gain is divided out), the mean gives a line of height ``mean`` at 0 Hz.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal as sps

from gear_analysis.errors import AnalysisError, NonFiniteSampleError


@dataclass(frozen=True)
class Spectrum:
    """Single-sided amplitude spectrum.

    Attributes
    ----------
    frequency_hz : ndarray
        Bin frequencies [Hz].
    amplitude : ndarray
        Peak amplitude per bin [unit of the signal].
    """

    frequency_hz: np.ndarray
    amplitude: np.ndarray


@dataclass(frozen=True)
class OrderSpectrum:
    """Fourier series of a one-revolution record: bin ``k`` is shaft order ``k``.

    Attributes
    ----------
    orders : ndarray of int
        Shaft orders 0 .. N/2 [1].
    coefficient : ndarray of complex
        Complex peak amplitude ``c_k``: the record is ``sum_k Re(c_k exp(i k theta))``
        (``c_0`` is the mean) [unit of the signal].
    """

    orders: np.ndarray
    coefficient: np.ndarray

    @property
    def amplitude(self) -> np.ndarray:
        """Peak amplitude per order [unit of the signal]."""
        return np.abs(self.coefficient)

    @property
    def phase_rad(self) -> np.ndarray:
        """Phase per order [rad] (cosine phase)."""
        return np.angle(self.coefficient)


def _check_real_finite(x: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        bad = int(np.flatnonzero(~np.isfinite(x).reshape(x.shape[0], -1).all(axis=1))[0])
        raise NonFiniteSampleError(f'{name} has a non-finite sample at index {bad}')
    return x


def amplitude_spectrum(x, *, fs: float, window: str = 'hann', detrend: str | bool = False
                       ) -> Spectrum:
    """Amplitude spectrum of a real signal, calibrated in peak amplitude.

    Parameters
    ----------
    x : array_like, shape (n,)
        Real samples [any unit].
    fs : float
        Sample rate [Hz].
    window : str
        Window name for :func:`scipy.signal.get_window` (periodic form).
    detrend : {'constant', 'linear', False}
        Optional detrending before windowing.

    Returns
    -------
    Spectrum
        ``amplitude[k] = 2 |sum(w x exp(-i 2 pi k n / N))| / sum(w)`` for ``0 < k < N/2`` and
        without the factor 2 at 0 Hz and at the Nyquist bin.
    """
    x = _check_real_finite(x, 'x')
    if x.ndim != 1 or x.size < 2:
        raise AnalysisError('x must be a 1-D array of at least 2 samples.')
    if not fs > 0:
        raise AnalysisError('fs must be positive.')
    if detrend:
        x = sps.detrend(x, type=detrend)
    w = sps.get_window(window, x.size, fftbins=True)
    spec = np.fft.rfft(w * x)
    amp = np.abs(spec) * 2.0 / np.sum(w)
    amp[0] *= 0.5
    if x.size % 2 == 0:
        amp[-1] *= 0.5
    return Spectrum(frequency_hz=np.fft.rfftfreq(x.size, d=1.0 / fs), amplitude=amp)


def order_spectrum(record) -> OrderSpectrum:
    """Order spectrum of a one-revolution record sampled at N equally spaced shaft angles.

    Parameters
    ----------
    record : array_like, shape (N,)
        One revolution, sample ``j`` at shaft angle ``2 pi j / N`` [any unit].

    Returns
    -------
    OrderSpectrum
        Exact Fourier-series coefficients (no window is needed: the record is periodic).
    """
    record = _check_real_finite(record, 'record')
    n = record.size
    coef = np.fft.rfft(record) * (2.0 / n)
    coef[0] *= 0.5
    if n % 2 == 0:
        coef[-1] *= 0.5
    return OrderSpectrum(orders=np.arange(coef.size), coefficient=coef)
