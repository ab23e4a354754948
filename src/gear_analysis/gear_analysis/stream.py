"""Live window scheduling and buffering: the stream core of the analyser node (no rclpy).

The node hands every received block to :meth:`LiveWindows.push` and asks
:meth:`LiveWindows.next_window` for work; this module decides what to keep, when a window is due
and which one. The policy (docs: "Flow control"):

* **Never across a discontinuity.** Each topic's ``first_sample_index`` must continue where its
  last block ended. A forward jump is a gap (samples lost), a backward jump a restart of the stream
  (simulator reset), a new sample rate a new stream: the topic's buffer starts afresh, so a window
  (the intersection of the topics' buffers) never straddles one.
* **The newest complete window, never a queue.** A window is due when the buffers hold
  ``window_revolutions`` complete input-shaft revolutions (plus a guard for the pipeline's
  anti-alias margin) and at least ``hop_revolutions`` new revolutions since the last window.
  :meth:`~LiveWindows.next_window` returns the window ending at the newest sample; every hop that
  passed while the analysis was busy is counted in :attr:`LiveWindows.windows_skipped`, not
  analysed later. So a slow analysis costs verdicts, never memory or latency.
* **Bounded memory.** A buffer is a deque of the blocks' own arrays (only the needed columns);
  :meth:`TopicBuffer.trim_before` frees whole blocks, :meth:`TopicBuffer.take` copies a range out
  without merging the blocks, and each buffer holds at most what the next window needs
  (``span + hop + guard`` revolutions, and never more than ``max_buffer_s`` of stream).
* **Two windows, one schedule.** The LTE and the vibration source average different spans
  (``AnalysisSettings.window_revolutions``, ``vibration_window_revolutions``): a window is due on
  the shorter span that the node's sources need (``window_revolutions``, :func:`live_spans`) and
  carries up to the longer one (``span_revolutions``) of the newest samples; a source whose span
  the window does not hold yet (after a start or an operating-point change) gives no verdict
  and says why (:func:`sources_for_window`).
* **Operating-point changes in stream order.** A change (from the ground truth) takes effect
  when the data reach its stamp: a window due before it is still returned, then the window
  restarts ``settle_s`` after the change and :attr:`Window.epoch` increases (the node starts new
  NA4/NB4 ensembles: their reference is per operating condition).
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

import numpy as np

#: revolutions kept beyond the window: the pipeline keeps 1.5 revolutions of margin for its
#: anti-alias filter, plus half a revolution of slack for the cut [1]
GUARD_REVOLUTIONS = 2.0


def needed_columns(encoders: str, transmission_error: str, vibration: tuple,
                   accelerometers: str, accelerometer_channels: tuple = ()) -> dict:
    """``{topic: columns}`` the analyser buffers; an empty topic name: not used.

    The encoders (``theta_1``, ``theta_2``), the LTE (``lte``), the vibration ``(topic,
    channel)`` and the accelerometers (all of ``accelerometer_channels``, first and in that
    order: the order of the clip bits); a topic named twice is buffered once with the union of
    its columns.
    """
    topics = {encoders: ('theta_1', 'theta_2')}

    def need(topic, *columns):
        have = topics.get(topic, ())
        topics[topic] = have + tuple(c for c in columns if c not in have)
    if transmission_error:
        need(transmission_error, 'lte')
    if vibration[0]:
        need(*vibration)
    if accelerometers:
        have = topics.get(accelerometers, ())
        topics[accelerometers] = tuple(accelerometer_channels) + tuple(
            c for c in have if c not in accelerometer_channels)
    return topics


@dataclass
class TopicBuffer:
    """Contiguous samples of the needed channels of one topic, as a deque of blocks.

    ``start`` is the stream index of the first buffered sample and ``end`` one past the last;
    ``start_stamp_s`` the time of sample ``start`` [s]; ``fs_hz`` the sample rate [Hz].
    """

    columns: tuple[str, ...]
    chunks: collections.deque = field(default_factory=collections.deque)
    start: int = -1
    end: int = -1
    start_stamp_s: float = 0.0
    fs_hz: float = 0.0
    gaps: int = 0
    samples_lost: int = 0
    restarts: int = 0
    samples_received: int = 0
    samples_discarded: int = 0
    #: samples of the stream before the first block this buffer got (published before the
    #: reader joined, or replaced in its keep-last queue before it took them)
    samples_before_first: int = 0

    @property
    def n_samples(self) -> int:
        """Samples held [1]."""
        return max(0, self.end - self.start) if self.chunks else 0

    @property
    def nbytes(self) -> int:
        """Bytes held by the buffered arrays [B]."""
        return sum(c.nbytes for c in self.chunks)

    def push(self, first: int, stamp_s: float, fs_hz: float, values: np.ndarray) -> str:
        """Append a block (``values``: samples x columns); returns '' or the discontinuity seen."""
        n = int(values.shape[0])
        if self.end < 0 and self.samples_received == 0:
            self.samples_before_first = max(0, int(first))
        self.samples_received += n
        event = ''
        if self.end >= 0 and first != self.end:
            if first > self.end:
                self.gaps += 1
                self.samples_lost += first - self.end
                event = f'gap: {first - self.end} samples lost before index {first}'
            else:
                self.restarts += 1
                event = f'restart: index {first} after {self.end}'
        elif self.end >= 0 and fs_hz != self.fs_hz:
            event = f'sample rate changed from {self.fs_hz:g} to {fs_hz:g} Hz'
        if event:
            self.samples_discarded += self.n_samples
            self.chunks.clear()
        if not self.chunks:
            self.start = first
            self.start_stamp_s = stamp_s
            self.fs_hz = fs_hz
        self.chunks.append(values)
        self.end = first + n
        return event

    def trim_before(self, index: int) -> None:
        """Free whole blocks that end at or before stream index ``index``."""
        while self.chunks and self.start + self.chunks[0].shape[0] <= index:
            n0 = self.chunks.popleft().shape[0]
            self.start += n0
            self.start_stamp_s += n0 / self.fs_hz
            self.samples_discarded += n0
        if not self.chunks:
            self.start = self.end

    def take(self, a: int, b: int) -> np.ndarray:
        """A copy of the samples of stream indices ``[a, b)`` (must lie inside the buffer).

        The blocks are left as they are, so :meth:`trim_before` can still free them one by one.
        """
        if not (self.start <= a <= b <= self.end):
            raise IndexError(f'[{a}, {b}) is not inside the buffer [{self.start}, {self.end})')
        parts = []
        pos = self.start
        for chunk in self.chunks:
            n = chunk.shape[0]
            lo, hi = max(a, pos), min(b, pos + n)
            if lo < hi:
                parts.append(chunk[lo - pos:hi - pos])
            pos += n
            if pos >= b:
                break
        if not parts:
            return np.empty((0, len(self.columns)))
        return np.concatenate(parts, axis=0)

    def column_at(self, index: int, column: int = 0) -> float:
        """The value of one column at stream index ``index`` (inside the buffer)."""
        pos = self.start
        for chunk in self.chunks:
            n = chunk.shape[0]
            if index < pos + n:
                return float(chunk[index - pos, column])
            pos += n
        raise IndexError(f'index {index} is not inside the buffer [{self.start}, {self.end})')


@dataclass(frozen=True)
class Window:
    """One window to analyse: the samples of every needed column over ``[first, end)``.

    Attributes
    ----------
    first, end : int
        Stream indices of the first sample and one past the last [1].
    fs_hz : float
        Sample rate [Hz].
    start_stamp_s : float
        Time of sample ``first`` [s].
    columns : dict
        ``{(topic, column): ndarray (n,)}``.
    epoch : int
        Operating-condition epoch (increases at each operating-point change or restart).
    output_torque_n_m, input_speed_rad_s : float
        Operating point of the window (from the ground truth; NaN before the first).
    skipped_before : int
        Windows that came due since the previous one and were not analysed [1].
    revolutions : float
        Input-shaft revolutions from the first sample to the last (NaN: not counted) [1];
        up to ``span_revolutions`` + :data:`GUARD_REVOLUTIONS`.
    """

    first: int
    end: int
    fs_hz: float
    start_stamp_s: float
    columns: dict
    epoch: int
    output_torque_n_m: float
    input_speed_rad_s: float
    skipped_before: int
    revolutions: float = math.nan

    @property
    def end_stamp_s(self) -> float:
        """Time just after the last sample [s]."""
        return self.start_stamp_s + (self.end - self.first) / self.fs_hz


@dataclass
class _Change:
    stamp_s: float
    torque: float
    speed: float
    text: str


class LiveWindows:
    """Buffers of the analysed topics and the window schedule; see the module docstring.

    Parameters
    ----------
    topics : dict
        ``{topic: columns}``; the first topic's first column is the input-shaft angle [rad]
        that counts revolutions.
    window_revolutions : int
        Complete input-shaft revolutions a window needs to be due [1].
    span_revolutions : int
        Most complete input-shaft revolutions a window carries (the longest span a source
        averages) [1]; 0 = ``window_revolutions``; at least ``window_revolutions``.
    hop_revolutions : float
        New revolutions between windows; 0 = ``window_revolutions`` [1].
    settle_s : float
        Stream time skipped after an operating-point change or a restart [s].
    max_buffer_s : float
        Most stream time a buffer holds, whatever the speed [s].
    """

    def __init__(self, topics: dict[str, tuple[str, ...]], *, window_revolutions: int,
                 span_revolutions: int = 0, hop_revolutions: float = 0.0,
                 settle_s: float = 0.1, max_buffer_s: float = 20.0) -> None:
        if window_revolutions < 1:
            raise ValueError(f'window_revolutions = {window_revolutions} must be >= 1')
        if span_revolutions and span_revolutions < window_revolutions:
            raise ValueError(f'span_revolutions = {span_revolutions} must be 0 or >= '
                             f'window_revolutions = {window_revolutions}')
        if not (hop_revolutions >= 0.0 and settle_s >= 0.0 and max_buffer_s > 0.0):
            raise ValueError('hop_revolutions and settle_s must be >= 0, max_buffer_s > 0')
        self.topics = {t: tuple(c) for t, c in topics.items()}
        self.buffers = {t: TopicBuffer(columns=c) for t, c in self.topics.items()}
        self._angle_topic = next(iter(self.topics))
        self.window_revolutions = int(window_revolutions)
        self.span_revolutions = int(span_revolutions) or self.window_revolutions
        self.hop_revolutions = float(hop_revolutions) or float(window_revolutions)
        self.settle_s = float(settle_s)
        self.max_buffer_s = float(max_buffer_s)
        self.known_operating_point = False
        self.output_torque_n_m = math.nan
        self.input_speed_rad_s = math.nan
        self.epoch = 0
        self.windows_due = 0
        self.windows_taken = 0
        self.windows_skipped = 0
        self.latest_stamp_s = 0.0
        self.last_window_end_s = 0.0
        self.last_event = ''
        #: '' or why the buffers cannot hold a window of ``span_revolutions`` at the present
        #: speed (``max_buffer_s`` too short): no window of that span comes then
        self.buffer_short = ''
        self._valid_from = 0
        self._last_end = -1
        self._pending: list[_Change] = []

    # -- input ---------------------------------------------------------------------------------

    def push(self, topic: str, first: int, stamp_s: float, fs_hz: float,
             values: np.ndarray) -> str:
        """Buffer a block of ``topic``; returns '' or the discontinuity it revealed."""
        buf = self.buffers[topic]
        event = buf.push(int(first), float(stamp_s), float(fs_hz), values)
        self.latest_stamp_s = max(self.latest_stamp_s, stamp_s + values.shape[0] / fs_hz)
        if event:
            self.last_event = f'{topic}: {event}; window restarted'
            if event.startswith('restart'):
                self._restart(int(first))
            else:
                self._last_end = -1
        self._bound_memory()
        return event

    def operating_point(self, stamp_s: float, output_torque_n_m: float,
                        input_speed_rad_s: float, text: str = '') -> None:
        """An operating point holding from stream time ``stamp_s`` [s] (ground truth)."""
        if not self.known_operating_point and not self._pending:
            # the first one: applies to everything buffered (it was latched before we came)
            self.known_operating_point = True
            self.output_torque_n_m = float(output_torque_n_m)
            self.input_speed_rad_s = float(input_speed_rad_s)
            return
        self._pending.append(_Change(float(stamp_s), float(output_torque_n_m),
                                     float(input_speed_rad_s), text))

    # -- schedule ------------------------------------------------------------------------------

    def _fs(self) -> float:
        return self.buffers[self._angle_topic].fs_hz

    def _restart(self, from_index: int) -> None:
        fs = self._fs()
        valid_from = from_index + (int(round(self.settle_s * fs)) if fs > 0 else 0)
        if valid_from == self._valid_from and self._last_end == -1:
            return   # the same restart seen on another topic
        self._valid_from = valid_from
        self._last_end = -1
        self.epoch += 1

    def common_range(self) -> tuple[int, int]:
        """``(a, b)``: stream indices every buffer holds (and past the settling time)."""
        if any(not b.chunks for b in self.buffers.values()):
            return 0, 0
        a = max([b.start for b in self.buffers.values()] + [self._valid_from])
        b = min(b.end for b in self.buffers.values())
        return a, max(a, b)

    def _revolutions(self, a: int, b: int) -> float:
        if b - a < 2:
            return 0.0
        buf = self.buffers[self._angle_topic]
        return abs(buf.column_at(b - 1) - buf.column_at(a)) / (2.0 * math.pi)

    def _apply_changes(self, b: int) -> int:
        """Apply the changes the data have reached; returns the end usable for a window."""
        buf = self.buffers[self._angle_topic]
        while self._pending and buf.fs_hz > 0 and buf.chunks:
            change = self._pending[0]
            idx = buf.start + int(round((change.stamp_s - buf.start_stamp_s) * buf.fs_hz))
            if idx > b:
                return b
            a = self.common_range()[0]
            if self._due(a, min(idx, b)):
                return min(idx, b)   # a window due before the change comes first
            self._pending.pop(0)
            self.output_torque_n_m, self.input_speed_rad_s = change.torque, change.speed
            self.known_operating_point = True
            self.last_event = change.text or (
                f'operating point changed to {change.torque:g} N m, {change.speed:.6g} rad/s: '
                'averages restarted')
            self._restart(max(idx, buf.start))
        return b

    def _due(self, a: int, b: int) -> bool:
        revs = self._revolutions(a, b)
        if revs < (self.window_revolutions + GUARD_REVOLUTIONS) * (1.0 - 1e-9):
            return False
        if self._last_end > b:
            return False
        if self._last_end >= a:
            # rounding: an angle difference of exactly hop revolutions may come out 1 ulp short
            return self._new_revolutions(a, b) >= self.hop_revolutions * (1.0 - 1e-9)
        return True

    def _new_revolutions(self, a: int, b: int) -> float:
        """Revolutions since the last sample of the previous window (inside ``[a, b)``)."""
        return self._revolutions(max(a, self._last_end - 1), b)

    def next_window(self, end_limit_s: float | None = None) -> Window | None:
        """The newest complete window, if one is due (copies its samples); else None.

        ``end_limit_s`` [s of stream]: the window's last sample is at or before it (the newest
        tachometer pulse, :meth:`TachBuffers.window_end_limit`: a window order-tracked on the
        pulses then has a pulse at each end, so all of its revolutions are inside them).
        """
        if not self.known_operating_point and not self._pending:
            return None
        a, b = self.common_range()
        enc = self.buffers[self._angle_topic]
        if end_limit_s is not None and enc.fs_hz > 0 and b > a:
            # last sample index at or before the limit; a sample on the pulse to within 1e-6 of
            # a sample period is left out (its time, computed elsewhere, may round after it)
            last = enc.start + math.floor((end_limit_s - enc.start_stamp_s) * enc.fs_hz - 1e-6)
            b = min(b, last + 1)
        if b - a < 16:
            return None
        b = self._apply_changes(b)
        a = self.common_range()[0]
        if b - a < 16 or not self._due(a, b):
            return None
        revs = self._revolutions(a, b)
        rev_samples = (b - a) / revs
        skipped = 0
        if self._last_end > 0:
            # revolutions since the previous window; the part already trimmed away (a busy
            # analysis) at the present speed
            samples_per_rev = (b - 1 - a) / revs   # revs spans samples a .. b - 1
            new = self._new_revolutions(a, b) + max(0, a - (self._last_end - 1)) / samples_per_rev
            skipped = max(0, int(math.floor(new / self.hop_revolutions * (1.0 + 1e-9))) - 1)
        start = max(a, b - int(math.ceil((self.span_revolutions + GUARD_REVOLUTIONS)
                                         * rev_samples)))
        cols = {}
        for topic, buf in self.buffers.items():
            block = buf.take(start, b)
            for j, name in enumerate(buf.columns):
                cols[(topic, name)] = np.ascontiguousarray(block[:, j])
        window = Window(first=start, end=b, fs_hz=enc.fs_hz,
                        start_stamp_s=enc.start_stamp_s + (start - enc.start) / enc.fs_hz,
                        columns=cols, epoch=self.epoch, output_torque_n_m=self.output_torque_n_m,
                        input_speed_rad_s=self.input_speed_rad_s, skipped_before=skipped,
                        revolutions=self._revolutions(start, b))
        self.windows_due += 1 + skipped
        self.windows_taken += 1
        self.windows_skipped += skipped
        self._last_end = b
        self.last_window_end_s = window.end_stamp_s
        self._bound_memory()
        return window

    def _bound_memory(self) -> None:
        """Keep what the next window needs: span + hop + guard revolutions, <= max_buffer_s."""
        enc = self.buffers[self._angle_topic]
        if not enc.chunks or enc.fs_hz <= 0:
            return
        b = enc.end
        keep = int(self.max_buffer_s * enc.fs_hz)
        revs = self._revolutions(enc.start, b)
        if revs > 0:
            need = self.span_revolutions + self.hop_revolutions + GUARD_REVOLUTIONS + 1.0
            need_samples = int(math.ceil(need * enc.n_samples / revs))
            span_s = (self.span_revolutions + GUARD_REVOLUTIONS) * enc.n_samples / revs / enc.fs_hz
            self.buffer_short = (
                f'buffer_max_s = {self.max_buffer_s:g} s holds '
                f'{self.max_buffer_s / span_s * (self.span_revolutions + GUARD_REVOLUTIONS):.1f} '
                f'revolutions at the present speed, a window of {self.span_revolutions} needs '
                f'{span_s:.2f} s: raise buffer_max_s' if span_s > self.max_buffer_s
                and enc.n_samples > 16 else '')
            keep = min(keep, need_samples)
        cut = b - keep
        if self._pending:   # keep what a pending change still has to be located in
            cut = min(cut, enc.start + int((self._pending[0].stamp_s - enc.start_stamp_s)
                                           * enc.fs_hz) - keep)
        if cut > enc.start:
            for buf in self.buffers.values():
                buf.trim_before(cut)

    # -- report --------------------------------------------------------------------------------

    @property
    def backlog_s(self) -> float:
        """Stream time received but not yet covered by a window [s] (0 before any sample)."""
        if self.last_window_end_s <= 0.0:
            return 0.0
        return max(0.0, self.latest_stamp_s - self.last_window_end_s)

    def stats(self) -> dict[str, float | int]:
        """Counters for /diagnostics (gaps and restarts: the topic that saw the most)."""
        bufs = self.buffers.values()
        return {
            'samples_received': min(b.samples_received for b in bufs),
            # received or known lost (a gap, or before the first block): what the lossy reader
            # has accounted for of the stream; a drain waits for this, not for the received
            # samples, which stay short of the published ones for ever after a loss
            'samples_accounted': min(b.samples_received + b.samples_lost
                                     + b.samples_before_first for b in bufs),
            'gaps': max(b.gaps for b in bufs),
            'samples_lost': max(b.samples_lost for b in bufs),
            'restarts': max(b.restarts for b in bufs),
            'windows_due': self.windows_due,
            'windows_analysed': self.windows_taken,
            'windows_skipped': self.windows_skipped,
            'buffered_samples_max': max(b.n_samples for b in bufs),
            'buffer_short': self.buffer_short,
            'buffered_bytes': sum(b.nbytes for b in bufs),
            'backlog_s': self.backlog_s,
            'latest_sample_time_s': self.latest_stamp_s,
        }


#: how far short of ``span + guard`` revolutions a full-span window may count (its first
#: sample is cut on a whole sample, and the count runs from the first sample to the last; the
#: guard keeps half a revolution of slack beyond the pipeline's margin) [1]
SPAN_TOLERANCE_REVOLUTIONS = 0.05


def live_spans(source: str, settings) -> tuple[int, int]:
    """``(window_revolutions, span_revolutions)`` of :class:`LiveWindows` for ``source``.

    A window is due when the shortest span of the sources run holds (the LTE's
    ``settings.window_revolutions`` for ``lte`` and ``auto``, the vibration's
    ``settings.vibration_window_revolutions`` for ``vibration``) and carries the longest.
    """
    spans = {'lte': (settings.window_revolutions,),
             'vibration': (settings.vibration_window_revolutions,),
             'auto': (settings.window_revolutions, settings.vibration_window_revolutions)}
    if source not in spans:
        raise ValueError(f'source must be one of {", ".join(spans)}, got {source!r}')
    return min(spans[source]), max(spans[source])


def sources_for_window(source: str, revolutions: float, settings) -> tuple[str, dict]:
    """The ``diagnose`` source a window of ``revolutions`` [1] feeds, and the ones it cannot.

    Returns ``(source, {source: why})``. With ``auto``, a window that does not hold the
    vibration source's span plus the :data:`GUARD_REVOLUTIONS` (to within
    :data:`SPAN_TOLERANCE_REVOLUTIONS`) runs the LTE source alone: the
    vibration verdict waits until ``vibration_window_revolutions`` revolutions have been seen
    since the start or the last operating-point change. A single source is scheduled on its own
    span (:func:`live_spans`), so its windows always hold it.
    """
    w = settings.vibration_window_revolutions
    if source == 'auto' and not revolutions >= w + GUARD_REVOLUTIONS - SPAN_TOLERANCE_REVOLUTIONS:
        have = max(0.0, revolutions - GUARD_REVOLUTIONS)
        return 'lte', {'vibration': (
            f'waiting for {w} revolutions since the start or the last operating-point change '
            f'(vibration_window_revolutions), {have:.1f} so far')}
    return source, {}


def diagnose_window(signals, geometry, *, source: str, revolutions: float, settings,
                    ensembles=None):
    """``sources.diagnose`` of a live window of ``revolutions`` [1] (:func:`sources_for_window`).

    A source that waits for its span is listed in the result's ``errors`` with the reason; when
    the sources run give no verdict either, the :class:`~gear_analysis.errors.AnalysisError`
    raised names both.
    """
    from gear_analysis.diagnosis.sources import SourceDiagnoses, diagnose
    from gear_analysis.errors import AnalysisError

    run, waiting = sources_for_window(source, revolutions, settings)
    try:
        result = diagnose(signals, geometry, source=run, settings=settings, ensembles=ensembles)
    except AnalysisError as exc:
        if not waiting:
            raise
        raise AnalysisError(f'{exc}' + ''.join(f'; {src}: {why}' for src, why in
                                                waiting.items())) from exc
    if waiting:
        result = SourceDiagnoses(by_source=result.by_source, errors={**waiting, **result.errors})
    return result


# -- tachometer pulses ---------------------------------------------------------------------------

#: longest a window waits for the tachometer pulses of its interval [s of stream]: the pulses
#: come on their own topics and an executor may take a burst of blocks first (measured: about
#: 1 s behind in a burst of 100 blocks); more than the 2 s a lossy reader holds
#: (gear_rig.contract.qos.ANALYZER_DEPTH blocks: 2 s of 10 ms blocks, 6 s of the default 30 ms)
#: would wait for pulses already lost
TACH_MAX_LAG_S = 2.0


class TachBuffer:
    """Once-per-revolution pulses of one shaft (``gear_msgs/TachPulses`` messages), bounded.

    :meth:`push` takes one message's fields. A message must continue the previous one: its
    ``first_pulse_index`` where the previous pulses ended and its interval where the previous
    one ended. Otherwise a forward index jump is a gap (the pulses are kept: the pulse index is
    the revolution number, so the order tracking interpolates over missing pulses as over
    the others, :func:`gear_analysis.dsp.order_tracking.angle_from_tach`), and a step back (of
    the index or of the interval: a simulator reset) a restart that empties the buffer.
    :meth:`pulses` returns the pulses around a window; :meth:`trim_before` frees old ones.
    """

    def __init__(self, max_buffer_s: float = 20.0) -> None:
        self.max_buffer_s = float(max_buffer_s)
        self._times: collections.deque = collections.deque()
        self._index: collections.deque = collections.deque()
        self.next_index = -1
        self.interval_end_s = -math.inf
        self.gaps = 0
        self.pulses_lost = 0
        self.restarts = 0
        self.pulses_received = 0
        self.messages = 0

    def __len__(self) -> int:
        return len(self._times)

    def push(self, first_pulse_index: int, interval_start_s: float, interval_end_s: float,
             pulse_times_s) -> str:
        """Buffer one message; returns '' or the discontinuity it revealed.

        Raises
        ------
        ValueError
            Non-finite or not strictly increasing pulse times, or an empty or reversed interval
            (nothing is buffered then).
        """
        times = np.asarray(pulse_times_s, dtype=np.float64).reshape(-1)
        first = int(first_pulse_index)
        t0, t1 = float(interval_start_s), float(interval_end_s)
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
            raise ValueError(f'interval [{t0!r}, {t1!r}) is empty or not finite')
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0.0):
            raise ValueError('pulse times must be finite and strictly increasing')
        # the interval may be rounded: a step back of more than a microsecond is a restart
        restart = self.next_index >= 0 and (first < self.next_index
                                            or t0 < self.interval_end_s - 1e-6)
        if not restart and self._times and times.size and times[0] <= self._times[-1]:
            raise ValueError(f'pulse time {times[0]!r} s is not after the previous '
                             f'{self._times[-1]!r} s')
        event = ''
        if restart:
            self.restarts += 1
            event = f'restart: pulse index {first} after {self.next_index}'
            self._times.clear()
            self._index.clear()
        elif self.next_index >= 0 and first > self.next_index:
            self.gaps += 1
            self.pulses_lost += first - self.next_index
            event = f'gap: {first - self.next_index} pulses lost before index {first}'
        self._times.extend(times.tolist())
        self._index.extend(range(first, first + times.size))
        self.next_index = first + times.size
        self.interval_end_s = t1
        self.pulses_received += int(times.size)
        self.messages += 1
        self.trim_before(t1 - self.max_buffer_s)
        return event

    def trim_before(self, t_s: float) -> None:
        """Free the pulses before ``t_s`` [s], keeping the last one at or before it (an edge)."""
        while len(self._times) >= 2 and self._times[1] <= t_s:
            self._times.popleft()
            self._index.popleft()

    def pulses(self, t_start_s: float, t_end_s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(pulse_times_s, pulse_index)`` covering ``[t_start_s, t_end_s]``.

        Every pulse inside, plus the last one at or before the start and the first one at or
        after the end (when buffered): the angle is then defined over the whole window.
        """
        times = np.fromiter(self._times, dtype=np.float64, count=len(self._times))
        index = np.fromiter(self._index, dtype=np.int64, count=len(self._index))
        a = max(0, int(np.searchsorted(times, t_start_s, side='right')) - 1)
        b = min(times.size, int(np.searchsorted(times, t_end_s, side='left')) + 1)
        return times[a:b].copy(), index[a:b].copy()


