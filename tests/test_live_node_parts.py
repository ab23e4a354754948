"""The nodes' plain parts, without DDS: parameter tables and checks, statuses, recorder helpers.

What the three node files call (:mod:`gear_sim.ros.parameters`, :mod:`gear_sim.ros.pacing`,
:mod:`gear_sim.ros.recording`, :mod:`gear_analysis.ros.parameters`,
:mod:`gear_analysis.ros.messages`); expected values are the rig file's own values and metadata,
the contract's names, or arithmetic on the inputs.
"""
from __future__ import annotations

import dataclasses
import math
import sys

import pytest
from conftest import REPO_ROOT

from gear_rig.contract import channels
from gear_rig.contract.truth import GroundTruthError


def test_the_plain_modules_need_no_rclpy():
    import gear_analysis.ros.parameters as ap
    import gear_sim.ros.parameters as sp
    import gear_sim.ros.recording as rec

    for mod in (ap, sp, rec):
        assert 'rclpy' not in mod.__dict__, mod.__name__
        assert mod.__name__ in sys.modules


# -- simulator -----------------------------------------------------------------------------------

def test_live_rig_parameters_come_from_the_rig_file_and_its_metadata():
    from gear_sim.params import load_config
    from gear_sim.ros.parameters import live_rig_parameters

    cfg = load_config(REPO_ROOT / 'config' / 'table1_rig.yaml')
    specs = {s.name: s for s in live_rig_parameters(cfg)}
    assert list(specs) == ['operating.output_torque_n_m', 'operating.input_speed_rad_s',
                           'simulation.block_size_samples']
    for name, spec in specs.items():
        section, key = name.split('.')
        field = {f.name: f for f in dataclasses.fields(getattr(cfg, section))}[key]
        assert spec.default == getattr(getattr(cfg, section), key)
        assert (spec.low, spec.high) == tuple(field.metadata['range'])
        assert spec.description.startswith(f'[{field.metadata["unit"]}] ')
        assert f"the rig file's {name}" in spec.description and not spec.read_only
    assert type(specs['simulation.block_size_samples'].default) is int
    assert type(specs['operating.input_speed_rad_s'].default) is float


def test_parameter_changes_refuse_non_finite_values_and_pass_the_operating_point():
    from gear_sim.ros.parameters import parameter_changes

    op, why = parameter_changes([('operating.output_torque_n_m', 80), ('duration_s', 2.0)])
    assert op == {'output_torque_n_m': 80.0} and why == ''
    op, why = parameter_changes([('real_time_factor', 1.0),
                                 ('operating.input_speed_rad_s', math.nan)])
    assert op == {} and why == 'operating.input_speed_rad_s must be finite, got nan'


def test_start_when_matched_counts_the_encoder_readers_and_the_others():
    from gear_sim.ros.parameters import matched

    assert matched([0, 0, 0], 0)
    assert matched([2, 1, 1], 2) and not matched([1, 1, 1], 2) and not matched([2, 0, 1], 2)


def test_simulator_parameter_table_names_are_unique_and_typed():
    from gear_sim.ros.parameters import SIMULATOR_PARAMETERS

    names = [s.name for s in SIMULATOR_PARAMETERS]
    assert len(names) == len(set(names))
    for s in SIMULATOR_PARAMETERS:
        if isinstance(s.default, (int, float)) and not isinstance(s.default, bool):
            assert s.low <= s.default <= s.high, s.name


