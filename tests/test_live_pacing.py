"""The simulator's pacing and publication ledger (:mod:`gear_sim.ros.pacing`), without ROS.

A fake clock makes every wall time exact, so each expected value is arithmetic on the inputs.
"""
from __future__ import annotations

import math
import sys

import pytest

from gear_sim.ros import pacing
from gear_sim.ros.pacing import MAX_LAG_S, Pacer, PublishLedger


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_pacing_module_needs_no_rclpy():
    import gear_sim.ros.pacing as pacing

    assert 'rclpy' not in pacing.__dict__
    assert 'gear_sim.ros.pacing' in sys.modules


def test_schedule_at_a_real_time_factor_and_overruns():
    clock = FakeClock()
    pacer = Pacer(clock)
    pacer.rebase(0.0)
    # rtf 2: the block ending at 0.01 s simulated is due 0.005 s after the rebase
    assert pacer.wait_s(0.01, 0.01, 2.0) == pytest.approx(0.005, abs=1e-12)
    clock.t += 0.005
    pacer.published(0.01)
    # late by 0.004 s (< one block period / rtf = 0.005 s): no overrun, no wait
    clock.t += 0.009
    assert pacer.wait_s(0.02, 0.01, 2.0) == 0.0 and pacer.overruns == 0
    # late by more than a period: an overrun; by more than MAX_LAG_S: the schedule restarts
    clock.t += 0.1
    assert pacer.wait_s(0.03, 0.01, 2.0) == 0.0 and pacer.overruns == 1
    clock.t += MAX_LAG_S + 0.1
    assert pacer.wait_s(0.04, 0.01, 2.0) == 0.0
    assert pacer.overruns == 2 and pacer.restarts == 1
    # after the restart the next block is due one block period / rtf later (no burst)
    assert pacer.wait_s(0.05, 0.01, 2.0) == pytest.approx(0.005, abs=1e-12)
    assert pacer.wait_s(0.05, 0.01, 0.0) == 0.0     # as fast as possible


def test_achieved_real_time_factor_over_the_window():
    clock = FakeClock()
    pacer = Pacer(clock)
    pacer.rebase(0.0)
    for k in range(1, 401):         # 10 ms simulated every 20 ms wall: rtf 0.5
        clock.t += 0.02
        pacer.published(0.01 * k)
    assert pacer.achieved_rtf == pytest.approx(0.5, rel=1e-9)


def test_ledger_retries_until_published_and_counts_the_wait():
    clock = FakeClock()
    ledger = PublishLedger()
    failures = iter([True, True, True, False])

    def attempt():
        if next(failures):
            raise RuntimeError('cannot publish data')

    def wait(s):
        clock.t += s

    assert ledger.publish('/t', attempt, stopping=lambda: False, wait=wait, clock=clock,
                          retry_wait_s=0.01)
    assert ledger.published['/t'] == 1 and ledger.retries == 3
    assert ledger.blocked_s == pytest.approx(0.03, abs=1e-12)   # three waits of 10 ms
    assert ledger.unpublished_at_stop == 0


def test_ledger_never_reports_a_failed_publish_as_done():
    ledger = PublishLedger()

    def attempt():
        raise RuntimeError('cannot publish data')

    stop = iter([False, False, True])
    assert not ledger.publish('/t', attempt, stopping=lambda: next(stop), wait=lambda s: None)
    assert ledger.published['/t'] == 0
    assert ledger.unpublished_at_stop == 1 and ledger.retries == 2


def test_a_topic_published_last_is_judged_by_its_own_readers_at_the_stop():
    """The stop's acknowledgement wait against readers that take their time.

    ``pacing.unacknowledged``: the recorder drains the block topics for the whole 10 s budget
    (real_time_factor 0); ``/clock`` and the ground truth, acknowledged already, must not be
    reported (before, they were: no budget left, no look), and a topic whose reader never
    acknowledges must be.
    """
    now = [0.0]
    acked_at = {'/gear_rig/encoders': 7.0, '/gear_rig/bearing_forces': 10.0,
                '/clock': 0.0, '/gear_rig/ground_truth': 0.0, '/gear_rig/never': math.inf}
    waits = {}

    def acked(topic, wait_s):
        waits[topic] = wait_s
        done = acked_at[topic] <= now[0] + wait_s
        now[0] = max(now[0], acked_at[topic]) if done else now[0] + wait_s
        return done

    topics = list(acked_at)
    assert pacing.unacknowledged(topics, acked, 10.0, clock=lambda: now[0]) == ['/gear_rig/never']
    assert waits['/gear_rig/encoders'] == 10.0      # the whole budget, then the 3 s left
    assert waits['/gear_rig/bearing_forces'] == 3.0
    assert waits['/clock'] == pacing.MIN_ACK_WAIT_S     # budget spent: the minimum wait


def test_the_stop_reports_every_topic_a_reader_never_acknowledged():
    now = [0.0]

    def acked(topic, wait_s):
        now[0] += wait_s
        return topic == '/clock'

    assert pacing.unacknowledged(['/a', '/clock', '/b'], acked, 1.0,
                                 clock=lambda: now[0]) == ['/a', '/b']
    assert now[0] == 1.0 + 2 * pacing.MIN_ACK_WAIT_S
