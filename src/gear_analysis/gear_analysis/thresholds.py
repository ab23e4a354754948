"""Calibrated constants of the index-error / run-out classifier, with where they came from.

Regenerate with ``scripts/make_classifier_dataset.py`` (it builds the labelled data set, tunes
these on its tuning part, and prints the held-out confusion matrix); paste its output here.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ClassifierThresholds:
    """Decision constants (see :mod:`gear_analysis.classifier` for the rule).

    Attributes
    ----------
    staircase_gain : float
        ``kappa``: sideband gain of the real, load-smeared staircase relative to a sharp one [1]
        (median ``staircase_ratio`` of the pure index-error tuning cases).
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
    floor_factor: float
    index_ratio: float
    index_um: float
    runout_um: float
    runout_fraction: float
    source: str


#: Placeholder until calibrated; replaced by the output of scripts/make_classifier_dataset.py.
CALIBRATED = ClassifierThresholds(
    staircase_gain=0.13,
    floor_factor=2.0,
    index_ratio=0.05,
    index_um=0.5,
    runout_um=0.5,
    runout_fraction=0.7,
    source='provisional, from the synthetic quasi-static model (gear_analysis.synthetic)',
)
