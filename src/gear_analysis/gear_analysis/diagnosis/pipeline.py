"""One call from rig signals and encoder angles to features, metrics and a verdict.

The live node (``gear_analysis.ros.analyzer_node``) and the offline commands
(``gear_analysis.cli``) both call
:func:`analyze`; nothing here knows about ROS or bags.

Signals used
------------
* Encoders ``theta_1``, ``theta_2`` [rad, unwrapped]: order tracking of each shaft.
* LTE (eq. 5) [rad of gear 1]: the ``lte`` channel when recorded, else
  ``theta_1 - s (Z2/Z1) theta_2`` with ``s`` the product of the two shafts' directions. It is
  taken in gear 1's direction of rotation, so its sign does not depend on the speed's sign. The
  classifier rests on it (:mod:`gear_analysis.diagnosis.features`).
* A vibration channel (by default the line-of-action force of bearing 1b1, the paper's Figs.
  19-23): the condition metrics and the AM/PM demodulation features.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from gear_rig.contract.truth import NominalGearing
from gear_analysis.diagnosis import metrics as mt
from gear_analysis.diagnosis.classifier import classify
from gear_analysis.dsp.demod import DemodResult, demodulate
from gear_analysis.errors import AnalysisError, InsufficientDataError, NonFiniteSampleError
from gear_analysis.errors import NonStationaryError
from gear_analysis.diagnosis.features import demod_features, lte_features, tooth_residuals
from gear_analysis.dsp.filters import order_band
from gear_analysis.dsp.tsa import TWO_PI, TsaResult, check_angle, decompose, tsa
from gear_analysis.diagnosis.thresholds import CALIBRATED, ClassifierThresholds


#: the longest window either source accepts [input-shaft revolutions] (the live analyser's
#: ``window_revolutions`` / ``vibration_window_revolutions`` parameters have the same range)
MAX_WINDOW_REVOLUTIONS = 1000


@dataclass(frozen=True)
class AnalysisSettings:
    """Analysis options (not physical parameters).

    Attributes
    ----------
    window_revolutions : int
        Complete input-shaft revolutions averaged per verdict of the LTE source [1] (the most
        recent ones), 1 to :data:`MAX_WINDOW_REVOLUTIONS`.
    vibration_window_revolutions : int
        Complete input-shaft revolutions averaged per verdict of the vibration source [1] (the
        most recent ones), 1 to :data:`MAX_WINDOW_REVOLUTIONS`. Longer than the LTE's: a
        condition-monitoring system averages tens of revolutions, and 40 resolve the bearings'
        ball-pass lines from the order-1 sidebands that 10 cannot (docs/analysis.md, "Vibration
        window"); the LTE rule scores best on its shorter window.
    n_per_rev : int
        Samples per revolution of the TSA records [1].
    demod_harmonic : int
        Mesh harmonic demodulated for the AM/PM features (the paper uses the 2nd) [1].
    demod_half_width_orders : int or None
        Demodulation band half width [orders]; None: ``ceil(Z/2) - 1``.
    n_shaft_harmonics : int
        Shaft orders counted as regular in the residual and difference signals [1].
    n_sidebands : int
        Mesh sidebands removed from the residual to form the difference signal [1].
    max_lte_drift_um : float or None
        Largest allowed spread of the revolution means of the LTE across the window, along the
        line of action [um]; beyond it, when the spread is a systematic move (a step or ramp
        :data:`MOVE_Z` standard errors out of their revolution-to-revolution scatter,
        :func:`lte_mean_move`), the window spans an operating-point change (a torque step moves
        the mean LTE, and a step inside the window leaks into order 1, about 1/20 of it) and
        :class:`NonStationaryError` is raised. None: no check. Steady gear_sim runs show 0.04
        um; a 20 % torque change 1.4 um at 10 N m, 8 um at 100 N m. A steady response that is
        not locked to the shafts (near the mesh resonance, where the mesh force nearly leaves
        contact) scatters the revolution means by 1-2 um without moving them: that spread is
        reported (``lte_drift_um``, ``lte_scatter_um``), not refused.
    remove_quantisation_beats : bool
        For an LTE from the encoders, fit and subtract the low harmonics of each encoder's
        count-quantisation sawtooth as the sample rate aliases them
        (:func:`remove_quantisation_beats`) before the averages.
    """

    window_revolutions: int = 8
    vibration_window_revolutions: int = 40
    n_per_rev: int = 1024
    remove_quantisation_beats: bool = True
    demod_harmonic: int = 2
    demod_half_width_orders: int | None = None
    n_shaft_harmonics: int = 2
    n_sidebands: int = 1
    max_lte_drift_um: float | None = 2.0

    def __post_init__(self):
        for name in ('window_revolutions', 'vibration_window_revolutions'):
            v = getattr(self, name)
            if (isinstance(v, bool) or not isinstance(v, (int, np.integer))
                    or not 1 <= v <= MAX_WINDOW_REVOLUTIONS):
                raise ValueError(f'{name} = {v!r} must be an integer from 1 to '
                                 f'{MAX_WINDOW_REVOLUTIONS}')


@dataclass(frozen=True)
class RigSignals:
    """Time-aligned samples of the rig, as arrays.

    Attributes
    ----------
    fs_hz : float
        Sample rate [Hz].
    first_sample_index : int
        Stream index of sample 0 [1].
    sample_index : ndarray of int64, shape (n,)
        Stream index of every sample (a jump of more than 1 is a gap) [1].
    theta_1_rad, theta_2_rad : ndarray, shape (n,)
        Unwrapped encoder angles [rad].
    lte_rad : ndarray or None
        LTE channel (eq. 5) [rad]; None to derive it from the encoders.
    vibration : ndarray or None
        The vibration channel for metrics and demodulation [its unit].
    vibration_name : str
        ``topic:channel`` of ``vibration``.
    lte_name, encoder_name : str
        Where ``lte_rad`` and the encoder angles came from (reported as ``source_topic``).
    vibration_unit : str
        SI unit of ``vibration``.
    start_time_s : float
        Simulated/recorded time of sample 0 [s].
    output_torque_n_m, input_speed_rad_s : float
        Operating point when known (ground truth), else NaN.
    accelerometers : ndarray or None, shape (n, k)
        Housing accelerometers [m/s^2] for the vibration source
        (:mod:`gear_analysis.diagnosis.sources`).
    accelerometer_names : tuple of str
        Channel names of ``accelerometers`` (``1b1_x`` ...).
    accelerometer_clip_flags : ndarray of int or None, shape (n,)
        The DAQ's clip bit mask per sample (bit ``c`` set when column ``c`` of
        ``accelerometers`` clipped); None when not recorded.
    tach : dict
        ``{'input' | 'output': (pulse_times_s, pulse_index)}``: once-per-revolution pulse times
        [s] (same clock as ``start_time_s``) and their revolution numbers.
    """

    fs_hz: float
    sample_index: np.ndarray
    theta_1_rad: np.ndarray
    theta_2_rad: np.ndarray
    lte_rad: np.ndarray | None = None
    vibration: np.ndarray | None = None
    vibration_name: str = ''
    vibration_unit: str = ''
    lte_name: str = 'lte'
    encoder_name: str = 'encoders'
    start_time_s: float = 0.0
    output_torque_n_m: float = float('nan')
    input_speed_rad_s: float = float('nan')
    accelerometers: np.ndarray | None = None
    accelerometer_names: tuple = ()
    accelerometer_clip_flags: np.ndarray | None = None
    tach: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """Samples [1]."""
        return int(self.theta_1_rad.size)

    def segments(self) -> list[tuple[int, int]]:
        """Gap-free ``(start, stop)`` stretches of the arrays."""
        breaks = np.flatnonzero(np.diff(self.sample_index) != 1) + 1
        edges = np.concatenate(([0], breaks, [self.n_samples]))
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]

    def gaps(self) -> list[tuple[int, int]]:
        """``(stream index after the gap, samples lost)`` of every gap."""
        jumps = np.flatnonzero(np.diff(self.sample_index) != 1)
        return [(int(self.sample_index[j + 1]), int(self.sample_index[j + 1]
                                                     - self.sample_index[j] - 1)) for j in jumps]


@dataclass(frozen=True)
class WindowInfo:
    """The samples a verdict rests on.

    Attributes
    ----------
    first_sample_index : int
        Stream index of the first sample of the first averaged revolution [1].
    n_samples : int
        Stream samples from there to the end of the last averaged revolution [1].
    revolutions : float
        Input-shaft revolutions averaged [1].
    start_time_s, end_time_s : float
        Time of the window's first and last sample [s].
    n_segments : int
        Gap-free stretches the revolutions came from [1].
    gaps : list of [int, int]
        ``[stream index after the gap, samples lost]`` of every gap in the record.
    """

    first_sample_index: int
    n_samples: int
    revolutions: float
    start_time_s: float
    end_time_s: float
    n_segments: int
    gaps: list


@dataclass(frozen=True)
class GearDiagnosis:
    """Verdict for one gear or for the pair; fields mirror gear_msgs/GearDiagnosis."""

    target: str
    per_pair: bool
    fault: str
    index_error_detected: bool
    index_error_score: float
    runout_detected: bool
    runout_score: float
    feature_names: tuple[str, ...]
    feature_values: tuple[float, ...]

    def features(self) -> dict:
        """Feature name -> value."""
        return dict(zip(self.feature_names, self.feature_values))


@dataclass(frozen=True)
class AnalysisProducts:
    """Intermediate results for plots (not part of the verdict)."""

    lte_tsa: dict = field(default_factory=dict)          # target -> TsaResult (rad)
    vibration_tsa: TsaResult | None = None
    vibration_demod: DemodResult | None = None
    lte_window: np.ndarray | None = None                  # LTE samples of the window [rad]
    vibration_window: np.ndarray | None = None            # vibration samples of the window


@dataclass(frozen=True)
class Diagnosis:
    """Result of :func:`analyze`; fields mirror gear_msgs/Diagnosis."""

    window: WindowInfo
    output_torque_n_m: float
    input_speed_rad_s: float
    source_topic: str
    gears: tuple[GearDiagnosis, ...]
    metrics: dict
    metrics_source: str
    thresholds_source: str
    products: AnalysisProducts | None = None
    source: str = 'lte'

    def to_dict(self) -> dict:
        """JSON-ready mapping (the schema of ``gear-analysis diagnose --json``)."""
        return {
            'window': asdict(self.window),
            'output_torque_n_m': _json_float(self.output_torque_n_m),
            'input_speed_rad_s': _json_float(self.input_speed_rad_s),
            'source_topic': self.source_topic,
            'gears': [{
                'target': g.target, 'per_pair': g.per_pair, 'fault': g.fault,
                'index_error': {'detected': g.index_error_detected,
                                'score': _json_float(g.index_error_score)},
                'runout': {'detected': g.runout_detected, 'score': _json_float(g.runout_score)},
                'features': {k: _json_float(v) for k, v in g.features().items()},
            } for g in self.gears],
            'metrics': {k: _json_float(v) for k, v in self.metrics.items()},
            'metrics_source': self.metrics_source,
            'thresholds_source': self.thresholds_source,
            'source': self.source,
        }


def _json_float(v: float):
    v = float(v)
    return v if math.isfinite(v) else None


def _window_slices(phi: np.ndarray, segments, n_revs: int, guard_revs: float = 1.5):
    """Trailing pieces of the segments that hold ``n_revs`` complete revolutions plus margin."""
    pieces, have = [], 0.0
    for start, stop in reversed(segments):
        if stop - start < 4:
            continue
        span = (phi[stop - 1] - phi[start]) / TWO_PI
        need = n_revs - have + guard_revs
        if span > need:
            cut = int(np.searchsorted(phi[start:stop], phi[stop - 1] - need * TWO_PI))
            pieces.append((start + cut, stop))
            break
        pieces.append((start, stop))
        have += max(0.0, span - guard_revs)
    return sorted(pieces)


def analyze(signals: RigSignals, geometry: NominalGearing, *,
            settings: AnalysisSettings = AnalysisSettings(),
            thresholds: ClassifierThresholds = CALIBRATED,
            ensembles: dict | None = None, keep_products: bool = False) -> Diagnosis:
    """Features, metrics and the index-error / run-out verdict over the latest window.

    Parameters
    ----------
    signals : RigSignals
        The record (any length; gaps allowed, never averaged across).
    geometry : NominalGearing
        Teeth and base radii.
    settings : AnalysisSettings
        Window and processing options.
    thresholds : ClassifierThresholds
        Classifier constants.
    ensembles : dict, optional
        ``{'na4': VarianceEnsemble, 'nb4': VarianceEnsemble}``: NA4/NB4 state carried between
        calls (per operating condition); a fresh one per call when omitted.
    keep_products : bool
        Keep the intermediate records for plotting.

    Raises
    ------
    InsufficientDataError
        Fewer complete gap-free revolutions than ``settings.window_revolutions``.
    NonMonotonicAngleError, NonFiniteSampleError, AnalysisError
        Bad input.
    """
    if not (math.isfinite(signals.fs_hz) and signals.fs_hz > 0.0):
        raise AnalysisError(f'fs_hz = {signals.fs_hz!r} must be finite and > 0.')
    g = geometry
    if (g.n_teeth_1 < 1 or g.n_teeth_2 < 1 or not math.isfinite(g.module_m) or g.module_m <= 0
            or not 0.0 < g.pressure_angle_rad < 0.5 * math.pi):
        raise AnalysisError(f'gear geometry is not physical: {g}.')
    n = signals.n_samples
    for name in ('theta_1_rad', 'theta_2_rad', 'lte_rad', 'vibration'):
        arr = getattr(signals, name)
        if arr is None:
            continue
        if np.asarray(arr).shape[0] != n:
            raise AnalysisError(f'{name} has {np.asarray(arr).shape[0]} samples, '
                                f'theta_1_rad has {n}.')
        finite = np.isfinite(arr)
        if not np.all(finite):
            i = int(np.flatnonzero(~finite)[0])
            raise NonFiniteSampleError(f'{name} has a NaN or infinite sample at stream index '
                                       f'{int(signals.sample_index[i])}')
    dir1 = check_angle(signals.theta_1_rad, 'theta_1')
    dir2 = check_angle(signals.theta_2_rad, 'theta_2')
    z1, z2 = geometry.n_teeth_1, geometry.n_teeth_2
    if signals.lte_rad is not None:
        lte = np.asarray(signals.lte_rad, dtype=float)
    else:
        lte = signals.theta_1_rad - dir1 * dir2 * (z2 / z1) * signals.theta_2_rad
    lte = dir1 * (lte - lte[0])      # in gear 1's direction of rotation; offset is irrelevant
    from_encoders = signals.lte_rad is None
    w = settings.window_revolutions
    segments = signals.segments()
    phi1 = dir1 * np.asarray(signals.theta_1_rad, dtype=float)
    pieces = _window_slices(phi1, segments, w)
    idx = np.concatenate([np.arange(a, b) for a, b in pieces]) if pieces else np.arange(0)
    local_segments, pos = [], 0
    for a, b in pieces:
        local_segments.append((pos, pos + b - a))
        pos += b - a
    if idx.size < 4:
        raise InsufficientDataError(w, 0, 'no usable samples')
    fs = signals.fs_hz
    n_per_rev = settings.n_per_rev
    have_vib = signals.vibration is not None
    if from_encoders and settings.remove_quantisation_beats:
        # the count quantisation of either encoder, where its count rate nearly divides the
        # sample rate, is a slow sawtooth that a short window does not average out
        lte = lte.copy()
        lte[idx] = remove_quantisation_beats(
            lte[idx], (signals.theta_1_rad[idx], signals.theta_2_rad[idx]), fs,
            local_segments)
    stack = np.column_stack([lte[idx]] + ([np.asarray(signals.vibration, float)[idx]]
                                          if have_vib else []))
    try:
        res1 = tsa(stack, signals.theta_1_rad[idx], fs=fs, n_per_rev=n_per_rev,
                   segments=local_segments, n_revolutions=w)
    except InsufficientDataError as exc:
        total = tsa_available(stack[:, 0], signals.theta_1_rad, fs, n_per_rev, segments)
        raise InsufficientDataError(w, total, f'{len(segments)} gap-free segment(s); '
                                    f'revolutions never span a gap') from exc
    rb1 = geometry.base_radius_m(1)
    products_lte = {}
    gears = []
    targets = [('pair', 1)] if geometry.is_one_to_one else [('gear_1', 1), ('gear_2', 2)]
    if not geometry.is_one_to_one:
        # Each gear on its own shaft's TSA; first the other shaft's synchronous content (all
        # but the orders both shafts share, the mesh among them) is subtracted from the LTE, so
        # that its once-per-turn line does not leak into this shaft's average (it is not
        # synchronous here, and a short window leaves ~1/N_rev of it).
        lte_w = lte[idx]
        theta = {1: signals.theta_1_rad[idx], 2: signals.theta_2_rad[idx]}
        raw = {1: res1.average[:, 0],
               2: tsa(lte_w, theta[2], fs=fs, n_per_rev=n_per_rev,
                      segments=local_segments).average}
    for target, gear in targets:
        if geometry.is_one_to_one:
            rec = res1.average[:, 0]
            products_lte[target] = _channel(res1, 0)
        else:
            other = 2 if gear == 1 else 1
            z_self, z_other = (z1, z2) if gear == 1 else (z2, z1)
            foreign = _foreign_part(raw[other], z_self=z_self, z_other=z_other)
            phi_other = np.mod((dir1 if other == 1 else dir2) * theta[other], TWO_PI)
            cleaned = lte_w - np.interp(phi_other, res1.angle_rad, foreign, period=TWO_PI)
            res_g = tsa(cleaned, theta[gear], fs=fs, n_per_rev=n_per_rev,
                        segments=local_segments)
            rec = res_g.average
            products_lte[target] = res_g
        # Stationarity, on the LTE this gear's TSA averages (the other shaft's content already
        # removed for an unequal pair, else it would vary from one revolution to the next).
        means_um = products_lte[target].revolutions.mean(axis=1) * rb1 * 1e6
        drift_um = float(np.ptp(means_um))
        z_move, scatter_um = lte_mean_move(means_um)
        if (settings.max_lte_drift_um is not None and drift_um > settings.max_lte_drift_um
                and z_move >= MOVE_Z):
            raise NonStationaryError(
                f'the window spans an operating-point change: the mean LTE moves by '
                f'{drift_um:.3g} um along the line of action between its revolutions (limit '
                f'{settings.max_lte_drift_um:g} um; a step or ramp {z_move:.3g} standard '
                f'errors out of their scatter of {scatter_um:.3g} um); analyse a window of '
                f'steady operation')
        z = z1 if gear == 1 else z2
        feats = lte_features(rec, n_teeth=z, base_radius_1_m=rb1,
                             staircase_gain=thresholds.gain,
                             floor_factor=thresholds.floor_factor,
                             tooth_revolutions=(
                                 tooth_residuals(products_lte[target].revolutions, z)
                                 if thresholds.tooth_floor_factor > 0
                                 or thresholds.tooth_min_t > 0 else None),
                             tooth_floor_factor=thresholds.tooth_floor_factor,
                             mesh_force_n=nominal_mesh_force_n(signals.output_torque_n_m,
                                                               geometry))
        verdict = classify(feats, thresholds)
        names = list(feats.as_dict().keys()) + ['lte_drift_um', 'lte_scatter_um']
        values = list(feats.as_dict().values()) + [drift_um, scatter_um]
        gears.append(GearDiagnosis(
            target=target, per_pair=target == 'pair', fault=verdict.fault,
            index_error_detected=verdict.index_error_detected,
            index_error_score=verdict.index_error_score,
            runout_detected=verdict.runout_detected, runout_score=verdict.runout_score,
            feature_names=tuple(names), feature_values=tuple(float(v) for v in values)))

    metrics_dict, demod = {}, None
    if have_vib:
        vib_rec = res1.average[:, 1]
        ens = ensembles or {}
        key = mt.condition_key(signals.output_torque_n_m, signals.input_speed_rad_s)
        metrics_dict, demod = _vibration_metrics(vib_rec, z1, settings, ens, key)
        dfeat = demod_features(result=demod)
        metrics_dict.update({f'demod_{k}': v for k, v in dfeat.as_dict().items()})

    bounds = res1_bounds(res1, phi1[idx])
    first_local, last_local = bounds
    first_stream = int(signals.sample_index[idx[first_local]])
    last_stream = int(signals.sample_index[idx[last_local]])
    window = WindowInfo(
        first_sample_index=first_stream, n_samples=last_stream - first_stream + 1,
        revolutions=float(res1.n_revolutions),
        start_time_s=signals.start_time_s + (first_stream - int(signals.sample_index[0])) / fs,
        end_time_s=signals.start_time_s + (last_stream - int(signals.sample_index[0])) / fs,
        n_segments=len({_segment_of(local_segments, first_local),
                        _segment_of(local_segments, last_local)}),
        gaps=[list(g) for g in signals.gaps()])
    products = None
    if keep_products:
        sel = slice(first_local, last_local + 1)
        products = AnalysisProducts(
            lte_tsa=products_lte, vibration_tsa=_channel(res1, 1) if have_vib else None,
            vibration_demod=demod, lte_window=lte[idx][sel],
            vibration_window=np.asarray(signals.vibration, float)[idx][sel] if have_vib
            else None)
    return Diagnosis(window=window, output_torque_n_m=float(signals.output_torque_n_m),
                     input_speed_rad_s=float(signals.input_speed_rad_s),
                     source_topic=(signals.lte_name if signals.lte_rad is not None
                                   else f'{signals.encoder_name} (LTE by eq. 5)'),
                     gears=tuple(gears), metrics=metrics_dict,
                     metrics_source=signals.vibration_name if have_vib else '',
                     thresholds_source=thresholds.source, products=products)


#: t statistic that the move of the revolution means must reach to count as an operating-point
#: change (:func:`lte_mean_move`): white scatter reaches it in 2 % of 8-revolution windows and
#: 1.0 % of 10-revolution ones (4000 seeded draws each), a 2.5 um step amid 0.3 um of scatter
#: in 99 %
MOVE_Z = 5.0


def nominal_mesh_force_n(output_torque_n_m: float, geometry: NominalGearing) -> float:
    """Nominal mesh force along the line of action, ``|T_out| / r_b2`` [N] (NaN if unknown)."""
    torque = float(output_torque_n_m)
    if not math.isfinite(torque):
        return float('nan')
    return abs(torque) / geometry.base_radius_m(2)


def lte_mean_move(means_um) -> tuple[float, float]:
    """How systematic the spread of a window's revolution means is: ``(t, scatter_um)``.

    A torque step or ramp moves the mean LTE: the revolution means before and after differ. A
    steady response that is not locked to the shafts (random for the average) scatters them
    from one revolution to the next. ``t`` is the larger of two change-point t statistics: the
    best single step (the two-level least-squares fit over every split ``j``: the step over
    ``s sqrt(1/j + 1/(N - j))``, ``s`` the residual standard deviation with ``N - 2`` degrees
    of freedom) and the least-squares line (its slope over its standard error).

    Parameters
    ----------
    means_um : array_like, shape (N,)
        Revolution means of the LTE along the line of action [um], in time order.

    Returns
    -------
    t : float
        The move in standard errors [1] (infinite when ``N < 4``: too few revolutions for a
        scatter estimate, every spread counts as a move; or without any scatter).
    scatter_um : float
        ``s`` of the best step fit [um] (0 when ``N < 4``).
    """
    m = np.asarray(means_um, dtype=float)
    n = m.size
    if n < 4:
        return math.inf, 0.0
    m = m - m.mean()
    j = np.arange(1, n)
    csum, csq = np.cumsum(m), np.cumsum(m * m)
    before = csum[:-1] / j
    after = (csum[-1] - csum[:-1]) / (n - j)
    rss = np.maximum(csq[-1] - j * before ** 2 - (n - j) * after ** 2, 0.0)
    k_best = int(np.argmax(np.abs(after - before) / np.sqrt(
        np.maximum(rss, 1e-300) * (1.0 / j + 1.0 / (n - j)))))
    scatter = math.sqrt(float(rss[k_best]) / (n - 2))
    k = np.arange(n) - (n - 1) / 2.0
    sxx = float(np.sum(k * k))
    slope = float(np.sum(k * m)) / sxx
    resid = float(np.sum((m - slope * k) ** 2))
    if scatter <= 0.0 or resid <= 0.0:
        return math.inf, scatter
    jb = j[k_best]
    t_step = abs(float(after[k_best] - before[k_best])) / (
        scatter * math.sqrt(1.0 / jb + 1.0 / (n - jb)))
    t_trend = abs(slope) / math.sqrt(resid / (n - 2) / sxx)
    return max(t_step, t_trend), scatter


#: harmonics of each encoder's quantisation sawtooth that :func:`remove_quantisation_beats`
#: fits (amplitude ``step / (pi m)``: the first three carry 61 % of the sawtooth's RMS)
QUANTISATION_HARMONICS = 3


def quantisation_step_rad(theta_rad) -> float:
    """The count step of a quantised encoder angle [rad] (NaN when it is not quantised).

    The readings are whole counts, so the sample-to-sample increments take the values
    ``k step`` (``k`` and ``k + 1`` at a steady speed): the step is the smallest spacing of
    the distinct increments, or the smallest increment where the angle stands still between
    counts.
    """
    d = np.abs(np.diff(np.asarray(theta_rad, dtype=float)))
    if d.size < 2:
        return math.nan
    scale = float(np.max(d)) if d.size else 0.0
    if not scale > 0:
        return math.nan
    tol = 1e-6 * scale
    u = np.unique(np.round(d / tol)) * tol
    gaps = np.diff(u)
    gaps = gaps[gaps > 100 * tol]
    cands = list(gaps) + ([float(u[1])] if u.size > 1 and u[0] <= tol else [])
    if not cands:
        return math.nan
    step = float(min(cands))
    # every increment a whole number of steps, else the angle is not count-wise
    if np.max(np.abs(d / step - np.round(d / step))) > 0.01:
        return math.nan
    return step


def quantisation_beats_hz(theta_rad, fs_hz: float, harmonics: int = QUANTISATION_HARMONICS
                          ) -> tuple[float, np.ndarray]:
    """``(step, frequencies)``: the aliased harmonics of an encoder's quantisation sawtooth.

    At ``c`` counts per sample, the reading's error ``step (frac(theta / step) - 1/2)`` is a
    sawtooth of the count phase, which advances ``c`` counts per sample: sampled at ``fs``, its
    harmonic ``m`` (amplitude ``step / (pi m)``) lies at ``fs dist(m c, integers)`` [Hz]. When
    ``c`` is near an integer (or a half, a third), that is a few hundred Hz: a line of the
    LTE that is synchronous with neither shaft.
    """
    step = quantisation_step_rad(theta_rad)
    a = np.asarray(theta_rad, dtype=float)
    if not math.isfinite(step) or a.size < 2:
        return step, np.zeros(0)
    # counts per sample: the least-squares slope of the whole counts (the reading's error is
    # bounded by a count, so the slope is good to far better than one count over the record;
    # a harmonic's frequency must be good to a small part of 1 / record length)
    counts = np.concatenate(([0.0], np.cumsum(np.round(np.abs(np.diff(a)) / step))))
    i = np.arange(a.size, dtype=float)
    i -= i.mean()
    # plain sums, not np.dot: a BLAS dot of this length runs on OpenBLAS threads, which on a
    # busy machine wait milliseconds for each other (8 ms a call at load 2 on 2 cores)
    c = float(np.sum(i * (counts - counts.mean())) / np.sum(i * i))
    m = np.arange(1, harmonics + 1)
    return step, fs_hz * np.abs(m * c - np.round(m * c))


def remove_quantisation_beats(lte_rad: np.ndarray, thetas, fs_hz: float, segments=None,
                              harmonics: int = QUANTISATION_HARMONICS) -> np.ndarray:
    """The LTE less a least-squares fit of the encoders' aliased quantisation lines [rad].

    For each quantised encoder angle of ``thetas`` (:func:`quantisation_beats_hz`), a sine and
    a cosine at each of its first ``harmonics`` aliased sawtooth harmonics, fitted over every
    gap-free segment of ``segments`` (``(start, stop)`` local indices; None: one) with an
    offset and a slope per segment, and subtracted. Those lines are not synchronous with
    either shaft, but one that lies within ``1 / N_rev`` of an order of the shaft a gear is
    averaged on survives its TSA (the sawtooth's first harmonic is ``step / pi``: 1.6 um
    along the line of action for a 40000-count encoder on a 31 mm base radius). Frequencies
    within one bin of the record length of 0 are left: over the window they are offsets and
    slopes, not lines.

    The normal equations are formed without a basis of the record's length
    (:func:`_beat_normal_equations`): the products of two lines summed over the record in
    closed form (Dirichlet kernels), the rest as sums over the samples.
    """
    x = np.asarray(lte_rad, dtype=float)
    n = x.size
    if segments is None:
        segments = [(0, n)]
    freqs = []
    for theta in thetas:
        for a, b in segments:
            _, f = quantisation_beats_hz(np.asarray(theta)[a:b], fs_hz, harmonics)
            freqs.extend(float(v) for v in f)
            break                           # one rate per encoder: the first segment's
    duration = n / fs_hz
    freqs = sorted({round(f, 6) for f in freqs if f * duration > 1.0 and f < 0.5 * fs_hz})
    if not freqs:
        return x
    nu = np.asarray(freqs) / fs_hz                        # cycles per sample
    lines = _phasors(nu, n)                               # cos + i sin of every line
    gram, rhs = _beat_normal_equations(lines, nu, x, segments, fs_hz)
    coef, *_ = np.linalg.lstsq(gram, rhs, rcond=None)
    fit = np.zeros(n)
    for j in range(nu.size):
        fit += coef[2 * j] * lines[j].real + coef[2 * j + 1] * lines[j].imag
    return x - fit


def _phasors(nu: np.ndarray, n: int, block: int = 512) -> np.ndarray:
    """``exp(2 pi i nu_f j)`` for ``j = 0 .. n-1``, shape ``(len(nu), n)`` [1].

    As the product of a block's start phasor and the phasor within the block (two ``exp`` of
    short arrays instead of ``n``): within 2 ulp of ``exp`` of each sample's own phase, the
    phase reduced to one cycle (``nu j mod 1``) before it is scaled by ``2 pi``.
    """
    nu = np.asarray(nu, dtype=float)[:, None]
    n_blocks = -(-n // block)
    start = np.exp(2j * np.pi * np.mod(nu * (block * np.arange(n_blocks)), 1.0))
    within = np.exp(2j * np.pi * (nu * np.arange(block)))
    return (start[:, :, None] * within[:, None, :]).reshape(nu.shape[0], -1)[:, :n]


def quantisation_beat_basis(freqs_hz, n_samples: int, segments, fs_hz: float) -> np.ndarray:
    """The explicit least-squares basis of :func:`remove_quantisation_beats` (a reference).

    Columns: ``cos`` and ``sin`` of each line of ``freqs_hz`` [Hz] over the record (two per
    line, in order), then an offset and a slope [s] per segment ``(a, b)`` of ``segments``;
    shape ``(n_samples, 2 L + 2 S)``. What the fit's closed-form normal equations stand for
    (:func:`_beat_normal_equations`); it costs a basis of the record's length, so the fit
    itself never forms it (kept for the tests and ``benchmarks/bench_analysis.py``).
    """
    n = int(n_samples)
    t = np.arange(n) / fs_hz
    cols = []
    for f in freqs_hz:
        cols += [np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)]
    for a, b in segments:
        on = np.zeros(n)
        on[a:b] = 1.0
        cols += [on, on * (t - t[a])]
    return np.column_stack(cols)


def _geometric_sum(nu, first: int, count: int):
    """``sum_{j=first}^{first+count-1} exp(2 pi i nu j)`` in closed form (Dirichlet kernel) [1].

    ``exp(i pi nu (2 first + count - 1)) sin(pi nu count) / sin(pi nu)``; ``count`` where
    ``nu`` is an integer.
    """
    nu = np.asarray(nu, dtype=float)
    s = np.sin(np.pi * nu)
    whole = np.abs(s) < 1e-300
    ratio = np.where(whole, float(count),
                     np.sin(np.pi * nu * count) / np.where(whole, 1.0, s))
    return np.exp(1j * np.pi * np.mod(nu * (2 * first + count - 1), 2.0)) * ratio


def _beat_normal_equations(lines: np.ndarray, nu: np.ndarray, x: np.ndarray, segments,
                           fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Normal equations of :func:`remove_quantisation_beats`' least-squares fit.

    Columns: ``cos``, ``sin`` of each line ``f`` (over the whole record), then per segment
    ``s`` an offset ``on_s`` and a slope ``on_s (t - t_a)``. Products of two lines in closed
    form: ``cos_f cos_g = Re(S+ + S-) / 2``, ``sin_f sin_g = Re(S- - S+) / 2``,
    ``cos_f sin_g = Im(S+ - S-) / 2``, ``sin_f cos_g = Im(S+ + S-) / 2`` with ``S+-`` the
    record's sums of ``exp(2 pi i (nu_f +- nu_g) j)`` (:func:`_geometric_sum`); the lines
    against the segments' offsets and slopes and everything against the data as sums over the
    samples. Returns ``(gram, rhs)``.
    """
    n = x.size
    n_lines = nu.size
    k = 2 * n_lines + 2 * len(segments)
    gram = np.zeros((k, k))
    rhs = np.zeros(k)
    plus = _geometric_sum(nu[:, None] + nu[None, :], 0, n)
    minus = _geometric_sum(nu[:, None] - nu[None, :], 0, n)
    gram[0:2 * n_lines:2, 0:2 * n_lines:2] = 0.5 * (plus + minus).real
    gram[1:2 * n_lines:2, 1:2 * n_lines:2] = 0.5 * (minus - plus).real
    gram[0:2 * n_lines:2, 1:2 * n_lines:2] = 0.5 * (plus - minus).imag
    gram[1:2 * n_lines:2, 0:2 * n_lines:2] = 0.5 * (plus + minus).imag
    proj = np.einsum('fj,j->f', lines, x)                 # no BLAS: see quantisation_beats_hz
    rhs[0:2 * n_lines:2], rhs[1:2 * n_lines:2] = proj.real, proj.imag
    t = np.arange(n) / fs_hz
    for s, (a, b) in enumerate(segments):
        on, ramp = 2 * n_lines + 2 * s, 2 * n_lines + 2 * s + 1
        r = t[a:b] - t[a]
        part = lines[:, a:b]
        level = part.sum(axis=1)
        slope = np.einsum('fj,j->f', part, r)
        gram[0:2 * n_lines:2, on], gram[1:2 * n_lines:2, on] = level.real, level.imag
        gram[0:2 * n_lines:2, ramp], gram[1:2 * n_lines:2, ramp] = slope.real, slope.imag
        gram[on, :2 * n_lines] = gram[:2 * n_lines, on]
        gram[ramp, :2 * n_lines] = gram[:2 * n_lines, ramp]
        gram[on, on] = float(b - a)
        gram[on, ramp] = gram[ramp, on] = float(np.sum(r))
        gram[ramp, ramp] = float(np.sum(r * r))
        rhs[on] = float(np.sum(x[a:b]))
        rhs[ramp] = float(np.sum(x[a:b] * r))
    return gram, rhs


