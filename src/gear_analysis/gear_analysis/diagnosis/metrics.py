"""Gear condition metrics on TSA records, with the exact definitions used (docs/analysis.md).

Published implementations differ (normalisation by N or N-1, mean removal, which harmonics count
as "regular"); the definitions here are stated once and tested against hand-computed values.
With ``d`` a record of N samples, ``mu`` its mean and ``S_k = sum_i (d_i - mu)^k``:

* RMS = sqrt(mean(x^2)); crest factor = max|x| / RMS; kurtosis = N S_4 / S_2^2 (not excess:
  3 for Gaussian data).
* FM0 = (max - min)(TSA) / sum_m A(m Z), A the peak amplitude of mesh order m Z, every harmonic
  below the record's Nyquist order (Stewart 1977; Zakrajsek 1993).
* FM4 = N S_4 / S_2^2 of the difference signal (Stewart 1977); M6A = N^2 S_6 / S_2^3 and
  M8A = N^3 S_8 / S_2^4 (Martin 1989).
* NA4 = N S_4(r) / [ (1/M) sum_j S_2(r_j) ]^2 of the residual r, the denominator averaged over the
  M records of the run ensemble so far, current one included (Zakrajsek, Townsend & Decker 1993):
  the ensemble state lives in :class:`VarianceEnsemble`, one per operating condition.
* NB4: the same with the envelope (Hilbert magnitude) of the band m Z +- B of the TSA instead of
  the residual (Zakrajsek 1993).
* ER = RMS(difference) / RMS(regular - mean(regular)) (Swansson 1980, energy ratio).
* SER = sum_{k=1..n} [A(Z-k) + A(Z+k)] / A(Z), n = 1 by default (first sidebands of GMF 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gear_analysis.errors import AnalysisError, NonFiniteSampleError


def _vec(x, name: str = 'x') -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise AnalysisError(f'{name} must be a 1-D array of at least 2 samples.')
    if not np.all(np.isfinite(x)):
        raise NonFiniteSampleError(f'{name} has non-finite samples.')
    return x


def central_sum(x, k: int) -> float:
    """``sum_i (x_i - mean(x))^k``."""
    x = _vec(x)
    return float(np.sum((x - np.mean(x)) ** k))


def normalized_moment(x, k: int) -> float:
    """``N^(k/2 - 1) S_k / S_2^(k/2)``: the k-th standardised moment (kurtosis for k = 4)."""
    x = _vec(x)
    s2 = central_sum(x, 2)
    if not s2 > 0:
        raise AnalysisError('the record is constant: its normalised moments are undefined.')
    return float(x.size ** (k / 2 - 1) * central_sum(x, k) / s2 ** (k / 2))


def rms(x) -> float:
    """Root mean square ``sqrt(mean(x^2))`` [unit of x]."""
    x = _vec(x)
    return float(np.sqrt(np.mean(x * x)))


def crest_factor(x) -> float:
    """``max|x| / RMS(x)`` [1]."""
    x = _vec(x)
    return float(np.max(np.abs(x)) / rms(x))


def kurtosis(x) -> float:
    """``N S_4 / S_2^2`` [1] (3 for a Gaussian, 1.5 for a sine)."""
    return normalized_moment(x, 4)


def fm4(difference) -> float:
    """FM4 of the difference signal [1]."""
    return normalized_moment(difference, 4)


def m6a(difference) -> float:
    """M6A = N^2 S_6 / S_2^3 of the difference signal [1]."""
    return normalized_moment(difference, 6)


def m8a(difference) -> float:
    """M8A = N^3 S_8 / S_2^4 of the difference signal [1]."""
    return normalized_moment(difference, 8)


def _order_amplitudes(record) -> np.ndarray:
    record = _vec(record, 'record')
    amp = np.abs(np.fft.rfft(record)) * (2.0 / record.size)
    amp[0] *= 0.5
    if record.size % 2 == 0:
        amp[-1] *= 0.5
    return amp


def fm0(tsa_record, *, n_teeth: int) -> float:
    """FM0 = peak-to-peak of the TSA / sum of the mesh-harmonic peak amplitudes [1]."""
    amp = _order_amplitudes(tsa_record)
    mesh = amp[n_teeth::n_teeth]
    total = float(np.sum(mesh))
    if not total > 1e-12 * float(np.max(amp)):          # round-off only: no mesh content
        raise AnalysisError('no mesh-harmonic content: FM0 is undefined.')
    return float(np.ptp(np.asarray(tsa_record, dtype=float)) / total)


def energy_ratio(difference, regular) -> float:
    """ER = RMS(difference) / RMS(regular - mean(regular)) [1]."""
    reg = _vec(regular, 'regular')
    denom = rms(reg - np.mean(reg))
    if not denom > 0:
        raise AnalysisError('the regular signal is constant: ER is undefined.')
    return rms(difference) / denom


def sideband_energy_ratio(tsa_record, *, n_teeth: int, n_sidebands: int = 1) -> float:
    """SER = sum of the sidebands GMF +- 1..n over the GMF amplitude [1]."""
    amp = _order_amplitudes(tsa_record)
    if n_teeth + n_sidebands >= amp.size:
        raise AnalysisError('the record is too short for the sidebands asked for.')
    side = sum(amp[n_teeth - k] + amp[n_teeth + k] for k in range(1, n_sidebands + 1))
    if not amp[n_teeth] > 1e-12 * float(np.max(amp)):
        raise AnalysisError('no GMF content: SER is undefined.')
    return float(side / amp[n_teeth])


@dataclass
class VarianceEnsemble:
    """Ensemble state of NA4/NB4: the sum and count of record variances, per operating condition.

    The key is any hashable label of the operating condition (see :func:`condition_key`); a new
    condition starts a new ensemble, as Zakrajsek et al. (1993) restart NA4's reference when the
    load changes.
    """

    sums: dict = field(default_factory=dict)

    def update(self, key, record) -> float:
        """Add the record's ``S_2`` to the ensemble of ``key``; return NA4/NB4 [1].

        The value is ``N S_4 / [(1/M) sum_j S_2,j]^2`` over the ``M`` records of the ensemble.
        """
        record = _vec(record, 'record')
        s2 = central_sum(record, 2)
        total, count = self.sums.get(key, (0.0, 0))
        total, count = total + s2, count + 1
        self.sums[key] = (total, count)
        mean_s2 = total / count
        if not mean_s2 > 0:
            raise AnalysisError('the ensemble variance is zero: NA4/NB4 undefined.')
        return float(record.size * central_sum(record, 4) / mean_s2 ** 2)

    def count(self, key) -> int:
        """Records in the ensemble of ``key`` [1]."""
        return self.sums.get(key, (0.0, 0))[1]


def condition_key(output_torque_n_m: float, input_speed_rad_s: float, *,
                  torque_step_n_m: float = 5.0, speed_step_rad_s: float = 5.0) -> tuple:
    """Operating-condition label: torque and speed rounded to bins [N m], [rad/s]."""
    if not (np.isfinite(output_torque_n_m) and np.isfinite(input_speed_rad_s)):
        return ('unknown',)
    return (round(output_torque_n_m / torque_step_n_m),
            round(input_speed_rad_s / speed_step_rad_s))


def na4(residual, ensemble: VarianceEnsemble | None = None, key=None) -> float:
    """NA4 of the residual; with no ensemble, the record is its own ensemble (M = 1) [1]."""
    return (ensemble or VarianceEnsemble()).update(key, residual)


def nb4(envelope, ensemble: VarianceEnsemble | None = None, key=None) -> float:
    """NB4 of the mesh-band envelope; with no ensemble, M = 1 [1]."""
    return (ensemble or VarianceEnsemble()).update(key, envelope)
