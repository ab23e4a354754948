"""SignalBlock -> arrays and analysis results -> ROS messages, for the analyser node."""
from __future__ import annotations

import array
import math

import numpy as np

from gear_rig.contract.stamps import time_msg


def block_values(msg, columns) -> np.ndarray:
    """The ``columns`` of a ``SignalBlock`` as float64 (samples x columns); ValueError if bad."""
    n_ch, n = len(msg.channel_names), int(msg.n_samples)
    if len(msg.data) and len(msg.data_f32):
        raise ValueError('both data and data_f32 are filled')
    flat = (np.frombuffer(msg.data, dtype=np.float64) if len(msg.data)
            else np.frombuffer(msg.data_f32, dtype=np.float32))
    if n_ch == 0 or n == 0 or flat.size != n * n_ch:
        raise ValueError(f'{flat.size} values for {n} samples x {n_ch} channels')
    fs_hz = float(msg.sample_rate_hz)
    if not (math.isfinite(fs_hz) and fs_hz > 0.0):
        raise ValueError(f'sample_rate_hz = {fs_hz!r} (must be finite and > 0)')
    names = list(msg.channel_names)
    missing = [c for c in columns if c not in names]
    if missing:
        raise ValueError(f'channels {missing} missing (has {names})')
    values = flat.reshape(n, n_ch)[:, [names.index(c) for c in columns]].astype(np.float64)
    if not np.all(np.isfinite(values)):
        # rejected whole: the next block then shows as a gap, no revolution spans the bad part
        raise ValueError('non-finite samples')
    return values


def diagnosis_msg(result):
    """``gear_msgs/Diagnosis`` of a :class:`gear_analysis.diagnosis.pipeline.Diagnosis`."""
    from gear_msgs.msg import Diagnosis, GearDiagnosis

    w = result.window
    msg = Diagnosis()
    msg.header.stamp = time_msg(w.end_time_s)
    msg.header.frame_id = 'gear_rig'
    msg.window_start = time_msg(w.start_time_s)
    msg.window_first_sample_index = int(w.first_sample_index)
    msg.window_n_samples = int(w.n_samples)
    msg.window_revolutions = float(w.revolutions)
    msg.output_torque_n_m = float(result.output_torque_n_m)
    msg.input_speed_rad_s = float(result.input_speed_rad_s)
    msg.source_topic = result.source_topic
    msg.source = getattr(result, 'source', 'lte')
    gears = []
    for g in result.gears:
        out = GearDiagnosis(target=g.target, per_pair=bool(g.per_pair), fault=g.fault,
                            index_error_detected=bool(g.index_error_detected),
                            index_error_score=float(g.index_error_score),
                            runout_detected=bool(g.runout_detected),
                            runout_score=float(g.runout_score))
        out.feature_names = list(g.feature_names)
        out.feature_values = array.array('d', [float(v) for v in g.feature_values])
        gears.append(out)
    msg.gears = gears
    metrics = {k: float(v) for k, v in result.metrics.items()}
    msg.metric_names = list(metrics)
    msg.metric_values = array.array('d', metrics.values())
    return msg


def gear_status_values(result, g) -> dict:
    """Key-values of one gear's (or pair's) /diagnostics status."""
    return {'fault': g.fault, 'index_error_detected': str(g.index_error_detected).lower(),
            'index_error_score': f'{g.index_error_score:.6g}',
            'runout_detected': str(g.runout_detected).lower(),
            'runout_score': f'{g.runout_score:.6g}',
            'window_first_sample_index': result.window.first_sample_index,
            'window_revolutions': f'{result.window.revolutions:g}',
            'output_torque_n_m': f'{result.output_torque_n_m:g}',
            'input_speed_rad_s': f'{result.input_speed_rad_s:.6g}',
            **{f'feature.{k}': f'{v:.6g}' for k, v in g.features().items()},
            **{f'metric.{k}': f'{v:.6g}' for k, v in result.metrics.items()}}


# -- /diagnostics statuses: ``(level, name, message, {key: value})``, level 'OK'|'WARN'|'ERROR'
# (gear_rig.node_support.diagnostic_array turns them into a DiagnosticArray)

def verdict_statuses(result, status_name) -> list[tuple]:
    """The /diagnostics statuses of one analysed window (a ``diagnose`` result).

    Per source that gave a verdict one ``'<source>'`` OK status and one per gear or pair (WARN
    for a fault); per source without a verdict one WARN with the reason.

    ``status_name(part)`` -> the status name (``'<node>: <part>'``).
    """
    statuses = []
    for src, d in result.by_source.items():
        statuses.append(('OK', status_name(src),
                         ', '.join(f'{g.target}: {g.fault}' for g in d.gears),
                         {'source': src, 'source_topic': d.source_topic,
                          'window_first_sample_index': d.window.first_sample_index,
                          'agree': str(result.agree).lower()}))
        statuses += [('WARN' if g.index_error_detected or g.runout_detected else 'OK',
                      status_name(f'{src}/{g.target}'), g.fault,
                      {'source': src, **gear_status_values(d, g)}) for g in d.gears]
    statuses += [('WARN', status_name(src), f'no verdict: {why}', {'source': src, 'error': why})
                 for src, why in result.errors.items()]
    return statuses


def stream_status_level(stats: dict, *, geometry_known: bool, reported_counts: tuple,
                        event: str) -> tuple[str, str, tuple]:
    """Level and message of the ``stream`` status, and the event counts now reported.

    WARN while samples arrive without a usable ground truth, while the buffers cannot hold the
    longest window at the present speed (``stats['buffer_short']``, :class:`LiveWindows`), and
    for one status after each new skipped window, gap or restart (``reported_counts``:
    ``(windows_skipped, gaps, restarts)`` at the previous status).
    """
    level, message = 'OK', 'ok'
    if stats.get('buffer_short'):
        level, message = 'WARN', f"no window of the longest span: {stats['buffer_short']}"
    if not geometry_known and stats['samples_received'] > 0:
        level, message = 'WARN', 'no usable ground truth yet (gear geometry unknown)'
    counts = (stats['windows_skipped'], stats['gaps'], stats['restarts'])
    if counts != reported_counts and geometry_known:
        level, message = 'WARN', (f'{counts[0]} windows skipped, {counts[1]} gaps, '
                                  f'{counts[2]} restarts so far; last event: {event}')
    return level, message, counts


def stream_status_values(stats: dict, tach_stats: dict, *, source: str, n_by_source: dict,
                         n_no_verdict: dict, last_source_error: str, n_diagnoses: int,
                         n_malformed: int, last_analysis_s: float, busy_s: float,
                         gaps_per_topic: dict, last_event: str, last_error: str) -> dict:
    """Key-values of the analyser's ``stream`` status (floats with 6 decimals) [s, 1]."""
    return {**{k: (f'{v:.6f}' if isinstance(v, float) else v) for k, v in stats.items()},
            **tach_stats, 'source': source,
            **{f'diagnoses_{k}': v for k, v in n_by_source.items()},
            **{f'no_verdict_{k}': v for k, v in n_no_verdict.items()},
            'last_source_error': last_source_error,
            'diagnoses': n_diagnoses, 'malformed_blocks': n_malformed,
            'analysis_time_s': f'{last_analysis_s:.6f}',
            'analysis_busy_s': f'{busy_s:.3f}', 'worker_idle': str(not busy_s).lower(),
            'gaps_per_topic': ', '.join(f'{t}={n}' for t, n in gaps_per_topic.items()),
            'last_event': last_event, 'last_error': last_error}
