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

    def summary(self) -> str:
        """One line: messages per topic, back-pressure time and retries, unpublished at stop."""
        counts = ', '.join(f'{t}={n}' for t, n in sorted(self.published.items()))
        return (f'published: {counts}; back-pressure {self.blocked_s:.3f} s over '
                f'{self.retries} retries; unpublished at stop {self.unpublished_at_stop}')


def stream_status(state: str, state_message: str, *, rtf: float, pacer: Pacer,
                  ledger: PublishLedger, sim_time_s: float, samples_published: int,
                  compute_s: tuple[float, float], matched: dict, torque_n_m: float,
                  speed_rad_s: float, clock_topic: str) -> tuple[str, str, dict]:
    """Level (``'OK'``, ``'WARN'``, ``'ERROR'``), message and key-values of the ``stream`` status.

    ERROR when diverged or halted by an error; WARN when running at under 0.9 of a requested
    real-time factor ``rtf`` > 0. ``matched``: ``{topic: readers matched}`` of every stream
    writer; ``compute_s``: (last, max) compute time per block [s]; ``clock_topic``: the
    ledger's name of the clock writer (its count is the blocks published).
    """
    achieved = pacer.achieved_rtf if state == 'running' else 0.0
    level, message = 'OK', state
    if state in ('diverged', 'error'):
        level, message = 'ERROR', f'{state}: {state_message}'
    elif state == 'running' and rtf > 0 and achieved < 0.9 * rtf:
        level = 'WARN'
        message = f'running behind: real-time factor {achieved:.3g} of {rtf:g} requested'
    kv = {'state': state, 'sim_time_s': f'{sim_time_s:.6f}',
          'real_time_factor_target': f'{rtf:g}', 'real_time_factor_achieved': f'{achieved:.4g}',
          'overruns': pacer.overruns, 'schedule_restarts': pacer.restarts,
          'back_pressure_s': f'{ledger.blocked_s:.3f}', 'publish_retries': ledger.retries,
          'dropped_messages': ledger.unpublished_at_stop,
          'blocks_published': ledger.published[clock_topic],
          'samples_published': samples_published,
          'compute_time_last_block_s': f'{compute_s[0]:.6f}',
          'compute_time_max_block_s': f'{compute_s[1]:.6f}',
          **{f'published:{t}': ledger.published[t] for t in matched},
          **{f'matched:{t}': n for t, n in matched.items()},
          'torque_n_m': f'{torque_n_m:g}', 'speed_rad_s': f'{speed_rad_s:g}'}
    return level, message, kv


#: of the simulator's stop budget, the part kept for the readers' acknowledgements [s]; the rest
#: is the block in flight's to finish its publishes (a refused one is retried as while running).
#: Before, the stop gave up at once and a recorder still draining at real_time_factor 0 lost the
#: block's last ``/clock`` tick (10-min soak, 2026-12-16; ``tests/test_live_stop.py``).
STOP_ACK_RESERVE_S = 2.0
#: the shortest wait given to each publisher at the stop, even once the shared budget is spent [s]
MIN_ACK_WAIT_S = 0.5


def unacknowledged(topics, acked, budget_s: float, clock=time.monotonic,
                   min_wait_s: float = MIN_ACK_WAIT_S) -> list[str]:
    """The topics whose last samples some reader has still not acknowledged at the stop.

    ``acked(topic, wait_s)`` waits up to ``wait_s`` wall seconds for every reliable reader of
    ``topic`` to acknowledge what was published (``Publisher.wait_for_all_acked``) and says
    whether they did. The topics share ``budget_s``; each still gets ``min_wait_s`` once the budget
    is spent, so a topic published last is judged by its own readers, not by the time the topics
    before it took (a recorder draining the block topics at real_time_factor 0 used the whole
    budget, and ``/clock`` and the ground truth were then reported unacknowledged without a
    look).
    """
    t_end = clock() + budget_s
    out = []
    for topic in topics:
        if not acked(topic, max(min_wait_s, t_end - clock())):
            out.append(topic)
    return out
