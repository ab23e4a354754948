"""The analyser's tachometer buffer (:class:`gear_analysis.stream.TachBuffers`) without ROS.

Synthetic pulses: a shaft at exactly ``F_REV_HZ`` revolutions per second has pulse ``k`` at
``k / F_REV_HZ`` s; messages cover ``BLOCK_S`` each, so every expected pulse and index below
follows from these constants.
"""
from __future__ import annotations

import numpy as np
import pytest

from gear_analysis.stream import TACH_MAX_LAG_S, TachBuffer, TachBuffers

F_REV_HZ = 16.0        # pulse every 62.5 ms (exact in binary)
BLOCK_S = 0.25         # 4 pulses per message


def message(k: int, *, offset_s: float = 0.0, index_offset: int = 0):
    """Message ``k``: ``(first_pulse_index, start, end, times)`` of [k BLOCK_S, (k+1) BLOCK_S)."""
    t0, t1 = k * BLOCK_S, (k + 1) * BLOCK_S
    first = int(np.ceil(t0 * F_REV_HZ))
    idx = np.arange(first, int(np.ceil(t1 * F_REV_HZ)))
    return first + index_offset, t0 + offset_s, t1 + offset_s, idx / F_REV_HZ + offset_s


def test_window_pulses_bracket_the_window_and_keep_their_indices():
    tach = TachBuffers()
    for k in range(8):                                   # 2 s: pulses 0 .. 31
        for shaft in ('input', 'output'):
            assert tach.push(shaft, *message(k)) == ''
    out = tach.for_window(0.51, 0.99)
    times, index = out['input']
    # pulses inside [0.51, 0.99] are 9 .. 15 (9 / 16 = 0.5625 s, 15 / 16 = 0.9375 s); plus the
    # one before (8, at 0.5 s) and the one after (16, at 1.0 s)
    assert index.tolist() == list(range(8, 17))
    # a pulse exactly on an edge is the edge itself
    assert tach.for_window(0.5, 1.0)['input'][1].tolist() == list(range(8, 17))
    np.testing.assert_array_equal(times, index / F_REV_HZ)
    assert tach.stats()['tach_pulses_received'] == 2 * 32
    assert tach.stats()['tach_gaps'] == 0


def test_a_gap_keeps_the_revolution_numbers_and_a_restart_empties_the_buffer():
    buf = TachBuffer()
    for k in (0, 1, 3):                                   # message 2 (pulses 8 .. 11) lost
        event = buf.push(*message(k))
    assert event == 'gap: 4 pulses lost before index 12'
    times, index = buf.pulses(0.0, 1.0)
    assert index.tolist() == [0, 1, 2, 3, 4, 5, 6, 7, 12, 13, 14, 15]
    assert buf.gaps == 1 and buf.pulses_lost == 4
    # a reset: the index starts at 0 again (the clock goes on: interval after the previous)
    event = buf.push(*message(0, offset_s=1.0))
    assert event.startswith('restart') and buf.restarts == 1
    times, index = buf.pulses(0.0, 2.0)
    assert index.tolist() == [0, 1, 2, 3]
    np.testing.assert_array_equal(times, 1.0 + np.arange(4) / F_REV_HZ)


def test_memory_is_bounded_to_max_buffer_s():
    buf = TachBuffer(max_buffer_s=1.0)
    for k in range(40):                                   # 10 s of pulses
        buf.push(*message(k))
    times, index = buf.pulses(0.0, 10.0)
    # pulses from 10 - 1 = 9 s on (144 at 9.0 s, the last one at or before, .. 159)
    assert index.tolist() == list(range(144, 160))
    assert len(buf) == 16


def test_bad_pulses_are_rejected_and_nothing_is_buffered():
    buf = TachBuffer()
    buf.push(*message(0))
    with pytest.raises(ValueError, match='strictly increasing'):
        buf.push(4, 0.25, 0.5, [0.3, 0.3])
    with pytest.raises(ValueError, match='finite'):
        buf.push(4, 0.25, 0.5, [float('nan')])
    with pytest.raises(ValueError, match='empty'):
        buf.push(4, 0.5, 0.25, [])
    assert len(buf) == 4 and buf.next_index == 4
    assert buf.push(*message(1)) == ''                    # and the next good one is taken
    assert len(buf) == 8


def test_a_shaft_with_fewer_than_two_pulses_is_left_out():
    tach = TachBuffers()
    tach.push('input', *message(0))
    tach.push('output', 0, 0.0, 0.25, [0.1])
    assert list(tach.for_window(0.0, 0.25)) == ['input']


def test_a_window_waits_for_lagging_pulses_but_not_for_a_stopped_tachometer():
    tach = TachBuffers()
    assert tach.lagging(1.0, since_s=0.0)         # no pulses yet: wait ...
    assert not tach.lagging(TACH_MAX_LAG_S, since_s=0.0)   # ... at most TACH_MAX_LAG_S
    for k in range(4):                            # both shafts cover [0, 1.0)
        tach.push('input', *message(k))
        tach.push('output', *message(k))
    assert not tach.lagging(1.0, 0.0)                  # blocks up to 1.0 s: covered
    assert tach.lagging(1.25, 0.0)                     # blocks 0.25 s ahead: wait
    tach.push('input', *message(4))
    assert tach.lagging(1.25, 0.0)                     # the output shaft still lags
    tach.push('output', *message(4))
    assert not tach.lagging(1.25, 0.0)
    assert tach.lagging(1.25 + TACH_MAX_LAG_S - 0.01, 0.0)
    assert not tach.lagging(1.25 + TACH_MAX_LAG_S, 0.0)  # stopped (or that far behind): go on