def test_stream_status_levels_and_counts():
    from gear_sim.ros.pacing import Pacer, PublishLedger, stream_status

    t = [10.0]
    pacer = Pacer(lambda: t[0])
    pacer.rebase(0.0)
    for k in range(1, 5):              # 0.1 s simulated per 0.2 s wall: rtf 0.5
        t[0] += 0.2
        pacer.published(0.1 * k)
    ledger = PublishLedger()
    for topic in ('/clock', '/clock', '/gear_rig/encoders'):
        assert ledger.publish(topic, lambda: None, stopping=lambda: False, wait=lambda s: None)
    kw = dict(pacer=pacer, ledger=ledger, sim_time_s=0.4, samples_published=3000,
              compute_s=(0.01, 0.02), matched={'/clock': 2, '/gear_rig/encoders': 1},
              torque_n_m=80.0, speed_rad_s=-104.72, clock_topic='/clock')
    level, message, kv = stream_status('running', '', rtf=1.0, **kw)
    assert level == 'WARN' and message == 'running behind: real-time factor 0.5 of 1 requested'
    assert kv['blocks_published'] == 2 and kv['published:/gear_rig/encoders'] == 1
    assert kv['matched:/clock'] == 2 and kv['real_time_factor_achieved'] == '0.5'
    assert stream_status('running', '', rtf=0.4, **kw)[:2] == ('OK', 'running')
    assert stream_status('running', '', rtf=0.0, **kw)[0] == 'OK'     # as fast as possible
    assert stream_status('diverged', 'x blew up', rtf=1.0, **kw)[:2] == (
        'ERROR', 'diverged: x blew up')
    assert ledger.summary() == ('published: /clock=2, /gear_rig/encoders=1; back-pressure '
                                '0.000 s over 0 retries; unpublished at stop 0')


# -- recorder ------------------------------------------------------------------------------------

def test_rig_topics_keep_a_block_preset_and_every_other_topic():
    from gear_sim.ros.recording import rig_topics

    keep = {channels.ENCODERS_TOPIC, channels.ACCELEROMETERS_TOPIC}
    topics, latched, root = rig_topics('/rig2', keep)
    every = channels.rig_topic_types('/rig2')
    assert set(topics) == {t for t in every if t not in root or root[t] in keep}
    assert '/rig2/gear_rig/encoders' in topics and '/rig2/gear_rig/mesh_forces' not in topics
    assert '/rig2/gear_rig/tachometer/input' in topics and '/rig2/clock' in topics
    assert latched == {'/rig2/gear_rig/ground_truth'}
    assert root['/rig2/gear_rig/mesh_forces'] == channels.MESH_FORCES_TOPIC


def test_parse_topics_message_class_and_summary():
    from gear_sim.ros.recording import message_class, parse_topics, summary

    assert parse_topics(None) is None
    assert parse_topics(['/a:std_msgs/msg/String', 'b']) == {'/a': 'std_msgs/msg/String',
                                                              'b': None}
    with pytest.raises(ValueError, match='must be a name'):
        parse_topics(['~/private'])
    with pytest.raises(ValueError, match='package/msg/Name'):
        message_class('no_slashes')
    with pytest.raises(ValueError, match='is not installed'):
        message_class('no_such_pkg_xyz/msg/Thing')
    line, warnings = summary('out/bag', {'/b': 2, '/a': 1}, parts=None, missing=[],
                             unrecordable={})
    assert line == 'recorder: wrote 3 messages to out/bag (/a=1, /b=2)' and warnings == []
    line, warnings = summary('out/bag', {}, parts=3, missing=['/x'], unrecordable={'/y': 'why'})
    assert line == 'recorder: wrote 0 messages to out/bag in 3 parts ()'
    assert warnings == ["recorder: never saw a publisher on ['/x']",
                        'recorder: did not record /y: why']