def _foreign_part(record: np.ndarray, *, z_self: int, z_other: int) -> np.ndarray:
    """The other shaft's TSA record without the orders this shaft shares with it.

    Order ``k`` of the other shaft is an integer order of this one when ``k`` is a multiple of
    ``z_other / gcd(z_self, z_other)`` (the mesh orders among them); those stay in the signal.
    """
    spec = np.fft.rfft(record)
    step = z_other // math.gcd(z_self, z_other)
    spec[0] = 0.0
    spec[::step] = 0.0
    return np.fft.irfft(spec, n=record.size)


def _segment_of(segments, i: int) -> int:
    for k, (a, b) in enumerate(segments):
        if a <= i < b:
            return k
    return -1


def res1_bounds(res: TsaResult, phi: np.ndarray) -> tuple[int, int]:
    """Local sample indices of the first and last sample of the averaged revolutions."""
    k0 = int(res.revolution_index[0])
    k1 = int(res.revolution_index[-1]) + 1
    first = int(np.searchsorted(phi, TWO_PI * k0))
    last = int(np.searchsorted(phi, TWO_PI * k1)) - 1
    return max(0, first), min(phi.size - 1, max(first, last))


def tsa_available(x, theta, fs, n_per_rev, segments) -> int:
    """Complete revolutions the whole record offers (for the error message)."""
    try:
        return tsa(x, theta, fs=fs, n_per_rev=n_per_rev, segments=segments).n_revolutions
    except InsufficientDataError as exc:
        return int(exc.available_revolutions)


