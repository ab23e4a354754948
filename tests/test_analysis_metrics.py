"""Every metric against values computed by hand on small arrays (definitions: docs/analysis.md).

Hand values for d = [1, -1, 2, -2] (mean 0): S2 = 10, S4 = 34, S6 = 130, S8 = 514, N = 4.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gear_analysis.diagnosis import metrics as mt
from gear_analysis.errors import AnalysisError

D = np.array([1.0, -1.0, 2.0, -2.0])


def test_moments_of_the_difference_signal():
    assert mt.fm4(D) == pytest.approx(4 * 34 / 10 ** 2, rel=1e-14)          # 1.36
    assert mt.m6a(D) == pytest.approx(4 ** 2 * 130 / 10 ** 3, rel=1e-14)    # 2.08
    assert mt.m8a(D) == pytest.approx(4 ** 3 * 514 / 10 ** 4, rel=1e-14)    # 3.2896
    assert mt.kurtosis(D + 7.0) == pytest.approx(1.36, rel=1e-14)           # mean removed


def test_rms_crest_and_kurtosis_of_a_sine():
    assert mt.rms(D) == pytest.approx(math.sqrt(10 / 4), rel=1e-15)
    assert mt.crest_factor(D) == pytest.approx(2 / math.sqrt(2.5), rel=1e-15)
    theta = 2 * np.pi * np.arange(32) / 32
    # sum cos^4 = 3N/8 and sum cos^2 = N/2 on a full period: kurtosis 1.5, crest sqrt(2).
    assert mt.kurtosis(np.cos(theta)) == pytest.approx(1.5, rel=1e-13)
    assert mt.crest_factor(np.cos(theta)) == pytest.approx(math.sqrt(2), rel=1e-13)


def test_fm0_er_ser_on_a_record_with_known_orders():
    theta = 2 * np.pi * np.arange(32) / 32
    # Mesh orders 4 and 8 (Z = 4) with amplitudes 2 and 1: sampled at 4 theta = pi j / 4 the
    # record 5 + 2 cos(4 theta) - cos(8 theta) = 5 + 2c - (2c^2 - 1) takes c in
    # {1, 1/sqrt2, 0, -1/sqrt2, -1}: max 5 + sqrt2, min 5 - 3.
    x = 5 + 2 * np.cos(4 * theta) - np.cos(8 * theta)
    assert mt.fm0(x, n_teeth=4) == pytest.approx((math.sqrt(2) + 3) / 3, rel=1e-13)
    rec = 1 + 2 * np.cos(4 * theta) + 0.5 * np.cos(5 * theta) + 0.3 * np.cos(6 * theta)
    from gear_analysis.dsp.tsa import decompose
    comps = decompose(rec, n_teeth=4, n_shaft_harmonics=2, n_sidebands=1)
    # difference = 0.3 cos(6 theta) (5 is a first sideband); regular AC = 2 cos(4 theta).
    assert mt.energy_ratio(comps.difference, comps.regular) == pytest.approx(0.15, rel=1e-12)
    assert mt.sideband_energy_ratio(rec, n_teeth=4) == pytest.approx(0.5 / 2, rel=1e-12)


def test_na4_and_nb4_use_the_ensemble_mean_variance_per_condition():
    ens = mt.VarianceEnsemble()
    key = mt.condition_key(20.0, -104.7)
    assert ens.update(key, D) == pytest.approx(1.36, rel=1e-14)              # M = 1: FM4 form
    r2 = 2 * D                                                                # S2 = 40, S4 = 544
    assert ens.update(key, r2) == pytest.approx(4 * 544 / ((10 + 40) / 2) ** 2, rel=1e-14)
    assert ens.count(key) == 2
    other = mt.condition_key(100.0, -104.7)
    assert other != key
    assert ens.update(other, r2) == pytest.approx(4 * 544 / 40 ** 2, rel=1e-14)  # fresh state
    env = np.array([1.0, 1.2, 0.8, 1.0])        # S2 = 0.08, S4 = 0.0032
    assert mt.nb4(env) == pytest.approx(4 * 0.0032 / 0.08 ** 2, rel=1e-12)
    assert mt.na4(D) == pytest.approx(1.36, rel=1e-14)


def test_undefined_metrics_are_errors():
    with pytest.raises(AnalysisError):
        mt.kurtosis(np.ones(8))
    with pytest.raises(AnalysisError):
        mt.fm0(np.cos(2 * np.pi * np.arange(32) / 32), n_teeth=4)   # no mesh content
