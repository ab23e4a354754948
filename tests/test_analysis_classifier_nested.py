"""The nested run-out split: the staircase gain measured at orders 2 and 3 (lte10).

Sources: an index error is one constant per tooth, so a per-tooth sequence with lines at orders
1-3 (eq. 3 with 3 harmonics) spread by load sharing over a window ``w`` of the tooth pitch gives
the LTE ``sum_k e_k w(theta - k p)``, whose order ``m`` coefficient is ``W(m) E(m mod Z)``
(``W`` the window's Fourier transform): its sidebands ``Z +- n`` are tied to its line ``n`` by
``W(Z +- n) / W(n)``, which for a window of 1.75 pitches changes by a few per cent from ``n`` =
1 to 3. Run-out (eq. 4) is a sinusoid of the shaft angle: order 1 alone, no sidebands.
``features.coherent_gain`` (``k_n``) of the staircase at order ``n`` is ``kappa_n`` times the
part of ``c_n`` the staircase explains, so with ``kappa_hat`` from orders 2-3 the run-out is
``|c_1| |1 - k_1 / kappa_hat|`` (features.py docstring), whatever the calibrated gain.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gear_analysis.diagnosis import features as ft
from gear_analysis.diagnosis.features import coherent_gain, lte_features
from gear_analysis.dsp.spectra import order_spectrum
from gear_rig.contract.truth import NominalGearing

Z = 28
GEOMETRY = NominalGearing(Z, Z, 3.175e-3, 0.3490658503988659)
RB1 = GEOMETRY.base_radius_m(1)
N = Z * 64
THETA = 2 * np.pi * np.arange(N) / N
PITCH = 2 * np.pi / Z


def _load_shared_index(amps_um, phases, contact_ratio=1.75):
    """Eq. 3 with harmonics as load sharing spreads it [rad of gear 1].

    Tooth k's error ``sum_n a_n sin(n k p + phi_n)`` acts over its path of contact (fully in
    its single-contact zone, centred at ``k p``, a share falling from 0.6 to 0.4 across each
    double-contact zone: the quasi-static 28/28 pair at 50 N m, as in
    ``test_analysis_classifier._load_shared_staircase``).
    """
    single = (2.0 - contact_ratio) / 2.0
    out = np.zeros_like(THETA)
    for k in range(Z):
        u = np.mod(THETA / PITCH - k + Z / 2, Z) - Z / 2
        a = np.abs(u)
        w = np.where(a <= single, 1.0, np.where(
            a <= contact_ratio / 2, 0.6 - 0.2 * (a - single) / (contact_ratio / 2 - single), 0.0))
        e = sum(am * 1e-6 / RB1 * np.sin((n + 1) * k * PITCH + ph)
                for n, (am, ph) in enumerate(zip(amps_um, phases)))
        out += e * w
    return out


#: the healthy mesh ripple, peaking mid-single-contact (the staircase's phase reference)
RIPPLE = (1e-6 / RB1) * np.cos(Z * THETA)
KW = dict(n_teeth=Z, base_radius_1_m=RB1, floor_factor=0)


def _runout(amp_um, phase):
    return amp_um * 1e-6 / RB1 * np.sin(THETA + phase)


def test_the_staircase_gain_is_the_same_at_orders_one_to_three():
    # the premise of the split: W(Z +- n) / W(n) of the 1.75-pitch load-sharing window at n =
    # 1, 2, 3; the gains are real (the staircase's phase is the mesh line's; the other
    # harmonics' lines leave up to 2.4 % in quadrature) and agree within 4 % (0.521, 0.506,
    # 0.510), so orders 2-3 stand for order 1
    stair = _load_shared_index((5.0, 2.0, 2.5), (0.4, -1.1, 2.0))
    c = order_spectrum(stair + RIPPLE).coefficient
    k = [coherent_gain(c, Z, n) for n in (1, 2, 3)]
    assert all(abs(v.imag) < 0.03 * abs(v.real) for v in k)
    assert 0.1 < k[0].real < 1.0
    assert k[1].real == pytest.approx(k[0].real, rel=0.04)
    assert k[2].real == pytest.approx(k[0].real, rel=0.04)
    floor = float(np.median(np.abs(c[[Z + j for j in range(2, Z // 2)]
                                    + [Z - j for j in range(2, Z // 2)]])))
    kappa = ft.measured_staircase_gain(c, Z, floor)
    assert min(k[1].real, k[2].real) <= kappa <= max(k[1].real, k[2].real)


@pytest.mark.parametrize('runout_um, runout_phase', [(0.0, 0.0), (2.0, 0.4), (2.0, 2.0),
                                                     (3.0, -1.3)])
def test_the_run_out_is_what_is_left_after_the_index_part(runout_um, runout_phase):
    # A combined fault: the load-shared eq. 3 error (5, 2, 2.5 um, order 1 at phase 0.4) and a
    # run-out sinusoid. Its order-1 line is the sum; the run-out of the nested split is the
    # run-out put in, within the spread of the gain over orders 1-3 times the index part's
    # order-1 line (4 % of its 5.0 um: 0.2 um; seen 0.06-0.14) - in phase with the index
    # error's line (0.4) too, where only the gain can tell the two apart, and whatever the
    # calibrated gain. The estimate before (nested_multiple inf) needs that gain: in phase, a
    # calibrated gain of 0.2 or 0.8 against the true 0.52 reads 0.18 or 4.13 um for 2 um.
    stair = _load_shared_index((5.0, 2.0, 2.5), (0.4, -1.1, 2.0))
    c1_index_um = abs(order_spectrum(stair).coefficient[1]) * RB1 * 1e6
    record = stair + RIPPLE + _runout(runout_um, runout_phase)
    f = lte_features(record, staircase_gain=0.2, **KW)
    g = lte_features(record, staircase_gain=0.8, **KW)
    assert math.isfinite(f.measured_gain)
    assert f.runout_um == pytest.approx(runout_um, abs=0.04 * c1_index_um)
    assert g.runout_um == f.runout_um
    assert math.isnan(lte_features(record, nested_multiple=math.inf, **KW).measured_gain)
    if runout_phase == 0.4:
        before = [lte_features(record, staircase_gain=s, nested_multiple=math.inf,
                               **KW).runout_um for s in (0.2, 0.8)]
        assert before[0] < 0.5 * runout_um and before[1] > 1.5 * runout_um


def test_no_harmonics_no_measured_gain():
    # eq. 3 with one harmonic and a run-out: orders 2-3 carry nothing, the gain cannot be
    # measured, and the estimate is the one with the calibrated gain (nested off gives the same)
    stair = _load_shared_index((5.0,), (0.4,))
    record = stair + RIPPLE + _runout(2.0, 2.0)
    f = lte_features(record, staircase_gain=0.5, **KW)
    assert math.isnan(f.measured_gain)
    assert f.runout_um == lte_features(record, staircase_gain=0.5, nested_multiple=math.inf,
                                       **KW).runout_um


@pytest.mark.parametrize('snr, used', [(20.0, False), (40.0, True)])
def test_orders_two_and_three_measure_the_gain_only_above_the_floor_multiple(snr, used):
    # NESTED_GAIN_FLOOR_MULTIPLE (30): a line c_2 of 20 x the sideband floor is not used, one of
    # 40 x is. Lines of 0.01 um at every floor order (seeded phases) and a 2-harmonic error
    # whose order-2 line is scaled to the wanted multiple of that floor.
    assert ft.NESTED_GAIN_FLOOR_MULTIPLE == 30.0
    rng = np.random.default_rng(11)
    floor_rad = 0.01e-6 / RB1
    near = [Z + k for k in range(2, Z // 2)] + [Z - k for k in range(2, Z // 2)]
    lines = sum(floor_rad * np.cos(k * THETA + rng.uniform(0, 2 * np.pi)) for k in near)
    unit = _load_shared_index((0.0, 1.0), (0.0, 0.3))
    c2_um = abs(order_spectrum(unit).coefficient[2]) * RB1 * 1e6       # per um of harmonic 2
    stair = _load_shared_index((5.0, snr * 0.01 / c2_um), (0.4, 0.3))
    f = lte_features(stair + RIPPLE + lines, staircase_gain=0.5, **KW)
    assert f.sideband_floor_um == pytest.approx(0.01, rel=0.25)
    assert math.isfinite(f.measured_gain) == used