def test_bag_qos_record_of_the_contract_profiles():
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability

    from gear_rig.contract import qos
    from gear_sim.ros.recording import bag_qos

    rec = bag_qos(qos.lossless_reader_qos(latched=True))
    assert (rec.history, rec.reliability, rec.durability) == (
        QosHistory.KEEP_ALL, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
    rec = bag_qos(qos.lossy_reader_qos(depth=7))
    assert (rec.history, rec.depth, rec.durability) == (QosHistory.KEEP_LAST, 7,
                                                        QosDurability.VOLATILE)


# -- analyser ------------------------------------------------------------------------------------

def test_analyzer_parameters_default_to_the_contract_names():
    from gear_analysis.ros.parameters import ANALYZER_PARAMETERS

    d = {s.name: s.default for s in ANALYZER_PARAMETERS}
    assert d['encoder_topic'] == channels.ENCODERS
    assert d['accelerometer_topic'] == channels.ACCELEROMETERS
    assert d['tachometer_output_topic'] == channels.TACHOMETERS['output']
    assert d['diagnosis_topic'] == channels.DIAGNOSIS and d['source'] == 'auto'
    live = {s.name for s in ANALYZER_PARAMETERS if not s.read_only}
    assert live == {'hop_revolutions', 'settle_s'}


def test_fixed_gearing_all_four_or_none():
    from gear_analysis.ros.parameters import check_source, fixed_gearing

    zero = dict(n_teeth_1=0, n_teeth_2=0, module_m=0.0, pressure_angle_rad=0.0)
    assert fixed_gearing(zero) is None
    g = fixed_gearing(dict(n_teeth_1=28, n_teeth_2=35, module_m=3e-3, pressure_angle_rad=0.35))
    assert (g.n_teeth_1, g.n_teeth_2, g.module_m, g.pressure_angle_rad) == (28, 35, 3e-3, 0.35)
    with pytest.raises(ValueError, match='all four gears'):
        fixed_gearing({**zero, 'n_teeth_1': 28})
    with pytest.raises(GroundTruthError):
        fixed_gearing(dict(n_teeth_1=28, n_teeth_2=28, module_m=3e-3, pressure_angle_rad=2.0))
    assert check_source('lte', ('vibration', 'lte', 'auto')) == 'lte'
    with pytest.raises(ValueError, match='source must be one of vibration, lte, auto'):
        check_source('vibes', ('vibration', 'lte', 'auto'))


def test_stream_status_level_warns_once_per_new_event():
    from gear_analysis.ros.messages import stream_status_level, stream_status_values

    stats = {'samples_received': 10, 'windows_skipped': 0, 'gaps': 0, 'restarts': 0}
    assert stream_status_level(stats, geometry_known=False, reported_counts=(0, 0, 0),
                               event='') == (
        'WARN', 'no usable ground truth yet (gear geometry unknown)', (0, 0, 0))
    stats = {**stats, 'gaps': 1}
    level, message, counts = stream_status_level(stats, geometry_known=True,
                                                 reported_counts=(0, 0, 0), event='gap at 75')
    assert (level, counts) == ('WARN', (0, 1, 0))
    assert message == '0 windows skipped, 1 gaps, 0 restarts so far; last event: gap at 75'
    assert stream_status_level(stats, geometry_known=True, reported_counts=counts,
                               event='gap at 75') == ('OK', 'ok', (0, 1, 0))
    # a buffer that cannot hold the vibration window: WARN for as long as it lasts
    short = {**stats, 'buffer_short': 'buffer_max_s = 2 s holds 33.3 revolutions'}
    assert stream_status_level(short, geometry_known=True, reported_counts=counts,
                               event='') == (
        'WARN', 'no window of the longest span: buffer_max_s = 2 s holds 33.3 revolutions',
        (0, 1, 0))
    kv = stream_status_values({'backlog_s': 0.25, 'gaps': 1}, {'tach_gaps': 0}, source='auto',
                              n_by_source={'lte': 3}, n_no_verdict={'lte': 1},
                              last_source_error='', n_diagnoses=3, n_malformed=0,
                              last_analysis_s=0.5, busy_s=0.0, gaps_per_topic={'a': 1, 'b': 0},
                              last_event='', last_error='')
    assert kv['backlog_s'] == '0.250000' and kv['gaps'] == 1 and kv['diagnoses_lte'] == 3
    assert kv['gaps_per_topic'] == 'a=1, b=0' and kv['worker_idle'] == 'true'


def test_needed_columns_put_the_accelerometers_in_contract_order():
    from gear_analysis.stream import needed_columns

    acc = channels.ACCELEROMETER_CHANNELS
    cols = needed_columns('enc', 'te', ('acc', '1b1_y'), 'acc', acc)
    assert list(cols) == ['enc', 'te', 'acc']
    assert cols['acc'] == acc                  # 1b1_y in its place, the clip bits in order
    cols = needed_columns('enc', '', ('bf', '1b1_loa'), '', acc)
    assert cols == {'enc': ('theta_1', 'theta_2'), 'bf': ('1b1_loa',)}


def test_verdict_statuses_of_a_real_diagnosis():
    # a synthetic run-out of 6 um (quasi-static model): the lte source flags it, the vibration
    # source has no accelerometers and says why; statuses as the analyser publishes them
    import numpy as np

    from gear_analysis.diagnosis.pipeline import AnalysisSettings, RigSignals
    from gear_analysis.diagnosis.sources import diagnose
    from gear_analysis.ros.messages import verdict_statuses
    from gear_analysis.synthetic import quasi_static_signals
    from gear_rig.contract.truth import NominalGearing

    fs, shaft_hz = 75_000.0, 1000.0 / 60.0
    phi = 2 * np.pi * shaft_hz * np.arange(int(fs * 10 / shaft_hz)) / fs
    s = quasi_static_signals(phi, torque_n_m=20.0, runout_m=6e-6)
    sig = RigSignals(fs_hz=fs, sample_index=np.arange(phi.size), theta_1_rad=phi,
                     theta_2_rad=-s['theta_2_rad'])
    result = diagnose(sig, NominalGearing(28, 28, 3.175e-3, 0.3490658503988659),
                      source='auto', settings=AnalysisSettings(window_revolutions=8,
                                                               vibration_window_revolutions=8))
    statuses = verdict_statuses(result, lambda part: f'gear_analyzer: {part}')
    by_name = {name: (level, message, kv) for level, name, message, kv in statuses}
    assert list(by_name) == ['gear_analyzer: lte', 'gear_analyzer: lte/pair',
                             'gear_analyzer: vibration']
    level, message, kv = by_name['gear_analyzer: lte']
    assert (level, message, kv['agree']) == ('OK', 'pair: runout', 'none')
    assert kv['source_topic'] == 'encoders (LTE by eq. 5)'     # RigSignals' default encoder name
    level, message, kv = by_name['gear_analyzer: lte/pair']
    assert (level, message, kv['runout_detected']) == ('WARN', 'runout', 'true')
    level, message, kv = by_name['gear_analyzer: vibration']
    assert level == 'WARN' and message == f'no verdict: {result.errors["vibration"]}'


def test_diagnose_window_lets_the_vibration_wait_for_its_span():
    # the node's diagnose call (gear_analysis.stream.diagnose_window) on a quasi-static run-out
    # of 6 um, 10 revolutions: with 'auto' and a window of 12 revolutions (short of 40 + 2) the
    # vibration source is not run and says why; the LTE gives its verdict. A record the LTE
    # cannot analyse either (4 revolutions, its window 8) fails naming both.
    import numpy as np
    import pytest

    from gear_analysis.diagnosis.pipeline import AnalysisSettings, RigSignals
    from gear_analysis.errors import AnalysisError
    from gear_analysis.stream import diagnose_window
    from gear_analysis.synthetic import quasi_static_signals
    from gear_rig.contract.truth import NominalGearing

    fs, shaft_hz = 75_000.0, 1000.0 / 60.0
    geometry = NominalGearing(28, 28, 3.175e-3, 0.3490658503988659)
    st = AnalysisSettings(window_revolutions=8, vibration_window_revolutions=40)

    def signals(revolutions):
        phi = 2 * np.pi * shaft_hz * np.arange(int(fs * revolutions / shaft_hz)) / fs
        s = quasi_static_signals(phi, torque_n_m=20.0, runout_m=6e-6)
        return RigSignals(fs_hz=fs, sample_index=np.arange(phi.size), theta_1_rad=phi,
                          theta_2_rad=-s['theta_2_rad'])
    result = diagnose_window(signals(10), geometry, source='auto', revolutions=12.0, settings=st)
    assert list(result.by_source) == ['lte']
    assert [g.fault for g in result.by_source['lte'].gears] == ['runout']
    assert result.errors == {'vibration': 'waiting for 40 revolutions since the start or the '
                                          'last operating-point change '
                                          '(vibration_window_revolutions), 10.0 so far'}
    with pytest.raises(AnalysisError, match=r'needs 8 complete revolutions.*; vibration: '
                                            r'waiting for 40 revolutions'):
        diagnose_window(signals(4), geometry, source='auto', revolutions=6.0, settings=st)