def test_a_window_over_lost_pulses_leaves_that_shaft_to_its_encoder():
    """Pulses lost inside a window: the shaft is left out (windows never straddle a gap)."""
    tach = TachBuffers()
    for k in range(8):                                    # 2 s: pulses 0 .. 31
        tach.push('input', *message(k))
        if k != 2:                                        # output: message 2 (8 .. 11) lost
            tach.push('output', *message(k))
    # [0.4, 0.9] holds the output's lost pulses 8 .. 11 (0.5 .. 0.6875 s): input only
    assert list(tach.for_window(0.4, 0.9)) == ['input']
    # a window after the gap, bracketed by pulses 16 .. 24 of both shafts: both
    out = tach.for_window(1.0, 1.5)
    assert sorted(out) == ['input', 'output']
    assert out['output'][1].tolist() == list(range(16, 25))


def _rig_stream(windows, tach, k, *, fs_hz=75_000.0, n=750, f_rev_hz=1000.0 / 60.0,
                phase_rev=0.37):
    """Block ``k`` of an exact 1000 rpm stream: encoder angle and its once-per-revolution pulses.

    Pulse ``j`` at ``(j + phase_rev) / f_rev_hz`` s (the pulse is off the encoder's zero), and
    the message of block ``k`` holds the pulses inside the block's interval.
    """
    idx = np.arange(k * n, (k + 1) * n)
    theta = 2.0 * np.pi * f_rev_hz * idx / fs_hz
    t0, t1 = k * n / fs_hz, (k + 1) * n / fs_hz
    j = np.arange(int(np.ceil(t0 * f_rev_hz - phase_rev)), int(np.ceil(t1 * f_rev_hz - phase_rev)))
    windows.push('enc', k * n, t0, fs_hz, np.column_stack([theta, -theta]))
    tach.push('input', int(np.ceil(t0 * f_rev_hz - phase_rev)), t0, t1, (j + phase_rev) / f_rev_hz)


@pytest.mark.parametrize('limit', [True, False])
def test_a_window_order_tracked_on_the_pulses_lies_inside_them(limit):
    """A window ends at the newest pulse (``TachBuffers.window_end_limit``).

    So the tachometer angle (:func:`gear_analysis.dsp.order_tracking.angle_from_tach`) is
    defined at every sample (the stream's first window excepted: it starts a sample before
    the first pulse ever, at 0.37 rev = 1665 samples). Without the limit a window ends on the
    newest block, up to one revolution after the newest pulse (the next has not happened yet):
    its last samples are outside the pulses, which cost the vibration source a revolution
    ("needs 8 complete revolutions, has 7"). At 1000 rpm and 10 ms blocks, 6 blocks per
    revolution: most windows end after the newest pulse.
    """
    from gear_analysis.dsp.order_tracking import angle_from_tach
    from gear_analysis.stream import LiveWindows

    windows = LiveWindows({'enc': ('theta_1', 'theta_2')}, window_revolutions=8,
                          hop_revolutions=1.0)
    windows.operating_point(0.0, 20.0, -104.7)
    tach = TachBuffers(('input',))
    outside, n_windows = [], 0
    for k in range(400):                                  # 4 s, 66.7 revolutions
        _rig_stream(windows, tach, k)
        end_limit = tach.window_end_limit(windows.latest_stamp_s) if limit else None
        w = windows.next_window(end_limit)
        if w is None:
            continue
        n_windows += 1
        t = w.start_stamp_s + np.arange(w.end - w.first) / w.fs_hz
        times, index = tach.for_window(w.start_stamp_s, w.end_stamp_s)['input']
        valid = angle_from_tach(t, times, index)[1]
        if times[0] <= t[0]:                              # not the stream's first window
            outside.append(int(np.count_nonzero(~valid)))
        tach.trim_before(w.start_stamp_s)
    # 66.7 revolutions, windows of 8 + 2 guard, hop 1: about 55 windows either way
    assert len(outside) >= 50 and len(outside) >= n_windows - 1
    if limit:
        assert outside == [0] * len(outside)
    else:
        assert sum(o > 0 for o in outside) > len(outside) // 2


def test_the_window_end_limit_is_the_slowest_shafts_newest_pulse_and_ignores_a_stopped_one():
    tach = TachBuffers()
    assert tach.window_end_limit(1.0) is None              # no pulses: no limit
    for k in range(4):                                     # both shafts: pulses 0 .. 15
        tach.push('input', *message(k))
        tach.push('output', *message(k))
    assert tach.window_end_limit(1.0) == 15 / F_REV_HZ
    tach.push('input', *message(4))                        # input to pulse 19
    assert tach.window_end_limit(1.25) == 15 / F_REV_HZ    # the output shaft's newest
    # the output's newest pulse (0.9375 s) more than TACH_MAX_LAG_S + 2 intervals behind: stopped
    late = 15 / F_REV_HZ + TACH_MAX_LAG_S + 2 / F_REV_HZ + 0.01
    assert tach.window_end_limit(late) == 19 / F_REV_HZ
