"""Index error versus run-out: a documented, physically motivated decision rule.

Per gear when the tooth counts differ (each on the TSA of its own shaft, where the other gear's
once-per-turn signature averages out), per pair for a 1:1 pair (both gears turn in lock step and
their once-per-turn signatures cannot be told apart: the verdict says ``target = 'pair'``).

Rule (features from :func:`gear_analysis.diagnosis.features.lte_features`, constants from
:mod:`gear_analysis.diagnosis.thresholds`)::

    staircase    = max(staircase_ratio / index_threshold(mesh_force_n),
                       staircase_ratio / (index_gain_fraction kappa(mesh_um)))
    index_threshold(F) = index_load_fraction load_kappa(F)   (index_ratio if F is unknown)
    index_score  = max(min(staircase, index_um / index_um_threshold), tooth)
    tooth        = min(tooth_step_um / tooth_um, tooth_step_t / tooth_min_t)
                   (the second term only when tooth_min_t > 0)
    runout_score = min(runout_um / runout_um_threshold,
                       (runout_um / once_per_turn_um) / runout_fraction)

A score >= 1 means detected. Physics: index error is discrete per tooth, so its once-per-turn
displacement is a staircase whose sidebands ``Z +- 1`` are tied to its order-1 line (both tests
must pass: the staircase must be a large enough part of the once-per-turn line, and large in um).
"Large enough" follows the load: a fraction ``index_load_fraction`` of the staircase gain
``load_kappa(F)`` that a pure eq. 3 index error shows in the quasi-static model at the window's
nominal mesh force ``F = |T_out| / r_b2`` (0.27-0.37 at 10 N m, 0.61-0.67 at 150 N m on the
labelled sets' pairs: the shared-contact zone over which load sharing smears each step grows
with the load); a fixed ``index_ratio`` when the torque is not known. A fraction
``index_gain_fraction`` of the fitted ``kappa(mesh_um)`` is a second staircase threshold (the
lower of the two decides; on since the coherent ``staircase_ratio``, which takes the sidebands
in the phase the mesh line gives a staircase: noise and mesh dynamics at another phase no
longer pass it).
A local pitch defect (one or a few displaced teeth) is broadband: its tooth sequence (the
record averaged over each tooth pitch) deviates from a smooth once-per-turn sinusoid by the
displaced teeth, which ``tooth_step_um`` measures. Run-out is a smooth once-per-turn
displacement: it is what is left of the order-1 line after the staircase part is taken out,
both in um and as a fraction of the line; where the index error has harmonics (orders 2-3 stand
out), the staircase gain is measured there and the index part of the order-1 line fitted out
first (``features.LteFeatures.measured_gain``, the nested split), else the calibrated gain
decides how much of the line the staircase explains.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from gear_analysis.diagnosis.features import LteFeatures
from gear_analysis.diagnosis.thresholds import CALIBRATED, ClassifierThresholds

FAULT_HEALTHY = 'healthy'
FAULT_INDEX_ERROR = 'index_error'
FAULT_RUNOUT = 'runout'
FAULT_BOTH = 'index_error+runout'
FAULTS = (FAULT_HEALTHY, FAULT_INDEX_ERROR, FAULT_RUNOUT, FAULT_BOTH)


@dataclass(frozen=True)
class Verdict:
    """Scores and decisions for one gear or pair."""

    index_error_score: float
    runout_score: float

    @property
    def index_error_detected(self) -> bool:
        """Index error detected (score >= 1)."""
        return self.index_error_score >= 1.0

    @property
    def runout_detected(self) -> bool:
        """Run-out detected (score >= 1)."""
        return self.runout_score >= 1.0

    @property
    def fault(self) -> str:
        """One of healthy, index_error, runout, index_error+runout."""
        return fault_label(self.index_error_detected, self.runout_detected)


def fault_label(index_error: bool, runout: bool) -> str:
    """The fault string of two decisions."""
    if index_error and runout:
        return FAULT_BOTH
    if index_error:
        return FAULT_INDEX_ERROR
    if runout:
        return FAULT_RUNOUT
    return FAULT_HEALTHY


def classify(features: LteFeatures, thresholds: ClassifierThresholds = CALIBRATED) -> Verdict:
    """Apply the decision rule of the module docstring."""
    staircase = features.staircase_ratio / thresholds.index_threshold(features.mesh_force_n)
    if math.isfinite(thresholds.index_gain_fraction):
        staircase = max(staircase, features.staircase_ratio / (
            thresholds.index_gain_fraction * thresholds.gain(features.mesh_um)))
    tooth = features.tooth_step_um / thresholds.tooth_um
    if thresholds.tooth_min_t > 0:
        tooth = min(tooth, features.tooth_step_t / thresholds.tooth_min_t)
    index_score = max(min(staircase, features.index_um / thresholds.index_um), tooth)
    once = features.once_per_turn_um
    fraction = features.runout_um / once if once > 0 else 0.0
    runout_score = min(features.runout_um / thresholds.runout_um,
                       fraction / thresholds.runout_fraction)
    return Verdict(index_error_score=float(index_score), runout_score=float(runout_score))