class TachBuffers:
    """:class:`TachBuffer` per shaft (``'input'``, ``'output'``) and the window's pulses."""

    def __init__(self, shafts=('input', 'output'), max_buffer_s: float = 20.0) -> None:
        self.buffers = {s: TachBuffer(max_buffer_s) for s in shafts}

    def push(self, shaft: str, first_pulse_index: int, interval_start_s: float,
             interval_end_s: float, pulse_times_s) -> str:
        """Buffer one message of ``shaft`` (KeyError for an unknown shaft)."""
        return self.buffers[shaft].push(first_pulse_index, interval_start_s, interval_end_s,
                                        pulse_times_s)

    def for_window(self, t_start_s: float, t_end_s: float) -> dict:
        """``{shaft: (pulse_times_s, pulse_index)}`` for the window (shafts with >= 2 pulses).

        The form of :attr:`gear_analysis.diagnosis.pipeline.RigSignals.tach`; a shaft with fewer
        pulses, or with pulses lost inside the window (a step of the pulse index other than 1),
        is left out: the vibration source then tracks that shaft's encoder. A window never
        straddles a tachometer gap, as it never straddles a block gap: an angle interpolated
        over lost revolutions carries the speed changes of those revolutions as a phase error
        that the demodulation would read as a tooth-to-tooth modulation (an index error seen
        on a run-out rig whose analyser had lost three pulses, 2026-12-16).
        """
        out = {}
        for shaft, buf in self.buffers.items():
            times, index = buf.pulses(t_start_s, t_end_s)
            if times.size >= 2 and np.all(np.diff(index) == 1):
                out[shaft] = (times, index)
        return out

    def window_end_limit(self, latest_s: float,
                         max_lag_s: float = TACH_MAX_LAG_S) -> float | None:
        """The end of the newest window the pulses cover at both ends [s], or None (no limit).

        The newest pulse of the slowest shaft: the pulse after a window's end must have come,
        or the tachometer angle stops at the last pulse before it and the window loses up to
        one revolution at its newest end (then with the order-tracking filter's edge guard,
        :func:`gear_analysis.dsp.tsa.tsa`, 7 of the 8 complete revolutions asked for: the
        windows without a vibration verdict of 2026-12-16). A shaft with fewer than two pulses,
        or whose newest pulse is more than ``max_lag_s`` plus two pulse intervals before
        ``latest_s`` (stopped, or standing still), sets no limit: that shaft is tracked on its
        encoder (:meth:`for_window`).
        """
        limit = None
        for buf in self.buffers.values():
            if len(buf) < 2:
                continue
            newest, interval = buf._times[-1], buf._times[-1] - buf._times[-2]
            if newest < latest_s - max_lag_s - 2.0 * interval:
                continue
            limit = newest if limit is None else min(limit, newest)
        return limit

    def lagging(self, latest_s: float, since_s: float,
                max_lag_s: float = TACH_MAX_LAG_S) -> bool:
        """Whether a window ending at ``latest_s`` [s] should wait for the tachometers.

        The pulses travel on their own topics and may arrive after the blocks of the same
        interval; a window taken before they did would lack its last pulses. True while a
        shaft covers less than ``latest_s`` (one that sent nothing yet: from ``since_s``, the
        first block's stamp) and lags it by less than ``max_lag_s`` (a tachometer that stopped,
        or never started, does not hold the analysis back longer).
        """
        for b in self.buffers.values():
            end = b.interval_end_s if b.messages else since_s
            if end < latest_s - 1e-9 and latest_s - end < max_lag_s:
                return True
        return False

    def trim_before(self, t_s: float) -> None:
        """Free every shaft's pulses before ``t_s`` [s] (one kept before it)."""
        for buf in self.buffers.values():
            buf.trim_before(t_s)

    def stats(self) -> dict:
        """Counters for /diagnostics."""
        return {'tach_pulses_received': sum(b.pulses_received for b in self.buffers.values()),
                'tach_gaps': sum(b.gaps for b in self.buffers.values()),
                'tach_pulses_lost': sum(b.pulses_lost for b in self.buffers.values()),
                'tach_restarts': sum(b.restarts for b in self.buffers.values()),
                'tach_pulses_buffered': sum(len(b) for b in self.buffers.values())}
