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
