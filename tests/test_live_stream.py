"""The analyser's stream core (:mod:`gear_analysis.stream`) without ROS: windows, skips, memory.

The input is an exact synthetic stream: the input-shaft angle turns at a constant
``F_REV_HZ`` revolutions per second, sampled at ``FS_HZ``, in blocks of ``BLOCK`` samples, so
every expected count follows from arithmetic on these constants (stated at each assertion).
"""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from gear_analysis.stream import GUARD_REVOLUTIONS, LiveWindows, TopicBuffer

FS_HZ = 75_000.0
BLOCK = 750
F_REV_HZ = 1000.0 / 60.0          # 1000 rpm: 4500 samples per revolution
REV_SAMPLES = FS_HZ / F_REV_HZ
ENC, TE = 'enc', 'te'


def block(k: int, n: int = BLOCK) -> tuple[int, float, np.ndarray, np.ndarray]:
    """Block ``k``: first index, stamp [s], encoder columns (theta_1, theta_2), lte column."""
    idx = np.arange(k * n, (k + 1) * n)
    theta = 2.0 * math.pi * F_REV_HZ * idx / FS_HZ
    return k * n, k * n / FS_HZ, np.column_stack([theta, -theta]), (1e-5 * np.sin(theta))[:, None]


def core(**kw) -> LiveWindows:
    windows = LiveWindows({ENC: ('theta_1', 'theta_2'), TE: ('lte',)},
                          window_revolutions=kw.pop('window_revolutions', 4), **kw)
    windows.operating_point(0.0, 20.0, -104.7)
    return windows


def feed(windows: LiveWindows, k: int, n: int = BLOCK) -> None:
    first, stamp, enc, te = block(k, n)
    windows.push(ENC, first, stamp, FS_HZ, enc)
    windows.push(TE, first, stamp, FS_HZ, te)


def test_core_imports_no_rclpy():
    assert 'gear_analysis.stream' in sys.modules
    # this test module never imported rclpy; the core must not have either
    import gear_analysis.stream as stream
    assert 'rclpy' not in stream.__dict__


def test_take_copies_and_trim_frees_whole_blocks():
    buf = TopicBuffer(columns=('theta_1', 'theta_2'))
    for k in range(10):
        first, stamp, enc, _ = block(k)
        assert buf.push(first, stamp, FS_HZ, enc) == ''
    part = buf.take(1000, 3000)
    # exact values: theta of index i is 2 pi F i / fs
    np.testing.assert_array_equal(part[:, 0], block(0, 10 * BLOCK)[2][1000:3000, 0])
    assert len(buf.chunks) == 10, 'take must not merge the blocks (trim could never free them)'
    buf.trim_before(2 * BLOCK + 10)      # frees blocks 0 and 1 only (block 2 holds index 1510)
    assert len(buf.chunks) == 8 and buf.start == 2 * BLOCK
    assert buf.nbytes == 8 * BLOCK * 2 * 8
    with pytest.raises(IndexError):
        buf.take(0, 10)


def test_windows_never_straddle_a_gap_and_the_gap_is_counted():
    windows = core(window_revolutions=4)
    gap_blocks = range(100, 103)          # 3 blocks = 2250 samples lost
    taken = []
    for k in range(200):
        if k in gap_blocks:
            continue
        feed(windows, k)
        w = windows.next_window()
        if w is not None:
            taken.append(w)
    gap_start, gap_end = 100 * BLOCK, 103 * BLOCK
    assert taken
    for w in taken:
        assert w.end <= gap_start or w.first >= gap_end, (w.first, w.end)
        assert np.all(np.diff(w.columns[(ENC, 'theta_1')]) > 0)     # contiguous samples
    assert any(w.first >= gap_end for w in taken)
    stats = windows.stats()
    assert stats['gaps'] == 1 and stats['samples_lost'] == 3 * BLOCK


def test_each_window_holds_the_revolutions_asked_for_and_hops_exactly():
    windows = core(window_revolutions=4, hop_revolutions=2.0)
    ends = []
    for k in range(300):
        feed(windows, k)
        w = windows.next_window()
        if w is not None:
            theta = w.columns[(ENC, 'theta_1')]
            revs = (theta[-1] - theta[0]) / (2 * math.pi)
            # window + guard (+ the half revolution of slack), to one sample's angle
            assert revs >= 4 + GUARD_REVOLUTIONS - 1e-9
            assert revs <= 4 + GUARD_REVOLUTIONS + 0.5 + 1.0 / REV_SAMPLES
            ends.append(w.end)
    # windows end on block boundaries: the first hop of >= 2 rev (9000 samples) is 12 blocks
    hops = np.diff(ends)
    assert np.all(hops == 12 * BLOCK), hops
    assert windows.windows_skipped == 0


