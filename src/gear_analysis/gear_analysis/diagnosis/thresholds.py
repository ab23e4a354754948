"""Calibrated constants of the index-error / run-out classifier, with where they came from.

Regenerate with ``scripts/make_classifier_dataset.py`` (it builds the labelled data set, tunes
these on its tuning part, and prints the held-out confusion matrix); paste its output here.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ClassifierThresholds:
    """Decision constants (see :mod:`gear_analysis.diagnosis.classifier` for the rule).

    Attributes
    ----------
    staircase_gain : float
        ``kappa`` at ``mesh_um = 1``: sideband gain of the real, load-smeared staircase relative
        to a sharp one [1] (power-law fit of ``staircase_ratio`` of the pure index-error tuning
        cases against ``mesh_um``).
    staircase_gain_exponent : float
        ``b`` of ``kappa = staircase_gain * mesh_um^b`` [1].
    floor_factor : float
        Multiple of the sideband noise floor subtracted before the staircase estimate [1].
    index_ratio : float
        ``staircase_ratio`` at which the index score reaches 1 [1].
    index_um : float
        Staircase-explained once-per-turn amplitude at which the index score reaches 1 [um].
    runout_um : float
        Unexplained once-per-turn amplitude at which the run-out score reaches 1 [um].
    runout_fraction : float
        Unexplained fraction of the once-per-turn amplitude at which the run-out score reaches 1.
    source : str
        Where the numbers came from.
    tooth_um : float
        ``tooth_step_um`` at which a second index score reaches 1 [um] (a local pitch defect;
        infinite: not used).
    index_gain_fraction : float
        Fraction of the expected staircase gain ``kappa(mesh_um)`` at which ``staircase_ratio``
        also reaches 1 [1] (infinite: not used). A pure index error has ``staircase_ratio``
        about ``kappa(mesh_um)``, which falls with the load (a light mesh smears the staircase
        over the contact ratio less, ``kappa`` ~ 0.3 at ``mesh_um`` = 1): a fixed
        ``index_ratio`` tuned over 10-150 N m misses the light-load index errors.
    """

    staircase_gain: float
    staircase_gain_exponent: float
    floor_factor: float
    index_ratio: float
    index_um: float
    runout_um: float
    runout_fraction: float
    source: str
    tooth_um: float = float('inf')
    index_gain_fraction: float = float('inf')

    def gain(self, mesh_um: float) -> float:
        """``kappa(mesh_um)``, kept within [0.02, 1] [1]."""
        kappa = self.staircase_gain * max(mesh_um, 1e-6) ** self.staircase_gain_exponent
        return min(1.0, max(0.02, kappa))


#: Recalibrated for the measured encoders (LTE from the two quadrature encoders, not the model's
#: exact LTE) on gear_sim runs over three pairs (28/28, 25/31, 21/37), 600-3000 rpm, 10-150 N m,
#: eq. 3 with 1-3 harmonics, local pitch defects (per-tooth tables), run-out, combined faults,
#: with the run-out mesh phase of the issue-9 dynamic model (dataset FEATURES_VERSION 7):
#: ``scripts/make_vibration_dataset.py --cases 240 --seed 20261216 --holdout-seed 777
#: --holdout-cases 120 --tune`` (10-revolution window), tuned on a seeded half of set A (197
#: targets, 191/197 there; ``floor_factor`` 0.75 won the grid). Of the many grid points of the
#: best tuning accuracy, the one of the largest classification margin (leximin of ``|ln
#: score|`` over the tuning targets' correct decisions, ``make_vibration_dataset.margin_key``):
#: it keeps ``index_gain_fraction`` off and moves ``runout_fraction`` 0.45 -> 0.475 and
#: ``tooth_um`` 0.688 -> 0.771. Held-out half: 190/201 targets correct (94.5 %); set B: 189/200
#: (94.5 %); no healthy target flagged in either. (The constants before, first grid point of a
#: tie: 190/201 and 190/200 once the stationarity check stopped refusing a steady window.)
CALIBRATED = ClassifierThresholds(
    staircase_gain=0.3002,
    staircase_gain_exponent=0.7362,
    floor_factor=0.75,
    index_ratio=0.3972,
    index_um=0.5,
    runout_um=0.5,
    runout_fraction=0.475,
    tooth_um=0.771,
    source=('scripts/make_vibration_dataset.py --cases 240 --seed 20261216: tuned on 197 '
            'targets of gear_sim runs with measured encoders (issue-9 model), max-margin tie '
            'break; held-out 94.5 %, set B 94.5 %'),
)
