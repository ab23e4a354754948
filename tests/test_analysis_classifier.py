"""Index-error / run-out classifier: the staircase identity, the rule, and simulated cases.

The simulated cases run ``gear_sim`` (short runs: 10 revolutions at 1000 rpm, about 1 s each
once the mesh tables are built) for the paper's scenarios at 10 and 100 N m.
"""
from __future__ import annotations

import numpy as np
import pytest

from gear_analysis.diagnosis.classifier import FAULT_BOTH, FAULT_HEALTHY, FAULT_INDEX_ERROR
from gear_analysis.diagnosis.classifier import FAULT_RUNOUT
from gear_analysis.diagnosis.classifier import classify, fault_label
from gear_analysis.diagnosis.features import LteFeatures, lte_features, staircase_ratios
from gear_analysis.diagnosis.pipeline import AnalysisSettings, RigSignals, analyze
from gear_analysis.io.blocks import rig_signals_from_block
from gear_rig.contract import channels
from gear_rig.contract.truth import NominalGearing
from gear_analysis.dsp.spectra import order_spectrum
from gear_analysis.diagnosis.thresholds import CALIBRATED, ClassifierThresholds

Z = 28
GEOMETRY = NominalGearing(Z, Z, 3.175e-3, 0.3490658503988659)


@pytest.mark.parametrize('psi_pitch, phase', [(0.0, 0.3), (0.37, -1.2), (0.81, 2.5)])
def test_staircase_sidebands_determine_its_order_one_line(psi_pitch, phase):
    # A sharp staircase: samples of a once-per-turn sine held over each tooth pitch, with the
    # tooth boundaries at an arbitrary phase psi. Identity (features.py docstring):
    # c_1^2 = c_{Z+1} conj(c_{Z-1}) / (rho_+ rho_-), whatever psi and the sine's phase.
    n = 28 * 256
    theta = 2 * np.pi * np.arange(n) / n
    pitch = 2 * np.pi / Z
    psi = psi_pitch * pitch
    tooth = np.floor((theta - psi) / pitch)
    record = np.sin(tooth * pitch + phase)
    c = order_spectrum(record).coefficient
    rho_p, rho_m = staircase_ratios(Z, 1)
    # The identity is for the continuous staircase; sampling it (N points) turns the sinc ratios
    # into Dirichlet-kernel ratios, which differ by about (pi (Z+1) / N)^2 / 6 = 3e-5.
    np.testing.assert_allclose(c[1] ** 2, c[Z + 1] * np.conj(c[Z - 1]) / (rho_p * rho_m),
                               rtol=2e-4)
    assert abs(c[Z + 1]) > 0.03 * abs(c[1])              # the sidebands are really there


def test_sharp_staircase_features_and_smooth_error_features():
    n = 1024
    theta = 2 * np.pi * np.arange(n) / n
    rb1 = GEOMETRY.base_radius_m(1)
    amp_rad = 5e-6 / rb1                               # 5 um along the line of action
    pitch = 2 * np.pi / Z
    stair = amp_rad * np.sin(np.floor(theta / pitch) * pitch + 0.4)
    f = lte_features(stair, n_teeth=Z, base_radius_1_m=rb1, staircase_gain=1.0, floor_factor=0)
    # Held samples: order 1 carries sinc(1/Z) of the amplitude; the sharp staircase explains
    # all of it (spectral leakage of the 1024-point record aside: a few parts in 1e3).
    assert f.once_per_turn_um == pytest.approx(5.0 * np.sinc(1 / Z), rel=1e-3)
    assert f.staircase_ratio == pytest.approx(1.0, rel=2e-2)
    assert f.index_um == pytest.approx(f.once_per_turn_um, rel=2e-2)
    assert f.runout_um < 0.02 * f.once_per_turn_um
    smooth = amp_rad * np.sin(theta + 0.4)
    g = lte_features(smooth, n_teeth=Z, base_radius_1_m=rb1, staircase_gain=1.0, floor_factor=0)
    assert g.staircase_ratio < 1e-9 and g.index_um < 1e-9
    assert g.runout_um == pytest.approx(5.0, rel=1e-12)
    # The same smooth error shifting the phase of a mesh line (0.5 um ripple) by Z * LTE, and
    # modulating its amplitude in step: sidebands Z +- 1 of the same sign on both sides, which
    # the staircase estimate cancels (features.py docstring).
    mesh = (0.5e-6 / rb1) * (1 + 300 * smooth) * np.cos(Z * (theta + smooth) + 0.3)
    h = lte_features(smooth + mesh, n_teeth=Z, base_radius_1_m=rb1, staircase_gain=1.0,
                     floor_factor=0)
    rho = np.sqrt(abs(np.prod(staircase_ratios(Z, 1))))
    naive = h.sideband_um / (rho * h.once_per_turn_um)  # sideband size as a staircase ratio
    assert naive > 0.04                                 # the sidebands are there ...
    assert h.staircase_ratio < 0.1 * naive              # ... but are no staircase (2nd order)


