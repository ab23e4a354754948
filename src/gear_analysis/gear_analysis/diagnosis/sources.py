"""One entry point for a verdict from a chosen source: ``vibration``, ``lte`` or ``auto``.

* ``vibration``: tachometer (or measured-encoder) order tracking, TSA per shaft of the housing
  accelerometers, GMF bands, AM/PM (:mod:`gear_analysis.diagnosis.vibration`). What a
  condition-monitoring system has on a real machine.
* ``lte``: the transmission error from the two *measured* encoders (eq. 5,
  :func:`gear_analysis.diagnosis.pipeline.analyze`), the classic TE rig measurement; quantised
  encoder angles are made strictly monotonic first
  (:func:`gear_analysis.dsp.order_tracking.angle_from_counts`).
* ``auto``: every source the signals allow; the result says which source gave which verdict and
  whether they agree.

The live analyzer node calls :func:`diagnose` with its ``source`` parameter; the offline command
``gear-analysis diagnose --source`` does the same.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gear_analysis.diagnosis import vibration as vb
from gear_analysis.diagnosis.pipeline import (AnalysisSettings, Diagnosis, GearDiagnosis,
                                              RigSignals, WindowInfo, analyze)
from gear_analysis.diagnosis.thresholds import CALIBRATED, ClassifierThresholds
from gear_analysis.dsp.order_tracking import angle_from_counts, angle_from_tach
from gear_analysis.dsp.tsa import check_angle, tsa
from gear_analysis.errors import (AnalysisError, InsufficientDataError, MissingTopicError,
                                  NonFiniteSampleError)
from gear_rig.contract.channels import ACCELEROMETER_CHANNELS, ACCELEROMETERS_TOPIC
from gear_rig.contract.truth import NominalGearing

SOURCES = ('vibration', 'lte', 'auto')


@dataclass(frozen=True)
class VibrationProducts:
    """Records behind one vibration verdict, for the report (per target)."""

    tsa: dict            # target -> TsaResult of the strongest channel
    demod: dict          # target -> DemodResult
    channel: dict        # target -> channel name
    n_teeth: dict        # target -> teeth of the gear on that shaft


@dataclass(frozen=True)
class SourceDiagnoses:
    """Verdicts by source; ``agree`` when every source gave the same fault per target."""

    by_source: dict
    errors: dict

    @property
    def agree(self) -> bool | None:
        """True/False when two or more sources gave verdicts, else None."""
        if len(self.by_source) < 2:
            return None
        faults = [tuple((g.target, g.fault) for g in d.gears) for d in self.by_source.values()]
        return all(f == faults[0] for f in faults)

    def to_dict(self) -> dict:
        """JSON-ready mapping: one entry per source plus the agreement."""
        return {'sources': {k: d.to_dict() for k, d in self.by_source.items()},
                'errors': dict(self.errors), 'agree': self.agree}


def _measured_lte_signals(signals: RigSignals) -> RigSignals:
    """The signals with the LTE derived from the measured encoders (count-wise angles smoothed)."""
    return dataclasses.replace(signals, lte_rad=None,
                               theta_1_rad=angle_from_counts(signals.theta_1_rad),
                               theta_2_rad=angle_from_counts(signals.theta_2_rad))


def _shaft_angle(signals: RigSignals, gear: int, t: np.ndarray):
    """Angle in the direction of rotation and the usable samples, tachometer first."""
    shaft = 'input' if gear == 1 else 'output'
    if shaft in signals.tach and len(signals.tach[shaft][0]) >= 2:
        times, index = signals.tach[shaft]
        angle, valid = angle_from_tach(t, times, index)
        return angle, valid, f'tachometer/{shaft}'
    theta = angle_from_counts(signals.theta_1_rad if gear == 1 else signals.theta_2_rad)
    direction = check_angle(theta, f'theta_{gear}')
    return direction * theta, np.ones(theta.size, dtype=bool), f'encoders:theta_{gear}'


def analyze_vibration(signals: RigSignals, geometry: NominalGearing, *,
                      settings: AnalysisSettings = AnalysisSettings(),
                      thresholds: vb.VibrationThresholds = vb.VIBRATION_CALIBRATED,
                      keep_products: bool = False) -> Diagnosis:
    """Verdict per gear (per pair for 1:1) from the accelerometers and tachometers alone.

    Raises
    ------
    MissingTopicError
        No accelerometer channels.
    AnalysisError
        Clipped accelerometer samples in the window (the DAQ's ``clipped`` flags), or bad
        input.
    InsufficientDataError
        Fewer complete revolutions than ``settings.vibration_window_revolutions`` on the input
        shaft.
    """
    if not (math.isfinite(signals.fs_hz) and signals.fs_hz > 0.0):
        raise AnalysisError(f'fs_hz = {signals.fs_hz!r} must be finite and > 0.')
    if signals.accelerometers is None or not signals.accelerometer_names:
        raise MissingTopicError('no accelerometer channels: the vibration source needs them')
    acc = np.asarray(signals.accelerometers, dtype=float)
    if acc.shape[0] != signals.n_samples:
        raise AnalysisError(f'accelerometers have {acc.shape[0]} samples, the encoders '
                            f'{signals.n_samples}.')
    fs = signals.fs_hz
    index = np.asarray(signals.sample_index, dtype=np.int64)
    z1, z2 = geometry.n_teeth_1, geometry.n_teeth_2
    w = settings.vibration_window_revolutions
    names = list(signals.accelerometer_names)
    targets = ([('pair', 1, SHAFT_ALL)] if geometry.is_one_to_one else
               [('gear_1', 1, vb.SHAFT_ACCELEROMETERS[1]),
                ('gear_2', 2, vb.SHAFT_ACCELEROMETERS[2])])
    gears, prod_tsa, prod_demod, prod_ch, prod_z = [], {}, {}, {}, {}
    window = None
    angle_names = []
    shafts = (1,) if geometry.is_one_to_one else (1, 2)
    # only the trailing revolutions the window needs (plus margin for the TSA filter)
    span_rad = (w + 1.5) * 2.0 * np.pi
    angles, sel_all = _window_angles(signals, shafts, index, span_rad)
    if sel_all.size < 4:
        raise InsufficientDataError(w, 0, 'no samples inside the tachometer pulses')
    phi1 = angles[1][0][_rows(sel_all)]
    sel_all = sel_all[phi1 >= phi1[-1] - span_rad]
    breaks = np.flatnonzero(np.diff(index[sel_all]) != 1) + 1
    edges = np.concatenate(([0], breaks, [sel_all.size]))
    segments = [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
    # every accelerometer channel sees the mesh: the mesh-wide AM/PM tests use them all
    every = [i for i, c in enumerate(names) if c in ALL_ACCELEROMETERS]
    for target, gear, wanted in targets:
        own_cols = [names.index(c) for c in wanted if c in names]
        if not own_cols:
            raise MissingTopicError(f'no accelerometer of {target} (wanted {", ".join(wanted)})')
        cols = own_cols + [i for i in every if i not in own_cols]
        own = list(range(len(own_cols)))
        sel = sel_all
        rows_sel = _rows(sel)                 # a slice where the window is one stretch
        phi = angles[gear][0][rows_sel]
        if signals.accelerometer_clip_flags is not None:
            flags = np.asarray(signals.accelerometer_clip_flags)[rows_sel]
            hit = np.flatnonzero(flags & sum(1 << c for c in own_cols))
            if hit.size:
                raise AnalysisError(
                    f'{ACCELEROMETERS_TOPIC} clipped (beyond the measurement range) at '
                    f'{hit.size} samples of the window from stream index '
                    f'{int(index[sel[hit[0]]])} on: no verdict from clipped vibration')
            # another bearing's channel that clipped is left out of the mesh-wide tests
            cols = own_cols + [c for c in cols[len(own_cols):] if not np.any(flags & (1 << c))]
        if isinstance(rows_sel, slice):                                  # one stretch: slice
            rows = acc[rows_sel]
            # every column in order (gear 1, a 1:1 pair): a view, else one C-ordered copy
            x = rows if cols == list(range(acc.shape[1])) else np.ascontiguousarray(rows[:, cols])
        else:
            x = np.ascontiguousarray(acc[np.ix_(sel, cols)])
        n_rev = w if gear == 1 else max(2, int(w * z1 / z2))
        # The first TSA of x checks its samples (its filter kernel, as it reads them).
        try:
            if not geometry.is_one_to_one:
                # The other shaft's synchronous content (all but the orders both shafts share)
                # is not synchronous here and a short window leaves ~1/R of it: subtract it.
                other = 2 if gear == 1 else 1
                x = x - _foreign(x, angles[other][0][rows_sel], fs=fs, settings=settings,
                                 segments=segments, z_self=z1 if gear == 1 else z2,
                                 z_other=z2 if gear == 1 else z1)
            res = tsa(x, phi, fs=fs, n_per_rev=settings.n_per_rev, segments=segments,
                      n_revolutions=n_rev, check_finite=geometry.is_one_to_one)
        except NonFiniteSampleError as exc:
            raise AnalysisError(f'the accelerometers have non-finite samples in the window '
                                f'({exc}).') from exc
        angle_names.append(angles[gear][2])
        z = z1 if gear == 1 else z2
        z_other = z2 if gear == 1 else z1
        # the bearings' ball-pass lines, where the configuration names the bearings (issue 9)
        lines = vb.bearing_line_orders(geometry.bearings, gear, z / z_other)
        # and the ones the mesh-wide tests fit where one lies near a tested order (vib11)
        fit = (vb.bearing_line_orders(geometry.bearings, gear, z / z_other,
                                      n_harmonics=vb.LINE_FIT_HARMONICS)
               if vb.LINE_FIT_HARMONICS > 0 else None)
        # the sign of the order-1 AM's axis against the PM (vb.am_axis_angle): +1 gear 1, -1
        # gear 2, 0 (its magnitude) for a pair, whose run-out may be on either gear
        sense = 0 if geometry.is_one_to_one else (1 if gear == 1 else -1)
        feats, demod = vb.vibration_features(
            res, n_teeth=z, own_channels=own,
            other_teeth=None if geometry.is_one_to_one else z_other, bearing_lines=lines,
            fit_lines=fit, sense=sense)
        # where the DAQ's sampling folds the mesh harmonics near fs (vb.alias_fold_offset)
        f_shaft = abs(res.mean_shaft_frequency_hz)
        feats = dataclasses.replace(feats, alias_fold_offset=(
            vb.alias_fold_offset(fs / f_shaft, z) if f_shaft > 0.0 else math.nan))
        verdict = vb.classify_vibration(feats, thresholds)
        fd = feats.as_dict()
        gears.append(GearDiagnosis(
            target=target, per_pair=target == 'pair', fault=verdict.fault,
            index_error_detected=verdict.index_error_detected,
            index_error_score=verdict.index_error_score,
            runout_detected=verdict.runout_detected, runout_score=verdict.runout_score,
            feature_names=tuple(fd), feature_values=tuple(float(v) for v in fd.values())))
        if keep_products:
            strongest = int(np.argmax(np.var(res.average[:, own], axis=0)))
            prod_tsa[target] = dataclasses.replace(
                res, average=res.average[:, strongest],
                revolutions=res.revolutions[..., strongest])
            prod_demod[target] = demod
            prod_ch[target] = names[cols[strongest]]
            prod_z[target] = z
        if gear == 1:
            k0, k1 = int(res.revolution_index[0]), int(res.revolution_index[-1]) + 1
            p = phi
            a = int(np.searchsorted(p, 2.0 * np.pi * k0))
            b = max(a, min(p.size - 1, int(np.searchsorted(p, 2.0 * np.pi * k1)) - 1))
            first, last = int(index[sel[a]]), int(index[sel[b]])
            window = WindowInfo(
                first_sample_index=first, n_samples=last - first + 1,
                revolutions=float(res.n_revolutions),
                start_time_s=signals.start_time_s + (first - int(index[0])) / fs,
                end_time_s=signals.start_time_s + (last - int(index[0])) / fs,
                n_segments=len(segments), gaps=[list(g) for g in signals.gaps()])
    d = Diagnosis(window=window, output_torque_n_m=float(signals.output_torque_n_m),
                  input_speed_rad_s=float(signals.input_speed_rad_s),
                  source_topic=f'{ACCELEROMETERS_TOPIC} (order tracking: '
                               f'{", ".join(angle_names)})',
                  gears=tuple(gears), metrics={}, metrics_source='',
                  thresholds_source=thresholds.source, source='vibration')
    if keep_products:
        d = dataclasses.replace(d, products=VibrationProducts(prod_tsa, prod_demod, prod_ch,
                                                              prod_z))
    return d


def _window_angles(signals: RigSignals, shafts: tuple, index: np.ndarray, span_rad: float):
    """Shaft angles (:func:`_shaft_angle` per shaft) and the samples valid on every shaft.

    Only the last ``span_rad`` of the input shaft's angle is used: where every shaft has a
    tachometer (the angle of a sample depends on its own time alone), the angles are formed on
    a trailing stretch of the record just long enough to reach that far back (doubled until it
    does), the samples before it left NaN and invalid. The angles and the valid samples at and
    after the first one the window can use are the same, bit for bit, as over the whole record.
    """
    n = index.size
    fs = signals.fs_hz

    def angles_from(lo: int):
        t = signals.start_time_s + (index[lo:] - index[0]) / fs
        out = {g: _shaft_angle(signals, g, t) for g in shafts}
        valid = out[1][1] if len(shafts) == 1 else out[1][1] & out[2][1]
        return out, lo + np.flatnonzero(valid)

    tachs = [signals.tach.get('input' if g == 1 else 'output') for g in shafts]
    if (n < 4096 or not math.isfinite(span_rad)
            or not all(tp is not None and len(tp[0]) >= 2 for tp in tachs)):
        return angles_from(0)
    times = np.asarray(tachs[0][0], dtype=float)
    k = (np.arange(times.size, dtype=float) if tachs[0][1] is None
         else np.asarray(tachs[0][1], dtype=float))
    if k.shape != times.shape or not np.all(np.diff(k) > 0):
        return angles_from(0)                  # angle_from_tach's own checks and errors
    with np.errstate(divide='ignore', invalid='ignore'):
        slowest_s = float(np.max(np.diff(times) / np.diff(k)))      # longest turn [s]
    if not (math.isfinite(slowest_s) and slowest_s > 0.0):
        return angles_from(0)
    lo = max(0, n - int(math.ceil((span_rad / (2.0 * np.pi) + 1.0) * slowest_s * fs)))
    while True:
        angles, sel = angles_from(lo)
        if lo == 0:
            return angles, sel
        if sel.size >= 2:
            phi1 = angles[1][0][sel - lo]
            if phi1[0] < phi1[-1] - span_rad:        # the window starts inside the stretch
                full = {}
                for g, (a, v, name) in angles.items():
                    fa = np.full(n, np.nan)
                    fa[lo:] = a
                    fv = np.zeros(n, dtype=bool)
                    fv[lo:] = v
                    full[g] = (fa, fv, name)
                return full, sel
        lo = max(0, n - 2 * (n - lo))


def _rows(sel: np.ndarray):
    """``sel`` (ascending sample numbers) as a slice when it is one unbroken stretch, else itself.

    Indexing with the slice gives the same values as with ``sel``, without a copy.
    """
    if sel.size and int(sel[-1]) - int(sel[0]) + 1 == sel.size:
        return slice(int(sel[0]), int(sel[-1]) + 1)
    return sel


#: a 1:1 pair shares every order: its verdict uses the input shaft's accelerometer
SHAFT_ALL = vb.SHAFT_ACCELEROMETERS[1]
#: the accelerometer channels of the rig (all four bearings, x and y): the mesh-wide tests
#: (:func:`gear_analysis.diagnosis.vibration.mesh_modulation`) use every one recorded
ALL_ACCELEROMETERS = tuple(c for c in ACCELEROMETER_CHANNELS if c != 'clipped')


def _foreign(x, phi_other, *, fs, settings, segments, z_self: int, z_other: int) -> np.ndarray:
    """The other shaft's synchronous signal at every sample, without the orders both share.

    Order ``k`` of the other shaft is an integer order of this one when ``k`` is a multiple of
    ``z_other / gcd(z_self, z_other)`` (the mesh orders among them); those stay in the signal.
    """
    res = tsa(x, phi_other, fs=fs, n_per_rev=settings.n_per_rev, segments=segments)
    spec = np.fft.rfft(res.average, axis=0)
    spec[0] = 0.0
    spec[::z_other // math.gcd(z_self, z_other)] = 0.0
    record = np.fft.irfft(spec, n=res.average.shape[0], axis=0)
    pos = np.mod(phi_other, 2.0 * np.pi)
    return np.column_stack([np.interp(pos, res.angle_rad, record[:, c], period=2.0 * np.pi)
                            for c in range(record.shape[1])])


def diagnose(signals: RigSignals, geometry: NominalGearing, *, source: str = 'auto',
             settings: AnalysisSettings = AnalysisSettings(),
             thresholds: ClassifierThresholds = CALIBRATED,
             vibration_thresholds: vb.VibrationThresholds = vb.VIBRATION_CALIBRATED,
             keep_products: bool = False, ensembles: dict | None = None) -> SourceDiagnoses:
    """Verdicts from ``source`` (``vibration``, ``lte`` or ``auto``).

    ``ensembles`` (optional) goes to the LTE source's
    :func:`~gear_analysis.diagnosis.pipeline.analyze`: the NA4/NB4 references a live analyser
    keeps per operating condition.

    With a single source its errors propagate (:class:`AnalysisError`); with ``auto`` a source
    the signals do not allow is listed in ``errors`` and the others still run (at least one
    must succeed, else the first error other than a missing topic is raised).
    """
    if source not in SOURCES:
        raise AnalysisError(f'source must be one of {", ".join(SOURCES)}, got {source!r}')
    wanted = ('vibration', 'lte') if source == 'auto' else (source,)
    out, errors = {}, {}
    first_exc = None
    for src in wanted:
        try:
            if src == 'vibration':
                out[src] = analyze_vibration(signals, geometry, settings=settings,
                                             thresholds=vibration_thresholds,
                                             keep_products=keep_products)
            else:
                d = analyze(_measured_lte_signals(signals), geometry, settings=settings,
                            thresholds=thresholds, keep_products=keep_products,
                            ensembles=ensembles)
                out[src] = dataclasses.replace(d, source='lte')
        except AnalysisError as exc:
            if source != 'auto':
                raise
            errors[src] = str(exc)
            # a source the bag cannot feed says less than why another one failed
            if first_exc is None or (isinstance(first_exc, MissingTopicError)
                                     and not isinstance(exc, MissingTopicError)):
                first_exc = exc
    if not out:
        raise first_exc
    return SourceDiagnoses(by_source=out, errors=errors)
