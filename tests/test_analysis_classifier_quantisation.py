"""The encoders' count quantisation in the LTE, and the tooth step less its revolution scatter.

Sources: the quantisation error of a reading ``step floor(theta / step)`` is ``-step
frac(theta / step)``, a sawtooth of the count phase whose Fourier series has harmonic ``m`` at
amplitude ``step / (pi m)``; sampled at ``fs`` with ``c`` counts per sample its harmonic ``m``
lies at ``fs dist(m c, integers)`` (aliasing). The first three harmonics carry
``sum_{m<=3} 1/m^2 / (pi^2 / 6)`` = 82.7 % of the sawtooth's AC power.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gear_analysis.diagnosis.classifier import classify
from gear_analysis.diagnosis.features import (LteFeatures, lte_features, tooth_residuals,
                                              tooth_step_excess, tooth_step_t)
from gear_analysis.diagnosis.thresholds import CALIBRATED
from gear_analysis.diagnosis.pipeline import (quantisation_beats_hz, quantisation_step_rad,
                                              remove_quantisation_beats)

from dataset_script import load_dataset_script

FS = 75000.0
STEP = 2 * math.pi / 40000          # x4 quadrature of 10000 lines, the rig file's encoders


def _quantised(counts_per_sample: float, n: int, phase_counts: float = 0.3) -> tuple:
    """(exact angle, reading) of a steady shaft [rad]."""
    theta = (phase_counts + counts_per_sample * np.arange(n)) * STEP
    return theta, np.floor(theta / STEP) * STEP


@pytest.mark.parametrize('counts_per_sample', [11.001867, 6.2443, 19.94])
def test_quantisation_beat_frequencies_of_a_steady_encoder(counts_per_sample):
    theta, reading = _quantised(counts_per_sample, 60000)
    assert quantisation_step_rad(reading) == pytest.approx(STEP, rel=1e-4)
    step, f = quantisation_beats_hz(reading, FS)
    m = np.arange(1, 4)
    # the mean count increment of whole counts: exact to one count over the record
    tol = 3 * FS / (reading.size - 1)
    expected = FS * np.abs(m * counts_per_sample - np.round(m * counts_per_sample))
    assert np.all(np.abs(f - expected) <= tol)
    # the error's spectrum peaks at harmonic 1 with amplitude step / pi
    err = reading - theta
    spec = np.abs(np.fft.rfft(err - err.mean())) * 2 / err.size
    freq = np.fft.rfftfreq(err.size, 1 / FS)
    k = int(np.argmin(np.abs(freq - expected[0])))
    assert spec[k - 2:k + 3].max() == pytest.approx(STEP / np.pi, rel=0.05)


def test_an_angle_that_is_not_count_wise_has_no_quantisation_lines():
    theta = np.cumsum(np.full(5000, 1e-3)) + 1e-4 * np.sin(np.arange(5000) / 40.0)
    assert math.isnan(quantisation_step_rad(theta))
    lte = np.sin(np.arange(5000) / 7.0)
    assert np.array_equal(remove_quantisation_beats(lte, (theta,), FS), lte)


def test_removing_the_beat_of_a_count_rate_near_an_integer():
    # set C (seed 4242) case 35: 1237.7 rpm input, 11.0019 counts per sample on shaft 1, a
    # 140 Hz sawtooth of one count (157 urad, 4.9 um peak to peak on a 31 mm base radius)
    n = 51000
    theta, reading = _quantised(11.001867, n)
    err = reading - theta
    # a synchronous LTE line beside it: order 7 of a 20.63 Hz shaft (144.4 Hz), 20 urad
    t = np.arange(n) / FS
    line = 20e-6 * np.cos(2 * np.pi * 7 * 20.6285 * t + 0.4)
    cleaned = remove_quantisation_beats(line + err, (reading,), FS)
    left = cleaned - line
    rms = lambda x: float(np.sqrt(np.mean((x - x.mean()) ** 2)))  # noqa: E731
    # what is left of the sawtooth: its harmonics 4 and up, sqrt(1 - 0.827) = 0.416 of its RMS
    assert rms(left) / rms(err) == pytest.approx(math.sqrt(1 - (1 + 1 / 4 + 1 / 9) * 6
                                                           / math.pi ** 2), abs=0.03)
    # the synchronous line 4.4 Hz (3 bins of the record) away keeps its amplitude
    c = 2 * np.mean(cleaned * np.exp(-2j * np.pi * 7 * 20.6285 * t))
    assert abs(c) == pytest.approx(20e-6, rel=0.03)


def test_tooth_step_less_its_revolution_scatter():
    z, n = 21, 21 * 48
    rng = np.random.default_rng(7)
    pitch = np.repeat(np.eye(z)[3], n // z) * 2e-6           # one displaced tooth, 2 urad
    revs = pitch + 1e-7 * rng.standard_normal((10, n))        # steady: noise only
    res = tooth_residuals(revs, z)
    assert res.shape == (10, z)
    avg = tooth_residuals(revs.mean(axis=0), z)
    assert np.allclose(res.mean(axis=0), avg, atol=1e-15)     # linear in the record
    plain = float(np.max(np.abs(avg)))
    # the displaced tooth stands out of its tiny scatter: barely changed
    assert tooth_step_excess(avg, res, 2.0) == pytest.approx(plain, rel=0.05)
    # a tooth-wise pattern that turns from revolution to revolution (order 5 drifting 0.1
    # order per revolution) scatters by its own size and is taken off
    k = np.arange(n) / n
    drift = np.array([3e-6 * np.cos(2 * np.pi * (5 * k + 0.1 * 5 * r)) for r in range(10)])
    res_d = tooth_residuals(drift, z)
    avg_d = res_d.mean(axis=0)
    assert tooth_step_excess(avg_d, res_d, 2.0) < 0.2 * float(np.max(np.abs(avg_d)))
    # factor 0 or no revolutions: the plain largest residual, as before
    assert tooth_step_excess(avg_d, res_d, 0.0) == float(np.max(np.abs(avg_d)))
    f = lte_features(revs.mean(axis=0), n_teeth=z, base_radius_1_m=0.03)
    assert f.tooth_step_um == pytest.approx(plain * 0.03e6, rel=1e-12)


def test_tooth_step_significance_and_its_score_term():
    z, n = 28, 28 * 32
    rng = np.random.default_rng(11)
    pitch = np.repeat(np.eye(z)[5], n // z) * 2e-6
    revs = pitch + 2e-7 * rng.standard_normal((10, n))
    res = tooth_residuals(revs, z)
    avg = res.mean(axis=0)
    k = int(np.argmax(np.abs(avg)))
    se = res[:, k].std(ddof=1) / math.sqrt(10)
    assert tooth_step_t(avg, res) == pytest.approx(abs(avg[k]) / se, rel=1e-12)
    assert tooth_step_t(avg, res) > 20                     # a steady step: far out
    assert tooth_step_t(avg, None) == math.inf
    assert tooth_step_t(avg, np.tile(avg, (4, 1))) == math.inf   # no scatter at all
    # the score: the lower of the amplitude and the significance terms (CALIBRATED: 4 sigma)
    f = LteFeatures(once_per_turn_um=0.3, low_order_um=0.7, mesh_um=21.7, sideband_um=0.5,
                    sideband_floor_um=0.1, staircase_ratio=0.0, index_um=0.3, runout_um=0.0,
                    tooth_step_um=0.895, mesh_force_n=971.0, tooth_step_t=3.4)
    assert CALIBRATED.tooth_min_t == 4.0
    v = classify(f, CALIBRATED)
    assert v.index_error_score == pytest.approx(3.4 / 4.0, rel=1e-12)
    assert v.fault == 'healthy'
    import dataclasses
    off = dataclasses.replace(CALIBRATED, tooth_min_t=0.0)
    assert classify(f, off).index_error_score == pytest.approx(0.895 / CALIBRATED.tooth_um)
    assert classify(f, off).fault == 'index_error'


def _dataset_script(monkeypatch):
    """``scripts/make_vibration_dataset.py`` as a module (its ``make_cases`` and ``simulate``)."""
    return load_dataset_script()


def test_healthy_target_of_set_c_is_no_longer_read_as_a_tooth_step(monkeypatch):
    # set C (seed 4242) case 35: 21/37, gear 2 healthy (gear 1 13 um run-out), 38.7 N m,
    # -1238 rpm. The shaft-1 encoder's quantisation beat (140 Hz = order 11.96 of shaft 2)
    # survived gear 2's 5-revolution TSA as a 1.06 um order-12 line and a 0.97 um tooth step
    # (tooth_um 0.771: index_error); exact angles give 0.009 um.
    pytest.importorskip('gear_sim.dynamics.stepper', reason='the simulator is not available')
    from gear_analysis.diagnosis import sources
    from gear_analysis.diagnosis.pipeline import AnalysisSettings

    mvd = _dataset_script(monkeypatch)
    case = mvd.make_cases(120, 4242)[35]
    assert case['faults'] == {'gear_1': {'runout_eccentricity_m': pytest.approx(13.14e-6,
                                                                                rel=1e-3),
                                         'runout_angle_rad': pytest.approx(3.234, rel=1e-3)},
                              'gear_2': {}}
    signals, geometry = mvd.simulate(case)
    out = {}
    for remove in (False, True):
        settings = AnalysisSettings(window_revolutions=10, remove_quantisation_beats=remove)
        d = sources.diagnose(signals, geometry, source='lte', settings=settings).by_source['lte']
        g2 = next(g for g in d.gears if g.target == 'gear_2')
        out[remove] = dict(zip(g2.feature_names, g2.feature_values)), g2.fault
    assert out[False][0]['tooth_step_um'] > 0.9                  # 0.97: the flag
    assert out[False][1] == 'index_error'
    assert out[True][0]['tooth_step_um'] < 0.5                   # 0.41
    assert out[True][1] == 'healthy'


def test_set_c_pair_at_its_mesh_resonance_is_healthy(monkeypatch):
    # set C (seed 4242) case 36: 28/28, healthy, 40.6 N m, +2243 rpm: at the mesh resonance
    # (mesh line 21.7 um, the mesh force nearly leaves contact) the LTE carries a response not
    # locked to the shaft around orders 2-3 that 10 revolutions do not average out: a 0.90 um
    # tooth step (tooth_um 0.765), but only 3.4 standard errors of its revolution scatter
    pytest.importorskip('gear_sim.dynamics.stepper', reason='the simulator is not available')
    import dataclasses
    from gear_analysis.diagnosis import sources
    from gear_analysis.diagnosis.pipeline import AnalysisSettings

    mvd = _dataset_script(monkeypatch)
    case = mvd.make_cases(120, 4242)[36]
    assert case['faults'] == {'gear_1': {}, 'gear_2': {}} and case['z1'] == case['z2'] == 28
    # on the linear table reading (the model lte9 traced it on): the C1 grid of fold8 puts this
    # case's tooth step at 0.68 um, under tooth_um, so the default model no longer shows the
    # mechanism the test is about (a large tooth step that is not synchronous); and on the point
    # reading: the rig file's step-averaged reading (since FEATURES_VERSION 17) puts it at 0.58 um
    case['mesh_table_refinement'] = 1
    case['mesh_antialias'] = 'point'
    signals, geometry = mvd.simulate(case)
    settings = AnalysisSettings(window_revolutions=10)
    out = {}
    for t_min in (0.0, CALIBRATED.tooth_min_t):
        th = dataclasses.replace(CALIBRATED, tooth_min_t=t_min)
        d = sources.diagnose(signals, geometry, source='lte', settings=settings,
                             thresholds=th).by_source['lte']
        g = d.gears[0]
        out[t_min] = dict(zip(g.feature_names, g.feature_values)), g.fault
    feats, fault = out[CALIBRATED.tooth_min_t]
    assert feats['tooth_step_um'] > CALIBRATED.tooth_um               # 0.90 um
    assert feats['tooth_step_t'] < CALIBRATED.tooth_min_t              # 3.4
    assert fault == 'healthy'
    assert out[0.0][1] == 'index_error'                                # the flag before
