"""Vibration: the axis of the order-1 AM against the mesh PM (issue 9, vib13).

``vibration.am_axis_angle``, the feature ``am_axis_angle_rad`` and the rule's axis split
(``VibrationThresholds.runout_am_axis_rad``).

References: the small-modulation identities of ``vibration.order1_modulation`` (a carrier
``c0`` with order-1 AM ``a`` and PM ``p`` has ``c_{hZ+1} = c0 (a + i p) / 2`` and
``conj(c_{hZ-1} / c0) = (a - i p) / 2``), with which the synthetic records are built
coefficient by coefficient; the doubled-angle mean of axial data (Mardia & Jupp, *Directional
Statistics*, 2000, sec. 9.3.2); seeded complex Gaussian scatter for the tolerances.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gear_analysis.diagnosis import vibration as vb


def _record(seed, *, z=13, n_h=3, n_ch=4, n_rev=20, pm=3e-3, am=None, axis_deg=25.0,
            noise=2e-5):
    """Order coefficients ``(n_rev, n_h Z + Z, n_ch)`` of a mesh with order-1 AM and PM.

    Carrier ``c0`` (a seeded complex value per harmonic and channel); PM ``h pm e^{i phi}``
    (one mesh phase modulation, ``h`` times that of harmonic 1); AM ``g_hc e^{i (phi + axis)}``
    with ``g_hc`` real and of either sign, 1-5e-3 (each channel's projection its own, one axis
    for all); ``am=0``: no AM. Every coefficient gets complex Gaussian scatter of RMS ``noise``
    per revolution.
    """
    rng = np.random.default_rng(seed)
    phi = rng.uniform(-math.pi, math.pi)
    coef = np.zeros((n_rev, (n_h + 1) * z + 2, n_ch), complex)
    for h in range(1, n_h + 1):
        c0 = (rng.uniform(0.3, 1.0, n_ch) * np.exp(1j * rng.uniform(-math.pi, math.pi, n_ch)))
        p = h * pm * np.exp(1j * phi)
        g = rng.choice([-1.0, 1.0], n_ch) * rng.uniform(1e-3, 5e-3, n_ch)
        a = (g if am is None else am * np.ones(n_ch)) * np.exp(1j * (phi + math.radians(axis_deg)))
        coef[:, h * z, :] = c0
        coef[:, h * z + 1, :] = c0 * (a + 1j * p) / 2
        coef[:, h * z - 1, :] = c0 * np.conj((a - 1j * p) / 2)
    shape = coef.shape
    coef += noise * (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / math.sqrt(2)
    return coef


@pytest.mark.parametrize('axis_deg', [25.0, -10.0, 60.0])
def test_the_axis_is_recovered_with_the_gear_sign(axis_deg):
    # One AM axis at axis_deg from the PM in every harmonic and channel, each channel's AM of
    # its own sign and size: am_axis_angle returns the axis (to 1 degree over these seeds, the
    # scatter's share: the AM is 50-250 standard errors), its negative for gear 2's sense and
    # its magnitude for a pair.
    for seed in range(4):
        coef = _record(seed, axis_deg=axis_deg)
        h = np.arange(1, 4)
        got = math.degrees(vb.am_axis_angle(coef, 13, h, +1))
        assert got == pytest.approx(axis_deg, abs=1.0), seed
        assert math.degrees(vb.am_axis_angle(coef, 13, h, -1)) == pytest.approx(-got, abs=1e-9)
        assert math.degrees(vb.am_axis_angle(coef, 13, h, 0)) == pytest.approx(abs(got),
                                                                              abs=1e-9)


def test_an_axis_is_not_a_direction_and_a_record_without_am_reads_index_like():
    # The doubled angle: the same axis with every channel's AM sign flipped reads the same
    # angle (a plain mean of the AM would cancel; 0.2 degrees: the scatter, the same seed's,
    # now adds to the flipped AM); an axis at 95 degrees is the axis at -85.
    # No order-1 sideband at all (no AM, no PM) gives -pi/2: the split's index side.
    h = np.arange(1, 4)
    a = vb.am_axis_angle(_record(7, axis_deg=30.0), 13, h, 1)
    flipped = _record(7, axis_deg=210.0)
    assert vb.am_axis_angle(flipped, 13, h, 1) == pytest.approx(a, abs=math.radians(0.2))
    assert math.degrees(vb.am_axis_angle(_record(8, axis_deg=95.0), 13, h, 1)) == pytest.approx(
        -85.0, abs=1.0)
    quiet = _record(9)
    quiet[:, np.concatenate((h * 13 - 1, h * 13 + 1)), :] = 0.0
    assert vb.am_axis_angle(quiet, 13, h, 1) == -math.pi / 2


def test_the_feature_and_the_axis_split_of_the_rule(monkeypatch):
    # features_from_coefficients carries the angle where AM_AXIS_FEATURE is set and a sense is
    # given (NaN otherwise: the shipped features, every other one unchanged), and the rule with a
    # finite runout_am_axis_rad reads a detected order-1 modulation as run-out above the
    # threshold and as an index error below it; NaN reads as no AM.
    z, n = 13, 128                  # 3 mesh harmonics in the TSA's passband
    coef = _record(3, z=z, n_h=3, axis_deg=30.0)
    full = np.zeros((coef.shape[0], n // 2 + 1, coef.shape[2]), complex)
    full[:, :coef.shape[1], :] = coef
    assert vb.AM_AXIS_FEATURE is False                       # shipped: measured, not used
    f_off, _ = vb.features_from_coefficients(full, n, n_teeth=z, own_channels=[0, 1], sense=1)
    monkeypatch.setattr(vb, 'AM_AXIS_FEATURE', True)
    f_none, _ = vb.features_from_coefficients(full, n, n_teeth=z, own_channels=[0, 1])
    f_one, _ = vb.features_from_coefficients(full, n, n_teeth=z, own_channels=[0, 1], sense=1)
    assert math.isnan(f_off.am_axis_angle_rad) and math.isnan(f_none.am_axis_angle_rad)
    assert math.degrees(f_one.am_axis_angle_rad) == pytest.approx(30.0, abs=1.0)
    for name, value in f_off.as_dict().items():
        if name != 'am_axis_angle_rad':
            assert getattr(f_one, name) == value or (math.isnan(value) and math.isnan(
                getattr(f_one, name))), name
    th = vb.VibrationThresholds(index_modulation=10.0, index_snr=8.0, runout_sideband_1=math.inf,
                                source='test', order1_log10p=4.0, tooth_log10p=9.0,
                                runout_am_axis_rad=math.radians(10.0))
    base = dict(carrier_rms_m_s2=1.0, modulation_ratio=0.01, sideband_1_ratio=0.01,
                tooth_wise_ratio=0.0, sideband_snr=0.0, am_order1=0.0, pm_order1_rad=0.0,
                pm_tooth_wise_rad=0.0, demod_harmonic=1, n_revolutions=20, order1_log10p=20.0,
                tooth_log10p=0.0)
    for deg, fault in ((30.0, 'runout'), (10.5, 'runout'), (9.5, 'index_error'),
                       (-40.0, 'index_error'), (math.nan, 'index_error')):
        f = vb.VibrationFeatures(**base, am_axis_angle_rad=math.radians(deg))
        assert vb.classify_vibration(f, th).fault == fault, deg
    # without the axis threshold the amplitude split decides, as before
    f = vb.VibrationFeatures(**base, am_axis_angle_rad=math.radians(-40.0), am_pm_amplitude=2.0)
    th_amp = vb.VibrationThresholds(index_modulation=10.0, index_snr=8.0,
                                    runout_sideband_1=math.inf, source='test',
                                    order1_log10p=4.0, tooth_log10p=9.0,
                                    runout_am_pm_amplitude=1.0)
    assert vb.classify_vibration(f, th_amp).fault == 'runout'
