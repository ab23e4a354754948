"""The measured sensor chain: what a real rig's DAQ records, made from the model's exact signals.

:class:`MeasurementChain` turns one block of the stepper's exact outputs into the *measured*
topics plus the model truth, in one call (:meth:`MeasurementChain.apply`):

Accelerometers (``/gear_rig/accelerometers``), per housing axis, in this order:

1. housing response to the bearing force (:mod:`gear_sim.dynamics.sensors`, a resonator);
2. anti-alias low-pass of the DAQ: Butterworth of order ``n`` with its -3 dB point at
   ``f_c = anti_alias_cutoff_per_fs * fs``, discretised by the bilinear transform with ``f_c``
   prewarped (second-order sections, state kept across blocks). Its gain is exactly
   ``|H(f)|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi f_c / fs))^(2n))``: -3.01 dB at ``f_c`` and a
   zero of order ``n`` at the Nyquist frequency ``fs / 2`` (the bilinear transform maps
   ``s = inf`` to ``z = -1``), so nothing at or near Nyquist reaches the record;
3. white Gaussian noise of RMS ``accelerometer_noise_m_s2`` (the noise floor of the recorded
   signal: sensor, amplifier and ADC noise referred to the output, so the setting is what a user
   measures on a quiet record);
4. the measurement range ``+-accelerometer_range_m_s2``: samples beyond it are clipped to it and
   flagged in the extra channel ``clipped`` (bit ``c`` set when channel ``c`` clipped at that
   sample; 0 on a clean sample), so a CM user sees exactly which samples are not to be trusted;
5. an ADC of ``adc_bits`` bits over the range: mid-tread rounding to the step
   ``2 range / 2^bits``.

Encoders (``/gear_rig/encoders``), one disc per shaft (``theta_1``, ``theta_2``, ``theta_out``):
``lines`` graduation lines per revolution read in x4 quadrature, i.e. ``4 lines`` counts per
revolution of width ``q = 2 pi / (4 lines)``. The head reads the *apparent* angle
``theta + g_j + (e / R) sin(theta - phi_e)`` where ``g_j`` is the graduation error of the line
under the head (seeded, normal, RMS ``encoder_graduation_error_rad``, one value per line and disc)
and ``e / R`` the disc eccentricity over the graduation radius (a once-per-revolution error; the
phase ``phi_e`` of each disc is seeded). The reading is the centre of the count interval,
``(floor(apparent / q) + 1/2) q``, so with no graduation or eccentricity error it lies within half
a count of the truth.

Tachometer: one once-per-revolution mark per shaft (input = gear 1, output = gear 2) at the angle
``tachometer_mark_angle_rad`` counted in the direction of rotation. The pulse times are those of a
DAQ counter/timer input: the instant the exact angle crosses the mark (linear interpolation between
the two samples around it), rounded to the counter period ``tachometer_timer_resolution_s``. CM
users expect pulse times from a keyphasor (order tracking needs exactly them; a sampled pulse train
only bounds them to one sample), hence ``gear_msgs/TachPulses``.

Model truth stays available: ``/gear_rig/truth/encoders`` carries the exact angles; the exact LTE,
bearing and mesh forces are not measurable on a real rig (see
:mod:`gear_rig.contract.channels`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_sim.dynamics._jit_cache import njit
from gear_rig.contract import channels
from gear_sim.dynamics.sensors import housing_biquad
from gear_sim.params import ConfigError, SensorParams

#: columns x, y of the four bearings in the bearing-force block (x, y, loa per bearing)
FORCE_XY_COLUMNS = np.array([0, 1, 3, 4, 6, 7, 9, 10], dtype=np.int64)
#: the shafts with a tachometer, and the encoder channel (exact angle) each one watches
TACH_SHAFTS = (('input', 0), ('output', 1))

# Independent random streams from the one seed (numpy SeedSequence spawn keys).
_STREAM_NOISE, _STREAM_GRADUATION, _STREAM_ECCENTRICITY = 1, 2, 3


# ------------------------------------------------------------------------------------ filters
def butterworth_lowpass_sos(order: int, cutoff_hz: float, sample_rate_hz: float) -> np.ndarray:
    """Digital Butterworth low-pass as second-order sections (bilinear, cut-off prewarped).

    Parameters
    ----------
    order : int
        Filter order ``n`` >= 1 [1].
    cutoff_hz : float
        -3 dB frequency, below ``sample_rate_hz / 2`` [Hz].
    sample_rate_hz : float
        Sample rate [Hz].

    Returns
    -------
    ndarray, shape (ceil(n/2), 6)
        Sections ``b0 b1 b2 1 a1 a2`` (scipy's layout); a first-order section for odd ``n`` has
        ``b2 = a2 = 0``.
    """
    fs = float(sample_rate_hz)
    if not 0.0 < cutoff_hz < 0.5 * fs:
        raise ConfigError(f'the anti-alias cut-off {cutoff_hz:g} Hz must lie in (0, fs/2 = '
                          f'{0.5 * fs:g}) Hz')
    k = 2.0 * fs
    wc = k * math.tan(math.pi * cutoff_hz / fs)        # prewarped analog cut-off [rad/s]
    sections = []
    for i in range(order // 2):
        # analog pole pair s^2 + 2 wc sin(theta) s + wc^2 (theta from the imaginary axis)
        theta = math.pi * (2 * i + 1) / (2 * order)
        a1s = 2.0 * wc * math.sin(theta)
        a0 = k * k + a1s * k + wc * wc
        b = wc * wc / a0
        sections.append([b, 2.0 * b, b, 1.0, (2.0 * wc * wc - 2.0 * k * k) / a0,
                         (k * k - a1s * k + wc * wc) / a0])
    if order % 2:
        a0 = k + wc
        sections.append([wc / a0, wc / a0, 0.0, 1.0, (wc - k) / a0, 0.0])
    return np.array(sections, dtype=np.float64)


def butterworth_gain(f_hz, order: int, cutoff_hz: float, sample_rate_hz: float) -> np.ndarray:
    """Exact magnitude of :func:`butterworth_lowpass_sos` at ``f_hz`` [1] (0 at Nyquist)."""
    f = np.asarray(f_hz, dtype=float)
    ratio = np.tan(np.pi * np.minimum(f, 0.5 * sample_rate_hz) / sample_rate_hz) / math.tan(
        math.pi * cutoff_hz / sample_rate_hz)
    with np.errstate(over='ignore'):
        return 1.0 / np.sqrt(1.0 + ratio ** (2 * order))


@njit(cache=True)
def _accelerometer_chain(x, cols, hb, ha, hz, sos, zs, noise, gen, z, rng_m_s2, step, y,
                         flags):
    """Housing biquad -> anti-alias SOS -> + noise -> clip -> ADC, per channel, in place.

    ``hz`` (2, c) and ``zs`` (n_sec, 2, c) are the filter states (updated); ``gen`` the noise
    generator (a ``numpy.random.Generator``, drawn from only when noise > 0) and ``z`` (n, c)
    the scratch its unit normals are drawn into first, sample by sample and channel by channel:
    the very stream ``gen.standard_normal((n, c))`` gives, in one tight loop (Numba's
    ``Generator`` runs NumPy's ziggurat on the same bit generator, whose state moves on as
    NumPy's would). ``y`` (n, c) or (n, c + 1) is the output, the extra column (when there)
    the clip bit masks, which also go to ``flags`` (n,). Returns whether every filtered value
    was finite.

    Stage by stage over all channels of a sample (channel loop innermost, states in local
    channel vectors): the channels' recurrences are independent, so each stage's update of the
    eight channels is free of dependencies on each other and pipelines (or vectorises), where a
    channel-by-channel walk through the sections waits on every section's latency in turn
    (measured: 0.059 against 0.051 us per sample). The arithmetic of each channel is the same
    expressions in the same order as a direct transposed-form-II cascade, so the results do not
    depend on this arrangement.
    """
    finite = True
    n_sec = sos.shape[0]
    nc = cols.shape[0]
    if noise > 0.0:
        for i in range(x.shape[0]):
            for c in range(nc):
                z[i, c] = gen.standard_normal()
    v = np.empty(nc)
    h0 = hz[0].copy()
    h1 = hz[1].copy()
    s0 = np.empty((n_sec, nc))
    s1 = np.empty((n_sec, nc))
    for s in range(n_sec):
        for c in range(nc):
            s0[s, c] = zs[s, 0, c]
            s1[s, c] = zs[s, 1, c]
    b0, b1, b2 = hb[0], hb[1], hb[2]
    a1, a2 = ha[1], ha[2]
    flag_column = y.shape[1] > nc
    for i in range(x.shape[0]):
        for c in range(nc):
            xi = x[i, cols[c]]
            w = b0 * xi + h0[c]
            h0[c] = b1 * xi - a1 * w + h1[c]
            h1[c] = b2 * xi - a2 * w
            v[c] = w
        for s in range(n_sec):
            q0 = sos[s, 0]
            q1 = sos[s, 1]
            q2 = sos[s, 2]
            p1 = sos[s, 4]
            p2 = sos[s, 5]
            for c in range(nc):
                vc = v[c]
                w = q0 * vc + s0[s, c]
                s0[s, c] = q1 * vc - p1 * w + s1[s, c]
                s1[s, c] = q2 * vc - p2 * w
                v[c] = w
        mask = 0
        for c in range(nc):
            vc = v[c]
            if not math.isfinite(vc):
                finite = False
            if noise > 0.0:
                vc += noise * z[i, c]
            if vc > rng_m_s2:
                vc = rng_m_s2
                mask |= 1 << c
            elif vc < -rng_m_s2:
                vc = -rng_m_s2
                mask |= 1 << c
            if step > 0.0:
                vc = step * math.floor(vc / step + 0.5)
                if vc > rng_m_s2:          # the top code of a mid-tread ADC
                    vc -= step
            y[i, c] = vc
        flags[i] = mask
        if flag_column:            # the clipped column, when the caller made one
            y[i, nc] = mask
    for c in range(nc):
        hz[0, c] = h0[c]
        hz[1, c] = h1[c]
    for s in range(n_sec):
        for c in range(nc):
            zs[s, 0, c] = s0[s, c]
            zs[s, 1, c] = s1[s, c]
    return finite


class AccelerometerChain:
    """Streaming accelerometer + DAQ chain for the eight housing axes.

    Parameters
    ----------
    sensors : SensorParams
        Housing, anti-alias, range, ADC and noise settings.
    sample_rate_hz : float
        DAQ sample rate (the output sample rate) [Hz].
    seed : int
        Seed of the noise stream.
    n_channels : int
        Force channels (x and y of four bearings: 8).
    """

    def __init__(self, sensors: SensorParams, sample_rate_hz: float, seed: int,
                 n_channels: int = 8) -> None:
        self.sensors = sensors
        self.sample_rate_hz = float(sample_rate_hz)
        self.n_channels = int(n_channels)
        self.seed = int(seed)
        self.hb, self.ha = housing_biquad(sensors, sample_rate_hz)
        #: anti-alias -3 dB frequency [Hz]
        self.anti_alias_cutoff_hz = sensors.anti_alias_cutoff_per_fs * self.sample_rate_hz
        self.sos = butterworth_lowpass_sos(sensors.anti_alias_order, self.anti_alias_cutoff_hz,
                                           sample_rate_hz)
        self.adc_step_m_s2 = 2.0 * sensors.accelerometer_range_m_s2 / 2.0 ** sensors.adc_bits
        #: noise RMS and measurement range [m/s^2]
        self.noise_m_s2 = float(sensors.accelerometer_noise_m_s2)
        self.range_m_s2 = float(sensors.accelerometer_range_m_s2)
        self._z = np.empty((0, self.n_channels))
        self.reset()

    def reset(self) -> None:
        """Zero the filter states and restart the noise stream from the seed."""
        self._hz = np.zeros((2, self.n_channels))
        self._zs = np.zeros((self.sos.shape[0], 2, self.n_channels))
        self._rng = np.random.default_rng([self.seed, _STREAM_NOISE])
        self.finite = True

    def process(self, force_n: np.ndarray, columns: np.ndarray = FORCE_XY_COLUMNS, *,
                with_flag_column: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """``(acceleration (n, c) [m/s^2], clip flags (n,))`` of a block of bearing forces [N].

        With ``with_flag_column`` the acceleration array has one more column holding the flags
        (the topic's ``clipped`` channel), written in the same pass.
        """
        x = np.ascontiguousarray(force_n, dtype=np.float64)
        cols = np.asarray(columns, dtype=np.int64)
        acc = np.empty((x.shape[0], self.n_channels + (1 if with_flag_column else 0)))
        flags = np.empty(x.shape[0], dtype=np.int64)
        self.finite = bool(_accelerometer_chain(
            x, cols, self.hb, self.ha, self._hz, self.sos, self._zs, self.noise_m_s2, self._rng,
            self.normals(x.shape[0]), self.range_m_s2, self.adc_step_m_s2, acc, flags))
        return acc, flags

    def normals(self, n: int) -> np.ndarray:
        """The scratch (n, channels) the kernel draws a block's unit normals into (kept)."""
        if self._z.shape[0] < n:
            self._z = np.empty((n, self.n_channels))
        return self._z[:n]


# ------------------------------------------------------------------------------------ encoders
class Encoders:
    """Quadrature encoders (one disc per angle channel) with graduation error and eccentricity.

    Parameters
    ----------
    sensors : SensorParams
        Line count, graduation error, eccentricity and graduation radius.
    seed : int
        Seed of the graduation and eccentricity draws (fixed for the life of the rig).
    n_discs : int
        Angle channels measured (``theta_1``, ``theta_2``, ``theta_out``: 3).
    """

    def __init__(self, sensors: SensorParams, seed: int, n_discs: int = 3) -> None:
        self.lines = int(sensors.encoder_lines_per_rev)
        self.count_rad = 2.0 * math.pi / (4 * self.lines)
        self.line_rad = 2.0 * math.pi / self.lines
        g = np.random.default_rng([int(seed), _STREAM_GRADUATION]).standard_normal(
            (n_discs, self.lines))
        #: graduation error of every line [rad], shape (n_discs, lines)
        self.graduation_error_rad = sensors.encoder_graduation_error_rad * g
        #: once-per-revolution error amplitude e / R [rad]
        self.eccentricity_rad = sensors.encoder_eccentricity_m / sensors.encoder_radius_m
        #: phase phi_e of each disc's eccentricity [rad]
        self.eccentricity_phase_rad = np.random.default_rng(
            [int(seed), _STREAM_ECCENTRICITY]).uniform(0.0, 2.0 * math.pi, n_discs)

    def apparent_angle(self, theta_rad: np.ndarray) -> np.ndarray:
        """Angle the read head sees, before counting [rad], shape like ``theta_rad`` (n, discs)."""
        return self._run(theta_rad, count=False)

    def measure(self, theta_rad: np.ndarray) -> np.ndarray:
        """Encoder readings [rad]: centre of the x4 count interval of the apparent angle."""
        return self._run(theta_rad, count=True)

    def _run(self, theta_rad, *, count: bool) -> np.ndarray:
        theta = np.ascontiguousarray(theta_rad, dtype=np.float64)
        out = np.empty_like(theta)
        _encoder_kernel(theta, self.graduation_error_rad, self.line_rad, self.eccentricity_rad,
                        self.eccentricity_phase_rad, self.count_rad if count else 0.0, out)
        return out


@njit(cache=True)
def _encoder_kernel(theta, grad, line_rad, ecc_rad, ecc_phase, count_rad, out):
    """Apparent angle (``count_rad`` = 0) or count-centre reading of every sample and disc."""
    two_pi = 2.0 * math.pi
    n_lines = grad.shape[1]
    for i in range(theta.shape[0]):
        for d in range(theta.shape[1]):
            th = theta[i, d]
            line = int(math.floor((th - two_pi * math.floor(th / two_pi)) / line_rad))
            if line > n_lines - 1:
                line = n_lines - 1
            a = th + grad[d, line] + ecc_rad * math.sin(th - ecc_phase[d])
            if count_rad > 0.0:
                a = (math.floor(a / count_rad) + 0.5) * count_rad
            out[i, d] = a


# ------------------------------------------------------------------------------------ tachometer
@dataclass(frozen=True)
class TachBlock:
    """Once-per-revolution pulses of one shaft over one block; mirrors gear_msgs/TachPulses.

    Attributes
    ----------
    shaft : str
        ``'input'`` (gear 1) or ``'output'`` (gear 2).
    first_pulse_index : int
        Index of ``pulse_times_s[0]`` since the stream started (the next index when empty) [1].
    interval_start_s, interval_end_s : float
        Time the block covers, ``[start, end)`` [s].
    timer_resolution_s : float
        Counter period the times are rounded to [s].
    pulse_times_s : ndarray
        Pulse times, ascending [s].
    """

    shaft: str
    first_pulse_index: int
    interval_start_s: float
    interval_end_s: float
    timer_resolution_s: float
    pulse_times_s: np.ndarray


class Tachometers:
    """Keyphasors on the input and output shafts, streaming (the last sample carries over)."""

    def __init__(self, sensors: SensorParams, sample_rate_hz: float) -> None:
        self.sample_rate_hz = float(sample_rate_hz)
        self.resolution_s = float(sensors.tachometer_timer_resolution_s)
        self.mark_rad = float(sensors.tachometer_mark_angle_rad)
        self.reset()

    def reset(self) -> None:
        """Forget the previous sample and restart the pulse counts."""
        #: the previous block's last exact angle per shaft [rad], valid where _has_last
        self._last_rad = np.zeros(len(TACH_SHAFTS))
        self._has_last = np.zeros(len(TACH_SHAFTS), dtype=np.bool_)
        self._count = {shaft: 0 for shaft, _ in TACH_SHAFTS}

    @property
    def _last(self) -> dict[str, float]:
        """``{shaft: last exact angle [rad]}`` of the shafts that have seen a block."""
        return {shaft: float(self._last_rad[k]) for k, (shaft, _) in enumerate(TACH_SHAFTS)
                if self._has_last[k]}

    def buffers(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Fresh ``(times (shafts, n), counts (shafts,))`` for one block's pulses."""
        return np.empty((len(TACH_SHAFTS), n)), np.zeros(len(TACH_SHAFTS), dtype=np.int64)

    def process(self, theta_exact: np.ndarray, first_sample_index: int) -> tuple[TachBlock, ...]:
        """Pulses of a block of exact angles (n, >= 2) from stream ``first_sample_index`` on."""
        theta = np.ascontiguousarray(theta_exact, dtype=np.float64)
        times, counts = self.buffers(theta.shape[0])
        _tach_pulses(theta, _TACH_COLUMNS, self._last_rad, self._has_last, self.mark_rad,
                     float(first_sample_index), self.sample_rate_hz, self.resolution_s, times,
                     counts)
        return self.blocks(times, counts, int(first_sample_index), theta.shape[0])

    def blocks(self, times: np.ndarray, counts: np.ndarray, first_sample_index: int,
               n: int) -> tuple[TachBlock, ...]:
        """The TachBlocks of one block from the kernel's pulse times and counts."""
        fs = self.sample_rate_hz
        out = []
        for k, (shaft, _) in enumerate(TACH_SHAFTS):
            m = int(counts[k])
            out.append(TachBlock(shaft=shaft, first_pulse_index=self._count[shaft],
                                 interval_start_s=first_sample_index / fs,
                                 interval_end_s=(first_sample_index + n) / fs,
                                 timer_resolution_s=self.resolution_s,
                                 pulse_times_s=times[k, :m]))
            self._count[shaft] += m
        return tuple(out)


_TACH_COLUMNS = np.array([col for _, col in TACH_SHAFTS], dtype=np.int64)


@njit(cache=True)
def _tach_pulses(theta, cols, last, has_last, mark_rad, first, fs, resolution, out, counts):
    """Mark-crossing times [s] of one block of exact angles, every tachometer shaft.

    Shaft ``k`` watches column ``cols[k]`` of ``theta``; its angle sequence is ``last[k]`` (when
    ``has_last[k]``: the previous block's last sample, stream index ``first - 1``) followed by
    the block. A pulse is a sample step where the count of revolutions completed past the mark,
    ``floor((direction theta - mark) / 2 pi)``, increases (``direction``: the sign of the
    block's net rotation); its time is the linear interpolation of the crossing between the two
    samples, rounded to the counter period ``resolution`` (half to even, as ``numpy.round``)
    when that is positive. Times go to ``out[k, :counts[k]]``; ``last`` and ``has_last`` move
    on to the block's last sample.
    """
    two_pi = 2.0 * math.pi
    n = theta.shape[0]
    for k in range(cols.shape[0]):
        col = cols[k]
        has_prev = has_last[k]
        if has_prev:
            a_prev = last[k]
            j0 = 0
            i0 = first - 1.0
        else:
            a_prev = theta[0, col]
            j0 = 1
            i0 = first
        direction = 1.0 if theta[n - 1, col] >= a_prev else -1.0
        cnt = 0
        rev_prev = math.floor((direction * a_prev - mark_rad) / two_pi)
        for j in range(j0, n):
            th = theta[j, col]
            rev = math.floor((direction * th - mark_rad) / two_pi)
            if rev > rev_prev:
                target = two_pi * rev + mark_rad
                a = direction * a_prev
                b = direction * th
                frac = (target - a) / (b - a) if b != a else 0.0
                t = (i0 + (j if has_prev else j - 1) + frac) / fs
                if resolution > 0.0:
                    t = np.rint(t / resolution) * resolution
                out[k, cnt] = t
                cnt += 1
            rev_prev = rev
            a_prev = th
        counts[k] = cnt
        last[k] = theta[n - 1, col]
        has_last[k] = True


@njit(cache=True)
def _chain_kernel(force, force_cols, hb, ha, hz, sos, zs, noise, gen, z, rng_m_s2, step, acc,
                  flags, theta, grad, line_rad, ecc_rad, ecc_phase, count_rad, enc, tach_cols,
                  tach_last, tach_has_last, mark_rad, first, fs, resolution, tach_out,
                  tach_counts):
    """One block through the whole chain in one call: accelerometers, encoders, tachometers.

    The three kernels above in turn (:func:`_accelerometer_chain`, :func:`_encoder_kernel`
    reading, :func:`_tach_pulses`), so the results are theirs; returns the accelerometer
    chain's finiteness.
    """
    finite = _accelerometer_chain(force, force_cols, hb, ha, hz, sos, zs, noise, gen, z,
                                  rng_m_s2, step, acc, flags)
    _encoder_kernel(theta, grad, line_rad, ecc_rad, ecc_phase, count_rad, enc)
    _tach_pulses(theta, tach_cols, tach_last, tach_has_last, mark_rad, first, fs, resolution,
                 tach_out, tach_counts)
    return finite


# ------------------------------------------------------------------------------------ the chain
@dataclass(frozen=True)
class MeasuredBlock:
    """One block after the chain: every block topic's samples and the tachometer pulses.

    Attributes
    ----------
    signals : dict
        ``{topic: (channel_names, units, data (n, c))}`` for every topic of
        :func:`gear_rig.contract.channels.topic_channels` (measured and truth).
    tach : tuple of TachBlock
        Pulses of the input and output shafts.
    finite : bool
        Whether the accelerometer chain stayed finite.
    """

    signals: dict
    tach: tuple
    finite: bool


class MeasurementChain:
    """All sensors of the rig: turns the stepper's exact outputs into measured + truth topics.

    Parameters
    ----------
    sensors : SensorParams
        The ``sensors`` section of the rig file.
    sample_rate_hz : float
        Output (DAQ) sample rate [Hz].
    seed : int
        ``simulation.seed``: noise, graduation and eccentricity draws.
    n_slots : int
        Mesh-force slots per flank side (names of the mesh-force topic).
    kernels : optional
        Entry points of :mod:`gear_sim.dynamics._aot` whose ``chain`` runs the block (default:
        the JIT :func:`_chain_kernel`).
    """

    def __init__(self, sensors: SensorParams, sample_rate_hz: float, seed: int,
                 n_slots: int, *, kernels=None) -> None:
        self.kernels = kernels
        self.topics = channels.topic_channels(n_slots)
        self.accelerometers = AccelerometerChain(sensors, sample_rate_hz, seed)
        self.encoders = Encoders(sensors, seed, len(channels.ENCODER_CHANNELS))
        self.tachometers = Tachometers(sensors, sample_rate_hz)

    def reset(self) -> None:
        """Restart noise, filter states and pulse counts (the discs' errors stay)."""
        self.accelerometers.reset()
        self.tachometers.reset()

    def state(self) -> dict:
        """A copy of the chain's state: what two chains that will measure alike share.

        ``noise``: the accelerometer noise generator's state; ``housing_filter``,
        ``anti_alias_filter``: the filter states; ``finite``; ``graduation_rad``,
        ``eccentricity_phase_rad``: the encoder discs; ``tach_last``, ``tach_count``: the
        tachometers' last angle and pulse count per shaft.
        """
        acc, enc, tach = self.accelerometers, self.encoders, self.tachometers
        return {'noise': acc._rng.bit_generator.state, 'housing_filter': acc._hz.copy(),
                'anti_alias_filter': acc._zs.copy(), 'finite': acc.finite,
                'graduation_rad': enc.graduation_error_rad.copy(),
                'eccentricity_phase_rad': enc.eccentricity_phase_rad.copy(),
                'tach_last': dict(tach._last), 'tach_count': dict(tach._count)}

    def apply(self, encoders_rad: np.ndarray, transmission_error: np.ndarray,
              bearing_forces_n: np.ndarray, mesh_forces: np.ndarray,
              first_sample_index: int) -> MeasuredBlock:
        """Measured and truth topics of one block of exact stepper outputs.

        Parameters
        ----------
        encoders_rad, transmission_error, bearing_forces_n, mesh_forces : ndarray
            The exact outputs, channels as in :mod:`gear_rig.contract.channels`.
        first_sample_index : int
            Stream index of the block's first sample [1].
        """
        a, e, t = self.accelerometers, self.encoders, self.tachometers
        force = np.ascontiguousarray(bearing_forces_n, dtype=np.float64)
        theta = np.ascontiguousarray(encoders_rad, dtype=np.float64)
        n = force.shape[0]
        acc = np.empty((n, a.n_channels + 1))
        flags = np.empty(n, dtype=np.int64)
        measured_enc = np.empty_like(theta)
        times, counts = t.buffers(theta.shape[0])
        first = int(first_sample_index)
        chain = _chain_kernel if self.kernels is None else self.kernels.chain
        a.finite = bool(chain(
            force, FORCE_XY_COLUMNS, a.hb, a.ha, a._hz, a.sos, a._zs, a.noise_m_s2, a._rng,
            a.normals(n), a.range_m_s2, a.adc_step_m_s2, acc, flags, theta,
            e.graduation_error_rad, e.line_rad, e.eccentricity_rad, e.eccentricity_phase_rad,
            e.count_rad, measured_enc, _TACH_COLUMNS, t._last_rad, t._has_last, t.mark_rad,
            float(first), t.sample_rate_hz, t.resolution_s, times, counts))
        tach = t.blocks(times, counts, first, theta.shape[0])
        data = {
            channels.ENCODERS_TOPIC: measured_enc,
            channels.TRUTH_ENCODERS_TOPIC: theta,
            channels.TRANSMISSION_ERROR_TOPIC: transmission_error,
            channels.BEARING_FORCES_TOPIC: force,
            channels.MESH_FORCES_TOPIC: mesh_forces,
            channels.ACCELEROMETERS_TOPIC: acc,
        }
        signals = {topic: (names, units, np.ascontiguousarray(data[topic]))
                   for topic, (names, units) in self.topics.items()}
        return MeasuredBlock(signals=signals, tach=tach, finite=a.finite)
