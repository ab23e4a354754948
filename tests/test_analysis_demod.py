"""Spectra calibration, band filters and narrowband AM/PM demodulation (McFadden 1986)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from gear_analysis.dsp.demod import demodulate
from gear_analysis.errors import AnalysisError
from gear_analysis.dsp.filters import mesh_band_filter, order_band
from gear_analysis.dsp.spectra import amplitude_spectrum, order_spectrum

N = 1024
THETA = 2 * np.pi * np.arange(N) / N
Z = 28


def test_amplitude_spectrum_is_calibrated_in_peak_amplitude():
    fs = 1000.0
    t = np.arange(2000) / fs
    x = 0.5 + 3.0 * np.sin(2 * np.pi * 50.0 * t)        # 50 Hz sits on bin 100
    spec = amplitude_spectrum(x, fs=fs)
    assert spec.frequency_hz[100] == pytest.approx(50.0)
    assert spec.amplitude[100] == pytest.approx(3.0, rel=1e-12)
    assert spec.amplitude[0] == pytest.approx(0.5, rel=1e-12)


def test_order_spectrum_is_the_exact_fourier_series():
    x = 0.2 + 1.5 * np.cos(3 * THETA + 0.4) + 0.1 * np.sin(28 * THETA)
    osp = order_spectrum(x)
    assert osp.amplitude[3] == pytest.approx(1.5, rel=1e-12)
    assert osp.phase_rad[3] == pytest.approx(0.4, abs=1e-12)
    assert osp.amplitude[28] == pytest.approx(0.1, rel=1e-12)
    assert osp.coefficient[0].real == pytest.approx(0.2, rel=1e-12)


def test_order_band_passes_the_band_and_rejects_the_rest():
    inside = np.cos(56 * THETA) + 0.3 * np.cos(43 * THETA) + 0.3 * np.cos(69 * THETA)
    outside = np.cos(28 * THETA) + np.cos(42 * THETA) + np.cos(70 * THETA) + np.cos(THETA)
    band = order_band(inside + outside, n_teeth=Z, harmonic=2, half_width_orders=13)
    np.testing.assert_allclose(band, inside, atol=1e-12)


def test_mesh_band_filter_passes_gmf_and_rejects_neighbours():
    fs, shaft_hz = 75_000.0, 1000.0 / 60.0
    t = np.arange(int(fs * 0.6)) / fs
    gmf2 = 2 * Z * shaft_hz
    mid = slice(5000, -5000)                             # away from the edge transients
    passed = mesh_band_filter(np.cos(2 * np.pi * gmf2 * t), fs=fs, shaft_frequency_hz=shaft_hz,
                              n_teeth=Z, harmonic=2, half_width_orders=13)
    # Forward-backward: magnitude squared of the Butterworth band-pass at the band centre, i.e.
    # 1 within the filter's design accuracy.
    assert np.max(np.abs(passed[mid] - np.cos(2 * np.pi * gmf2 * t[mid]))) < 1e-3
    for order in (Z, 3 * Z):                             # GMF 1 and GMF 3: outside the band
        y = mesh_band_filter(np.cos(2 * np.pi * order * shaft_hz * t), fs=fs,
                             shaft_frequency_hz=shaft_hz, n_teeth=Z, harmonic=2,
                             half_width_orders=13)
        # Independent reference: scipy's own frequency response of the same design, squared.
        sos = sps.butter(4, ((2 * Z - 13) * shaft_hz, (2 * Z + 13) * shaft_hz),
                         btype='bandpass', output='sos', fs=fs)
        _, h = sps.sosfreqz(sos, worN=[order * shaft_hz], fs=fs)
        assert np.max(np.abs(y[mid])) == pytest.approx(abs(h[0]) ** 2, rel=0.05, abs=1e-6)
        assert np.max(np.abs(y[mid])) < 0.05


def test_known_am_and_pm_recovered_to_1e_3():
    am = 0.2 * np.cos(THETA + 0.3) + 0.05 * np.cos(3 * THETA)
    pm = 0.1 * np.sin(THETA) + 0.04 * np.cos(2 * THETA + 1.0)
    x = 2.5 * (1 + am) * np.cos(2 * Z * THETA + pm + 0.7) + np.cos(Z * THETA)
    res = demodulate(x, n_teeth=Z, harmonic=2)
    assert res.half_width_orders == 13 and res.carrier_order == 56
    np.testing.assert_allclose(res.amplitude, am, atol=1e-3)
    np.testing.assert_allclose(res.phase_rad, pm - np.mean(pm), atol=1e-3)
    assert res.pm_spectrum().amplitude[1] == pytest.approx(0.1, abs=1e-3)
    assert res.am_spectrum().amplitude[1] == pytest.approx(0.2, abs=1e-3)


def test_known_carrier_slope_keeps_order_one_pm_a_free_slope_does_not():
    x = np.cos(Z * THETA + 0.1 * np.sin(THETA))
    res = demodulate(x, n_teeth=Z, harmonic=1)
    assert res.pm_spectrum().amplitude[1] == pytest.approx(0.1, abs=1e-4)
    # A least-squares line with a free slope absorbs the once-per-turn PM: what is left at
    # order 1 is 0.1 (1 - 6/pi^2) = 0.0392 (the slope of the fit is -0.3/pi^2 rad/rad).
    raw = np.unwrap(np.angle(np.exp(-1j * Z * THETA) * (
        np.fft.ifft(np.where(np.abs(np.fft.fftfreq(N, 1 / N) - Z) <= 13, 2, 0)
                    * np.fft.fft(x)))))
    free = raw - np.polyval(np.polyfit(THETA, raw, 1), THETA)
    assert order_spectrum(free).amplitude[1] == pytest.approx(0.1 * (1 - 6 / np.pi ** 2),
                                                              abs=2e-3)


def test_bands_that_do_not_fit_are_errors():
    with pytest.raises(AnalysisError, match='Nyquist'):
        demodulate(np.cos(Z * THETA[::8]), n_teeth=Z, harmonic=2)
    with pytest.raises(AnalysisError):
        order_band(np.cos(THETA), n_teeth=Z, harmonic=1, half_width_orders=30)