def _load_shared_staircase(theta, centre_rad, amp_rad, contact_ratio=1.75):
    """An eq. 3 index error (one harmonic) as load sharing spreads it [rad].

    Tooth k acts over its whole path of contact (``contact_ratio`` pitches centred on its
    single-contact zone at ``centre_rad + k pitch``), fully in single contact and with a share
    falling linearly from 0.6 to 0.4 across each double-contact zone (as a displaced tooth does
    in the quasi-static model of the 28/28 pair at 50 N m: 1.8-2.8 of 4.7 um).
    """
    pitch = 2 * np.pi / Z
    single = (2.0 - contact_ratio) / 2.0           # half-width of the single-contact zone [pitch]
    out = np.zeros_like(theta)
    for k in range(Z):
        u = np.mod((theta - centre_rad) / pitch - k + Z / 2, Z) - Z / 2
        a = np.abs(u)
        w = np.where(a <= single, 1.0, np.where(
            a <= contact_ratio / 2, 0.6 - 0.2 * (a - single) / (contact_ratio / 2 - single), 0.0))
        out += amp_rad * np.sin(k * pitch + 0.4) * w
    return out


@pytest.mark.parametrize('centre_pitch', [0.0, 0.37, 0.81])
def test_staircase_is_taken_in_the_phase_of_the_mesh_line(centre_pitch):
    # features.py docstring: a tooth's error acts over its whole path of contact, centred on its
    # single-contact zone, where the healthy mesh ripple (c_Z) peaks; that spread step puts its
    # lines Z +- 1 opposite to a one-pitch step's, so a staircase has (q_+ + q_-) / 2 =
    # -|kappa| c_Z / |c_Z| and staircase_ratio is its part along that phase. A 5 um load-shared
    # staircase and a 1 um ripple peaking mid-single-contact: the ratio is its modulus (about
    # 0.3 here). The same staircase with the ripple peaking mid-double-contact (its phase turned
    # by pi): 0, where the modulus (coherent=False, the rule before) still reads the staircase.
    n = Z * 64
    theta = 2 * np.pi * np.arange(n) / n
    rb1 = GEOMETRY.base_radius_m(1)
    pitch = 2 * np.pi / Z
    centre = centre_pitch * pitch
    stair = _load_shared_staircase(theta, centre, 5e-6 / rb1)
    ripple = (1e-6 / rb1) * np.cos(Z * (theta - centre))
    kw = dict(n_teeth=Z, base_radius_1_m=rb1, staircase_gain=1.0, floor_factor=0)
    peak = lte_features(stair + ripple, **kw)
    modulus = lte_features(stair + ripple, coherent=False, **kw)
    assert peak.mesh_um == pytest.approx(1.0, rel=1e-2)    # (the sampled staircase's own)
    assert 0.1 < modulus.staircase_ratio < 1.0
    # (the windows, sampled 64 points a pitch, are centred to half a sample: 2.8 deg of the
    # mesh cycle, 1 - cos = 1.2e-3)
    assert peak.staircase_ratio == pytest.approx(modulus.staircase_ratio, rel=1.5e-3)
    assert lte_features(stair - ripple, **kw).staircase_ratio == 0.0
    assert lte_features(stair - ripple, coherent=False, **kw).staircase_ratio == pytest.approx(
        modulus.staircase_ratio, rel=1e-6)
    # a quarter pitch off: cos(pi / 2) of it
    quarter = (1e-6 / rb1) * np.cos(Z * (theta - centre - 0.25 * pitch))
    assert lte_features(stair + quarter, **kw).staircase_ratio < 0.05 * modulus.staircase_ratio
    # no mesh line to refer to (the staircase alone): the modulus
    assert lte_features(stair, **kw).staircase_ratio == pytest.approx(
        lte_features(stair, coherent=False, **kw).staircase_ratio, rel=1e-12)


