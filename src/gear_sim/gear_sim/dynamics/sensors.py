"""Virtual accelerometers on the bearing housings.

Each housing axis is a single-degree-of-freedom resonator driven by the bearing force ``F``::

    m_h x'' + 2 zeta omega_n m_h x' + m_h omega_n^2 x = F,     output a = x'' + noise

i.e. ``A(s)/F(s) = s^2 / (m_h (s^2 + 2 zeta omega_n s + omega_n^2))``, discretised by the bilinear
transform with ``omega_n`` prewarped (``2 f_s tan(omega_n / 2 f_s)``, so the digital resonance
sits exactly at ``omega_n``; Oppenheim & Schafer, *Discrete-Time Signal Processing*, sec. 7.1)
and run as one biquad (transposed direct form II) whose state is kept between blocks, so blocks
join seamlessly. Noise is white Gaussian (seeded ``numpy.random.default_rng``) of the configured
RMS per sample. No scipy.signal: importing it costs more than a second of start-up.
"""
from __future__ import annotations

import math

import numpy as np

from gear_sim.dynamics._jit_cache import njit
from gear_sim.params import ConfigError, SensorParams


def housing_biquad(sensors: SensorParams, sample_rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """``(b, a)`` of the discretised housing response, ``a[0] = 1`` [m/s^2 per N]."""
    fs = float(sample_rate_hz)
    wn = 2.0 * math.pi * sensors.housing_natural_frequency_hz
    if wn >= math.pi * fs:
        raise ConfigError('sensors.housing_natural_frequency_hz must be below half of '
                          'simulation.output_sample_rate_hz')
    k = 2.0 * fs
    w = k * math.tan(wn / k)                       # prewarped
    zeta = sensors.housing_damping_ratio
    a0 = k * k + 2.0 * zeta * w * k + w * w
    b = np.array([1.0, -2.0, 1.0]) * k * k / (sensors.housing_mass_kg * a0)
    a = np.array([1.0, (2.0 * w * w - 2.0 * k * k) / a0,
                  (k * k - 2.0 * zeta * w * k + w * w) / a0])
    return b, a


@njit(cache=True)
def _biquad(b, a, x, cols, zi, noise, z, y):
    """Filter columns ``cols`` of x (n, .) into y (n, c), plus ``noise * z``.

    ``z`` (n, c) is read only when noise > 0; ``zi`` (2, c) is the state, updated in place.
    Returns whether y is all finite.
    """
    finite = True
    for i in range(x.shape[0]):
        for c in range(cols.shape[0]):
            xi = x[i, cols[c]]
            yi = b[0] * xi + zi[0, c]
            zi[0, c] = b[1] * xi - a[1] * yi + zi[1, c]
            zi[1, c] = b[2] * xi - a[2] * yi
            if noise > 0.0:
                yi += noise * z[i, c]
            y[i, c] = yi
            finite = finite and math.isfinite(yi)
    return finite


class HousingAccelerometers:
    """Streaming housing response for ``n_channels`` force channels.

    Parameters
    ----------
    sensors : SensorParams
        Housing modal mass, resonance, damping and noise.
    sample_rate_hz : float
        Sample rate of the force signal [Hz].
    n_channels : int
        Force channels (x and y of four bearings: 8).
    seed : int
        Seed of the noise generator.
    """

    def __init__(self, sensors: SensorParams, sample_rate_hz: float, n_channels: int,
                 seed: int) -> None:
        self.sensors = sensors
        self.sample_rate_hz = float(sample_rate_hz)
        self.n_channels = int(n_channels)
        self.seed = int(seed)
        self.b, self.a = housing_biquad(sensors, sample_rate_hz)
        self.reset()

    def reset(self) -> None:
        """Zero the housing states and restart the noise sequence from the seed."""
        self._zi = np.zeros((2, self.n_channels))
        self._rng = np.random.default_rng(self.seed)
        self.finite = True

    def process(self, force_n: np.ndarray, columns: np.ndarray | None = None) -> np.ndarray:
        """Housing accelerations [m/s^2] for a block of forces [N], shape (n, n_channels).

        ``columns`` (n_channels integers), if given, picks the force channels from the columns
        of a wider ``force_n`` (no copy of the selection). :attr:`finite` tells whether the
        result is all finite.
        """
        x = np.asarray(force_n, dtype=np.float64)
        cols = (np.arange(self.n_channels) if columns is None
                else np.asarray(columns, dtype=np.int64))
        if x.ndim != 2 or cols.shape != (self.n_channels,):
            raise ValueError(f'need {self.n_channels} force channels')
        acc = np.empty((x.shape[0], self.n_channels))
        noise = self.sensors.accelerometer_noise_m_s2
        z = self._rng.standard_normal(acc.shape) if noise > 0.0 else acc
        self.finite = bool(_biquad(self.b, self.a, x, cols, self._zi, float(noise), z, acc))
        return acc
