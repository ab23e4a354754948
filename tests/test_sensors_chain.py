"""The measured sensor chain: encoders, accelerometer DAQ (anti-alias, noise, range, ADC), tach.

References: the x4 count width ``2 pi / (4 lines)``; the bilinear Butterworth gain
``1 / sqrt(1 + (tan(pi f/fs) / tan(pi fc/fs))^(2n))`` (zero at Nyquist), checked against scipy's
independent design; crossing times of an analytic angle found by root finding.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, signal as sps

from gear_rig.contract import channels
from gear_sim.dynamics.measurement import (AccelerometerChain, Encoders, Tachometers,
                                           butterworth_gain, butterworth_lowpass_sos)
from gear_sim.dynamics.sensors import housing_biquad
from gear_sim.dynamics.stepper import RigStepper
from gear_sim.params import ConfigError
from test_dyn_reference import config

FS = 75000.0


def sensors(*sets):
    return config(*sets).sensors


def test_encoder_reading_within_half_a_count_without_disc_errors():
    s = sensors('sensors.encoder_graduation_error_rad=0.0', 'sensors.encoder_eccentricity_m=0.0',
                'sensors.encoder_lines_per_rev=1000')
    enc = Encoders(s, seed=3)
    rng = np.random.default_rng(11)
    theta = rng.uniform(-40.0, 40.0, size=(200000, 3))
    err = enc.measure(theta) - theta
    q = 2 * math.pi / 4000
    assert enc.count_rad == pytest.approx(q, rel=1e-15)
    # half a count, plus float64 rounding of angles up to 40 rad
    assert np.max(np.abs(err)) <= 0.5 * q + 1e-12
    # uniform quantisation: RMS q / sqrt(12) (sampling error of 200k draws: < 1 %)
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(q / math.sqrt(12), rel=0.01)
    # the readings are whole counts apart (count centres)
    frac = np.mod(enc.measure(theta) / q - 0.5, 1.0)
    assert np.max(np.minimum(frac, 1 - frac)) < 1e-6


def test_graduation_and_eccentricity_recovered_from_the_error():
    lines, grad, ecc_m, radius = 250, 20e-6, 2e-6, 0.025
    s = sensors(f'sensors.encoder_lines_per_rev={lines}',
                f'sensors.encoder_graduation_error_rad={grad}',
                f'sensors.encoder_eccentricity_m={ecc_m}', f'sensors.encoder_radius_m={radius}')
    enc = Encoders(s, seed=5)
    # 1024 samples per count over one revolution: the sampled mean of the quantisation sawtooth
    # over whole counts is then within q / 2048 = 6 urad of zero, whatever its phase
    n = lines * 4 * 1024
    theta = (np.arange(n) + 0.5) / n * 2 * math.pi
    err = enc.measure(np.column_stack([theta] * 3)) - theta[:, None]
    recovered = []
    for d in range(3):
        e = err[:, d]
        # eccentricity: the order-1 line of the error (graduation leaks sigma sqrt(2/lines) =
        # 1.8 urad into it, 2 % of e/R)
        c1 = 2.0 * np.mean(e * np.exp(-1j * theta))
        assert abs(c1) == pytest.approx(ecc_m / radius, rel=0.05)
        # graduation: the per-line mean error once the once-per-turn part is removed
        resid = e - np.real(c1 * np.exp(1j * theta))
        per_line = resid.reshape(lines, -1).mean(axis=1)
        truth = enc.graduation_error_rad[d]
        assert np.corrcoef(per_line, truth)[0, 1] > 0.95
        recovered.append(per_line)
    # 750 draws: the RMS of the draws scatters by 2.6 % about the setting; 10 % is 4 sigma
    assert np.sqrt(np.mean(np.square(recovered))) == pytest.approx(grad, rel=0.10)
    # seeded: the same seed gives the same disc, another seed another
    assert np.array_equal(Encoders(s, seed=5).graduation_error_rad, enc.graduation_error_rad)
    assert not np.array_equal(Encoders(s, seed=6).graduation_error_rad, enc.graduation_error_rad)


def test_anti_alias_design_matches_scipy_and_its_attenuation_at_nyquist():
    for order, fc in ((6, 30000.0), (5, 20000.0), (1, 10000.0)):
        sos = butterworth_lowpass_sos(order, fc, FS)
        ref = sps.butter(order, fc, btype='low', output='sos', fs=FS)
        f = np.linspace(10.0, 0.5 * FS, 801)
        _, h = sps.sosfreqz(sos, worN=f, fs=FS)
        _, h_ref = sps.sosfreqz(ref, worN=f, fs=FS)
        np.testing.assert_allclose(np.abs(h), np.abs(h_ref), atol=1e-9)
        np.testing.assert_allclose(np.abs(h), butterworth_gain(f, order, fc, FS), atol=1e-9)
        # -3.01 dB at the cut-off, a zero of order n at Nyquist
        assert 20 * np.log10(butterworth_gain(fc, order, fc, FS)) == pytest.approx(
            -10 * np.log10(2), abs=1e-9)
        assert abs(h[-1]) < 1e-12
    # streaming chain: the alternating (Nyquist) sequence does not get through; a tone in the
    # pass band passes with housing x anti-alias gain
    s = sensors('sensors.accelerometer_noise_m_s2=0.0')
    chain = AccelerometerChain(s, FS, seed=1)
    n = 30000
    i = np.arange(n)
    nyq = np.where(i % 2 == 0, 1.0, -1.0) * 1000.0
    acc, _ = chain.process(np.column_stack([nyq] * 12))
    hb, ha = housing_biquad(s, FS)
    _, h_house = sps.freqz(hb, ha, worN=[0.5 * FS], fs=FS)
    # without the anti-alias filter the housing alone would pass |h_house| * 1000
    assert abs(h_house[0]) * 1000 > 100
    assert np.max(np.abs(acc[-5000:, :8])) < 1e-6 * abs(h_house[0]) * 1000
    chain.reset()
    f0 = 0.45 * FS
    tone = np.cos(2 * np.pi * f0 * i / FS) * 1000.0
    acc, _ = chain.process(np.column_stack([tone] * 12))
    _, h0 = sps.freqz(hb, ha, worN=[f0], fs=FS)
    expect = abs(h0[0]) * 1000 * butterworth_gain(f0, s.anti_alias_order,
                                                   s.anti_alias_cutoff_per_fs * FS, FS)
    tail = acc[-10000:, 0]
    amp = math.sqrt(2.0) * np.sqrt(np.mean(tail ** 2))
    assert amp == pytest.approx(expect, rel=2e-3)


def test_streamed_accelerometer_chain_equals_scipy_cascade():
    # Independent reference: scipy's lfilter (housing biquad) then sosfilt (anti-alias) over the
    # whole record at once; the chain streams it in uneven blocks, all eight channels at a time
    # (its stage-by-stage loop and the filter states carried across blocks). Without noise the
    # only difference left is the ADC rounding, at most half a step (32 bits: 2.3e-6 m/s^2).
    s = sensors('sensors.accelerometer_noise_m_s2=0.0', 'sensors.adc_bits=32',
                'sensors.anti_alias_order=5')
    chain = AccelerometerChain(s, FS, seed=3)
    rng = np.random.default_rng(11)
    n = 9000
    force = 300.0 * rng.standard_normal((n, 12))
    got = np.vstack([chain.process(force[a:a + 977])[0] for a in range(0, n, 977)])
    hb, ha = housing_biquad(s, FS)
    sos = butterworth_lowpass_sos(5, s.anti_alias_cutoff_per_fs * FS, FS)
    cols = [0, 1, 3, 4, 6, 7, 9, 10]
    ref = sps.sosfilt(sos, sps.lfilter(hb, ha, force[:, cols], axis=0), axis=0)
    step = 2 * s.accelerometer_range_m_s2 / 2 ** 32
    assert np.max(np.abs(ref)) > 1e3 * step
    assert np.all(np.abs(got - ref) <= 0.5 * step + 1e-9 * np.max(np.abs(ref)))


def test_anti_alias_cutoff_must_be_below_nyquist():
    with pytest.raises(ConfigError, match='anti_alias_cutoff_per_fs'):
        sensors('sensors.anti_alias_cutoff_per_fs=0.5')
    with pytest.raises(ConfigError, match='fs/2'):
        butterworth_lowpass_sos(4, 40000.0, FS)


def test_noise_rms_within_five_percent_of_the_setting():
    for sigma in (0.05, 0.5, 2.0):
        s = sensors(f'sensors.accelerometer_noise_m_s2={sigma}')
        chain = AccelerometerChain(s, FS, seed=7)
        acc, flags = chain.process(np.zeros((100000, 12)))
        rms = np.sqrt(np.mean(acc[:, :8] ** 2, axis=0))
        # 8 x 100k samples: the RMS estimate scatters by 0.2 %; 5 % is the tolerance
        np.testing.assert_allclose(rms, sigma, rtol=0.05)
        assert not flags.any()


def test_clipping_is_flagged_and_the_adc_quantises():
    s = sensors('sensors.accelerometer_noise_m_s2=0.0', 'sensors.accelerometer_range_m_s2=50.0',
                'sensors.adc_bits=12')
    chain = AccelerometerChain(s, FS, seed=1)
    n = 4000
    force = np.zeros((n, 12))
    force[:, 0] = 3e5 * np.sin(2 * np.pi * 3000.0 * np.arange(n) / FS)   # far beyond range
    force[:, 1] = 10.0 * np.sin(2 * np.pi * 3000.0 * np.arange(n) / FS)  # well inside
    acc, flags = chain.process(force)
    step = 2 * 50.0 / 2 ** 12
    clipped = (flags & 1) != 0
    assert clipped.sum() > 100
    # clipped samples sit at the range (the top code for positive ones); others are inside
    assert np.all(np.abs(acc[clipped, 0]) >= 50.0 - step - 1e-12)
    assert np.all(np.abs(acc[~clipped, 0]) < 50.0 + 1e-12)
    assert not (flags & 2).any()
    assert not (flags & ~3).any()
    # ADC: every output is an integer number of steps
    codes = acc[:, :8] / step
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-9)


def test_tachometer_pulse_times_against_the_exact_crossings():
    mark = 0.7
    s = sensors(f'sensors.tachometer_mark_angle_rad={mark}',
                'sensors.tachometer_timer_resolution_s=1e-8')
    tach = Tachometers(s, FS)

    def angle(t):                      # clockwise, with a 3 Hz speed fluctuation
        return -(2 * np.pi * 17.0 * t + 0.4 * np.sin(2 * np.pi * 3.0 * t))

    n = int(FS * 0.5)
    t = np.arange(n) / FS
    theta = np.column_stack([angle(t), -0.5 * angle(t), angle(t)])
    pulses = {'input': [], 'output': []}
    for a in range(0, n, 1234):       # uneven blocks: crossings at block joints too
        for tb in tach.process(theta[a:a + 1234], a):
            assert tb.first_pulse_index == len(pulses[tb.shaft])
            pulses[tb.shaft].extend(tb.pulse_times_s)
    for shaft, sign, scale in (('input', -1.0, 1.0), ('output', 1.0, -0.5)):
        got = np.array(pulses[shaft])

        def phase(tt):
            return sign * scale * angle(tt)          # in the direction of rotation

        k = np.arange(np.ceil((phase(0.0) - mark) / (2 * np.pi)),
                      np.floor((phase(t[-1]) - mark) / (2 * np.pi)) + 1)
        truth = np.array([optimize.brentq(lambda tt: phase(tt) - (2 * np.pi * kk + mark),
                                          0.0, t[-1]) for kk in k])
        assert got.size == truth.size
        # within one sample (the issue); linear interpolation does far better: 1e-3 sample
        assert np.max(np.abs(got - truth)) * FS < 1e-3


def test_stepper_topics_measured_and_truth():
    st = RigStepper(config('operating.input_speed_rad_s=-150.0'))
    block = st.advance(int(FS * 0.2))
    meas = block.signals[channels.ENCODERS_TOPIC].data
    truth = block.signals[channels.TRUTH_ENCODERS_TOPIC].data
    s = st.cfg.sensors
    q = 2 * math.pi / (4 * s.encoder_lines_per_rev)
    bound = 0.5 * q + 6 * s.encoder_graduation_error_rad + s.encoder_eccentricity_m / \
        s.encoder_radius_m
    err = meas - truth
    assert np.max(np.abs(err)) < bound
    assert np.max(np.abs(err)) > 0.3 * q       # it is quantised, not the truth
    acc = block.signals[channels.ACCELEROMETERS_TOPIC]
    assert acc.channel_names[-1] == 'clipped' and not acc.data[:, -1].any()
    # tachometer: one pulse per revolution where the exact angle crosses 0 (the mark)
    tb = {b.shaft: b for b in block.tach}
    t = np.arange(truth.shape[0]) / FS
    for shaft, col in (('input', 0), ('output', 1)):
        phi = -truth[:, col] if shaft == 'input' else truth[:, col]
        k = np.arange(np.ceil(phi[0] / (2 * np.pi)), np.floor(phi[-1] / (2 * np.pi)) + 1)
        expect = np.interp(2 * np.pi * k, phi, t)
        got = tb[shaft].pulse_times_s
        assert got.size == expect.size >= 4
        assert np.max(np.abs(got - expect)) * FS < 1.0


def test_accelerometer_noise_is_numpys_normal_stream_of_the_seed():
    # The kernel draws the noise itself from the chain's numpy Generator (Numba's port of
    # NumPy's ziggurat on the same bit generator). Reference: numpy's own
    # default_rng([seed, 1]).standard_normal((n, 8)) per block. With no force the filters give
    # exactly 0, so each output is the ADC of noise * z: the same float64 operations here.
    s = sensors('sensors.accelerometer_noise_m_s2=0.3', 'sensors.adc_bits=24')
    chain = AccelerometerChain(s, FS, seed=12)
    ref = np.random.default_rng([12, 1])
    step = chain.adc_step_m_s2
    for n in (750, 1, 333):
        acc, flags = chain.process(np.zeros((n, 12)))
        expect = step * np.floor(0.3 * ref.standard_normal((n, 8)) / step + 0.5)
        np.testing.assert_array_equal(acc, expect)
        assert not flags.any()
    # and the generator moved on exactly as numpy's did (the stream continues seamlessly)
    assert chain._rng.bit_generator.state == ref.bit_generator.state


def test_fused_chain_equals_its_three_parts():
    # MeasurementChain.apply runs accelerometers, encoders and tachometers in one kernel call;
    # the reference is the three parts' own calls on a twin chain (same seed), block by
    # block: every measured value, pulse time and state must be identical.
    from gear_sim.dynamics.measurement import MeasurementChain

    s = sensors('sensors.accelerometer_range_m_s2=400.0', 'sensors.adc_bits=16',
                'sensors.tachometer_timer_resolution_s=1e-7')
    fused = MeasurementChain(s, FS, seed=4, n_slots=3)
    parts = MeasurementChain(s, FS, seed=4, n_slots=3)
    rng = np.random.default_rng(5)
    first = 0
    for n in (1000, 7, 2500, 1):
        t = (first + np.arange(n)) / FS
        theta = np.column_stack([-2 * np.pi * 200.0 * t, 2 * np.pi * 100.0 * t + 0.1,
                                 2 * np.pi * 100.0 * t]) + 1e-4 * rng.standard_normal((n, 3))
        force = 500.0 * rng.standard_normal((n, 12))
        te, mesh = rng.standard_normal((n, 2)), rng.standard_normal((n, 8))
        got = fused.apply(theta, te, force, mesh, first)
        acc, _ = parts.accelerometers.process(force, with_flag_column=True)
        enc = parts.encoders.measure(theta)
        tach = parts.tachometers.process(theta, first)
        np.testing.assert_array_equal(got.signals[channels.ACCELEROMETERS_TOPIC][2], acc)
        np.testing.assert_array_equal(got.signals[channels.ENCODERS_TOPIC][2], enc)
        assert np.any(acc[:, -1] > 0)                       # some samples clipped
        for a, b in zip(got.tach, tach):
            assert (a.shaft, a.first_pulse_index, a.interval_start_s, a.interval_end_s) == (
                b.shaft, b.first_pulse_index, b.interval_start_s, b.interval_end_s)
            np.testing.assert_array_equal(a.pulse_times_s, b.pulse_times_s)
        first += n
    st_f, st_p = fused.state(), parts.state()
    assert st_f['noise'] == st_p['noise'] and st_f['tach_count'] == st_p['tach_count']
    assert st_f['tach_last'] == st_p['tach_last'] and st_f['tach_count']['input'] >= 4
    np.testing.assert_array_equal(st_f['anti_alias_filter'], st_p['anti_alias_filter'])
