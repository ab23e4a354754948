"""Virtual accelerometers on the bearing housings.

Each housing axis is a single-degree-of-freedom resonator driven by the bearing force ``F``::

    m_h x'' + 2 zeta omega_n m_h x' + m_h omega_n^2 x = F,     output a = x'' + noise

i.e. ``A(s)/F(s) = s^2 / (m_h (s^2 + 2 zeta omega_n s + omega_n^2))``, discretised with the
bilinear transform prewarped at ``omega_n`` (``scipy.signal.bilinear_zpk``) and run as
second-order sections with state kept between blocks, so blocks join seamlessly. Noise is
white Gaussian (seeded ``numpy.random.default_rng``) of the configured RMS per sample.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal

from gear_sim.params import ConfigError, SensorParams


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
        wn = 2.0 * math.pi * sensors.housing_natural_frequency_hz
        if wn >= math.pi * self.sample_rate_hz:
            raise ConfigError('sensors.housing_natural_frequency_hz must be below half of '
                              'simulation.output_sample_rate_hz')
        zeta = sensors.housing_damping_ratio
        # prewarped analogue resonance: the digital one then sits exactly at omega_n
        wp = 2.0 * self.sample_rate_hz * math.tan(wn / (2.0 * self.sample_rate_hz))
        disc = complex(zeta * zeta - 1.0) ** 0.5
        poles = [wp * (-zeta + disc), wp * (-zeta - disc)]
        z, p, k = signal.bilinear_zpk([0.0, 0.0], poles, 1.0 / sensors.housing_mass_kg,
                                      fs=self.sample_rate_hz)
        self.sos = signal.zpk2sos(z, p, np.real(k))
        self.reset()

    def reset(self) -> None:
        """Zero the housing states and restart the noise sequence from the seed."""
        self._zi = np.zeros((self.sos.shape[0], 2, self.n_channels))
        self._rng = np.random.default_rng(self.seed)

    def process(self, force_n: np.ndarray) -> np.ndarray:
        """Housing accelerations [m/s^2] for a block of forces [N], shape (n, n_channels)."""
        acc, self._zi = signal.sosfilt(self.sos, force_n, axis=0, zi=self._zi)
        noise = self.sensors.accelerometer_noise_m_s2
        if noise > 0.0:
            acc = acc + noise * self._rng.standard_normal(acc.shape)
        return np.ascontiguousarray(acc, dtype=np.float64)
