"""The simulator's pacing and publication accounting: plain Python, no rclpy (tested without DDS).

:class:`Pacer` schedules blocks on simulated time: at ``real_time_factor`` ``r > 0`` the block
that ends at simulated time ``t`` goes out at wall time ``wall0 + (t - sim0) / r``; at ``r = 0``
as soon as it is computed. A block that is late by more than one block period is an overrun; a
lag over :data:`MAX_LAG_S` restarts the schedule (no burst to catch up: a reader would see a
stream at many times the asked-for rate). Achieved real-time factor: simulated over wall time
across the last :data:`RATE_WINDOW_S` of wall time.

:class:`PublishLedger` counts, per topic, what was published, and the time spent waiting for the
middleware to accept a message (back-pressure from a lossless reader: the simulator retries the
same message, it never drops it).
"""
from __future__ import annotations

import collections
import time
from dataclasses import dataclass, field

#: a schedule this far behind is restarted instead of caught up [s] (wall)
MAX_LAG_S = 0.5
#: wall time over which the achieved real-time factor is measured [s]
RATE_WINDOW_S = 2.0


class Pacer:
    """Wall-clock schedule of simulated time; see the module docstring.

    Parameters
    ----------
    clock : callable
        Monotonic wall clock [s] (injectable for tests).
    """

    def __init__(self, clock=time.monotonic) -> None:
        self._clock = clock
        self._wall0 = 0.0
        self._sim0 = 0.0
        self._rate: collections.deque = collections.deque()
        self.overruns = 0
        self.restarts = 0

    def rebase(self, sim_s: float) -> None:
        """Restart the schedule at simulated time ``sim_s`` now (start, resume, new rate)."""
        self._wall0 = self._clock()
        self._sim0 = float(sim_s)
        self._rate.clear()

    def wait_s(self, block_end_sim_s: float, block_period_s: float, rtf: float) -> float:
        """Wall seconds to wait before publishing the block that ends at ``block_end_sim_s``.

        Counts an overrun when the block is later than one block period (wall) and restarts the
        schedule when it is more than :data:`MAX_LAG_S` late.
        """
        if rtf <= 0.0:
            return 0.0
        due = self._wall0 + (block_end_sim_s - self._sim0) / rtf
        now = self._clock()
        if now < due:
            return due - now
        late = now - due
        if late > block_period_s / rtf:
            self.overruns += 1
        if late > MAX_LAG_S:
            self.restarts += 1
            self._wall0, self._sim0 = now, float(block_end_sim_s)
        return 0.0

    def published(self, sim_s: float) -> None:
        """Note that the stream reached simulated time ``sim_s`` [s] now."""
        now = self._clock()
        self._rate.append((now, float(sim_s)))
        while len(self._rate) > 2 and now - self._rate[0][0] > RATE_WINDOW_S:
            self._rate.popleft()

    @property
    def achieved_rtf(self) -> float:
        """Simulated over wall time across the last :data:`RATE_WINDOW_S` [1] (0 if unknown)."""
        if len(self._rate) < 2:
            return 0.0
        (w0, s0), (w1, s1) = self._rate[0], self._rate[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0


@dataclass
class PublishLedger:
    """Per-topic publication counts and back-pressure time [s]."""

    published: dict = field(default_factory=collections.Counter)
    retries: int = 0
    blocked_s: float = 0.0
    unpublished_at_stop: int = 0

    def publish(self, topic: str, attempt, *, stopping, wait, clock=time.monotonic,
                retry_wait_s: float = 0.01) -> bool:
        """Call ``attempt()`` until it returns without an exception; count it under ``topic``.

        ``attempt`` raises when the middleware refuses the message (a keep-all history full of
        samples a lossless reader has not acknowledged): the same message is tried again after
        ``wait(retry_wait_s)``, for as long as it takes, and the time is counted as
        back-pressure. Gives up only when ``stopping()`` is true (the node is shutting down);
        that message is counted in :attr:`unpublished_at_stop` and False is returned.
        """
        t0 = None
        while True:
            try:
                attempt()
            except Exception:   # noqa: BLE001 - rclpy raises RCLError (not exported)
                if stopping():
                    self.unpublished_at_stop += 1
                    if t0 is not None:
                        self.blocked_s += clock() - t0
                    return False
                if t0 is None:
                    t0 = clock()
                self.retries += 1
                wait(retry_wait_s)
                continue
            if t0 is not None:
                self.blocked_s += clock() - t0
            self.published[topic] += 1
            return True
