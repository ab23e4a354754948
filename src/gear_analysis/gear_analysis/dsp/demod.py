"""Narrowband amplitude and phase demodulation of a mesh harmonic (McFadden 1986).

On a one-revolution TSA record (N samples, sample ``j`` at shaft angle ``theta_j = 2 pi j/N``):

1. keep the orders ``m Z - B .. m Z + B`` of the record's Fourier series (``B < Z/2``, so that
   neighbouring mesh harmonics' sidebands stay out);
2. analytic signal ``z``: those positive-order coefficients doubled, no negative orders;
3. ``AM(theta) = |z| / mean|z| - 1`` [1];
4. ``PM(theta) = unwrap(arg z) - m Z theta - mean`` [rad]. The carrier slope is known exactly on
   a one-revolution record (``m Z`` radians of phase per radian of shaft angle), so only it and
   the mean are removed. A least-squares line with a free slope would absorb part of any
   once-per-turn phase modulation: for ``PM = 0.1 sin(theta)`` it leaves about 0.039 rad at
   order 1 instead of 0.1 (see docs/analysis.md), and order 1 is what tells the faults apart.

Reference: P. D. McFadden, "Detecting fatigue cracks in gears by amplitude and phase demodulation
of the meshing vibration", J. Vib. Acoust. Stress Reliab. Des. 108 (1986) 165-170.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gear_analysis.errors import AnalysisError, NonFiniteSampleError
from gear_analysis.dsp.spectra import OrderSpectrum, order_spectrum


@dataclass(frozen=True)
class DemodResult:
    """AM and PM of one mesh harmonic over one revolution.

    Attributes
    ----------
    angle_rad : ndarray, shape (N,)
        Shaft angle of each sample [rad].
    amplitude : ndarray, shape (N,)
        Amplitude modulation ``|z| / mean|z| - 1`` [1].
    phase_rad : ndarray, shape (N,)
        Phase modulation, carrier slope and mean removed [rad].
    envelope : ndarray, shape (N,)
        ``|z|`` [unit of the signal].
    carrier_order : int
        ``m Z`` [shaft orders].
    half_width_orders : int
        ``B`` [shaft orders].
    """

    angle_rad: np.ndarray
    amplitude: np.ndarray
    phase_rad: np.ndarray
    envelope: np.ndarray
    carrier_order: int
    half_width_orders: int

    def am_spectrum(self) -> OrderSpectrum:
        """Order spectrum of the AM [1 per order]."""
        return order_spectrum(self.amplitude)

    def pm_spectrum(self) -> OrderSpectrum:
        """Order spectrum of the PM [rad per order]."""
        return order_spectrum(self.phase_rad)


def analytic_band(record, *, n_teeth: int, harmonic: int, half_width_orders: int
                  ) -> np.ndarray:
    """Analytic signal of the orders ``m Z - B .. m Z + B`` of a one-revolution record."""
    record = np.asarray(record, dtype=float)
    if record.ndim != 1:
        raise AnalysisError('record must be 1-D.')
    if not np.all(np.isfinite(record)):
        raise NonFiniteSampleError('record has non-finite samples.')
    n = record.size
    carrier = n_teeth * harmonic
    if not 0 < half_width_orders < carrier:
        raise AnalysisError('half_width_orders must lie in (0, harmonic * n_teeth).')
    if carrier + half_width_orders >= n // 2:
        raise AnalysisError(f'band reaches order {carrier + half_width_orders}, not below the '
                            f"record's Nyquist order {n // 2}.")
    spec = np.fft.fft(record)
    keep = np.zeros(n, dtype=bool)
    keep[carrier - half_width_orders:carrier + half_width_orders + 1] = True
    return np.fft.ifft(np.where(keep, 2.0 * spec, 0.0))


def demodulate(record, *, n_teeth: int, harmonic: int = 1, half_width_orders: int | None = None
               ) -> DemodResult:
    """AM/PM demodulation of mesh harmonic ``m`` of a one-revolution TSA record.

    Parameters
    ----------
    record : array_like, shape (N,)
        TSA record [any unit].
    n_teeth : int
        Teeth Z of the gear on the averaged shaft [1].
    harmonic : int
        Mesh harmonic m [1].
    half_width_orders : int, optional
        Band half width B [shaft orders]; default ``ceil(Z/2) - 1``, the widest band that keeps
        out the neighbouring harmonics' sidebands.

    Returns
    -------
    DemodResult
    """
    if half_width_orders is None:
        half_width_orders = int(np.ceil(n_teeth / 2.0)) - 1
    z = analytic_band(record, n_teeth=n_teeth, harmonic=harmonic,
                      half_width_orders=half_width_orders)
    n = z.size
    angle = 2.0 * np.pi * np.arange(n) / n
    carrier = n_teeth * harmonic
    envelope = np.abs(z)
    mean_env = float(np.mean(envelope))
    if not mean_env > 0:
        raise AnalysisError('the mesh band is empty: nothing to demodulate.')
    # Remove the exact carrier before unwrapping: the remaining phase changes slowly from sample
    # to sample, so unwrapping cannot slip a cycle.
    phase = np.unwrap(np.angle(z * np.exp(-1j * carrier * angle)))
    phase = phase - np.mean(phase)
    return DemodResult(angle_rad=angle, amplitude=envelope / mean_env - 1.0, phase_rad=phase,
                       envelope=envelope, carrier_order=carrier,
                       half_width_orders=int(half_width_orders))