@pytest.mark.parametrize('multiple, coherent_used', [(2.5, False), (3.5, True)])
def test_mesh_line_is_the_phase_reference_only_above_the_floor_multiple(multiple,
                                                                       coherent_used):
    # features.lte_features: the mesh line c_Z gives the staircase its phase only when |c_Z| >
    # MESH_REFERENCE_FLOOR_MULTIPLE (3) x the sideband floor (median |c_k| over Z +- 2..Z/2-1);
    # below, its phase is noise and the modulus is used. The load-shared 5 um staircase with
    # a ripple in antiphase to its reference (coherent part 0), and lines of 0.1 um at every
    # floor order: a ripple 2.5 x the floor leaves the modulus, 3.5 x gives 0.
    from gear_analysis.diagnosis import features as ft
    assert ft.MESH_REFERENCE_FLOOR_MULTIPLE == 3.0
    n = Z * 64
    theta = 2 * np.pi * np.arange(n) / n
    rb1 = GEOMETRY.base_radius_m(1)
    rng = np.random.default_rng(5)
    floor_rad = 0.1e-6 / rb1
    near = [Z + k for k in range(2, Z // 2)] + [Z - k for k in range(2, Z // 2)]
    lines = sum(floor_rad * np.cos(k * theta + rng.uniform(0, 2 * np.pi)) for k in near)
    stair = _load_shared_staircase(theta, 0.0, 5e-6 / rb1)
    ripple = multiple * floor_rad * np.cos(Z * theta)
    kw = dict(n_teeth=Z, base_radius_1_m=rb1, staircase_gain=1.0, floor_factor=0)
    f = lte_features(stair - ripple + lines, **kw)
    modulus = lte_features(stair - ripple + lines, coherent=False, **kw).staircase_ratio
    assert f.sideband_floor_um == pytest.approx(0.1, rel=1e-2)      # (the staircase adds 0.5 %)
    assert f.mesh_um == pytest.approx(0.1 * multiple, abs=0.01)     # (and 0.004 um its own)
    assert 0.1 < modulus < 1.0
    assert f.staircase_ratio == (0.0 if coherent_used else pytest.approx(modulus, rel=1e-12))


def test_rule_scores_and_labels():
    th = ClassifierThresholds(0.3, 0.4, 2.0, 0.2, 0.5, 0.5, 0.6, 'test')
    f = LteFeatures(once_per_turn_um=4.0, low_order_um=4.0, mesh_um=1.0, sideband_um=0.1,
                    sideband_floor_um=0.0, staircase_ratio=0.4, index_um=4.0, runout_um=0.4)
    v = classify(f, th)
    assert v.index_error_score == pytest.approx(min(0.4 / 0.2, 4.0 / 0.5))
    assert v.runout_score == pytest.approx(min(0.4 / 0.5, (0.4 / 4.0) / 0.6))
    assert v.fault == FAULT_INDEX_ERROR
    assert fault_label(True, True) == FAULT_BOTH and fault_label(False, True) == FAULT_RUNOUT
    assert fault_label(False, False) == FAULT_HEALTHY


def test_kappa_relative_staircase_test():
    # classifier docstring: staircase = max(ratio / index_ratio, ratio / (f kappa(mesh_um))),
    # kappa = 0.3 mesh_um^0.7 here: a light mesh (1 um) whose staircase ratio (0.25) is below
    # a fixed index_ratio of 0.4 but above 0.8 of its expected kappa (0.24) is an index error
    # with the test on, healthy with it off (the shipped constants: on since the coherent
    # staircase_ratio, tuned so; off before)
    f = LteFeatures(once_per_turn_um=6.0, low_order_um=6.0, mesh_um=1.0, sideband_um=0.1,
                    sideband_floor_um=0.0, staircase_ratio=0.25, index_um=6.0, runout_um=0.2)
    off = ClassifierThresholds(0.3, 0.7, 1.0, 0.4, 0.5, 0.5, 0.45, 'test')
    on = ClassifierThresholds(0.3, 0.7, 1.0, 0.4, 0.5, 0.5, 0.45, 'test',
                              index_gain_fraction=0.8)
    assert classify(f, off).fault == FAULT_HEALTHY
    v = classify(f, on)
    assert v.fault == FAULT_INDEX_ERROR
    assert v.index_error_score == pytest.approx(0.25 / (0.8 * 0.3))
    # a heavy mesh (kappa clipped at 1): the fixed ratio decides
    heavy = LteFeatures(**{**f.as_dict(), 'mesh_um': 20.0})
    assert classify(heavy, on).index_error_score == pytest.approx(0.25 / 0.4)
    assert np.isfinite(CALIBRATED.index_gain_fraction)


def test_index_threshold_follows_the_mesh_force():
    # thresholds.index_threshold: index_load_fraction * load_kappa(F) with load_kappa(F) =
    # a (F / 1 kN)^b, F clamped to [load_min_n, load_max_n], kappa at most 1; here a = 0.5,
    # b = 0.5: F = 250 N gives 0.25, 4000 N gives 1. A staircase ratio of 0.3 is an index error
    # on a light mesh (threshold 0.8 x 0.25 = 0.2) and not on a heavy one (0.8), nor with the
    # torque unknown (the fixed index_ratio 0.4 then) or the test off.
    th = ClassifierThresholds(0.3, 0.7, 1.0, 0.4, 0.5, 0.5, 0.45, 'test',
                              index_load_fraction=0.8, load_gain=0.5, load_gain_exponent=0.5,
                              load_min_n=200.0, load_max_n=4000.0)
    assert th.load_kappa(250.0) == pytest.approx(0.25)
    assert th.load_kappa(4000.0) == pytest.approx(1.0)
    assert th.load_kappa(16000.0) == pytest.approx(1.0)                 # clamped, not 2
    assert th.load_kappa(50.0) == pytest.approx(0.5 * np.sqrt(0.2))     # clamped at 200 N
    assert th.index_threshold(float('nan')) == 0.4
    f = LteFeatures(once_per_turn_um=6.0, low_order_um=6.0, mesh_um=1.0, sideband_um=0.1,
                    sideband_floor_um=0.0, staircase_ratio=0.3, index_um=6.0, runout_um=0.2,
                    mesh_force_n=250.0)
    v = classify(f, th)
    assert v.fault == FAULT_INDEX_ERROR
    assert v.index_error_score == pytest.approx(0.3 / (0.8 * 0.25))
    heavy = LteFeatures(**{**f.as_dict(), 'mesh_force_n': 4000.0})
    assert classify(heavy, th).fault == FAULT_HEALTHY
    assert classify(heavy, th).index_error_score == pytest.approx(0.3 / 0.8)
    unknown = LteFeatures(**{**f.as_dict(), 'mesh_force_n': float('nan')})
    assert classify(unknown, th).index_error_score == pytest.approx(0.3 / 0.4)
    off = ClassifierThresholds(0.3, 0.7, 1.0, 0.4, 0.5, 0.5, 0.45, 'test')
    assert classify(f, off).index_error_score == pytest.approx(0.3 / 0.4)
    # the shipped rule follows the load
    assert np.isfinite(CALIBRATED.index_load_fraction)
    assert CALIBRATED.index_threshold(300.0) < CALIBRATED.index_threshold(3000.0)


def _script(monkeypatch, name: str):
    import importlib.util
    from pathlib import Path

    scripts = Path(__file__).resolve().parents[1] / 'scripts'
    monkeypatch.syspath_prepend(str(scripts))
    spec = importlib.util.spec_from_file_location(name, scripts / f'{name}.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_classifier_dataset_script_scores_the_load_following_rule(monkeypatch):
    # scripts/make_classifier_dataset.py (--evaluate-only scores CALIBRATED) recomputes the LTE
    # features from each case's cached TSA record: they must carry the case's nominal mesh force
    # T / r_b2, as pipeline.analyze gives them, else CALIBRATED's index test silently falls back
    # to the fixed index_ratio. A record with a once-per-turn line and a staircase (an eq. 3
    # index error's tooth-wise steps) at 40 N m on the 28/28 pair.
    mcd = _script(monkeypatch, 'make_classifier_dataset')
    n = 28 * 64
    phase = 2 * np.pi * np.arange(n) / n
    stairs = np.repeat(np.sin(2 * np.pi * np.arange(28) / 28), 64)
    record = (3e-6 * np.cos(phase) + 2e-6 * stairs) / mcd.GEOMETRY.base_radius_m(1)
    f = mcd.features_of({'lte_tsa_rad': record.tolist(), 'torque_n_m': 40.0}, CALIBRATED)
    force = 40.0 / mcd.GEOMETRY.base_radius_m(2)
    assert f.mesh_force_n == pytest.approx(force, rel=1e-12)
    v = classify(f, CALIBRATED)
    assert CALIBRATED.index_threshold(force) != pytest.approx(CALIBRATED.index_ratio, rel=0.01)
    staircase = max(f.staircase_ratio / CALIBRATED.index_threshold(force),
                    f.staircase_ratio / (CALIBRATED.index_gain_fraction
                                         * CALIBRATED.gain(f.mesh_um)))
    expected = max(min(staircase, f.index_um / CALIBRATED.index_um),
                   f.tooth_step_um / CALIBRATED.tooth_um)
    assert v.index_error_score == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize('z1, z2, gear, torque_n_m', [(25, 31, 'gear_2', 15.0),
                                                      (25, 31, 'gear_2', 110.0),
                                                      (21, 37, 'gear_1', 30.0),
                                                      (28, 28, 'gear_1', 80.0)])
def test_quasistatic_index_staircase_follows_the_shipped_load_gain(monkeypatch, z1, z2, gear,
                                                                   torque_n_m):
    # The physics behind the load-following index threshold: load sharing smears the staircase
    # of an eq. 3 index error less the lighter the mesh, so its noise-free staircase_ratio in
    # the quasi-static model (a 2 um error, hunting period, TSA on the faulted gear's shaft)
    # is CALIBRATED.load_kappa at the nominal mesh force T / r_b2, on every pair. The fit
    # (scripts/staircase_load_gain.py, 160 solves) leaves at most 8.3 % on the 2 um errors
    # (28/28 at 15 N m; 21 % on a 12 um error at 10 N m on 21/37, where contact is lost) and
    # under 2 % at these four; 5 % here. Between 15 and 110 N m the ratio rises 1.6 x, so a
    # constant would fail.
    pytest.importorskip('gear_sim.mesh.quasistatic', reason='the simulator is not available')
    slg = _script(monkeypatch, 'staircase_load_gain')
    cfg = slg.index_case_config(z1, z2, torque_n_m, gear, 2.0)
    ratio, force_n = slg.quasistatic_staircase(cfg, torque_n_m, gear)
    rb2 = NominalGearing(z1, z2, cfg.gears.module_m, cfg.gears.pressure_angle_rad).base_radius_m(2)
    assert force_n == pytest.approx(torque_n_m / rb2, rel=1e-9)
    assert ratio == pytest.approx(CALIBRATED.load_kappa(force_n), rel=0.05)


@pytest.mark.parametrize('z1, z2, gear, torque_n_m, direction', [
    (25, 31, 'gear_2', 15.0, 1), (21, 37, 'gear_1', 110.0, -1), (28, 28, 'gear_1', 50.0, 1)])
def test_quasistatic_index_staircase_is_in_antiphase_with_the_mesh_line(
        monkeypatch, z1, z2, gear, torque_n_m, direction):
    # The physics behind the coherent staircase_ratio (features.py docstring): in the
    # noise-free quasi-static model a pure eq. 3 index error's (q_+ + q_-) / 2 lies opposite the
    # first mesh harmonic c_Z of the LTE (the steps and the ripple are both centred on the
    # single-contact zone). Measured over the three pairs, either gear, both directions, 10-150
    # N m, 2 and 12 um: within 5.4 deg (docs/measurements.md, lte8); 8 deg here. So the coherent
    # ratio keeps the staircase whole (cos 8 deg = 0.990).
    pytest.importorskip('gear_sim.mesh.quasistatic', reason='the simulator is not available')
    from gear_sim.mesh.quasistatic import solve_quasistatic

    slg = _script(monkeypatch, 'staircase_load_gain')
    cfg = slg.index_case_config(z1, z2, torque_n_m, gear, 2.0, direction=direction,
                                phase_rad=-1.1)
    res = solve_quasistatic(cfg, torque_n_m, positions_per_mesh_cycle=32)
    z = z1 if gear == 'gear_1' else z2
    per = z * 32
    record = res.lte_rad[:res.lte_rad.size // per * per].reshape(-1, per).mean(axis=0)
    c = order_spectrum(record).coefficient
    rho_p, rho_m = staircase_ratios(z, 1)
    q_sym = 0.5 * (c[z + 1] / (rho_p * c[1]) + c[z - 1] / (rho_m * np.conj(c[1])))
    assert abs(np.degrees(np.angle(-q_sym * np.conj(c[z])))) < 8.0
    kw = dict(n_teeth=z, base_radius_1_m=res.base_radius_1_m, floor_factor=0.0)
    coherent = lte_features(record, **kw).staircase_ratio
    assert coherent == pytest.approx(abs(q_sym), rel=1e-9 + 1 - np.cos(np.radians(8.0)))
    assert coherent <= abs(q_sym) * (1 + 1e-12)
    assert coherent > 0.25                     # a staircase of the load_kappa size is there


def test_analysis_passes_the_nominal_mesh_force_to_the_rule():
    # pipeline.analyze: the window's nominal output torque over gear 2's base radius is the
    # mesh force of the load-following threshold; a window of unknown torque has NaN there and
    # the fixed index_ratio decides (the synthetic model of test_unequal_pair_...).
    from gear_analysis.synthetic import SyntheticPair, quasi_static_signals

    fs, shaft_hz = 75_000.0, 1000.0 / 60.0
    t = np.arange(int(fs * 10 / shaft_hz)) / fs
    phi = 2 * np.pi * shaft_hz * t
    s = quasi_static_signals(phi, torque_n_m=20.0, pair=SyntheticPair(), runout_m=6e-6)
    geometry = NominalGearing(28, 28, 3.175e-3, 0.3490658503988659)
    for torque, expected in ((20.0, 20.0 / geometry.base_radius_m(2)), (float('nan'), None)):
        sig = RigSignals(fs_hz=fs, sample_index=np.arange(t.size), theta_1_rad=phi,
                         theta_2_rad=-s['theta_2_rad'], vibration=s['force_n'],
                         output_torque_n_m=torque)
        (g,) = analyze(sig, geometry, settings=AnalysisSettings(window_revolutions=8)).gears
        force = g.features()['mesh_force_n']
        if expected is None:
            assert np.isnan(force)
        else:
            assert force == pytest.approx(expected, rel=1e-12)
            assert force == pytest.approx(478.8, rel=1e-3)     # 20 N m / 41.77 mm


@pytest.fixture(scope='module')
def simulate():
    pytest.importorskip('gear_sim.dynamics.stepper',
                        reason='the simulator (gear_sim) is not available')
    from gear_sim.params import load_config
    from gear_sim.dynamics.stepper import RigStepper

    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    tables = {}

    def run(scenario: str, torque_n_m: float, revolutions: int = 10, extra=()) -> RigSignals:
        cfg = load_config(root / 'config' / 'scenarios' / f'{scenario}.yaml',
                          [f'operating.output_torque_n_m={torque_n_m}', *extra])
        # The mesh tables depend on the gears only, not on the faults: build once per pair.
        key = (cfg.gears.n_teeth_1, cfg.gears.n_teeth_2)
        stepper = RigStepper(cfg, mesh_tables=tables.get(key))
        tables[key] = stepper.mesh_tables
        shaft_hz = abs(cfg.operating.input_speed_rad_s) / (2 * np.pi)
        block = stepper.advance(int(75_000 * revolutions / shaft_hz))
        # model truth: the exact LTE and the 1b1 line-of-action bearing force
        return rig_signals_from_block(
            block, lte=f'{channels.TRANSMISSION_ERROR_TOPIC}:lte',
            vibration=f'{channels.BEARING_FORCES_TOPIC}:1b1_loa', accelerometers=None,
            output_torque_n_m=torque_n_m, input_speed_rad_s=cfg.operating.input_speed_rad_s)

    return run


@pytest.mark.parametrize('torque_n_m', [10.0, 100.0])
@pytest.mark.parametrize('scenario, expected', [('healthy', FAULT_HEALTHY),
                                                ('index_error_gear1', FAULT_INDEX_ERROR),
                                                ('runout_gear1', FAULT_RUNOUT)])
def test_simulated_cases(simulate, scenario, expected, torque_n_m):
    # (the exact-LTE 7 um index error at 10 N m, staircase_ratio ~0.34, failed the fixed
    # index_ratio 0.3972 and passes the load-following threshold, ~0.33 at 239 N)
    d = analyze(simulate(scenario, torque_n_m), GEOMETRY,
                settings=AnalysisSettings(window_revolutions=8), thresholds=CALIBRATED)
    (g,) = d.gears
    assert g.target == 'pair' and g.per_pair
    assert g.fault == expected, g.features()
    if expected == FAULT_INDEX_ERROR:
        # 7 um along the pitch circle = 6.6 um along the line of action (cos 20 deg).
        assert g.features()['index_um'] == pytest.approx(7.0 * np.cos(0.349), rel=0.35)
    if expected == FAULT_RUNOUT:
        assert g.features()['runout_um'] == pytest.approx(7.0, rel=0.2)


def test_unequal_pair_is_diagnosed_per_gear_without_cross_leakage():
    # 28:35 pair, run-out 6 um on gear 1 (synthetic model): gear 1's once-per-turn line is not
    # synchronous with shaft 2; without removing it first, 12 revolutions would leave ~10 % of
    # it (a Dirichlet sidelobe) in gear 2's average.
    from gear_analysis.synthetic import SyntheticPair, quasi_static_signals

    fs, shaft_hz = 75_000.0, 1000.0 / 60.0
    t = np.arange(int(fs * 14 / shaft_hz)) / fs
    phi = 2 * np.pi * shaft_hz * t
    s = quasi_static_signals(phi, torque_n_m=20.0, pair=SyntheticPair(n_teeth_2=35),
                             runout_m=6e-6)
    sig = RigSignals(fs_hz=fs, sample_index=np.arange(t.size), theta_1_rad=phi,
                     theta_2_rad=-s['theta_2_rad'], vibration=s['force_n'])
    d = analyze(sig, NominalGearing(28, 35, 3.175e-3, 0.3490658503988659),
                settings=AnalysisSettings(window_revolutions=12))
    g1, g2 = d.gears
    assert (g1.target, g2.target) == ('gear_1', 'gear_2') and not g1.per_pair
    assert g1.fault == FAULT_RUNOUT and g1.features()['runout_um'] == pytest.approx(6.0, rel=0.02)
    assert g2.fault == FAULT_HEALTHY and g2.features()['once_per_turn_um'] < 0.05


def test_simulated_unequal_pair_index_error_on_gear_2(simulate):
    d = analyze(simulate('index_error_gear1', 20.0, revolutions=14,
                         extra=['gears.n_teeth_2=35', 'faults.gear_1.index_error_amplitudes_m=[]',
                                'faults.gear_2.index_error_amplitudes_m=[7e-6]']),
                NominalGearing(28, 35, 3.175e-3, 0.3490658503988659),
                settings=AnalysisSettings(window_revolutions=12))
    g1, g2 = d.gears
    assert g1.fault == FAULT_HEALTHY, g1.features()
    assert g2.fault == FAULT_INDEX_ERROR, g2.features()


_STEADY_FS_HZ, _STEADY_SHAFT_HZ = 75_000.0, 1000.0 / 60.0
#: time [s] and input angle [rad] of a 10.6-revolution window at 1000 rpm, 75 kHz
_STEADY_T = np.arange(int(_STEADY_FS_HZ * 10.6 / _STEADY_SHAFT_HZ)) / _STEADY_FS_HZ
_STEADY_PHI = 2 * np.pi * _STEADY_SHAFT_HZ * _STEADY_T


def _quasi_static_window(load, theta_1_extra_rad=0.0) -> RigSignals:
    """Quasi-static signals of that window at ``load`` [N m] (a constant or one per sample)."""
    from gear_analysis.synthetic import quasi_static_signals

    s = quasi_static_signals(_STEADY_PHI, torque_n_m=load)
    return RigSignals(fs_hz=_STEADY_FS_HZ, sample_index=np.arange(_STEADY_T.size),
                      theta_1_rad=_STEADY_PHI + theta_1_extra_rad,
                      theta_2_rad=-s['theta_2_rad'], vibration=s['force_n'])


def test_a_window_across_a_torque_step_is_refused_a_steady_one_is_not():
    from gear_analysis.errors import NonStationaryError

    t = _STEADY_T
    # 20 -> 40 N m over one revolution in the middle of the window (quasi-static: the mean LTE
    # follows the deflection, 2.7 um more along the line of action).
    torque = np.interp(t, [0.25, 0.31], [20.0, 40.0])
    for load, raises in ((torque, True), (20.0, False)):
        sig = _quasi_static_window(load)
        if raises:
            with pytest.raises(NonStationaryError, match='operating-point change'):
                analyze(sig, GEOMETRY)
        else:
            (g,) = analyze(sig, GEOMETRY).gears
            # Steady: the revolutions differ only by the resampling of the model's abrupt
            # contact changes (1e-3 um), far below the 2 um limit.
            assert g.fault == FAULT_HEALTHY and g.features()['lte_drift_um'] < 0.01


def test_revolution_means_scattered_by_a_response_not_locked_to_the_shafts_are_not_a_step():
    # Near the mesh resonance gear_sim's LTE is not periodic with the shafts (set A case 216:
    # 28/28, 2491 rpm, 104 N m, the mesh force down to 66 N of 2500): the revolution means
    # scatter by 1-2 um at a steady operating point. Modelled here by non-synchronous lines
    # (orders 0.31-2.21, 1.5 um each along the line of action, seeded phases): the spread
    # exceeds the 2 um limit, but no step or ramp stands out of the scatter, so the window is
    # analysed (the TSA averages such content out: healthy). The same window across a 20 -> 100
    # N m step (the mean LTE moves 18 um) is refused.
    from gear_analysis.errors import NonStationaryError

    t, phi = _STEADY_T, _STEADY_PHI
    rng = np.random.default_rng(9)
    orders = np.array([0.31, 0.58, 0.77, 1.43, 2.21])
    phases = rng.uniform(-np.pi, np.pi, orders.size)
    extra = 1.5e-6 / GEOMETRY.base_radius_m(1) * np.sum(
        np.cos(np.outer(phi, orders) + phases), axis=1)
    for load, raises in ((20.0, False), (np.interp(t, [0.25, 0.31], [20.0, 100.0]), True)):
        sig = _quasi_static_window(load, extra)
        if raises:
            with pytest.raises(NonStationaryError, match='operating-point change'):
                analyze(sig, GEOMETRY)
        else:
            (g,) = analyze(sig, GEOMETRY).gears
            f = g.features()
            assert f['lte_drift_um'] > 2.0 and f['lte_scatter_um'] > 0.5, f
            assert g.fault == FAULT_HEALTHY, f


def test_change_point_statistic_of_the_revolution_means():
    # lte_mean_move: a t statistic (best step or line over the residual scatter). Seeded white
    # scatter reaches MOVE_Z in about 2 % of 8-revolution windows (binomial standard error 0.2 %
    # for 4000 draws); a 2.5 um step at a random revolution amid 0.3 um of scatter in >= 95 %;
    # a step or a ramp without scatter is as far out as rounding allows.
    from gear_analysis.diagnosis.pipeline import MOVE_Z, lte_mean_move

    rng = np.random.default_rng(2026)
    null = [lte_mean_move(rng.normal(size=8)) for _ in range(4000)]
    assert np.mean([z >= MOVE_Z for z, _ in null]) < 0.03
    hits = []
    for _ in range(400):
        j = int(rng.integers(1, 8))
        m = np.r_[np.zeros(j), np.full(8 - j, 2.5)] + rng.normal(scale=0.3, size=8)
        hits.append(lte_mean_move(m)[0] >= MOVE_Z)
    assert np.mean(hits) >= 0.95
    assert lte_mean_move(np.r_[np.zeros(4), np.ones(6)])[0] > 1e6
    assert lte_mean_move(np.linspace(0.0, 3.0, 10))[0] > 1e6


def test_tuner_tie_break_is_the_largest_margin_threshold(monkeypatch):
    # scripts/make_vibration_dataset.py: of the grid points of the best tuning accuracy, the one
    # whose correct decisions lie farthest (in |ln score|) from the threshold 1. For a single
    # threshold on a ratio feature that is the geometric mean of the closest targets on either
    # side: here sqrt(0.2 x 0.8) = 0.4, to within half a grid step; the first grid point of the
    # tie (the earlier rule) would be the first above 0.2. One index target (0.05) is missed by
    # every threshold of the best accuracy and does not move the choice.
    mvd = _script(monkeypatch, 'make_vibration_dataset')
    x = np.array([0.1, 0.2, 0.8, 1.6, 0.05])
    truth = np.array([False, False, True, True, True])
    ratios = np.geomspace(0.01, 10.0, 61)
    idx_score = (x[None, :] / ratios[:, None])[:, None, None, :]          # (r, g, t, n)
    ok_i = (idx_score >= 1.0) == truth
    ro_score = np.full((1, x.size), 0.1)                                   # (f, n): no run-out
    ok_r = ro_score < 1.0
    acc = np.einsum('rgtn,fn->rftg', ok_i.astype(float), ok_r.astype(float)) / x.size
    assert acc.max() == pytest.approx(0.8)
    key, (i_r, i_f, i_t, i_g) = mvd.max_margin_point(acc, idx_score, ok_i, ro_score, ok_r)
    step = np.log(ratios[1] / ratios[0])
    assert abs(np.log(ratios[i_r] / 0.4)) <= step / 2 + 1e-12
    assert key[0] == pytest.approx(min(np.log(0.8 / ratios[i_r]), np.log(ratios[i_r] / 0.2)))
    first = int(np.argmax(acc[:, 0, 0, 0] > acc.max() - 1e-12))
    assert ratios[first] < 0.25
