"""The simulator node's ROS parameters as data, and their checks (plain Python, no rclpy).

:data:`SIMULATOR_PARAMETERS` are declared at construction; :func:`live_rig_parameters` (the
operating point and the block size, with the rig file's names, units and ranges from
:mod:`gear_sim.params` metadata) once the rig file is loaded. :func:`parameter_changes` is the
one check of a parameter change before the node applies it (the stepper then decides on the
operating point); :func:`matched` the ``start_when_matched`` rule. docs/live_rig.md,
"Simulator node", lists them for users.
"""
from __future__ import annotations

import dataclasses
import math

from gear_rig.parameter_spec import ParameterSpec

_P = ParameterSpec
SIMULATOR_PARAMETERS = (
    _P('config_file', 'config/table1_rig.yaml', 'rig YAML (gear_simulator: ros__parameters: '
       'layout, extends: overlays); relative: from the working directory, else the gear_rig '
       'share'),
    _P('overrides', [], 'key=value overrides of the rig file (dotted keys, YAML values), e.g. '
       'faults.gear_1.runout_eccentricity_m=7e-6', array_of=str),
    _P('scenario', '', 'label copied into the ground truth'),
    _P('start_paused', False, 'start paused (resume with ~/set_paused)'),
    _P('start_when_matched', 0, '[1] hold the first block until the encoder writer has matched '
       'N readers and every other block and clock writer N - 1 (the analyser reads the encoders '
       'but not every topic): N = 2 with analyser and recorder, so a bag and the verdicts start '
       'at sample 0 when a launch file starts the nodes in any order; 0 = stream at once', 0,
       100),
    _P('real_time_factor', 1.0, '[1] simulated seconds per wall second: 1 = wall clock, > 1 '
       'faster, 0 = as fast as possible', 0.0, 1000.0, read_only=False),
    _P('ground_truth_period_s', 1.0, '[s] simulated time between repeats of the latched ground '
       'truth', 0.01, 3600.0, read_only=False),
    _P('duration_s', 0.0, '[s] simulated time after which streaming stops (0 = never)', 0.0,
       1e6, read_only=False),
)
#: the live parameters that take the rig file's names: (section, field)
LIVE_RIG_KEYS = (('operating', 'output_torque_n_m'), ('operating', 'input_speed_rad_s'),
                 ('simulation', 'block_size_samples'))


def live_rig_parameters(cfg) -> tuple[ParameterSpec, ...]:
    """The live rig-file parameters of a loaded :class:`~gear_sim.params.RigConfig`.

    Default: the file's value; unit, description and range: the field's metadata; an integer
    parameter for ``*_samples``, else a double.
    """
    out = []
    for section, key in LIVE_RIG_KEYS:
        part = getattr(cfg, section)
        meta = {f.name: f.metadata for f in dataclasses.fields(part)}[key]
        kind = int if key.endswith('_samples') else float
        lo, hi = meta['range']
        name = f'{section}.{key}'
        out.append(ParameterSpec(name, kind(getattr(part, key)),
                                 f'[{meta["unit"]}] {meta["doc"]} (the rig file\'s {name}); live, '
                                 'from the next block', kind(lo), kind(hi), read_only=False))
    return tuple(out)


def parameter_changes(params) -> tuple[dict, str]:
    """Check a parameter change: ``(operating point changes, '')`` or ``({}, reason)``.

    ``params``: ``(name, value)`` pairs. A non-finite double is refused; the ``operating.*``
    values come back as ``{field: float}`` for ``RigStepper.set_operating_point``.
    """
    op = {}
    for name, value in params:
        if isinstance(value, float) and not math.isfinite(value):
            return {}, f'{name} must be finite, got {value}'
        if name.startswith('operating.'):
            op[name.split('.', 1)[1]] = float(value)
    return op, ''


def matched(counts: list[int], need: int) -> bool:
    """Whether streaming may start under ``start_when_matched`` = ``need``.

    The encoder writer (``counts[0]``) must have ``need`` readers and every other stream writer
    ``need - 1`` (the analyser reads the encoders, not every topic).
    """
    return counts[0] >= need and min(counts[1:], default=need) >= need - 1