def test_a_busy_analysis_skips_to_the_newest_window_and_counts_the_skips():
    windows = core(window_revolutions=4, hop_revolutions=1.0)
    k = 0
    while windows.next_window() is None:
        feed(windows, k)
        k += 1
    last_end = windows._last_end
    # the analysis is busy for 60 blocks (45,000 samples = 10 revolutions)
    for _ in range(60):
        feed(windows, k)
        k += 1
    w = windows.next_window()
    assert w.end == k * BLOCK, 'not the newest window'
    new_revs = (k * BLOCK - last_end) / REV_SAMPLES   # newest sample minus the last one: 10 rev
    assert w.skipped_before == math.floor(new_revs / 1.0) - 1 == 9
    assert windows.windows_skipped == 9
    assert windows.next_window() is None       # nothing queued behind it


def test_memory_stays_bounded_with_or_without_windows():
    for analyse in (True, False):
        windows = core(window_revolutions=8)
        for k in range(3000):                  # 30 s of stream, 2.25 M samples per topic
            feed(windows, k)
            if analyse:
                windows.next_window()
        # window + hop + guard + 1 revolutions, rounded up to whole blocks, plus one block
        bound = math.ceil((8 + 8 + GUARD_REVOLUTIONS + 1.0) * REV_SAMPLES / BLOCK + 1) * BLOCK
        held = windows.stats()['buffered_samples_max']
        assert held <= bound, (analyse, held, bound)
        assert windows.stats()['buffered_bytes'] <= bound * 3 * 8


def test_memory_bounded_by_time_when_the_shaft_stands_still():
    windows = core(window_revolutions=8, max_buffer_s=2.0)
    for k in range(1000):
        first, stamp, enc, te = block(k)
        windows.push(ENC, first, stamp, FS_HZ, np.zeros_like(enc))
        windows.push(TE, first, stamp, FS_HZ, te)
        assert windows.next_window() is None
    assert windows.stats()['buffered_samples_max'] <= 2.0 * FS_HZ + BLOCK


def test_restart_and_operating_point_change_restart_the_window_after_settling():
    windows = core(window_revolutions=4, settle_s=0.1)
    for k in range(100):
        feed(windows, k)
        windows.next_window()
    epoch = windows.epoch
    # a change from the stamp of block 120; blocks up to 140 arrive before we look again
    windows.operating_point(120 * BLOCK / FS_HZ, 80.0, -104.7, 'to 80 N m')
    for k in range(100, 140):
        feed(windows, k)
    before = windows.next_window()
    assert before is not None and before.end <= 120 * BLOCK and before.epoch == epoch
    after = None
    for k in range(140, 300):
        feed(windows, k)
        after = after or windows.next_window()
    assert after is not None and after.epoch == epoch + 1
    assert after.first >= 120 * BLOCK + round(0.1 * FS_HZ)
    assert after.output_torque_n_m == 80.0
    # a backward jump (simulator reset) restarts too
    feed(windows, 0)
    assert windows.stats()['restarts'] == 1 and windows.epoch == epoch + 2


def test_a_lossy_reader_accounts_for_every_published_sample_and_the_drain_ends():
    """A drain waits for the samples *accounted for*, not only those received (CI, 2026-12-16).

    The analyser's block readers are keep-last: blocks replaced in the queue before the node
    took them are never received. Here the reader joins at block 3 (blocks 0-2 replaced before
    its first take) and loses blocks 50-52 (a gap) of 120 published: received = 114 blocks, so a
    drain on ``samples_received >= samples_published`` would wait for ever; accounted =
    114 + 3 (gap) + 3 (before the first block) = 120 blocks = the published count, exactly.
    """
    from gear_analysis.ros.messages import stream_status_values
    from gear_rig.launcher import analyzer_drained

    windows = core()
    lost = {0, 1, 2, 50, 51, 52}
    for k in range(120):
        if k not in lost:
            feed(windows, k)
    stats = windows.stats()
    assert stats['samples_received'] == 114 * BLOCK
    assert stats['samples_lost'] == 3 * BLOCK
    assert stats['samples_accounted'] == 120 * BLOCK
    sim = {'state': 'finished', 'samples_published': str(120 * BLOCK)}

    def analyser(busy_s: float) -> dict:      # the key-values the node publishes
        kv = stream_status_values(
            stats, {}, source='vibration', n_by_source={}, n_no_verdict={},
            last_source_error='', n_diagnoses=0, n_malformed=0, last_analysis_s=0.0,
            busy_s=busy_s, gaps_per_topic={}, last_event='', last_error='')
        return {k: str(v) for k, v in kv.items()}

    assert analyzer_drained(sim, analyser(0.0))
    assert not analyzer_drained(sim, analyser(1.5)), 'a window still in analysis'
    assert not analyzer_drained({**sim, 'samples_published': str(121 * BLOCK)}, analyser(0.0))
    # an analyser without the count (older build): judged on what it received, as before
    old = {k: v for k, v in analyser(0.0).items() if k != 'samples_accounted'}
    assert not analyzer_drained(sim, old)


