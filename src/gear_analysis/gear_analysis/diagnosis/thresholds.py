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
    """

    staircase_gain: float
    staircase_gain_exponent: float
    floor_factor: float
    index_ratio: float
    index_um: float
    runout_um: float
    runout_fraction: float
    source: str

    def gain(self, mesh_um: float) -> float:
        """``kappa(mesh_um)``, kept within [0.02, 1] [1]."""
        kappa = self.staircase_gain * max(mesh_um, 1e-6) ** self.staircase_gain_exponent
        return min(1.0, max(0.02, kappa))


#: Calibrated on gear_sim data (commit b064579 of the dynamic core, Table 1 rig, 1:1 pair):
#: ``scripts/make_classifier_dataset.py --cases 240 --seed 20261214`` (10 revolutions per run,
#: 8-revolution window), tuned on a seeded random half (120 runs), rules in README.md.
#: Held-out half (120 runs): 115/120 correct (95.8 %), no healthy case flagged; the misses are
#: index error + run-out cases with a run-out well below the index error.
CALIBRATED = ClassifierThresholds(
    staircase_gain=0.4315,
    staircase_gain_exponent=0.2193,
    floor_factor=2.0,
    index_ratio=0.0129,
    index_um=0.536,
    runout_um=0.516,
    runout_fraction=0.325,
    source=('scripts/make_classifier_dataset.py --cases 240 --seed 20261214: tuned on 120 '
            'gear_sim runs, held-out 120 (95.8 % correct, 0/40 healthy flagged)'),
)
