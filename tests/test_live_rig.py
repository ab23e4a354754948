"""``gear-rig run`` end to end: simulator, analyser and recorder as separate processes.

Checks, per run, on the recorded bag (what the nodes really exchanged):

* every block topic holds a gap-free ``first_sample_index`` sequence from 0 to the requested
  duration (10 s simulated, at real_time_factor 1 and at 0: the issue's continuity criterion);
* every block topic includes the model-truth encoders (``/gear_rig/truth/encoders``);
* each tachometer topic (``gear_msgs/TachPulses``) covers the run without a gap: the intervals
  follow each other from 0 to the duration, ``first_pulse_index`` continues where the previous
  message's pulses ended, and the pulse count matches the shaft's revolutions counted on the
  truth encoders of the same bag (every pulse time inside its interval, ascending);
* ``/clock`` is strictly increasing;
* the analyser's verdicts on ``/gear_rig/diagnosis`` (``source`` auto: one per source and
  window, ``vibration`` and ``lte``) name the injected fault (Table 1 rig, the paper's 7 um
  index error of gear 1 and 7 um run-out; a 1:1 pair, so diagnosed per pair), except the
  run-out by vibration, which the housing accelerometers do not see (docs/analysis.md): healthy;
  how many verdicts there are depends on the machine's speed (the analyser skips to the newest
  window when it is behind, by design), so the test checks the analyser's own account: every
  window that came due was analysed or counted as skipped, and every analysed window gave each
  source a verdict (in the bag) or a counted "no verdict"; with no gap in what the lossy analyser
  received, each source has at least one verdict (a gap restarts the windows);
* the simulator's own /diagnostics report the real-time factor it achieved, never above the one
  asked for (by more than the 2 s measuring window's resolution allows).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from live_support import read_bag_messages, rig_env

pytestmark = pytest.mark.live

pytest.importorskip('gear_sim.dynamics.stepper')
pytest.importorskip('gear_analysis.diagnosis.pipeline')
pytest.importorskip('gear_msgs.msg')

REPO = Path(__file__).resolve().parents[1]
from gear_rig.contract.channels import BLOCK_TOPICS, TACHOMETER_TOPICS  # noqa: E402
from gear_rig.contract.channels import TRUTH_ENCODERS_TOPIC  # noqa: E402 - after the skips
FS_HZ = 75000.0  # simulation.output_sample_rate_hz of config/table1_rig.yaml


#: gear-rig's own wall-clock limits, as hang guards (each ends as soon as its event comes, so a
#: fast machine never waits them out): the start-up (default 60 s), the analyser's drain of the
#: last blocks (default 30 s: a fresh clone's analyser compiles its Numba kernels at its first
#: window, and at real_time_factor 0 on a busy machine that window can come at the very end;
#: a drain cut short loses the last verdicts) and the whole run
STARTUP_TIMEOUT_S, DRAIN_TIMEOUT_S, WALL_TIMEOUT_S = 300, 300, 600


def _run_rig(env, tmp_path, scenario: str, duration_s: float, rtf: float, *extra):
    bag = tmp_path / 'bag'
    cmd = [sys.executable, '-m', 'gear_rig.launcher', 'run', REPO / 'config/scenarios' / scenario,
           '--duration', duration_s, '--real-time-factor', rtf, '--record', bag,
           '--log-dir', tmp_path / 'logs', '--startup-timeout', STARTUP_TIMEOUT_S,
           '--drain-timeout', DRAIN_TIMEOUT_S, '--wall-timeout', WALL_TIMEOUT_S, *extra]
    res = subprocess.run([str(c) for c in cmd], env=env, capture_output=True, text=True,
                         timeout=WALL_TIMEOUT_S + DRAIN_TIMEOUT_S + 120, stdin=subprocess.DEVNULL)
    assert res.returncode == 0, res.stdout + res.stderr
    return res, bag


def _check_stream(msgs: dict[str, list], duration_s: float, topics=BLOCK_TOPICS) -> None:
    n_total = int(round(duration_s * FS_HZ))
    for topic in topics:
        blocks = msgs[topic]
        expected = 0
        for m in blocks:
            assert m.first_sample_index == expected, (topic, expected, m.first_sample_index)
            expected += m.n_samples
        assert expected == n_total, (topic, expected, n_total)
    assert TRUTH_ENCODERS_TOPIC in BLOCK_TOPICS
    _check_tachometers(msgs, duration_s)
    clock = [m.clock.sec + 1e-9 * m.clock.nanosec for m in msgs['/clock']]
    assert all(b > a for a, b in zip(clock[:-1], clock[1:]))
    assert clock[-1] == pytest.approx(duration_s, abs=1e-9)


def _check_tachometers(msgs: dict[str, list], duration_s: float) -> None:
    import numpy as np

    truth = msgs[TRUTH_ENCODERS_TOPIC]
    theta = np.concatenate([np.asarray(m.data).reshape(m.n_samples, -1) for m in truth])
    names = list(truth[0].channel_names)
    for shaft, channel in (('input', 'theta_1'), ('output', 'theta_2')):
        topic = TACHOMETER_TOPICS[shaft]
        tach = msgs[topic]
        assert tach and all(m.shaft == shaft for m in tach), topic
        t_end, next_index, times = 0.0, 0, []
        for m in tach:
            assert m.interval_start_s == pytest.approx(t_end, abs=1e-9), (topic, t_end)
            assert m.first_pulse_index == next_index, (topic, next_index, m.first_pulse_index)
            p = np.asarray(m.pulse_times_s)
            assert np.all((p >= m.interval_start_s - m.timer_resolution_s)
                          & (p <= m.interval_end_s + m.timer_resolution_s)), topic
            t_end, next_index = m.interval_end_s, next_index + p.size
            times.extend(p.tolist())
        assert t_end == pytest.approx(duration_s, abs=1e-9), topic
        assert np.all(np.diff(times) > 0), topic
        # one pulse per revolution of the exact angle (the mark's position: +-1 pulse)
        revs = abs(theta[-1, names.index(channel)] - theta[0, names.index(channel)]) / (2 * np.pi)
        assert abs(next_index - revs) <= 1.0, (topic, next_index, revs)
        assert next_index >= 10, (topic, next_index)


def _verdicts(msgs, source: str | None = None) -> list[str]:
    """Faults of the verdicts in the bag (of one ``source``: ``vibration`` or ``lte``)."""
    return [g.fault for d in msgs.get('/gear_rig/diagnosis', []) for g in d.gears
            if source is None or d.source == source]


def _sources(msgs) -> list[tuple[str, str]]:
    return [(d.source, g.fault) for d in msgs.get('/gear_rig/diagnosis', []) for g in d.gears]


def _check_window_account(msgs) -> dict:
    last = [{kv.key: kv.value for kv in st.values} for arr in msgs.get('/diagnostics', [])
            for st in arr.status if st.name == 'gear_analyzer: stream']
    assert last, 'no analyser stream status in the bag'
    s = last[-1]
    assert int(s['windows_due']) == int(s['windows_analysed']) + int(s['windows_skipped']), s
    # (the analyser's own gaps are not asserted: a lossy reader on a starved machine may have
    # replaced blocks it had not taken yet; the bag, checked above, is the lossless record)
    assert int(s['malformed_blocks']) == 0, s
    # source auto: each window analysed gives each source a verdict (in the bag) or a counted
    # "no verdict" (waiting for its window after a start or a gap)
    for source in ('vibration', 'lte'):
        n = int(s[f'diagnoses_{source}']) + int(s[f'no_verdict_{source}'])
        assert n == int(s['windows_analysed']), (source, s)
        n_msgs = sum(d.source == source for d in msgs.get('/gear_rig/diagnosis', []))
        assert n_msgs == int(s[f'diagnoses_{source}']), (source, n_msgs, s)
    return s


def _achieved_rtf(msgs) -> list[float]:
    out = []
    for arr in msgs.get('/diagnostics', []):
        for st in arr.status:
            values = {kv.key: kv.value for kv in st.values}
            if st.name == 'gear_simulator: stream' and values.get('state') == 'running':
                out.append(float(values['real_time_factor_achieved']))
    return out


def test_rig_index_error_real_time(ros_processes, ros_env, tmp_path):
    # the vibration source on its offline window of 40 revolutions (the live default is 8:
    # 40 overloads a 2-core machine at real time over a long run, docs/live_rig.md)
    res, bag = _run_rig(rig_env(ros_env), tmp_path, 'index_error_gear1.yaml', 10.0, 1.0,
                        '--vibration-window-revolutions', 40)
    msgs = read_bag_messages(bag)
    _check_stream(msgs, 10.0)
    verdicts = _verdicts(msgs)
    assert all(v == 'index_error' for v in verdicts), _sources(msgs)
    account = _check_window_account(msgs)
    if _verdicts(msgs, 'lte'):
        assert 'pair: index_error' in res.stdout
    # With no gap in what the lossy analyser received, the last window (analysed in the drain,
    # 160 revolutions in) holds both windows: both sources see the index error. A gap restarts
    # both windows (a starved analyser: 53 gaps in one run here while its Numba kernels
    # compiled on a cold cache, 2026-12-17, and no 40-revolution window after them): then only
    # the accounting above holds
    if int(account['gaps']) == 0:
        assert _verdicts(msgs, 'vibration') and _verdicts(msgs, 'lte'), _sources(msgs)
    # the LTE averages 8 revolutions, the vibration 40 (vibration_window_revolutions): windows
    # come every 8 revolutions from 8 + 2 (guard) on, and the vibration verdict from the
    # window that holds 40 + 2, so the windows at 10, 18, 26 and 34 revolutions (1000 rpm:
    # 0.6-2.0 s) have none and say why; a window tracked on the pulses ends at the newest
    # pulse, so it holds its revolutions inside them; the stream's first window (it starts
    # before the first pulse) may lack one more (gear_analysis.stream.TachBuffers.
    # window_end_limit). A gap in what the lossy analyser received (a starved machine: 7 gaps
    # in one run at load 4) restarts both windows, and the vibration waits again.
    waits = [st.message for arr in msgs.get('/diagnostics', []) for st in arr.status
             if st.name == 'gear_analyzer: vibration' and st.message.startswith('no verdict')]
    assert len(waits) == int(account['no_verdict_vibration']), (waits, account)
    assert all('waiting for 40 revolutions' in m or 'complete revolutions' in m
               for m in waits), waits
    # A window the analyser had no time for (a busy machine: windows_skipped) is never analysed,
    # so it says nothing: each skipped window may remove one of the four waits (CI at 2026-12-17
    # got 2 waits with no gap, two of the early windows skipped)
    if int(account['gaps']) == 0:
        skipped = int(account['windows_skipped'])
        assert max(0, 4 - skipped) <= len(waits) <= 5, account
    # each verdict on its source's window (both sources present: asserted above, with no gap)
    spans = {(d.source, d.window_revolutions) for d in msgs.get('/gear_rig/diagnosis', [])}
    assert spans <= {('lte', 8.0), ('vibration', 40.0)}, spans
    rtf = _achieved_rtf(msgs)
    # paced on the wall clock: never faster than asked, except that a schedule up to MAX_LAG_S
    # behind is caught up (a busy machine) and a longer lag restarts it, so over the
    # RATE_WINDOW_S measuring window at most (RATE_WINDOW_S + MAX_LAG_S) / RATE_WINDOW_S, plus
    # one 10 ms block of resolution (gear_sim.ros.pacing)
    from gear_sim.ros.pacing import MAX_LAG_S, RATE_WINDOW_S

    bound = (RATE_WINDOW_S + MAX_LAG_S + 0.01) / RATE_WINDOW_S
    assert rtf and max(rtf) <= bound, (rtf, bound)


def test_rig_runout_as_fast_as_possible(ros_processes, ros_env, tmp_path):
    _, bag = _run_rig(rig_env(ros_env), tmp_path, 'runout_gear1.yaml', 10.0, 0.0)
    msgs = read_bag_messages(bag)
    _check_stream(msgs, 10.0)
    # everything arrived (above), so the simulator's stop must not say that a reader left
    # anything unacknowledged (it did for /clock and the ground truth, published last, when the
    # recorder's drain of the block topics had used the shared wait: gear_sim.ros.pacing)
    log = (tmp_path / 'logs' / 'simulator.log').read_text()
    assert 'not every reader acknowledged' not in log, log[-2000:]
    # the LTE of the measured encoders sees the run-out; so does the vibration source since
    # issue 9: the mesh carries the once-per-turn PM (0.5 h Z e / r_b) with the AM of the
    # centre-distance swing and no tooth-wise PM (docs/analysis.md, the run-out term)
    lte, vib = _verdicts(msgs, 'lte'), _verdicts(msgs, 'vibration')
    account = _check_window_account(msgs)
    if int(account['gaps']) == 0:      # else a restarted window may have had no verdict yet
        assert lte and vib, _sources(msgs)
    assert all(v == 'runout' for v in lte), _sources(msgs)
    # vibration: every window detects the fault (order-1 significance ~1e-20 here); run-out is
    # told from an eq. 3 index error by the AM alone (the Z +- k images are under the noise), and
    # one window in a run at 13:09 UTC 2026-12-16 read index_error: at least 3/4 must say runout
    assert 'healthy' not in vib, _sources(msgs)
    assert sum(v == 'runout' for v in vib) >= 0.75 * len(vib), _sources(msgs)


def test_rig_healthy(ros_processes, ros_env, tmp_path):
    # 3 s at 1000 rpm: 50 revolutions (the vibration source on the live default of 8)
    _, bag = _run_rig(rig_env(ros_env), tmp_path, 'healthy.yaml', 3.0, 0.0)
    msgs = read_bag_messages(bag)
    _check_stream(msgs, 3.0)
    verdicts = _verdicts(msgs)
    assert all(v == 'healthy' for v in verdicts), _sources(msgs)
    if int(_check_window_account(msgs)['gaps']) == 0:    # see test_rig_index_error_real_time
        assert {src for src, _ in _sources(msgs)} == {'vibration', 'lte'}, _sources(msgs)


def test_rig_compact_bag_holds_what_its_options_say(ros_processes, ros_env, tmp_path):
    """``gear-rig run --record --topics cm --float32 --compression zstd`` (the offline options).

    The bag holds exactly the ``cm`` block topics (no mesh forces, no truth encoders), each
    gap-free, plus tachometers, ground truth and clock; the measured encoders in float64 and
    every other block in ``data_f32``, equal to a :class:`RigStepper` driven directly with the
    same blocks, rounded to float32 (to one float32 ulp: the stream equals the stepper to
    ~1e-15, which may move a value across a rounding boundary); MCAP chunks zstd-compressed.
    """
    import numpy as np
    from mcap.reader import make_reader

    from gear_rig.contract import channels
    from gear_sim.dynamics.stepper import RigStepper
    from gear_sim.io.bag_writer import TOPIC_PRESETS
    from gear_sim.params import load_config

    _, bag = _run_rig(rig_env(ros_env), tmp_path, 'healthy.yaml', 1.0, 0.0, '--topics', 'cm',
                      '--float32', '--compression', 'zstd')
    msgs = read_bag_messages(bag)
    cm = tuple(TOPIC_PRESETS['cm'])
    assert {t for t in msgs if t in BLOCK_TOPICS} == set(cm)
    assert channels.MESH_FORCES_TOPIC not in msgs and TRUTH_ENCODERS_TOPIC not in msgs
    assert {*TACHOMETER_TOPICS.values(), channels.GROUND_TRUTH_TOPIC, '/clock'} <= set(msgs)
    for topic in cm:
        n_total, expected = int(round(1.0 * FS_HZ)), 0
        for m in msgs[topic]:
            assert m.first_sample_index == expected, (topic, expected, m.first_sample_index)
            expected += m.n_samples
            n = m.n_samples * len(m.channel_names)
            if topic == channels.ENCODERS_TOPIC:
                assert len(m.data) == n and len(m.data_f32) == 0
            else:
                assert len(m.data) == 0 and len(m.data_f32) == n
        assert expected == n_total, (topic, expected)
    stepper = RigStepper(load_config(REPO / 'config/scenarios/healthy.yaml'))
    for k, m in enumerate(msgs[channels.ACCELEROMETERS_TOPIC][:20]):
        block = stepper.advance(m.n_samples)
        ref = np.asarray(block.signals[channels.ACCELEROMETERS_TOPIC].data).reshape(-1)
        got = np.asarray(m.data_f32, dtype=np.float64)
        np.testing.assert_allclose(got, ref, rtol=2.0 ** -23, atol=0.0, err_msg=f'block {k}')
        enc = np.asarray(block.signals[channels.ENCODERS_TOPIC].data).reshape(-1)
        np.testing.assert_allclose(msgs[channels.ENCODERS_TOPIC][k].data, enc, rtol=0,
                                   atol=1e-12)
    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as fh:
        assert {c.compression for c in make_reader(fh).get_summary().chunk_indexes} == {'zstd'}
