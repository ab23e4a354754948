"""The cheaper quantisation-beat fit (issue 9, vibspeed9) against the explicit basis it replaces.

``pipeline.remove_quantisation_beats`` forms its normal equations without a basis of the
record's length: line-by-line products in closed form (Dirichlet kernels), the rest as sums.
These tests rebuild the explicit basis (cos/sin of every line over the record, an offset and a
slope per segment) and solve it by QR (``numpy.linalg.lstsq`` on the basis itself, the
reference), on records shaped like the LTE windows of the labelled set.
"""
from __future__ import annotations

import numpy as np
import pytest

from gear_analysis.diagnosis.pipeline import (_beat_normal_equations, _geometric_sum, _phasors,
                                              quantisation_beat_basis, remove_quantisation_beats)

FS = 75_000.0


def _explicit_basis(freqs, n, segments):
    return quantisation_beat_basis(freqs, n, segments, FS)


def test_phasors_match_exp_of_each_phase():
    # reference phase nu j mod 1 in extended precision; the block product's start phase
    # nu (block b) is rounded once in double: error up to eps nu n cycles (2 pi of it in
    # rad), plus two roundings of the product
    nu = np.array([0.0871, 0.2751, 0.4999, 1e-5])
    n = 30_001
    j = np.arange(n, dtype=np.longdouble)
    phase = np.mod(nu.astype(np.longdouble)[:, None] * j, 1.0).astype(float)
    ref = np.exp(2j * np.pi * phase)
    bound = 2 * np.pi * np.finfo(float).eps * float(np.max(nu)) * n * 2 + 1e-15
    assert np.max(np.abs(_phasors(nu, n) - ref)) < bound


@pytest.mark.parametrize('first,count', [(0, 25_000), (1234, 777), (0, 1)])
def test_geometric_sum_matches_the_plain_sum(first, count):
    # plain sum of count unit phasors: rounding ~ sqrt(count) eps per term; the closed form's
    # error is ~ |phase| eps (phase up to 2 pi nu count): 1e-9 absolute on sums up to 25000
    nu = np.array([0.0, 1e-9, 3.3e-6, 0.0871, 0.4999, 0.9, -0.31])
    j = first + np.arange(count)
    ref = np.exp(2j * np.pi * np.mod(nu[:, None] * j, 1.0)).sum(axis=1)
    assert np.max(np.abs(_geometric_sum(nu, first, count) - ref)) < 1e-9


def test_normal_equations_match_the_explicit_basis():
    rng = np.random.default_rng(11)
    n = 40_000
    segments = [(0, 15_000), (15_000, 40_000)]
    freqs = [161.3, 322.6, 6541.08, 6541.17, 20639.3]
    basis = _explicit_basis(freqs, n, segments)
    x = rng.standard_normal(n)
    nu = np.asarray(freqs) / FS
    gram, rhs = _beat_normal_equations(_phasors(nu, n), nu, x, segments, FS)
    # entries up to n / 2 = 2e4; the two bases differ by the cos argument's rounding (~1e-11
    # at phase 5e3 rad): 1e-7 absolute on the Gram (5e-12 of its scale)
    assert np.max(np.abs(gram - basis.T @ basis)) < 1e-7
    assert np.max(np.abs(rhs - basis.T @ x)) < 1e-7


def test_fit_equals_least_squares_on_the_explicit_basis():
    # an LTE with two encoder beats (the sawtooth harmonics at aliased frequencies) and a
    # drift, over two segments; the cleaned record must equal x less the QR least-squares fit
    # of the explicit basis to 1e-9 of the record (the goal's tolerance; measured ~1e-11)
    rng = np.random.default_rng(5)
    n = 36_000
    counts_per_sample = (1.00215, 0.99781)   # near 1 count per sample: beats of 161 / 164 Hz
    thetas, beat = [], np.zeros(n)
    step = 2 * np.pi / 40_000
    for c in counts_per_sample:
        true = step * (c * np.arange(n) + rng.uniform())
        reading = np.floor(true / step) * step
        thetas.append(reading)
        beat += reading - true
    x = 1e-5 * np.sin(2 * np.pi * 16.7 * np.arange(n) / FS) + beat + 1e-7 * np.arange(n) / n
    segments = [(0, 20_000), (20_000, n)]
    cleaned = remove_quantisation_beats(x, thetas, FS, segments)
    assert not np.array_equal(cleaned, x)
    from gear_analysis.diagnosis.pipeline import quantisation_beats_hz
    freqs = sorted({round(float(f), 6) for th in thetas
                    for f in quantisation_beats_hz(th[:20_000], FS)[1]
                    if f * n / FS > 1.0 and f < 0.5 * FS})
    basis = _explicit_basis(freqs, n, segments)
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    ref = x - basis[:, :2 * len(freqs)] @ coef[:2 * len(freqs)]
    assert np.max(np.abs(cleaned - ref)) < 1e-9 * np.max(np.abs(x))
