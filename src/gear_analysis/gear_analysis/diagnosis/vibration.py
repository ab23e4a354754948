"""Index error versus run-out from vibration alone, with a documented decision rule.

Tachometer order tracking, TSA per shaft, GMF harmonic band filtering, Hilbert AM/PM.

Chain (what a condition-monitoring system does with a tachometer and housing accelerometers)
--------------------------------------------------------------------------------------------
1. **Order tracking** from the once-per-revolution tachometer of each shaft
   (:func:`gear_analysis.dsp.order_tracking.angle_from_tach`), or from the measured encoders
   when no tachometer was recorded.
2. **TSA per shaft** (:func:`gear_analysis.dsp.tsa.tsa`) of every accelerometer channel (all
   see the mesh), ``n_per_rev`` samples per revolution; the sideband features use the biaxial
   accelerometer on the gear's own bearing (:data:`SHAFT_ACCELEROMETERS`), the mesh-wide
   AM/PM tests all channels.
3. **GMF harmonic bands**: for every mesh harmonic ``m = 1..M`` the orders ``m Z +- B``
   (``B = ceil(Z/2) - 1``), and per order ``k`` the *synchronous power* of the revolutions'
   order coefficients ``c_{r,k}`` (``r`` = revolution, ``R`` revolutions)::

       S_k = (R |mean_r c_{r,k}|^2 - mean_r |c_{r,k}|^2) / (R - 1)

   an unbiased estimate of ``|c_k|^2`` of the synchronous part alone: noise and every
   non-synchronous line (bearing ball-pass modulation, the other shaft's orders) contribute
   zero on average, where the plain TSA keeps ``1/R`` of their power.
4. **Hilbert AM/PM** of the harmonic with the largest carrier
   (:func:`gear_analysis.dsp.demod.demodulate`, carrier slope removed exactly): order-1 AM and
   PM amplitudes and the tooth-wise (orders 2..B) share of the PM, reported as features.

Shipped rule: the mesh-wide tests (issue 9)
-------------------------------------------
:func:`mesh_modulation` combines the order-``k`` PM of every mesh harmonic and channel into one
estimate of the mesh's phase modulation (the PM of harmonic ``h`` is ``h`` times that of
harmonic 1: a mesh-phase modulation, run-out or index error, is one function of the shaft
angle) and the AM likewise, per revolution, and tests the mean against the scatter of those
``R`` values: ``F(2, 2R - 2)`` for noise, a false-alarm probability the same at every speed,
torque, noise level and window, whatever the correlation of the channels. With the features
``order1_log10p`` (order-1 AM and PM, Fisher), ``tooth_log10p`` (orders 2..B) and
``am_pm_amplitude = |A_1| / |P_1|``::

    order1       = order1_harmonic_log10p / order1_log10p_thr     (order1_per_harmonic;
                   order1_log10p where it is off), 0 where alias_fold_guarded
    tooth        = tooth_log10p / tooth_log10p_thr
    split        = am_pm_amplitude / runout_am_pm_amplitude
    index_score  = max(min(modulation_ratio / index_modulation, sideband_snr / index_snr),
                       tooth, min(order1, 1 / split))
    runout_score = min(order1, split, index_modulation / modulation_ratio, 1 / tooth)

The shipped order-1 detection is the coherent test. vib9 added, as an option
(``VibrationThresholds.order1_per_harmonic``), one order-1 AM/PM test per mesh harmonic of the
TSA's passband without a common phase (Bonferroni, :func:`harmonic_order1_log10p`): the dynamic
response turns each harmonic's run-out sidebands differently and its signature sits at the
harmonic nearest a housing resonance. It is off: on the default healthy rig (28/28, 1000 rpm,
20 N m) it reads 2.8-4.8 against its threshold 4.881. Its first known
false alarm, a healthy run whose sampling (a fixed-step simulation's step) folds the mesh
harmonics near the sample rate onto modulation order ``(fs / f_shaft) mod Z`` within half a
cycle over the window of order 1, is the simulator's: it shrinks at 4 sub-steps (docs/dynamics.md,
default policy). The aliasing-fold guard (:func:`alias_fold_order`, feature ``alias_fold_offset``,
``VibrationThresholds.alias_guard``), which would take the order-1 evidence away there, is off in
the shipped rule: a DAQ's anti-alias filter leaves no such line, and a guard would blind the rule
to a real run-out at those speeds.

The bearings' lines (issue 9, bpf9): where the gearing names the bearings
(``NominalGearing.bearings``, from the configuration's ``bearings`` section), the orders within
``0.5 / R`` of a ball-pass line ``k BPFO`` of either shaft or of its intermodulation with the
mesh are left out of the tooth-wise test (and the order-1 tests are not made where one lands on
order 1): :func:`bearing_line_orders`, :func:`bearing_modulation_orders`. Without bearing data
the tests are those before. vib11 (shipped since its variant S1, FEATURES_VERSION 17:
:data:`LINE_FIT_HARMONICS` 10; 0 is the rule before): the lines ``k BPFO``, ``k <= K``,
within one cycle over the window of a tested order *fitted* jointly with its synchronous value
(:func:`line_offsets`, :func:`line_fit_test`: the complex linear model, ``F(2, 2 (R - 1 - J))``
exactly), so that the eighth ball-pass harmonic, 0.034
orders from every order-1 sideband of a 28/28 pair, is not read as run-out.

Run-out: a detected once-per-turn modulation of the whole mesh with the AM of the
centre-distance swing, no tooth-wise modulation, no strong sidebands; an eq. 3 index error's
order-1 PM is the same mesh PM with little AM; tooth-wise content (a local pitch defect, eq. 3
with 2-3 harmonics) is an index error. The older terms below stay as features (and as the rule
when ``order1_log10p`` is infinite).

Shipped since vib11 (its variant S1, with the rig file's step-averaged mesh reading): every
mesh harmonic of the TSA's passband (:data:`MESH_WIDE_HARMONICS` ``None``; 6 before) and the
bearing-line fit (:data:`LINE_FIT_HARMONICS` 10). A variant of the mesh-wide tests, measured
and not shipped (docs/analysis.md, Calibration): a revolution scatter from the quietest bins
of the per-revolution periodogram, robust to the bearings' ball-pass lines
(:data:`SCATTER_KEEP` < 1, :func:`trimmed_scatter`, exact null :func:`trimmed_log10_sf`;
shipped 1, the sample variance).
One order-1 test per passband harmonic without a common phase, Bonferroni with the coherent one
(:func:`harmonic_order1_log10p`, feature ``order1_harmonic_log10p``, used where
``VibrationThresholds.order1_per_harmonic``), was one of these until vib9 (it flagged a
healthy target of the held-out half, the integrator's step fold near order 1); vib9 shipped
it, and it is off again: on the default healthy rig it reads 2.8-4.8 against its threshold
4.881 (the bearings' eighth ball-pass harmonic, ``8 BPFO = Z + 0.966``, intermodulated with the
mesh, within the 8-revolution resolution of an order-1 sideband: docs/analysis.md).

Measured in vib13, not shipped (:data:`AM_AXIS_FEATURE` False): the *axis* of the order-1 AM
against the mesh PM (:func:`am_axis_angle`, feature ``am_axis_angle_rad``). A run-out's order-1
AM changes sign from harmonic to harmonic and channel to channel (so the coherent AM cancels), but
lies on one axis leading the PM (median 19-45 deg by pair on the labelled set), an eq. 3 index
error's near the PM's own (median about 1 deg); with the split ``runout_am_axis_rad`` in place of
``runout_am_pm_amplitude`` the tuner finds no gain on the tuning half (the tails overlap), so the
amplitude split stays (docs/analysis.md, Calibration, "Tried in vib13").

Features (per gear; per pair for 1:1), from the synchronous powers summed over the channels and
harmonics: ``carrier = sum S_{mZ}``, ``sideband_1 = sum S_{mZ+-1}``,
``sideband_high = sum_{k=2..B} S_{mZ+-k}``::

    modulation_ratio  = sqrt((sideband_1 + sideband_high) / carrier)     [1]
    sideband_1_ratio  = sqrt(sideband_1 / carrier)                        [1]
    tooth_wise_ratio  = sqrt(sideband_high / sideband_1)                  [1]

Physics of the rule
-------------------
An index error displaces whole teeth: the mesh excitation is a staircase along the line of
action with one step per tooth. Its Fourier series has lines at ``k Z +- n`` for every order
``n`` of the per-tooth error (``sinc``-weighted, :mod:`gear_analysis.diagnosis.features`), and
those sit right next to the mesh harmonics, where the gear's dynamic response is large: strong
sidebands, at ``+-1`` for eq. 3 with one harmonic, at ``+-n`` for ``n`` harmonics and at all
``k <= B`` for a local pitch defect (one displaced tooth is broadband). Run-out is a smooth
once-per-turn displacement (order 1 only, at 10-50 Hz, where the housing accelerometer's
response ``(f / f_housing)^2`` is about ``1e-5``) plus a once-per-turn swing of the pressure angle
and centre distance, which modulates the mesh only weakly: a small ``+-1`` sideband, no tooth-wise
content. Hence::

    order1       = hypot(am1_snr, pm1_snr) / order1_snr
    am_pm        = am1_snr / pm1_snr
    index_score  = max(min(modulation_ratio / index_modulation, sideband_snr / index_snr),
                       pm1_snr / index_pm_snr, pm_high_z / index_pm_high_z,
                       min(order1, runout_am_pm_ratio / am_pm))
    runout_score = max(min(sideband_1_ratio / runout_sideband_1, sideband_snr / index_snr,
                           index_modulation / modulation_ratio),
                       min(order1, am_pm / runout_am_pm_ratio,
                           index_modulation / modulation_ratio, index_pm_high_z / pm_high_z))

(a score >= 1 means detected; ``sideband_snr >= index_snr`` makes sure the sidebands are
synchronous content, not noise). The second index term is the joint order-1 phase modulation of
all mesh harmonics (:func:`order1_modulation`, inverse-variance weighted over the harmonics): a
tooth displaced along the line of action shifts the mesh phase, ``2 pi m delta / p_b`` at harmonic
``m``; combining the harmonics finds eq. 3 index errors whose sideband power alone is below
``index_snr``. The third is the same for the PM orders 2..B (``pm_high_z``): a local pitch defect
(one displaced tooth) puts about equal PM at every order.

Run-out physically modulates the mesh *phase* once per turn: the flanks of a gear whose centre
runs out by ``e`` move along the line of action by about ``e sin(theta)`` while the contact-path
end set by the other gear's tip circle stays put, an order-1 PM of about half of
``h Z e / r_b`` at harmonic ``h`` (the quasi-static contact solver: 0.51-0.52; 15 mrad at h = 3
for 15 um on 28 teeth), which this chain would measure (standard error 1.4-4 mrad over 40
revolutions). gear_sim produces it since the issue-9 fix of its mesh kernel (before, its
tables were read at the roll angle of gear 1 alone and 15 um added 0.05-0.2 mrad). The
order-1 terms (issue 9) use it: a once-per-turn modulation detected jointly in AM and PM
(``order1``) is run-out when it carries AM (the centre distance and the pressure angle swing
once per turn: ``am_pm`` above ``runout_am_pm_ratio``) and has neither tooth-wise PM nor strong
sidebands; nearly pure order-1 PM is the order-1 content of an eq. 3 index error (whole teeth
shifted smoothly move no load between them to first order). The split is weak (run-out AM
varies with the operating point; docs/analysis.md gives the measured ranges and the limits).
The model also
carries a modulation of the *direction* of the mesh force (line of centres, operating pressure
angle), i.e. opposite-signed AM in the x and y axes (``am1_xy_diff_snr``), but at 15 um that
AM is about one standard error of the rig's own asynchronous scatter over 20 revolutions, even
without sensor noise (``scripts/runout_visibility.py``): it is reported as a feature, not used by
the rule. The run-out
band lies between the healthy floor and the index level; the last run-out term keeps a strong
(index) modulation from also counting as run-out, so this rule never reports index error +
run-out: a combined fault reads as index error from vibration (its run-out part is what the LTE
source resolves). Constants: :data:`VIBRATION_CALIBRATED`, tuned by
``scripts/make_vibration_dataset.py``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from gear_analysis.diagnosis.classifier import Verdict
from gear_analysis.dsp.demod import DemodResult, demodulate
from gear_analysis.dsp.tsa import TsaResult
from gear_analysis.errors import AnalysisError

#: accelerometer channels used for each shaft: the biaxial accelerometer on the bearing next to
#: the gear on the drive side (1b1, 2b1), as a CM system would mount one per shaft
SHAFT_ACCELEROMETERS = {1: ('1b1_x', '1b1_y'), 2: ('2b1_x', '2b1_y')}


#: mesh harmonics of the mesh-wide tests (``None``: every one of the TSA's anti-alias passband,
#: :func:`n_mesh_harmonics`). Shipped: None (vib11's S1; 6 before). Every harmonic of the
#: passband finds more run-outs but flags healthy targets through the simulator's step fold on
#: the ``point`` mesh reading; with the ``step_average`` reading and :data:`LINE_FIT_HARMONICS`
#: 10 it flags none and beats the rule before on every part of the labelled set; the rig file
#: reads the mesh step-averaged since vib11 (docs/analysis.md, Calibration)
MESH_WIDE_HARMONICS: int | None = None
#: share of the revolution periodogram's bins (the quietest) the mesh-wide tests take their
#: scatter from (:func:`trimmed_scatter`; 1: the sample variance, shipped)
SCATTER_KEEP = 1.0
#: the same for the inverse-variance weights of the harmonics and channels
WEIGHT_KEEP = 1.0
#: how the mesh-wide tests pool each harmonic's and channel's revolution scatter over the orders
#: tested into its weight: ``'median'`` (shipped since vib8, robust to asynchronous lines at a
#: few orders) or ``'mean'`` (the rule before)
WEIGHT_POOL = 'median'
#: marks "the module constant" for the arguments above
_DEFAULT = object()

#: Harmonics ``k = 1..K`` of the bearings' outer-race ball pass whose orders (and their
#: intermodulation with the mesh harmonics) are left out of the modulation tests where the
#: analysis knows the bearings (:func:`bearing_line_orders`; issue 9, the B.85 trace: the
#: input shaft's ``2 BPFO``)
BEARING_HARMONICS = 3
#: Harmonics ``k = 1..K`` of the ball pass whose lines the mesh-wide tests *fit* where one lies
#: within :data:`LINE_FIT_CYCLES` ``/ R`` of a tested order (:func:`line_offsets`,
#: :func:`mesh_modulation`): the line is estimated jointly with the order's synchronous value
#: instead of being taken for it (0: no fit, the rule before). Issue 9, vib11: the eighth
#: harmonic of Table 1's bearing, ``8 BPFO = Z + 0.966`` on a 28/28 pair, lies 0.034 orders from
#: every order-1 sideband. Shipped: 10 (vib11's S1)
LINE_FIT_HARMONICS = 10
#: how close (cycles over the window, ``|delta| R``) a bearing line must lie to a tested order
#: to be fitted: one cycle, the window's resolution (a line further off turns at least once
#: and averages out of the mean)
LINE_FIT_CYCLES = 1.0
#: singular values of the bearing lines' columns below this fraction of the largest are
#: dropped (:func:`line_fit_test`): lines that close over the window are one line (review9)
LINE_FIT_RANK_TOL = 1e-8
#: compute the axis of the order-1 AM against the mesh PM (feature ``am_axis_angle_rad``,
#: :func:`am_axis_angle`; issue 9, vib13) where the caller gives the gear's sense. Measured, not
#: shipped (False): the axis split it allows (``VibrationThresholds.runout_am_axis_rad``) gains
#: nothing on the labelled set's tuning half (docs/analysis.md, Calibration); off, the feature
#: is NaN and every other feature is that of FEATURES_VERSION 17
AM_AXIS_FEATURE = False


@dataclass(frozen=True)
class VibrationThresholds:
    """Constants of the vibration rule (module docstring).

    Attributes
    ----------
    index_modulation : float
        ``modulation_ratio`` at which the index score reaches 1 [1].
    index_snr : float
        ``sideband_snr`` at which the index score reaches 1 [1].
    runout_sideband_1 : float
        ``sideband_1_ratio`` at which the run-out score reaches 1 [1].
    source : str
        Where the numbers came from.
    index_pm_snr : float
        ``pm1_snr`` at which the index score reaches 1 on its own [1] (infinite: not used).
    index_pm_high_z : float
        ``pm_high_z`` at which the index score reaches 1 on its own [1] (infinite: not used).
    order1_snr : float
        ``hypot(am1_snr, pm1_snr)`` (joint once-per-turn AM and PM significance) at which an
        order-1 modulation counts as detected [1] (infinite: the order-1 terms are not used).
    runout_am_pm_ratio : float
        ``am1_snr / pm1_snr`` that splits a detected order-1 modulation: above, run-out (AM from
        the centre-distance and pressure-angle swing), below, an index error (pure PM) [1].
    order1_log10p : float
        ``order1_log10p`` (the false-alarm probability of the mesh-wide order-1 AM/PM test, as
        ``-log10 p``) at which an order-1 modulation counts as detected [1]; finite: the
        mesh-wide terms replace the ``order1_snr`` ones (4: p = 1e-4 per target).
    tooth_log10p : float
        ``tooth_log10p`` at which the tooth-wise (orders 2..B) mesh modulation counts as an index
        error and vetoes run-out [1] (infinite: not used).
    runout_am_pm_amplitude : float
        ``am_pm_amplitude`` that splits a detected mesh-wide order-1 modulation: above, run-out;
        below, an index error [1].
    order1_per_harmonic : bool
        True: the order-1 detection reads ``order1_harmonic_log10p`` (the coherent test and one
        test per mesh harmonic of the TSA's passband, Bonferroni) instead of ``order1_log10p``;
        ``order1_log10p`` (the threshold) applies to it.
    alias_guard : float
        The aliasing-fold guard, in cycles over the window (0: off): where the fold order
        lies within ``alias_guard / n_revolutions`` of order 1 (``alias_fold_offset``), the
        order-1 terms take no evidence (:func:`alias_fold_guarded`) [1].
    runout_am_axis_rad : float
        Finite: the AM/PM split of a detected order-1 modulation reads ``am_axis_angle_rad``
        instead of ``am_pm_amplitude``: at or above this angle, run-out; below, an index error
        [rad] (``split = (angle + pi/2) / (runout_am_axis_rad + pi/2)``; infinite: the amplitude
        split, the rule before vib13).
    """

    index_modulation: float
    index_snr: float
    runout_sideband_1: float
    source: str
    index_pm_snr: float = math.inf
    index_pm_high_z: float = math.inf
    order1_snr: float = math.inf
    runout_am_pm_ratio: float = 1.0
    order1_log10p: float = math.inf
    tooth_log10p: float = math.inf
    runout_am_pm_amplitude: float = 1.0
    order1_per_harmonic: bool = False
    alias_guard: float = 0.0
    runout_am_axis_rad: float = math.inf


#: Shipped since vib12 (FEATURES_VERSION 17, the vibration source's own 40-revolution window,
#: ``AnalysisSettings.vibration_window_revolutions``): the tuner's constants on 40-revolution
#: windows, ``tooth_log10p`` 9.294 (the tuner's max-margin point of a grid that starts at 1.05x
#: the tuning half's largest healthy value, 5.94: a longer average makes the model's
#: near-synchronous lines of a healthy run more significant too; held-out / B / C / D healthy
#: maxima 6.79 / 1.30 / 5.98 / 6.90), the rest as before, ``runout_am_pm_amplitude`` 0.05 the
#: lowest point of its grid; figures in
#: docs/analysis.md, "Shipped now". Before it (vib11's S1, 10-revolution windows, ``tooth_log10p``
#: 4.0): held-out half 162/197 (82.2 %), set B 170/200 (85.0 %), set C 159/200, set D 175/200,
#: no healthy target flagged. The rest of this comment is the calibration before that:
#: calibrated on gear_sim runs through the measured chain (28/28, 25/31, 21/37; 600-3000 rpm;
#: 10-150 N m), with the mesh-wide AM/PM tests on all eight accelerometer channels
#: (FEATURES_VERSION 16: the model's mesh tables read on the C1 grid, ``ode3``, the
#: aliasing-fold offset, the bearings' lines of each case's configuration left out):
#: ``scripts/make_vibration_dataset.py --cases 240 --seed 20261216 --holdout-seed 777
#: --holdout-cases 120 --tune``, tuned on a seeded half of set A by case id (120 runs, 203
#: targets; 83.3 % there). The order-1 detection is the coherent test (``order1_log10p`` 4.0, the
#: false-alarm level p = 1e-4). The per-harmonic tests of vib9 (``order1_per_harmonic``; 87.2 /
#: 82.7 / 86.0 % tuning / held-out / set B) are not shipped: on the default healthy rig
#: (``config/scenarios/healthy.yaml``, 28/28, 1000 rpm, 20 N m) they read 2.8-4.8 over 20 seeds
#: against their threshold 4.881 (the bearings' eighth ball-pass harmonic, 0.034 orders from an
#: order-1 sideband) and a live window went over it, and they flag set D case 1. Held-out half
#: 158/197 (80.2 %), set B 167/200 (83.5 %), no healthy target flagged in either (since bpf9:
#: B.85, a ball-pass line of the other shaft near order 9, is left out; set D case 54 is
#: flagged, the ``8 BPFO`` line: set C 145/200, set D 165/200); short of the 95 % goal,
#: mostly combined faults (read index) and run-outs below the detection level over 10
#: revolutions (docs/analysis.md, Calibration). ``tooth_log10p`` is the false-alarm level
#: p = 1e-4 per target (the largest healthy value of the tuning half: 3.09); the ``order1_snr``,
#: ``pm_high_z`` and sideband-1 run-out terms are off (the mesh-wide terms replace them).
VIBRATION_CALIBRATED = VibrationThresholds(
    index_modulation=0.08379, index_snr=8.0, runout_sideband_1=math.inf,
    source=('scripts/make_vibration_dataset.py --cases 240 --seed 20261216: tuned on 120 '
            'gear_sim runs (half of set A), 40-revolution windows'), index_pm_snr=math.inf,
    index_pm_high_z=math.inf, order1_snr=math.inf, runout_am_pm_ratio=1.0, order1_log10p=4.0,
    tooth_log10p=9.294, runout_am_pm_amplitude=0.05, order1_per_harmonic=False,
    alias_guard=0.0)


@dataclass(frozen=True)
class VibrationFeatures:
    """Vibration features of one gear (or the pair); see the module docstring.

    Attributes
    ----------
    carrier_rms_m_s2 : float
        ``sqrt(carrier)``: synchronous mesh-harmonic amplitude, RSS over channels and harmonics
        [m/s^2].
    modulation_ratio, sideband_1_ratio, tooth_wise_ratio : float
        [1].
    sideband_snr : float
        The larger of ``sideband_1`` and ``sideband_high`` over its standard error (the
        asynchronous scatter of the revolutions, :func:`synchronous_power`) [1]: how far the
        sidebands stand out of the noise.
    am_order1, pm_order1_rad, pm_tooth_wise_rad : float
        Order-1 AM [1], order-1 PM [rad] and RSS of the PM orders 2..B [rad] of the strongest
        harmonic of the strongest channel.
    demod_harmonic : int
        That harmonic [1].
    n_revolutions : int
        Revolutions averaged [1].
    am1_snr, pm1_snr : float
        Significance of the order-1 AM and PM of the mesh harmonics, estimated jointly
        (:func:`order1_modulation`): ``sqrt(sum over channels of |X|^2 / var X)`` with ``X``
        the inverse-variance weighted mean over the harmonics [1] (about 1 per channel for
        noise alone).
    am1_xy_diff_snr : float
        Significance of the *difference* of the order-1 AM of the x and y axes of an
        accelerometer, ``|AM_x - AM_y| / sqrt(var AM_x + var AM_y)`` [1]: a once-per-turn swing
        of the mesh force's direction (run-out: line of centres and operating pressure angle)
        modulates the two axes with opposite signs, a change of its magnitude (index error)
        with the same sign.
    pm_high_z : float
        Tooth-wise phase modulation (orders 2..B of every harmonic, :func:`order1_modulation`
        with ``order`` = 2..B): ``(sum |PM_k|^2 / var_k - d) / sqrt(d)`` over the ``d`` terms
        (orders x channels) [1], about N(0, 1) for noise alone; a local pitch defect (one tooth
        displaced: every order alike) raises it.
    pm1_log10p, am1_log10p : float
        Mesh-wide order-1 PM and AM tests (:func:`mesh_modulation`, every accelerometer
        channel and mesh harmonic, the PM scaled with the harmonic number): ``-log10`` of the
        false-alarm probability of the estimate against its per-revolution scatter,
        ``F(2, 2R - 2)`` for noise [1].
    order1_log10p : float
        The two combined (Fisher's method) [1].
    tooth_log10p : float
        The same test for the PM and AM of the orders ``2..B``, all combined (Fisher) [1]: a
        local pitch defect or eq. 3 with several harmonics.
    am_pm_amplitude : float
        ``|A_1| / |P_1|``: the mesh-wide order-1 AM [1] over the order-1 PM of mesh harmonic 1
        [rad] [1], the harmonics and channels weighted by order 1's own revolution scatter.
    n_channels : int
        Accelerometer channels in the mesh-wide tests [1] (those that carry the mesh: a channel
        that reads zero or a constant takes no weight, :func:`_carriers`).
    order1_harmonic_log10p : float
        Order-1 detection over every mesh harmonic of the TSA's passband without assuming a
        common phase (:func:`harmonic_order1_log10p`): the largest of ``order1_log10p`` and the
        per-harmonic order-1 AM/PM tests, Bonferroni-corrected for their number [1].
    order1_best_harmonic : int
        The harmonic of the largest per-harmonic test [1].
    alias_fold_offset : float
        Distance from modulation order 1 of the order ``(fs / f_shaft) mod Z`` onto which the
        DAQ's sampling (and a fixed-step simulation's step) folds the mesh harmonics near the
        sample rate (:func:`alias_fold_offset`) [1]; NaN where the sample rate is not known.
    n_bearing_orders : int
        Tooth-wise orders left out because a bearing line lies within ``0.5 / R`` of them
        (:func:`bearing_modulation_orders`; beyond those :func:`tooth_orders` leaves out for
        the other shaft) [1]; 0 without bearing data.
    bearing_order1 : int
        1 where a bearing line lies within ``0.5 / R`` of modulation order 1: the order-1 tests
        (``pm1_log10p``, ``am1_log10p``, ``order1_log10p``, ``order1_harmonic_log10p``) are then
        not made (0) [1].
    am_axis_angle_rad : float
        Axis of the order-1 AM relative to the mesh's order-1 PM, signed by the gear
        (:func:`am_axis_angle`) [rad], in ``[-pi/2, pi/2]``: leading (median +19 to +45 deg
        by pair) for a run-out, near 0 for an eq. 3 index error; ``-pi/2`` where no harmonic
        and channel carries order-1 AM; NaN where not computed (:data:`AM_AXIS_FEATURE` off,
        as shipped; issue 9, vib13).
    """

    carrier_rms_m_s2: float
    modulation_ratio: float
    sideband_1_ratio: float
    tooth_wise_ratio: float
    sideband_snr: float
    am_order1: float
    pm_order1_rad: float
    pm_tooth_wise_rad: float
    demod_harmonic: int
    n_revolutions: int
    am1_snr: float = 0.0
    pm1_snr: float = 0.0
    am1_xy_diff_snr: float = 0.0
    pm_high_z: float = 0.0
    pm1_log10p: float = 0.0
    am1_log10p: float = 0.0
    order1_log10p: float = 0.0
    tooth_log10p: float = 0.0
    am_pm_amplitude: float = 0.0
    n_channels: int = 0
    order1_harmonic_log10p: float = 0.0
    order1_best_harmonic: int = 0
    alias_fold_offset: float = math.nan
    n_bearing_orders: int = 0
    bearing_order1: int = 0
    am_axis_angle_rad: float = math.nan

    def as_dict(self) -> dict:
        """Feature name -> value (the fields in order; flat numbers, so no deep copy)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def synchronous_power(revolutions: np.ndarray, coefficients: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Unbiased synchronous power per order and its standard error [unit^2].

    ``revolutions`` is ``(R, n_per_rev[, channels])`` (unused where ``coefficients`` are
    given); coefficients are scaled so that a
    synchronous cosine of amplitude ``a`` at order ``k`` gives ``S_k = a^2``. With ``A_k`` the
    revolution-to-revolution variance of the coefficient (the asynchronous power), the mean
    coefficient is ``c_k`` plus complex Gaussian scatter of variance ``A_k / R``, so ``S_k``
    scatters by ``sqrt((A_k / R)^2 + 2 S_k A_k / R)``. ``coefficients`` (optional), the
    ``rfft`` of ``revolutions`` along the revolution scaled ``2 / n`` (same shape rules), saves
    recomputing it.

    Returns
    -------
    power, standard_error : ndarray, shape (n_per_rev // 2 + 1, channels)
    """
    if coefficients is None:
        r = np.asarray(revolutions, dtype=float)
        if r.ndim == 2:
            r = r[..., None]
        c = np.fft.rfft(r, axis=1) * (2.0 / r.shape[1])
    else:
        c = coefficients if coefficients.ndim == 3 else coefficients[..., None]
    n_rev = c.shape[0]
    if n_rev < 2:
        raise AnalysisError('the synchronous power needs at least two revolutions.')
    mean = c.mean(axis=0)
    total = np.mean(np.abs(c) ** 2, axis=0)
    power = (n_rev * np.abs(mean) ** 2 - total) / (n_rev - 1)
    async_power = (total - np.abs(mean) ** 2) * n_rev / (n_rev - 1)
    a = async_power / n_rev
    return power, np.sqrt(a * a + 2.0 * np.maximum(power, 0.0) * a)


def n_mesh_harmonics(n_teeth: int, n_per_rev: int, max_harmonics: int | None = 6,
                     antialias_fraction: float = 0.8) -> int:
    """Mesh harmonics whose whole band lies below the TSA's anti-alias cut-off [1].

    At most ``max_harmonics`` (``None``: all of them).
    """
    half = int(math.ceil(n_teeth / 2.0)) - 1
    top = antialias_fraction * 0.5 * n_per_rev
    m = int((top - half) // n_teeth)
    if m < 1:
        raise AnalysisError(f'n_per_rev = {n_per_rev} is too small for the mesh band of '
                            f'{n_teeth} teeth.')
    return m if max_harmonics is None else min(int(max_harmonics), m)


def vibration_features(res: TsaResult, *, n_teeth: int, max_harmonics: int = 6,
                       own_channels=None, other_teeth: int | None = None,
                       mesh_wide_harmonics=_DEFAULT, scatter_keep=_DEFAULT,
                       weight_keep=_DEFAULT, bearing_lines=None, fit_lines=None,
                       sense: int | None = None
                       ) -> tuple[VibrationFeatures, DemodResult]:
    """Features of one shaft's accelerometer TSA (``res.revolutions`` (R, N, channels)).

    ``own_channels`` (indices, default all) are the channels of the accelerometer on the gear's
    own bearing: the sideband, ``order1_modulation`` and demodulation features use those and the
    first ``max_harmonics`` mesh harmonics; the mesh-wide tests (:func:`mesh_modulation`) use
    every channel (each sees the mesh) and ``mesh_wide_harmonics`` harmonics (``None``: every one
    whose band lies in the TSA's anti-alias passband, :func:`n_mesh_harmonics`), with the
    revolution scatter kept to ``scatter_keep`` of its quietest periodogram bins
    (:func:`trimmed_scatter`; ``weight_keep`` likewise for the weights of the harmonics and
    channels). ``other_teeth``: teeth of the gear on the other shaft of an
    unequal pair (see :func:`tooth_orders`). ``bearing_lines``: the bearings' line orders in
    this shaft's order domain (:func:`bearing_line_orders`; ``None``: no bearing data, as
    before), left out of the modulation tests (:func:`bearing_modulation_orders`).
    ``fit_lines``: bearing line orders the mesh-wide tests fit where one lies within
    :data:`LINE_FIT_CYCLES` ``/ R`` of a tested order (:func:`line_offsets`; ``None``: none).
    ``sense``: the sign of :func:`am_axis_angle` for this target (+1 gear 1, -1 gear 2, 0 a
    pair; ``None``: not computed, ``am_axis_angle_rad`` NaN; computed only where
    :data:`AM_AXIS_FEATURE` is set).
    """
    every = res.revolutions if res.revolutions.ndim == 3 else res.revolutions[..., None]
    n = every.shape[1]
    coef_all = np.fft.rfft(every, axis=1) * (2.0 / n)
    return features_from_coefficients(
        coef_all, n, n_teeth=n_teeth, max_harmonics=max_harmonics, own_channels=own_channels,
        other_teeth=other_teeth, mesh_wide_harmonics=mesh_wide_harmonics,
        scatter_keep=scatter_keep, weight_keep=weight_keep, bearing_lines=bearing_lines,
        fit_lines=fit_lines, sense=sense)


def features_from_coefficients(coef_all: np.ndarray, n_per_rev: int, *, n_teeth: int,
                               max_harmonics: int = 6, own_channels=None,
                               other_teeth: int | None = None,
                               mesh_wide_harmonics=_DEFAULT, scatter_keep=_DEFAULT,
                               weight_keep=_DEFAULT, bearing_lines=None, fit_lines=None,
                               sense: int | None = None
                               ) -> tuple[VibrationFeatures, DemodResult]:
    """:func:`vibration_features` from the revolutions' order coefficients.

    ``coef_all`` ``(R, n_per_rev // 2 + 1, channels)``: ``rfft`` of every revolution scaled
    ``2 / n_per_rev``. Arguments left out take the module constants
    (:data:`MESH_WIDE_HARMONICS`, :data:`SCATTER_KEEP`, :data:`WEIGHT_KEEP`).
    """
    if mesh_wide_harmonics is _DEFAULT:
        mesh_wide_harmonics = MESH_WIDE_HARMONICS
    scatter_keep = SCATTER_KEEP if scatter_keep is _DEFAULT else float(scatter_keep)
    weight_keep = WEIGHT_KEEP if weight_keep is _DEFAULT else float(weight_keep)
    n = int(n_per_rev)
    own = np.arange(coef_all.shape[2]) if own_channels is None else np.asarray(own_channels)
    coef = coef_all[..., own]
    z = int(n_teeth)
    half = int(math.ceil(z / 2.0)) - 1
    m_max = n_mesh_harmonics(z, n, max_harmonics)
    s, se = synchronous_power(None, coefficients=coef)     # (orders, channels)
    harmonics = np.arange(1, m_max + 1)
    car = s[harmonics * z].sum()
    side1 = np.concatenate((harmonics * z + 1, harmonics * z - 1))
    sideh = np.concatenate([harmonics * z + k for k in range(2, half + 1)]
                           + [harmonics * z - k for k in range(2, half + 1)])
    # sums of unbiased estimates (noise averages out in the sum; clipping each at 0 would not)
    sb1, high = float(s[side1].sum()), float(s[sideh].sum())
    # significance of each group on its own: a group polluted by deterministic asynchronous
    # leakage (negative estimates) must not mask the other
    snr = max(_snr(s[side1], se[side1]), _snr(s[sideh], se[sideh]))
    sb1, high = max(sb1, 0.0), max(high, 0.0)
    if not car > 0.0:
        raise AnalysisError('no synchronous mesh carrier in the vibration: nothing to demodulate.')
    # Demodulate the strongest harmonic of the strongest channel.
    per = s[harmonics * z]                                # (m, channels)
    m_i, ch = np.unravel_index(int(np.argmax(per)), per.shape)
    avg = np.fft.irfft(coef[:, :, ch].mean(axis=0) * (0.5 * n), n)
    demod = demodulate(avg, n_teeth=z, harmonic=int(harmonics[m_i]), half_width_orders=half)
    pm = demod.pm_spectrum().amplitude
    am = demod.am_spectrum().amplitude
    am1, am1_var, pm1, pm1_var = order1_modulation(None, z, harmonics, coefficients=coef)
    # tooth-wise PM (orders 2..B): sum of |PM_k|^2 / var over orders and channels, as a z-score
    # against its noise-only expectation (each term ~ Exp(1): mean d, variance d for d terms)
    terms = _pm_terms(coef, z, harmonics, np.arange(2, half + 1))
    if not np.all(np.isfinite(am1_var)):       # the channels that carry the mesh only
        terms = terms[:, np.isfinite(am1_var)]
    d_terms = terms.size
    pm_high_z = (float(np.sum(terms)) - d_terms) / math.sqrt(d_terms) if d_terms else 0.0
    diff = [abs(am1[i] - am1[i + 1]) / math.sqrt(am1_var[i] + am1_var[i + 1])
            for i in range(0, am1.size - 1, 2)]
    wide = np.arange(1, n_mesh_harmonics(z, n, mesh_wide_harmonics) + 1)
    n_rev = coef.shape[0]
    orders = tooth_orders(z, n_rev, other_teeth)
    near = bearing_modulation_orders(bearing_lines, z, n_rev, half)
    kept = orders[~np.isin(orders, near)]
    mesh_wide = mesh_wide_features(coef_all, z, wide, kept,
                                   scatter_keep=scatter_keep, weight_keep=weight_keep,
                                   fit_lines=fit_lines)
    per_h = harmonic_order1_log10p(coef_all, z, np.arange(1, n_mesh_harmonics(z, n, None) + 1))
    o1_h = max(0.0, max(mesh_wide['order1_log10p'], float(np.max(per_h)))
               - math.log10(per_h.size + 1))
    bearing_order1 = int(1 in near)
    if bearing_order1:              # a bearing line reads as once-per-turn: no order-1 test
        mesh_wide.update(pm1_log10p=0.0, am1_log10p=0.0, order1_log10p=0.0)
        o1_h = 0.0
    axis_angle = math.nan
    if sense is not None and AM_AXIS_FEATURE:
        offsets1 = (line_offsets(fit_lines, z, [1], n_rev)[0]
                    if fit_lines is not None and len(fit_lines) else None)
        axis_angle = am_axis_angle(coef_all, z, wide, int(sense), offsets1)
    feats = VibrationFeatures(
        carrier_rms_m_s2=float(math.sqrt(car)),
        modulation_ratio=float(math.sqrt((sb1 + high) / car)),
        sideband_1_ratio=float(math.sqrt(sb1 / car)),
        tooth_wise_ratio=float(math.sqrt(high / sb1)) if sb1 > 0 else float('inf'),
        sideband_snr=float(snr),
        am_order1=float(am[1]), pm_order1_rad=float(pm[1]),
        pm_tooth_wise_rad=float(np.sqrt(np.sum(pm[2:half + 1] ** 2))),
        demod_harmonic=int(harmonics[m_i]), n_revolutions=int(n_rev),
        am1_snr=float(math.sqrt(np.sum(np.abs(am1) ** 2 / am1_var))),
        pm1_snr=float(math.sqrt(np.sum(np.abs(pm1) ** 2 / pm1_var))),
        am1_xy_diff_snr=float(math.sqrt(np.sum(np.square(diff)))) if diff else 0.0,
        pm_high_z=float(pm_high_z), order1_harmonic_log10p=float(o1_h),
        order1_best_harmonic=int(np.argmax(per_h)) + 1,
        n_bearing_orders=int(orders.size - kept.size), bearing_order1=bearing_order1,
        am_axis_angle_rad=float(axis_angle), **mesh_wide)
    return feats, demod


def am_axis_angle(coef: np.ndarray, n_teeth: int, harmonics: np.ndarray, sense: int,
                  offsets=None) -> float:
    """Axis of the mesh's order-1 AM relative to its order-1 PM, signed by the gear [rad].

    What it reads (issue 9, vib13): under run-out the AM of every harmonic and channel lies on
    one axis tilted against the mesh PM, leading it in the faulty gear's sense (measured on the
    labelled set's run-outs, FEATURES_VERSION 17: median +19 deg on 21/37, +34 deg on 25/31,
    45 deg in magnitude on 28/28, concentration 0.8-1.0), while an eq. 3 index error's order-1
    AM lies near the PM's own axis (unequal pairs: median +1 deg, 10th-90th percentile -25 to
    +31). A plausible mechanism, not derived here: the centre's offset along the line of action
    shifts the mesh phase (the PM, :func:`mesh_modulation`), the offset across the line of
    centres turns that line and with it the mesh force's direction, whose projection on each
    accelerometer axis the channel reads as AM (its sign and size the channel's and harmonic's
    own, its phase that of the tangential offset); the two offsets are the one eccentricity seen
    at two angles. An index error moves teeth along the pitch circle and turns no line: its AM
    is the load the displaced teeth take or give up, in step with their displacement.

    Per harmonic ``h`` and channel ``c``, ``pm_hc`` and ``am_hc`` are the order-1 PM (scaled to
    harmonic 1) and AM of :func:`mesh_modulation`'s per-revolution values, averaged over the
    revolutions (least squares beside the bearing lines ``offsets`` near order 1, the model of
    :func:`line_fit_test`); ``P`` is their inverse-variance mean PM. The axis is half the angle
    of the doubled-angle mean of ``am_hc / P`` weighted by the AM's excess significance
    ``max(|am_hc|^2 / var - 1, 0)`` (an axis, not a direction: each channel's projection has
    its own sign). ``sense``: +1 for gear 1, -1 for gear 2 (the angle's sign flips with the
    gear), 0 for a pair whose faulty gear is unknown (the angle's magnitude). Returns the angle
    in ``[-pi/2, pi/2]``; ``-pi/2`` where no harmonic and channel carries AM (index-like).
    """
    z = int(n_teeth)
    h = np.asarray(harmonics)
    base = h * z
    c0, live = _carriers(coef[:, base, :].mean(axis=0))                  # (M, C)
    u = coef[:, base + 1, :] / c0                                         # (R, M, C)
    lo = np.conj(coef[:, base - 1, :] / c0)
    n_rev = coef.shape[0]
    q = np.ones(n_rev, complex)
    rank = 0
    pm = (u - lo) / 1j / h[None, :, None].astype(float)
    am = u + lo
    d = np.zeros(0) if offsets is None else np.asarray(offsets, dtype=float)
    d = d[np.isfinite(d)]
    if d.size:
        basis = _line_basis(n_rev, d)
        rank = basis.shape[1]
        q = q - basis @ (basis.conj().T @ q)
        proj = basis @ basis.conj().T
        pm = pm - np.einsum('rs,smc->rmc', proj, pm)
        am = am - np.einsum('rs,smc->rmc', proj, am)
    qq = float(np.real(np.vdot(q, q)))
    dof = n_rev - 1 - rank
    if dof < 1 or not qq * 1e6 > n_rev:
        return -math.pi / 2
    stats = []
    for x in (pm, am):
        mu = np.tensordot(q.conj(), x, axes=(0, 0)) / qq                  # (M, C)
        res = x - q[:, None, None] * mu
        var = np.sum(np.abs(res) ** 2, axis=0) / dof / qq
        stats.append((mu, var))
    (pm_m, pm_v), (am_m, am_v) = stats
    wp = np.where(live, 1.0 / np.maximum(pm_v, 1e-300), 0.0)
    if not np.sum(wp) > 0:
        return -math.pi / 2
    p_mean = np.sum(wp * pm_m) / np.sum(wp)
    w = np.where(live, np.maximum(np.abs(am_m) ** 2 / np.maximum(am_v, 1e-300) - 1.0, 0.0), 0.0)
    if not np.sum(w) > 0 or p_mean == 0:
        return -math.pi / 2
    c2 = np.sum(w * np.exp(2j * np.angle(am_m * np.exp(-1j * np.angle(p_mean))))) / np.sum(w)
    angle = float(np.angle(c2)) / 2.0
    return abs(angle) if int(sense) == 0 else float(np.sign(sense)) * angle


def harmonic_order1_log10p(coef: np.ndarray, n_teeth: int, harmonics: np.ndarray) -> np.ndarray:
    """Order-1 AM/PM test of each mesh harmonic on its own, as ``-log10 p`` [1].

    :func:`mesh_modulation` restricted to one harmonic ``h`` at a time: per revolution, the
    order-1 PM ``(u - l) / i`` and AM ``u + l`` (``u = c_{hZ+1} / c0``, ``l = conj(c_{hZ-1} /
    c0)``) of every channel, combined over the channels with inverse-variance weights (each
    channel's revolution scatter), and the mean tested against the scatter of its own ``R``
    values (``F(2, 2R - 2)`` for Gaussian scatter, whatever the correlation of the channels;
    the weights from the scatter pooled over the band's orders ``1..B`` and over PM and AM);
    PM and AM by Fisher's method (for white scatter ``u`` and ``l`` are independent with equal
    variance, so the two are uncorrelated). Unlike the coherent test, no common phase of the
    harmonics is assumed: the dynamic response turns and scales the run-out's sidebands
    differently at every harmonic (the coherent estimate's harmonics disagree far beyond their
    scatter on the labelled set's run-outs), and its signature sits at whichever harmonic lies
    near a housing resonance.

    ``coef`` ``(R, orders, channels)``: order coefficients of every revolution. Returns shape
    ``(harmonics,)``.
    """
    n_rev = coef.shape[0]
    z = int(n_teeth)
    base = np.asarray(harmonics) * z
    k = np.arange(1, int(math.ceil(z / 2.0)))[:, None]                 # orders 1..B
    c0, live = _carriers(coef[:, base, :].mean(axis=0))                 # (H, C)
    u = coef[:, base + 1, :] / c0                                       # (R, H, C)
    lo = np.conj(coef[:, base - 1, :] / c0)
    pm, am = (u - lo) / 1j, u + lo
    # channel weights from the scatter pooled over the band's orders and over PM and AM: a
    # weight from order 1's own few-revolution scatter would favour the channels whose noise
    # happens to be small there and fatten the tail of T beyond F(2, 2R - 2). The PM's and the
    # AM's scatter add up to 2 (var u + var l), so the band's coefficient scatter gives it.
    top = int(base[-1] + k[-1, 0]) + 1
    head = coef[:, :top, :]
    v_all = np.sum(np.abs(head - head.mean(axis=0)) ** 2, axis=0)      # (orders, C)
    band = np.concatenate((base[None, :] + k, base[None, :] - k))       # (2B, H)
    var = 4.0 * np.mean(v_all[band], axis=0) / np.maximum(np.abs(c0) ** 2, 1e-300)
    w = np.where(live, 1.0 / np.maximum(var, 1e-300), 0.0)              # (H, C)
    w_sum = np.sum(w, axis=1)
    w_sum = np.where(w_sum > 0, w_sum, 1.0)          # a harmonic no channel carries: 0
    out = np.zeros((2, base.size))
    for i, x in enumerate((pm, am)):
        per_rev = np.sum(w * x, axis=2) / w_sum                          # (R, H)
        m = per_rev.mean(axis=0)
        s2 = np.sum(np.abs(per_rev - m) ** 2, axis=0) / max(1, n_rev - 1)
        out[i] = f2_log10_sf(np.abs(m) ** 2 / np.maximum(s2 / n_rev, 1e-300), 2.0 * n_rev - 2.0)
    # Fisher of two tests: -log10 p = y - log10(1 + y ln 10), y = sum of the two -log10 p
    y = out.sum(axis=0)
    return np.maximum(0.0, y - np.log10(1.0 + y * math.log(10.0)))


def f2_log10_sf(t, nu: float):
    """``-log10`` of the survival function of ``F(2, nu)`` at ``t`` [1].

    Exact: the survival function of ``F(2, nu)`` is ``(1 + 2 t / nu)^(-nu / 2)``.
    """
    return 0.5 * nu * np.log10(1.0 + 2.0 * np.maximum(np.asarray(t, dtype=float), 0.0) / nu)


def fisher_log10p(log10p) -> float:
    """``-log10`` of Fisher's combined p-value of independent tests given as ``-log10 p`` [1].

    ``X = -2 sum ln p_i`` is chi-square with ``2 n`` degrees of freedom for ``n`` tests; for even
    degrees of freedom its survival function is ``exp(-X/2) sum_{j<n} (X/2)^j / j!`` (closed
    form, evaluated in logs).
    """
    lp = np.asarray(log10p, dtype=float).ravel()
    if lp.size == 0:
        return 0.0
    half = math.log(10.0) * float(np.sum(lp))              # X / 2
    if half <= 0.0:
        return 0.0
    j = np.arange(lp.size)
    terms = j * math.log(half) - np.cumsum(np.log(np.maximum(j, 1)))
    top = float(np.max(terms))
    log_sf = -half + top + math.log(float(np.sum(np.exp(terms - top))))
    return max(0.0, -log_sf / math.log(10.0))


def scatter_weights(n_revolutions: int, keep: float = 1.0) -> np.ndarray:
    """Weights ``a_j`` of the trimmed revolution scatter (:func:`trimmed_scatter`) [1].

    With ``n = R - 1`` periodogram bins of which the ``L = max(1, round(keep n))`` smallest are
    kept, their sum over ``sigma^2`` is ``sum_j a_j E_j`` with ``E_j`` independent ``Exp(1)``
    and ``a_j = (L - j + 1) / (n - j + 1)``, ``j = 1..L`` (Renyi's representation of the order
    statistics of exponentials).
    """
    n = max(1, int(n_revolutions) - 1)
    keep_n = max(1, min(n, int(round(float(keep) * n))))
    j = np.arange(1, keep_n + 1)
    return (keep_n - j + 1.0) / (n - j + 1.0)


def trimmed_scatter(per_rev: np.ndarray, keep: float = 1.0) -> np.ndarray:
    """Variance of one revolution's value, robust to non-synchronous lines [unit^2].

    ``per_rev`` ``(R, ...)``: one complex value per revolution (axis 0). Its periodogram over
    the revolutions, ``|P_j|^2 / R`` with ``P = fft(per_rev)``, ``j = 1..R-1``, holds the
    scatter about the mean (Parseval: the bins sum to ``sum_r |x_r - mean|^2``); a line that is
    not locked to the shaft (the bearings' ball pass modulating the mesh, at ``m Z - 3.6``)
    concentrates in the bin of its fractional order, ``j = R frac(f)``, and adds little to the
    mean (nothing where ``R frac(f)`` is an integer). Only the quietest ``L`` bins
    (:func:`scatter_weights`) are summed and scaled to an unbiased variance for Gaussian white
    scatter, ``sum / sum_j a_j``; ``keep = 1`` is the sample variance.
    """
    x = np.asarray(per_rev)
    n_rev = x.shape[0]
    a = scatter_weights(n_rev, keep)
    if a.size == x.shape[0] - 1:
        m = x.mean(axis=0)
        return np.sum(np.abs(x - m) ** 2, axis=0) / max(1, n_rev - 1)
    bins = np.abs(np.fft.fft(x, axis=0)[1:]) ** 2 / n_rev
    return np.sum(np.sort(bins, axis=0)[:a.size], axis=0) / float(np.sum(a))


def trimmed_log10_sf(t, weights: np.ndarray):
    """``-log10 P(T > t)`` of ``T = |mean|^2 / (var / R)`` with the trimmed scatter [1].

    Under "no modulation" (Gaussian white scatter over the revolutions) ``R |mean|^2 / sigma^2``
    is ``Exp(1)`` and independent of the periodogram bins, so with :func:`scatter_weights`
    ``a_j`` (sum ``A``) ``P(T > t) = prod_j 1 / (1 + t a_j / A)``, exactly. All weights 1 (no
    trimming) give ``F(2, 2R - 2)`` (:func:`f2_log10_sf`).
    """
    a = np.asarray(weights, dtype=float)
    tt = np.maximum(np.asarray(t, dtype=float), 0.0)[..., None]
    return np.sum(np.log10(1.0 + tt * a / float(np.sum(a))), axis=-1)


def mesh_modulation(coef: np.ndarray, n_teeth: int, harmonics: np.ndarray, orders: np.ndarray,
                    scatter_keep: float = 1.0, weight_keep: float = 1.0,
                    line_offsets=None) -> dict:
    """Mesh-wide PM and AM at shaft orders ``orders``, tested against their own scatter.

    ``coef`` ``(R, orders, channels)``: the order coefficients of every revolution (``rfft``
    scaled ``2 / n``). Per mesh harmonic ``h`` and channel ``c``, with ``c0`` the mean carrier
    ``c_{hZ}``, each revolution gives ``u = c_{hZ+k} / c0`` and ``l = conj(c_{hZ-k} / c0)``,
    hence a PM ``(u - l) / i`` and an AM ``u + l`` (:func:`order1_modulation`). The physics
    (issue 9): a mesh-phase modulation (run-out, index error) is one function of the shaft
    angle for the whole mesh, so the PM of harmonic ``h`` is ``h`` times the PM of harmonic 1 in
    every channel; the AM is taken common to all. Each is combined over harmonics and channels
    with inverse-variance weights (per harmonic and channel: its revolution scatter, pooled
    over the orders by :data:`WEIGHT_POOL`), *per revolution*, so
    that the combined estimate's variance is estimated from the scatter of its own ``R``
    values, whatever the correlation between channels and harmonics (noise and asynchronous
    content are common to channels that see the same housing). For Gaussian scatter,
    ``T = |mean|^2 / (s^2 / R)`` is ``F(2, 2R - 2)`` under "no modulation", exactly; its
    survival function gives the false-alarm probability, the same at every speed, torque,
    noise level and window.

    ``scatter_keep`` < 1: the scatter from the quietest bins of the revolution periodogram
    (:func:`trimmed_scatter`), so that the bearings' ball-pass lines, which average out of the
    mean, do not inflate it; ``T``'s survival function is then :func:`trimmed_log10_sf`.
    ``weight_keep`` < 1: the inverse-variance weights from such a trimmed scatter too.

    ``line_offsets`` (one array per order, :func:`line_offsets`; ``scatter_keep`` 1 only): a
    line at order ``k + delta`` turns by ``2 pi delta`` per revolution in the revolutions'
    values of order ``k`` (in ``u`` and in ``conj(l)`` alike). Where an order has such lines,
    its combined per-revolution values ``x_r`` are fitted by least squares to
    ``mu + sum_j b_j exp(2 pi i delta_j r)`` and ``mu`` is tested against the residual scatter:
    ``T = |mu|^2 / (s^2 G_00)``, ``G = (X^H X)^-1``, ``s^2`` the residual sum over ``R - 1 - J``,
    is ``F(2, 2 (R - 1 - J))`` for Gaussian scatter, exactly (the complex linear model; ``J = 0``
    is the test without lines). A line within a small fraction of a cycle of ``k`` cannot be
    told from a synchronous value, and ``G_00`` grows to say so.

    Returns
    -------
    dict
        ``pm``, ``am``: complex mean PM of harmonic 1 [rad] and AM [1] per order;
        ``pm_own``, ``am_own``: the same for the first order with the harmonics and channels
        weighted by that order's own revolution scatter (an estimate, not a test);
        ``t_pm``, ``t_am``: the ``T`` statistics [1]; ``nu``: ``2R - 2`` (that of the orders
        without fitted lines; an order with ``J`` lines has ``2 (R - 1 - J)``); ``log10p_pm``,
        ``log10p_am``: ``-log10`` of their false-alarm probabilities [1].
    """
    n_rev = coef.shape[0]
    z = int(n_teeth)
    k = np.asarray(orders)[:, None]
    base = harmonics * z
    c0, live = _carriers(coef[:, base, :].mean(axis=0))                # (M, C)
    u = coef[:, base[None, :] + k, :] / c0                             # (R, K, M, C)
    lo = np.conj(coef[:, base[None, :] - k, :] / c0)
    out = {'nu': 2.0 * n_rev - 2.0}
    for name, x, scale in (('pm', (u - lo) / 1j, harmonics[:, None].astype(float)),
                           ('am', u + lo, np.ones((harmonics.size, 1)))):
        mean = x.mean(axis=0)
        # weights from the scatter pooled over the orders of each harmonic and channel: weights
        # from each bin's own few-revolution scatter would favour the bins whose noise happens
        # to be small, which fattens the tail of T beyond F(2, 2R - 2)
        # (from the same trimmed scatter as the test: the ball-pass lines would otherwise weigh
        # down the harmonics near the housing resonance, where they and the run-out both peak)
        # (the median over the orders since issue 9's vib8: the asynchronous lines at a few
        # orders, m Z +- 3.6, inflate the mean of a harmonic's scatter and move the weight to
        # the harmonics whose estimates are noisiest; WEIGHT_POOL 'mean' is the rule before)
        per_order = np.sum(np.abs(x - mean) ** 2, axis=0) / max(1, n_rev - 1)   # (K, M, C)
        if weight_keep >= 1.0:
            var = (np.median(per_order, axis=0) if WEIGHT_POOL == 'median'
                   else np.mean(per_order, axis=0))
        else:
            var = np.mean(trimmed_scatter(x, weight_keep), axis=0)
        # the first order's mean weighted by its own scatter (an estimate, not a test)
        w_own = np.where(live, scale ** 2 / np.maximum(per_order[0], 1e-300), 0.0)
        out[name + '_own'] = complex(np.sum(w_own * mean[0] / scale) / np.sum(w_own))
        w = np.where(live, scale ** 2 / np.maximum(var, 1e-300), 0.0)   # (M, C)
        per_rev = np.sum(w * x / scale, axis=(2, 3)) / np.sum(w)          # (R, K)
        m = per_rev.mean(axis=0)
        s2 = trimmed_scatter(per_rev, scatter_keep)
        out[name] = m
        out['t_' + name] = np.abs(m) ** 2 / np.maximum(s2 / n_rev, 1e-300)
        out['log10p_' + name] = trimmed_log10_sf(out['t_' + name],
                                                 scatter_weights(n_rev, scatter_keep))
        if line_offsets is not None:
            m, t, lp = out[name].copy(), out['t_' + name].copy(), out['log10p_' + name].copy()
            for i, delta in enumerate(line_offsets):
                if len(delta):
                    m[i], t[i], lp[i] = line_fit_test(per_rev[:, i], delta)
            out[name], out['t_' + name], out['log10p_' + name] = m, t, lp
    return out


def _line_basis(n_revolutions: int, delta: np.ndarray) -> np.ndarray:
    """Orthonormal basis ``(R, rank)`` of the lines ``exp(2 pi i delta_j r)``, r = 0..R-1.

    Rank-revealing (SVD): columns the window cannot tell apart (singular values below
    :data:`LINE_FIT_RANK_TOL` of the largest) count once.
    """
    r = np.arange(n_revolutions)
    basis, sv, _ = np.linalg.svd(np.exp(2j * np.pi * r[:, None] * delta[None, :]),
                                 full_matrices=False)
    return basis[:, sv > sv[0] * LINE_FIT_RANK_TOL]


def line_fit_test(x: np.ndarray, delta) -> tuple[complex, float, float]:
    """Test of the synchronous part of ``x_r`` beside lines turning ``2 pi delta_j`` a revolution.

    ``x`` ``(R,)`` complex, one value per revolution; the model ``x_r = mu + sum_j b_j
    exp(2 pi i delta_j r) + e_r`` (``e`` white, circular Gaussian) is fitted by least squares.
    Returns ``mu``, ``T = |mu|^2 / (s^2 G_00)`` and ``-log10 P(F(2, 2 (R - 1 - J)) > T)`` [1]
    (:func:`mesh_modulation`), ``J`` the rank of the lines' columns (lines the window cannot
    tell apart, :data:`LINE_FIT_RANK_TOL`, count once). Where the lines leave no residual degree
    of freedom, or ``mu`` cannot be told from them (``G_00 R > 1e6``), the test is 0.
    """
    x = np.asarray(x, dtype=complex)
    d = np.atleast_1d(np.asarray(delta, dtype=float))
    d = d[np.isfinite(d)]
    # The lines' columns through an orthonormal basis of their span (SVD, rank-revealing):
    # lines the window cannot tell apart (columns equal to LINE_FIT_RANK_TOL) are one line, and
    # their near-singular X^H X is never inverted (review9: two lines 1e-12 apart gave garbage).
    # Then mu = q^H x / |q|^2 with q the ones column off the lines' span, G_00 = 1 / |q|^2,
    # the same least-squares fit as X's, and R - 1 - rank residual degrees of freedom.
    q = np.ones(x.size, complex)
    x_off = x
    rank = 0
    if d.size:
        basis = _line_basis(x.size, d)
        rank = basis.shape[1]
        q = q - basis @ (basis.conj().T @ q)
        x_off = x - basis @ (basis.conj().T @ x)
    dof = x.size - 1 - rank
    qq = float(np.real(np.vdot(q, q)))
    if dof < 1 or not qq * 1e6 > x.size:        # G_00 R > 1e6: mu not told from the lines
        return 0j, 0.0, 0.0
    g00 = 1.0 / qq
    mu = complex(np.vdot(q, x_off) * g00)
    s2 = float(np.sum(np.abs(x_off - mu * q) ** 2)) / dof
    t = float(abs(mu) ** 2 / max(s2 * g00, 1e-300))
    return mu, t, float(f2_log10_sf(t, 2.0 * dof))


def line_offsets(lines, n_teeth: int, orders, n_revolutions: int,
                 cycles: float | None = None) -> list[np.ndarray]:
    """Per tested order ``k``, the offsets ``delta`` of the bearing lines near it [orders].

    A line at shaft order ``l`` sits at modulation offset ``o = j Z +- l`` of the mesh
    harmonics (:func:`bearing_modulation_orders`); where ``|o - k| < cycles / R`` (default
    :data:`LINE_FIT_CYCLES`) the line turns by less than ``cycles`` over the ``R`` revolutions
    and ``delta = o - k`` is returned for order ``k`` (sorted, duplicates within 1e-9 merged).
    """
    lines = np.abs(np.asarray([] if lines is None else lines, dtype=float).ravel())
    cyc = LINE_FIT_CYCLES if cycles is None else float(cycles)
    tol = cyc / max(1, int(n_revolutions))
    z = float(int(n_teeth))
    out = []
    for k in np.asarray(orders, dtype=float):
        if lines.size == 0:
            out.append(np.zeros(0))
            continue
        j1 = np.round((k - lines) / z)
        j2 = np.round((k + lines) / z)
        dl = np.concatenate((j1 * z + lines - k, j2 * z - lines - k))
        dl = np.sort(dl[np.abs(dl) < tol])
        if dl.size > 1:
            dl = dl[np.concatenate(([True], np.diff(dl) > 1e-9))]
        out.append(dl)
    return out


def tooth_orders(n_teeth: int, n_revolutions: int, other_teeth: int | None = None
                 ) -> np.ndarray:
    """Modulation orders ``2..B`` of the tooth-wise test, less those the other shaft shares.

    On an unequal pair, order ``j`` of the other shaft lies at order ``j Z / Z_other`` of this
    one; where that is within ``0.5 / R`` of an integer order ``k`` it turns by less than half a
    cycle over the ``R`` revolutions averaged, so the other gear's own modulation (its mesh
    sidebands) is nearly synchronous here and would read as this gear's: such ``k`` are left
    out.
    """
    z = int(n_teeth)
    half = int(math.ceil(z / 2.0)) - 1
    k = np.arange(2, half + 1)
    if other_teeth is None or int(other_teeth) == z or k.size == 0:
        return k
    step = z / float(other_teeth)
    near = np.abs(k - np.round(k / step) * step)
    return k[near >= 0.5 / max(1, int(n_revolutions))]


def bearing_line_orders(bearings, shaft: int, speed_ratio: float = 1.0,
                        n_harmonics: int = BEARING_HARMONICS) -> np.ndarray:
    """Orders of the bearings' ball-pass lines in shaft ``shaft``'s order domain [1].

    What the rig's healthy bearings make (``gear_sim.dynamics.bearings``): the inner ring turns
    with the shaft, the outer ring is fixed and the balls, all alike, sit at the cage angle, so
    the load zone's stiffness repeats each time a ball passes a point of the outer race, at
    ``BPFO = Z_b FTF`` orders (``FTF = (1 - d / D_p cos alpha) / 2``), and at its harmonics
    (the Hertzian contacts with clearance are strongly nonlinear): the varying compliance
    (Sunnersjo, J. Sound Vib. 58 (1978) 363). Without a defect there is no BPFI (a uniform
    inner race turning through a load zone fixed in space changes nothing), no BSF (uniform
    balls) and no line at FTF itself (the pattern of ``Z_b`` equal balls repeats ``Z_b`` times
    per turn of the cage), so the lines are ``k BPFO``, ``k = 1..n_harmonics``, of both
    shafts, the other shaft's scaled by its speed over this one's.

    Parameters
    ----------
    bearings : gear_rig.contract.truth.NominalBearings or None
        The shafts' bearings; ``None`` gives no line.
    shaft : int
        1 or 2: the shaft whose orders are wanted.
    speed_ratio : float
        The other shaft's speed over this one's [1]: ``Z_self / Z_other`` (1 for a 1:1 pair).
    n_harmonics : int
        ``K`` [1].

    Returns
    -------
    ndarray
        The line orders [1] (empty without bearings), this shaft's ``K`` first.
    """
    if bearings is None or n_harmonics < 1:
        return np.zeros(0)
    k = np.arange(1, int(n_harmonics) + 1, dtype=float)
    other = 2 if shaft == 1 else 1
    return np.concatenate((k * bearings.of_shaft(shaft).bpfo_order,
                           k * bearings.of_shaft(other).bpfo_order * float(speed_ratio)))


def bearing_modulation_orders(lines, n_teeth: int, n_revolutions: int, max_order: int
                              ) -> np.ndarray:
    """Modulation orders ``1..max_order`` within ``0.5 / R`` of a bearing line [1].

    A line at shaft order ``l`` that modulates the mesh makes sidebands at ``m Z +- l`` of every
    mesh harmonic ``m`` (the lines at ``m Z +- 3.6`` of the labelled set), read at modulation
    order ``|l|``; the line itself (added, not modulating) sits at ``l - m Z`` from harmonic
    ``m``: every line is at modulation offset ``|j Z +- l|`` for some integer ``j``. Where that
    lies within ``0.5 / R`` of an integer order ``k`` it turns by less than half a cycle over the
    ``R`` revolutions averaged and reads as synchronous at ``k`` (TSA suppresses it by only
    about ``1 / R``), exactly as the other shaft's orders (:func:`tooth_orders`): such ``k``
    are returned (sorted, unique).
    """
    lines = np.abs(np.asarray([] if lines is None else lines, dtype=float).ravel())
    if lines.size == 0 or max_order < 1:
        return np.zeros(0, dtype=int)
    z = float(int(n_teeth))
    tol = 0.5 / max(1, int(n_revolutions))
    j = np.arange(0, int(math.ceil((lines.max() + max_order) / z)) + 2)
    offsets = np.abs(np.concatenate(((j[:, None] * z - lines[None, :]).ravel(),
                                     (j[:, None] * z + lines[None, :]).ravel())))
    k = np.round(offsets)
    hit = (np.abs(offsets - k) < tol) & (k >= 1) & (k <= max_order)
    return np.unique(k[hit].astype(int))


def mesh_wide_features(coef: np.ndarray, n_teeth: int, harmonics: np.ndarray,
                       orders: np.ndarray | None = None, scatter_keep: float = 1.0,
                       weight_keep: float = 1.0, fit_lines=None) -> dict:
    """The mesh-wide features of :class:`VibrationFeatures` from every channel's coefficients.

    ``orders``: the tooth-wise orders (default ``2..B``, :func:`tooth_orders`);
    ``scatter_keep``: see :func:`mesh_modulation`; ``fit_lines``: bearing line orders fitted
    where one lies near a tested order (:func:`line_offsets`).
    """
    z = int(n_teeth)
    if orders is None:
        orders = tooth_orders(z, coef.shape[0])
    tested = np.concatenate(([1], np.asarray(orders, int)))
    offsets = (line_offsets(fit_lines, z, tested, coef.shape[0])
               if fit_lines is not None and len(fit_lines) and scatter_keep >= 1.0 else None)
    mm = mesh_modulation(coef, z, harmonics, tested,
                         scatter_keep=scatter_keep, weight_keep=weight_keep,
                         line_offsets=offsets)
    lp_pm, lp_am = mm['log10p_pm'], mm['log10p_am']
    # The AM/PM split is an estimate, not a test: its harmonics and channels are weighted by
    # order 1's own scatter. The tests' weights, pooled over the tooth-wise orders (which keeps
    # their null exact), follow the asynchronous content there instead (the lines at
    # m Z +- 3.6, identified as the bearings' ball pass, made the order-3 scatter of a run-out's
    # strongest harmonic 131x its order-1 scatter) and move the weight to the harmonics whose
    # order-1 estimate is noisiest.
    return dict(pm1_log10p=float(lp_pm[0]), am1_log10p=float(lp_am[0]),
                order1_log10p=fisher_log10p([lp_pm[0], lp_am[0]]),
                tooth_log10p=fisher_log10p(np.concatenate((lp_pm[1:], lp_am[1:]))),
                am_pm_amplitude=float(abs(mm['am_own']) / max(abs(mm['pm_own']), 1e-300)),
                n_channels=int(np.sum(np.any(                 # channels that carry the mesh
                    np.abs(coef[:, np.asarray(harmonics) * z, :].mean(axis=0)) > 0, axis=0))))


def order1_modulation(revs: np.ndarray, n_teeth: int, harmonics: np.ndarray, order: int = 1,
                      coefficients: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Order-1 AM and PM of the mesh harmonics, averaged over the harmonics per channel.

    ``order`` > 1 gives the AM and PM at that order instead (``c_{mZ +- order}``);
    ``coefficients``, the ``rfft`` of ``revs`` along the revolution (scaled ``2 / n``), saves
    recomputing it.

    With the synchronous order coefficients ``c0 = c_{mZ}``, ``u = c_{mZ+1}``, ``l = c_{mZ-1}``
    (mean over the revolutions), a carrier ``cos(mZ phi)`` with AM ``a cos(phi + phi_a)`` and
    PM ``p cos(phi + phi_p)`` has ``u / c0 + conj(l / c0) = a e^{i phi_a}`` and
    ``(u / c0 - conj(l / c0)) / i = p e^{i phi_p}`` (small modulation). The variance of each
    is ``(var u + var l) / |c0|^2`` with ``var`` the revolution-to-revolution scatter of the
    coefficient over ``R``. Per channel, the harmonics are combined with inverse-variance
    weights (a once-per-turn change of the force's direction or magnitude is common to every
    harmonic).

    Returns
    -------
    am, am_var, pm, pm_var : ndarray, shape (channels,)
        Complex order-1 AM [1] and PM [rad] and their variances.
    """
    z = int(n_teeth)
    k = int(order)
    idx = np.concatenate([harmonics * z, harmonics * z + k, harmonics * z - k])
    if coefficients is None:
        r = revs if revs.ndim == 3 else revs[..., None]
        c = np.fft.rfft(r, axis=1)[:, idx, :] * (2.0 / r.shape[1])     # (R, 3M, channels)
    else:
        c = coefficients[:, idx, :]
    n_rev = c.shape[0]
    mean = c.mean(axis=0)
    var = np.sum(np.abs(c - mean) ** 2, axis=0) / max(1, n_rev - 1) / n_rev
    m = harmonics.size
    c0, live = _carriers(mean[:m])
    u, lo = mean[m:2 * m], mean[2 * m:]
    v = (var[m:2 * m] + var[2 * m:]) / np.maximum(np.abs(c0) ** 2, 1e-300)
    ru, rl = u / c0, np.conj(lo / c0)
    w = np.where(live, 1.0 / np.maximum(v, 1e-300), 0.0)
    w_sum = np.sum(w, axis=0)
    carried = w_sum > 0                        # a channel without any carrier: 0, infinite var
    w_sum = np.where(carried, w_sum, 1.0)
    am = np.sum(w * (ru + rl), axis=0) / w_sum
    pm = np.sum(w * (ru - rl) / 1j, axis=0) / w_sum
    var_mean = np.where(carried, 1.0 / w_sum, np.inf)
    return am, var_mean, pm, var_mean


def _pm_terms(coef: np.ndarray, n_teeth: int, harmonics: np.ndarray, orders: np.ndarray
              ) -> np.ndarray:
    """``|PM_k|^2 / var PM_k`` per order ``k`` and channel [1].

    :func:`order1_modulation` for every order at once, from the coefficients ``coef``
    ``(R, orders, channels)``.
    """
    if orders.size == 0:
        return np.zeros((0, coef.shape[2]))
    n_rev = coef.shape[0]
    z = int(n_teeth)
    base = harmonics * z                                          # (M,)
    up = base[None, :] + orders[:, None]                          # (K, M)
    lo = base[None, :] - orders[:, None]
    c_base = coef[:, base, :]                                      # (R, M, C)
    c_up, c_lo = coef[:, up, :], coef[:, lo, :]                    # (R, K, M, C)

    def mean_var(c):
        m = c.mean(axis=0)
        return m, np.sum(np.abs(c - m) ** 2, axis=0) / max(1, n_rev - 1) / n_rev

    c0, live = _carriers(c_base.mean(axis=0)[None])                # (1, M, C)
    u, vu = mean_var(c_up)
    lw, vl = mean_var(c_lo)
    v = (vu + vl) / np.maximum(np.abs(c0) ** 2, 1e-300)
    w = np.where(live, 1.0 / np.maximum(v, 1e-300), 0.0)
    w_sum = np.sum(w, axis=1)
    safe = np.where(w_sum > 0, w_sum, 1.0)    # a channel without any carrier: no term
    pm = np.sum(w * (u / c0 - np.conj(lw / c0)) / 1j, axis=1) / safe   # (K, C)
    return np.abs(pm) ** 2 * w_sum


def _carriers(c0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(c0 with each absent carrier set to 1, mask of the present ones)``.

    A channel that reads exactly zero or a constant (dead, unplugged) has ``c_{mZ} = 0``: its
    ratios ``c_{mZ +- k} / c_{mZ}`` are ``0 / 0``, which would make every combined estimate NaN
    and silently read healthy. Such a (harmonic, channel) takes no weight (the others decide,
    as if the channel were left out).
    """
    live = np.abs(c0) > 0
    return np.where(live, c0, 1.0), live


def _snr(power: np.ndarray, standard_error: np.ndarray) -> float:
    se = float(np.sqrt(np.sum(standard_error ** 2)))
    return float(np.sum(power)) / se if se > 0 else float('inf')


def classify_vibration(f: VibrationFeatures,
                       th: VibrationThresholds = VIBRATION_CALIBRATED) -> Verdict:
    """The rule of the module docstring (the order-1 terms only where ``order1_snr`` is finite)."""
    significance = f.sideband_snr / th.index_snr
    index_score = max(min(f.modulation_ratio / th.index_modulation, significance),
                      f.pm1_snr / th.index_pm_snr, f.pm_high_z / th.index_pm_high_z)
    runout_score = min(f.sideband_1_ratio / th.runout_sideband_1, significance,
                       th.index_modulation / max(f.modulation_ratio, 1e-300))
    if math.isfinite(th.order1_log10p):
        return _classify_mesh_wide(f, th, index_score)
    if math.isfinite(th.order1_snr):
        order1 = math.hypot(f.am1_snr, f.pm1_snr) / th.order1_snr
        am_pm = f.am1_snr / max(f.pm1_snr, 1e-300)
        # smooth once-per-turn PM with little AM: the order-1 content of an eq. 3 staircase
        index_score = max(index_score, min(order1, th.runout_am_pm_ratio / max(am_pm, 1e-300)))
        # once-per-turn modulation with the AM of the centre-distance swing, no tooth-wise PM,
        # no strong sidebands: run-out
        runout_score = max(runout_score, min(
            order1, am_pm / th.runout_am_pm_ratio,
            th.index_modulation / max(f.modulation_ratio, 1e-300),
            th.index_pm_high_z / max(f.pm_high_z, 1e-300)))
    return Verdict(index_error_score=float(index_score), runout_score=float(runout_score))


def _classify_mesh_wide(f: VibrationFeatures, th: VibrationThresholds, index_score: float
                        ) -> Verdict:
    """The mesh-wide terms (issue 9, module docstring); ``index_score`` has the sideband term."""
    order1 = (f.order1_harmonic_log10p if th.order1_per_harmonic else f.order1_log10p
              ) / th.order1_log10p
    if alias_fold_guarded(f, th.alias_guard):       # the fold reads as a once-per-turn line
        order1 = 0.0
    tooth = f.tooth_log10p / th.tooth_log10p
    if math.isfinite(th.runout_am_axis_rad):      # the AM's axis (vib13); NaN: not known
        ang = f.am_axis_angle_rad if math.isfinite(f.am_axis_angle_rad) else -math.pi / 2
        ratio = (ang + math.pi / 2) / max(th.runout_am_axis_rad + math.pi / 2, 1e-300)
    else:
        ratio = f.am_pm_amplitude / th.runout_am_pm_amplitude
    strong = f.modulation_ratio / th.index_modulation
    index_score = max(index_score, tooth, min(order1, 1.0 / max(ratio, 1e-300)))
    runout_score = min(order1, ratio, 1.0 / max(strong, 1e-300), 1.0 / max(tooth, 1e-300))
    return Verdict(index_error_score=float(index_score), runout_score=float(runout_score))


def alias_fold_order(samples_per_revolution: float, n_teeth: int) -> float:
    """The modulation order onto which sampling folds the mesh harmonics near the rate [1].

    A mesh harmonic ``N`` at ``N Z f`` (``f`` the shaft rate) near the sample rate ``fs``
    aliases to ``|fs - N Z f|``, i.e. ``fs / f - N Z`` shaft orders from mesh harmonic 0, hence
    onto the modulation order ``o = (fs / f) mod Z`` beside *every* mesh harmonic (the same line
    is order ``o - Z`` of the next harmonic). In a real DAQ that is the anti-alias filter's
    residue; in a fixed-step simulation with one step per sample the integrator's fold of the
    mesh force's harmonics near the step rate (docs/analysis.md, Calibration: ``pmtrace``).
    Where ``o`` lies within ``1 / (2 R)`` of an integer order, the folded line turns by less
    than half a cycle over the ``R`` revolutions averaged and reads as synchronous modulation.

    Parameters
    ----------
    samples_per_revolution : float
        ``fs / f_shaft``: samples of the accelerometers per revolution of the target's shaft [1].
    n_teeth : int
        Teeth of the target gear [1].

    Returns
    -------
    float
        ``o`` in ``[0, Z)`` [1].
    """
    z = int(n_teeth)
    return float(math.fmod(abs(float(samples_per_revolution)), z))



def alias_fold_offset(samples_per_revolution: float, n_teeth: int) -> float:
    """Distance of the aliasing fold (:func:`alias_fold_order`) from modulation order 1 [1].

    ``min(|o - 1|, |o - (Z - 1)|)``: the fold ``o`` and its image ``Z - o`` (order ``Z - 1`` of
    mesh harmonic ``h`` is order ``-1`` of harmonic ``h + 1``, the same sideband pair).
    """
    o = alias_fold_order(samples_per_revolution, n_teeth)
    return float(min(abs(o - 1.0), abs(o - (int(n_teeth) - 1.0))))


def alias_fold_guarded(f: VibrationFeatures, guard: float) -> bool:
    """Whether the aliasing fold sits on order 1 for the order-1 terms [1].

    True where ``guard > 0`` and ``f.alias_fold_offset`` (:func:`alias_fold_offset`) is below
    ``guard / f.n_revolutions``: the folded line turns by less than ``guard`` cycles over the
    window, so the order-1 tests cannot tell it from a once-per-turn modulation. False where
    the offset is unknown (NaN: no sample rate).
    """
    if not guard > 0.0 or not math.isfinite(f.alias_fold_offset):
        return False
    return f.alias_fold_offset < guard / max(1, int(f.n_revolutions))
