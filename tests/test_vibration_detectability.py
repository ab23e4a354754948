"""Sanity of the ideal-observer bound (``scripts/vibration_detectability.py``), on short runs.

The deflection ``d = sqrt(Delta^T C^-1 Delta)`` of the matched filter of a known signal in Gaussian
noise (Kay, *Fundamentals of Statistical Signal Processing*, Vol. II, sec. 4.3-4.5): zero for
identical records; its noise-only statistic ``Delta^T C^-1 n / d`` has unit variance when the
whitening ``C`` is right; it is linear in the signal and scales as ``1 / sigma`` with the noise.
Runs of 3 revolutions at 3000 rpm (the 28/28 Table 1 pair), so each simulation is short, on the
linear reading of the mesh tables (``mesh_table_refinement`` 1, the model of the bound's figures):
on the C1 grid (the default since fold8) any non-zero run-out, however small, gives this point a
deflection floor of about 0.25 (2.5 / 5 / 10 / 20 nm: d = 0.26 / 0.29 / 0.49 / 1.02, against 0.10 /
0.20 / 0.39 / 5.25 on the linear reading; the lead's check, docs/measurements.md), a numerical
difference of the run-out code path not traced yet, which would break the linearity test below.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'scripts'))

import vibration_detectability as vd  # noqa: E402
from gear_analysis.diagnosis.pipeline import AnalysisSettings  # noqa: E402

WINDOW = 3
SETTINGS = AnalysisSettings(window_revolutions=WINDOW, vibration_window_revolutions=WINDOW)


def _case(faults: dict, noise: float = 0.0) -> dict:
    return {'id': 0, 'seed_set': 0, 'z1': 28, 'z2': 28, 'label': 'x', 'torque_n_m': 60.0,
            'speed_rad_s': 3000.0 * 2 * math.pi / 60.0, 'accelerometer_noise_m_s2': noise,
            'seed': 12345, 'faults': {'gear_1': faults, 'gear_2': {}}, 'kinds': {},
            'window': WINDOW, 'mesh_table_refinement': 1}


def _tsa(case: dict):
    sig, geo = vd.mvd.simulate(case)
    chain = vd.TsaChain(sig, geo, SETTINGS)
    return chain, chain.signal_tsa('pair'), sig, geo


@pytest.fixture(scope='module')
def runs():
    """Healthy (twice), run-out 5 nm, 10 nm and 1 um on gear 1, without accelerometer noise."""
    healthy = _tsa(_case({}))
    again = _tsa(_case({}))
    ro = {a: _tsa(_case({'runout_eccentricity_m': a, 'runout_angle_rad': 0.7}))
          for a in (5e-9, 10e-9, 1e-6)}
    return healthy, again, ro


def test_healthy_against_its_own_rerun_has_zero_deflection_and_the_chain_is_the_rules(runs):
    (chain, h1, sig, geo), (_, h2, _, _), _ = runs
    # the replayed chain gives the rule's own TSA, bit for bit (analyze_vibration's record)
    np.testing.assert_array_equal(h1, vd.rule_tsas(sig, geo, SETTINGS)['pair'])
    spec = vd.noise_spectra(chain, 'pair', 0.5, vd.K_COV, seed=[1, 2])
    v, band = vd.whitening(spec)
    delta = np.fft.rfft(h1 - h2, axis=0)
    # the simulation is deterministic: the same case twice gives the same record
    assert float(np.sum(vd.deflection(delta, v, band))) == 0.0
    assert band.sum() > 300                         # the passband is most of the 512 orders


def test_noise_only_matched_filter_statistic_has_unit_variance(runs):
    """Var(T) = 1 for T = Delta^T C^-1 n / d, n not used to estimate C.

    400 independent realisations: the sample variance of unit-variance normals has a standard
    error sqrt(2 / 400) = 0.071; tolerance 0.25 (3.5 standard errors), plus the mean within
    4 standard errors (0.2) of 0.
    """
    (chain, h, _, _), _, ro = runs
    delta = np.fft.rfft(ro[1e-6][1] - h, axis=0)
    spec = vd.noise_spectra(chain, 'pair', 0.5, vd.K_COV + 400, seed=[7, 7])
    v, band = vd.whitening(spec[:vd.K_COV])
    t = vd.mf_statistic(delta, spec[vd.K_COV:], v, band)
    assert t.shape == (400,)
    assert abs(float(np.mean(t))) < 0.2
    assert abs(float(np.var(t)) - 1.0) < 0.25


def test_deflection_is_linear_in_a_small_runout(runs):
    """10 nm against 5 nm of run-out: d doubles within 3 % (same noise covariance for both).

    The model and the TSA are linear in perturbations this small: with a 32-bit ADC, d per um
    is the same to 4 digits from 0.1 to 10 nm (38.6 at 0.5 m/s^2 here, measured). The tolerance
    covers the 24-bit ADC of the rig file, whose quantisation adds a floor of d ~ 0.03 (in
    quadrature: ~1 % of d at 5 nm). Above ~30 nm the model's response is not linear (d per
    um 47-69 from 0.1 to 8 um: the bearings' clearance contacts), see docs/analysis.md.
    """
    (chain, h, _, _), _, ro = runs
    spec = vd.noise_spectra(chain, 'pair', 0.5, vd.K_COV, seed=[3, 4])
    v, band = vd.whitening(spec)
    d = {a: math.sqrt(float(np.sum(vd.deflection(np.fft.rfft(r[1] - h, axis=0), v, band))))
         for a, r in ro.items()}
    assert d[10e-9] > 0.1                           # above the ADC floor (~0.03)
    assert d[10e-9] / d[5e-9] == pytest.approx(2.0, rel=0.03)


def test_deflection_scales_as_one_over_the_noise(runs):
    """Noise 0.5 against 2 m/s^2, each covariance measured on its own realisations (seeded).

    d falls by 4 within 10 % (the per-order variance of 30 x 8 realisations has a relative
    standard error of 1 / sqrt(240) = 6.5 % per order; d pools many orders).
    """
    (chain, h, _, _), _, ro = runs
    delta = np.fft.rfft(ro[1e-6][1] - h, axis=0)
    d = {}
    for sigma, seed in ((0.5, [5, 1]), (2.0, [5, 2])):
        v, band = vd.whitening(vd.noise_spectra(chain, 'pair', sigma, vd.K_COV, seed=seed))
        d[sigma] = math.sqrt(float(np.sum(vd.deflection(delta, v, band))))
    assert d[0.5] / d[2.0] == pytest.approx(4.0, rel=0.10)


def test_neyman_pearson_detection_probability():
    """P_D = Q(Q^-1(P_FA) - d): P_FA at d = 0, 1/2 at d = Q^-1(P_FA) (normal tables)."""
    assert vd.p_detect(0.0, 1e-4) == pytest.approx(1e-4, rel=1e-9)
    assert vd.q_inv(1e-4) == pytest.approx(3.719, abs=1e-3)
    assert vd.p_detect(vd.q_inv(1e-4), 1e-4) == pytest.approx(0.5, abs=1e-12)
    assert vd.p_detect(vd.q_inv(1e-4) + 1.645, 1e-4) == pytest.approx(0.95, abs=1e-3)
