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
