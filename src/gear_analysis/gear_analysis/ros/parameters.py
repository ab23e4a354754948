"""The analyser node's ROS parameters as data, and their checks (plain Python, no rclpy).

:data:`ANALYZER_PARAMETERS` is what :class:`gear_analysis.ros.analyzer_node.AnalyzerNode`
declares, row by row (``gear_rig.node_support.declare``); docs/live_rig.md, "Analysis node",
lists them for users. The checks that do not need the node (the four ``gears.*`` values, the
``source``) are here so that they are tested without DDS.
"""
from __future__ import annotations

from gear_rig.contract import channels
from gear_rig.contract.truth import NominalGearing, nominal_gearing
from gear_rig.parameter_spec import ParameterSpec

ANALYZER_NODE_NAME = 'gear_analyzer'
#: the ``gears.*`` parameters: the nominal gearing of a real rig (all four or none)
GEAR_KEYS = ('n_teeth_1', 'n_teeth_2', 'module_m', 'pressure_angle_rad')
#: the windows of the LTE and the vibration source (``AnalysisSettings`` fields of these names)
WINDOW_KEYS = ('window_revolutions', 'vibration_window_revolutions')

_P = ParameterSpec
ANALYZER_PARAMETERS = (
    _P('encoder_topic', channels.ENCODERS, 'SignalBlock topic with theta_1, theta_2 [rad, '
       'unwrapped]'),
    _P('transmission_error_topic', channels.TRANSMISSION_ERROR,
       'SignalBlock topic with lte [rad] (eq. 5)'),
    _P('vibration_topic', channels.BEARING_FORCES, 'SignalBlock topic of the vibration channel '
       'for the metrics (empty: none)'),
    _P('vibration_channel', '1b1_loa', 'channel of vibration_topic (default: line-of-action '
       'force of bearing 1b1 [N])'),
    _P('accelerometer_topic', channels.ACCELEROMETERS, 'SignalBlock topic of the housing '
       'accelerometers for the vibration source (empty: none)'),
    _P('tachometer_input_topic', channels.TACHOMETERS['input'], 'TachPulses topic of the input '
       'shaft (empty: none; the vibration source then tracks theta_1)'),
    _P('tachometer_output_topic', channels.TACHOMETERS['output'], 'TachPulses topic of the '
       'output shaft (empty: none)'),
    _P('ground_truth_topic', channels.GROUND_TRUTH, 'GroundTruth topic (operating point; '
       'geometry in config_yaml)'),
    _P('diagnosis_topic', channels.DIAGNOSIS, 'where the Diagnosis goes'),
    _P('source', 'auto', "what the verdict rests on: 'vibration' (tachometers + "
       "accelerometers), 'lte' (transmission error from the measured encoders) or 'auto' "
       '(every source the inputs allow, one Diagnosis each)'),
    _P('window_revolutions', 8, '[1] complete input-shaft revolutions per verdict of the LTE '
       'source', 1, 1000),
    _P('vibration_window_revolutions', 8, '[1] complete input-shaft revolutions per verdict of '
       'the vibration source (none before that many since a start or an operating-point '
       'change; 8 live: the offline default 40 overloads a 2-core machine at real time)', 1,
       1000),
    _P('hop_revolutions', 0.0, '[1] input-shaft revolutions between verdicts (0 = '
       'window_revolutions, or vibration_window_revolutions for source vibration); live',
       0.0, 1000.0, read_only=False),
    _P('settle_s', 0.1, '[s] stream time skipped after an operating-point change or restart '
       '(the simulator ramps over simulation.ramp_duration_s); live', 0.0, 100.0,
       read_only=False),
    _P('buffer_max_s', 20.0, '[s] most stream time buffered per topic (memory bound at low '
       'speed)', 0.1, 600.0),
    _P('gears.n_teeth_1', 0, '[1] teeth of gear 1 (0: all four gears.* from the ground truth)',
       0, 400),
    _P('gears.n_teeth_2', 0, '[1] teeth of gear 2', 0, 400),
    _P('gears.module_m', 0.0, '[m] module', 0.0, 0.1),
    _P('gears.pressure_angle_rad', 0.0, '[rad] rack pressure angle', 0.0, 0.62),
)


def fixed_gearing(values: dict) -> NominalGearing | None:
    """The gearing the four ``gears.*`` values give (``{key: value}``, keys of GEAR_KEYS).

    None when all are 0 (the ground truth supplies the geometry); ValueError when only some are
    given; :class:`~gear_rig.contract.truth.GroundTruthError` when they are no gearing.
    """
    given = [values[k] for k in GEAR_KEYS]
    if not any(given):
        return None
    if not all(given):
        raise ValueError('give all four gears.* parameters or none (then the ground truth '
                         f'supplies them): got {dict(zip(GEAR_KEYS, given))}')
    return nominal_gearing(*given)


def check_source(source: str, sources) -> str:
    """``source`` if it is one of ``sources``, else ValueError naming them."""
    if source not in sources:
        raise ValueError(f'source must be one of {", ".join(sources)}, got {source!r}')
    return source
