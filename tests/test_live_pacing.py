"""The simulator's pacing and publication ledger (:mod:`gear_sim.ros.pacing`), without ROS.

A fake clock makes every wall time exact, so each expected value is arithmetic on the inputs.
"""
from __future__ import annotations

import sys

import pytest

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