def _channel(res: TsaResult, c: int) -> TsaResult:
    return TsaResult(average=res.average[:, c], angle_rad=res.angle_rad,
                     revolutions=res.revolutions[..., c], revolution_index=res.revolution_index,
                     direction=res.direction, mean_shaft_frequency_hz=res.mean_shaft_frequency_hz)


def _vibration_metrics(rec: np.ndarray, z: int, settings: AnalysisSettings, ens: dict, key):
    comps = decompose(rec, n_teeth=z, n_shaft_harmonics=settings.n_shaft_harmonics,
                      n_sidebands=settings.n_sidebands)
    ac = rec - np.mean(rec)
    half = settings.demod_half_width_orders or int(np.ceil(z / 2.0)) - 1
    band = order_band(rec, n_teeth=z, harmonic=1, half_width_orders=half)
    demod = demodulate(rec, n_teeth=z, harmonic=settings.demod_harmonic,
                       half_width_orders=settings.demod_half_width_orders)
    envelope = np.abs(_analytic(band))
    na4_ens = ens.get('na4') or mt.VarianceEnsemble()
    nb4_ens = ens.get('nb4') or mt.VarianceEnsemble()
    out = {
        'rms': mt.rms(ac),
        'kurtosis': mt.kurtosis(ac),
        'crest_factor': mt.crest_factor(ac),
        'fm0': mt.fm0(rec, n_teeth=z),
        'fm4': mt.fm4(comps.difference),
        'm6a': mt.m6a(comps.difference),
        'm8a': mt.m8a(comps.difference),
        'na4': na4_ens.update(key, comps.residual),
        'nb4': nb4_ens.update(key, envelope),
        'er': mt.energy_ratio(comps.difference, comps.regular),
        'ser': mt.sideband_energy_ratio(rec, n_teeth=z, n_sidebands=1),
    }
    return out, demod


def _analytic(band: np.ndarray) -> np.ndarray:
    spec = np.fft.fft(band)
    n = band.size
    h = np.zeros(n)
    h[0] = 1.0
    h[1:(n + 1) // 2] = 2.0
    if n % 2 == 0:
        h[n // 2] = 1.0
    return np.fft.ifft(spec * h)