def test_a_window_due_on_the_short_span_carries_up_to_the_long_one():
    # Due on 4 revolutions (the LTE window), carrying up to 12 (the vibration window): the
    # stream starts at rest-free constant speed, so the window's revolutions are the stream's
    # revolutions since the start, (k + 1) * BLOCK / REV_SAMPLES, up to 12 + GUARD.
    windows = core(window_revolutions=4, span_revolutions=12, hop_revolutions=1.0)
    spans = []
    for k in range(200):                      # 200 blocks = 33.3 revolutions
        feed(windows, k)
        w = windows.next_window()
        if w is not None:
            # the count runs from the first sample to the last: (n - 1) samples
            assert w.revolutions == pytest.approx((w.end - w.first - 1) / REV_SAMPLES, abs=1e-9)
            spans.append(w.revolutions)
    # the first is due at 4 + GUARD revolutions: 6 rev = 27000 samples = block 35 (k = 35)
    assert spans[0] == pytest.approx(4 + GUARD_REVOLUTIONS, abs=BLOCK / REV_SAMPLES)
    # the windows grow by the hop until they hold the span, then stay at it
    assert max(spans) <= 12 + GUARD_REVOLUTIONS + 1.0 / REV_SAMPLES
    assert spans[-1] == pytest.approx(12 + GUARD_REVOLUTIONS, abs=2.0 / REV_SAMPLES)
    assert np.all(np.diff(spans) >= -2.0 / REV_SAMPLES)
    # memory: span + hop + guard + 1 revolutions, whole blocks, plus one block
    bound = math.ceil((12 + 1.0 + GUARD_REVOLUTIONS + 1.0) * REV_SAMPLES / BLOCK + 1) * BLOCK
    assert windows.stats()['buffered_samples_max'] <= bound
    with pytest.raises(ValueError, match='span_revolutions = 3 must be 0 or >= '):
        core(window_revolutions=4, span_revolutions=3)


def test_a_buffer_too_short_for_the_span_says_so():
    # 40 + GUARD revolutions at 1000 rpm take 42 / (1000 / 60) = 2.52 s; buffer_max_s 2.0 s
    # holds 2.0 * 1000 / 60 = 33.3 revolutions
    windows = core(window_revolutions=8, span_revolutions=40, max_buffer_s=2.0)
    for k in range(400):                       # 4 s of stream
        feed(windows, k)
        windows.next_window()
    short = windows.stats()['buffer_short']
    assert 'buffer_max_s = 2 s holds 33.3 revolutions' in short, short
    assert 'a window of 40 needs 2.52 s' in short, short
    roomy = core(window_revolutions=8, span_revolutions=40, max_buffer_s=3.0)
    for k in range(400):
        feed(roomy, k)
    assert roomy.stats()['buffer_short'] == ''


def test_live_spans_and_the_vibration_verdict_waits_for_its_window():
    from gear_analysis.diagnosis.pipeline import AnalysisSettings
    from gear_analysis.stream import SPAN_TOLERANCE_REVOLUTIONS, live_spans, sources_for_window

    st = AnalysisSettings(window_revolutions=8, vibration_window_revolutions=40)
    assert live_spans('auto', st) == (8, 40)
    assert live_spans('lte', st) == (8, 8)
    assert live_spans('vibration', st) == (40, 40)
    with pytest.raises(ValueError, match='source must be one of'):
        live_spans('both', st)
    full = 40 + GUARD_REVOLUTIONS
    assert sources_for_window('auto', full - 0.5 * SPAN_TOLERANCE_REVOLUTIONS, st) == ('auto', {})
    src, waiting = sources_for_window('auto', 26.0, st)
    assert src == 'lte'
    assert waiting == {'vibration': 'waiting for 40 revolutions since the start or the last '
                                    'operating-point change (vibration_window_revolutions), '
                                    '24.0 so far'}
    assert sources_for_window('lte', 10.0, st) == ('lte', {})
    assert sources_for_window('vibration', full, st) == ('vibration', {})


def test_after_an_operating_point_change_the_long_span_starts_again():
    # settle_s 0.1 s = 7500 samples after the change's stamp; the first window after it holds
    # the short span only (4 + GUARD revolutions), so the vibration source waits again.
    from gear_analysis.diagnosis.pipeline import AnalysisSettings
    from gear_analysis.stream import sources_for_window

    st = AnalysisSettings(window_revolutions=4, vibration_window_revolutions=12)
    windows = core(window_revolutions=4, span_revolutions=12, hop_revolutions=1.0, settle_s=0.1)
    last = None
    for k in range(150):                       # 25 revolutions: full-span windows
        feed(windows, k)
        last = windows.next_window() or last
    assert sources_for_window('auto', last.revolutions, st) == ('auto', {})
    windows.operating_point(150 * BLOCK / FS_HZ, 80.0, -104.7, 'to 80 N m')
    after = None
    for k in range(150, 300):
        feed(windows, k)
        after = after or windows.next_window()
    assert after.epoch == 1 and after.first >= 150 * BLOCK + round(0.1 * FS_HZ)
    assert after.revolutions == pytest.approx(4 + GUARD_REVOLUTIONS, abs=BLOCK / REV_SAMPLES)
    assert sources_for_window('auto', after.revolutions, st)[0] == 'lte'
