"""Fault features of the loaded transmission error (LTE) and of a vibration signal's demodulation.

All features are displacements along the line of action [um] or dimensionless ratios, so they
hold across torque and speed; see docs/analysis.md for the physics behind each.

Notation: ``c_k`` are the complex order coefficients of the one-revolution TSA of the LTE on the
shaft of the gear under test (:func:`gear_analysis.dsp.spectra.order_spectrum`), ``Z`` its teeth,
and
``r_b1`` the base radius of gear 1 (the LTE of eq. 5 is a gear-1 angle, so ``LTE r_b1`` is the
displacement along the line of action).

Why the sidebands ``Z +- 1`` separate the faults
-----------------------------------------------
Both faults displace the mesh once per turn, so both put a line at order 1 of the LTE.

* Index error (eq. 3) is one constant per tooth: the displacement is a *staircase* (samples of
  the smooth error held over a tooth pitch, smeared by load sharing during double contact). The
  Fourier series of a held sequence of ``Z`` samples of ``Re(C e^{i n theta})`` has lines at
  ``n`` and at ``k Z +- n``; with ``s(x) = sinc(x)`` (numpy's normalised sinc) and a step at the
  tooth boundaries ``psi``::

      c_{Z+n} = rho_+ e^{-i Z psi} c_n,   c_{Z-n} = rho_- e^{-i Z psi} conj(c_n),
      rho_+- = s((Z +- n)/Z) / s(n/Z),   so   c_n^2 = c_{Z+n} conj(c_{Z-n}) / (rho_+ rho_-),

  whatever the tooth-boundary phase: the order-``n`` line that a staircase explains follows from
  its two sidebands, up to a sign. Smearing over the double-contact zone scales both sidebands by
  a common gain ``kappa`` (calibrated, ``thresholds.py``).
* Run-out (eq. 4) is smooth: no staircase. What it does put on ``Z +- 1`` is a modulation of the
  mesh line (a mesh-phase shift ``Z u / r_b`` for a displacement ``u`` along the line of action,
  ``c_{Z+-1} = i Z c_Z c_{+-1} / 2``; a centre-distance change, which modulates the mesh
  stiffness): such sidebands have the *same* sign relative to ``c_1`` and ``conj(c_1)`` on both
  sides, while a staircase's have opposite signs (``rho_+ < 0 < rho_-``). With
  ``q_+ = c_{Z+1} / (rho_+ c_1)`` and ``q_- = c_{Z-1} / (rho_- conj(c_1))``, a staircase gives
  ``q_+ = q_- = kappa e^{-iZ psi}``; ``|q_+ + q_-| / 2`` keeps it and cancels the modulation
  part. (On gear_sim data the predicted mesh-phase term is absent from the LTE: subtracting it
  made run-out look *more* like a staircase, so it is not subtracted.)
* The staircase's phase is known: the mesh line carries it. Load sharing makes each tooth's
  step take effect over that tooth's single-contact zone, and the healthy mesh ripple (the
  first mesh harmonic ``c_Z``) peaks in the same zone (the largest deflection); a step starts
  half a pitch before the zone's centre, so ``e^{-iZ psi} = -c_Z / |c_Z|``: a staircase has
  ``q_+ + q_-`` opposite in phase to ``c_Z``. Measured: within 5.4 deg in the noise-free
  quasi-static model (three pairs, either gear, both directions, 10-150 N m), and on the
  measured encoders of the labelled sets (600-3000 rpm) within 20 deg for nearly every eq. 3
  index error, because the sidebands ``Z +- 1`` and the mesh line pass through the same mesh
  dynamics. ``staircase_ratio`` is therefore *coherent*: the part of ``(q_+ + q_-) / 2`` along
  ``-c_Z / |c_Z|`` (negative: 0). Noise and mesh dynamics that are no staircase put sidebands at
  any phase; the coherent part keeps half their power and drops every one that points away
  (``coherent=False``, or a mesh line that does not stand out of the sideband floor: the
  modulus, as before).

* The staircase gain is measured where the index error has harmonics (issue 9, lte10). An
  eq. 3 error with 2-3 harmonics, or a local pitch defect, is a staircase at orders 2 and 3 too,
  with sidebands ``Z +- n`` tied to ``c_n`` by the same smearing gain (``rho_+-`` of order
  ``n``); run-out is order 1 alone. Where ``c_2`` or ``c_3`` stands
  :data:`NESTED_GAIN_FLOOR_MULTIPLE` times out of the sideband floor, their coherent gains
  ``k_n = Re((q_n+ + q_n-)/2 conj(-c_Z/|c_Z|))`` (weighted by ``|c_n|^2``) give ``kappa_hat``,
  and the order-1 line is split *after* the index part is fitted out (nested): the complex
  ``k_1 = (q_+ + q_-)/2 conj(-c_Z/|c_Z|)`` is ``kappa c_1,index / c_1``, so the index part is
  ``c_1 k_1 / kappa_hat`` and ``runout_um = |c_1| min(1, |1 - k_1 / kappa_hat|)``, with no
  calibrated gain and no tooth-sequence cap. On the labelled sets' two halves (ode3, measured
  encoders), ``|1 - k_1 / kappa_hat|`` of the pure eq. 3 index errors with harmonics below
  2000 rpm: median 0.14, 22 of 23 at most 0.34; of the combined faults 0.25-1.20. The limits:
  a run-out in phase with the index error's order-1 line changes only ``|k_1|``, so the split
  rests on ``kappa_hat`` being the order-1 gain; near the mesh resonance (above about 2200 rpm
  on these pairs) the gain varies from ``Z +- 1`` to ``Z +- 3`` (``k_2`` up to 5 x ``k_1``)
  and pure index errors reach 0.48. An eq. 3 error of one harmonic has nothing to measure the
  gain at: its once-per-turn part is a sampled sinusoid like run-out's, and the LTE tells them
  apart only by the sideband gain the load predicts (below). The run-out's own modulation of
  the mesh line (centre distance, mesh phase) is no help on the measured encoders: its
  sidebands ``Z +- 1`` on the 41 pure run-out targets of the tuning half are 1.2 x the sideband
  floor (median; 0.004 um per um of eccentricity).

The index amplitude uses the geometric mean of the two sidebands (``sqrt|c_{Z+1} c_{Z-1}|``),
less a multiple of the local noise floor (median of ``|c|`` over the other orders near ``Z``), so
a single spurious line does not make an index error.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from gear_analysis.dsp.demod import DemodResult, demodulate
from gear_analysis.errors import AnalysisError
from gear_analysis.dsp.spectra import order_spectrum


@dataclass(frozen=True)
class LteFeatures:
    """Fault features of one LTE TSA record (one gear, or the pair).

    Attributes
    ----------
    once_per_turn_um : float
        ``|c_1| r_b1``: amplitude of the once-per-turn displacement along the LOA [um].
    low_order_um : float
        ``sqrt(sum_{n=1..3} |c_n|^2) r_b1`` [um].
    mesh_um : float
        ``|c_Z| r_b1``: first mesh harmonic of the LTE [um].
    sideband_um : float
        Geometric mean of the two sidebands ``Z +- 1`` [um].
    sideband_floor_um : float
        Median ``|c_k| r_b1`` over ``k = Z +- (2 .. Z/2 - 1)`` (noise and non-synchronous leakage)
        [um].
    staircase_ratio : float
        The part of ``(q_+ + q_-) / 2`` in the staircase's phase, ``-c_Z / |c_Z|`` (see the
        module docstring; the modulus without a mesh line to refer to), less ``f floor /
        (sqrt|rho_+ rho_-| once_per_turn)``, at least 0 [1]: about ``kappa`` for a pure index
        error, 0 for a smooth once-per-turn error.
    index_um : float
        Index-error amplitude at order 1 explained by the staircase, ``/ kappa`` [um].
    runout_um : float
        Once-per-turn amplitude left unexplained by the staircase [um] (the smaller of the two
        sign choices); when the tooth sequence is not smooth (``tooth_step_um``), at most
        ``|c_1|`` less the mean of the tooth sequence's orders 2 and 3 (a broadband per-tooth
        error such as a local pitch defect carries about as much at order 1 as at its
        neighbours).
    tooth_step_um : float
        Largest deviation of the tooth sequence from its mean and its once-per-turn sinusoid
        [um]: the record averaged over each of the ``Z`` tooth pitches gives one value per
        tooth; run-out (smooth, order 1) leaves nothing, a local pitch defect leaves the
        displaced teeth. With the revolutions' residuals, each tooth's less
        ``tooth_floor_factor`` standard errors (:func:`tooth_step_excess`): what is not
        synchronous with the shaft does not count.
    mesh_force_n : float
        Nominal mesh force along the line of action, ``|T_out| / r_b2`` [N], from the nominal
        operating point (NaN when the window's torque is not known): the load that sets the
        expected staircase gain of an index error (``thresholds.ClassifierThresholds.
        load_gain``).
    tooth_step_t : float
        The largest tooth residual over its standard error across the window's revolutions
        [1] (:func:`tooth_step_t`; infinite without the revolutions): a tooth-wise error is the
        same in every revolution, a response not locked to the shaft scatters by its own size.
    measured_gain : float
        ``kappa_hat``: the staircase gain measured at orders 2 and 3 (module docstring) [1];
        NaN when neither order stands :data:`NESTED_GAIN_FLOOR_MULTIPLE` times out of the
        sideband floor (or the mesh line does not), and then ``runout_um`` is the estimate
        with the calibrated gain.
    """

    once_per_turn_um: float
    low_order_um: float
    mesh_um: float
    sideband_um: float
    sideband_floor_um: float
    staircase_ratio: float
    index_um: float
    runout_um: float
    tooth_step_um: float = 0.0
    mesh_force_n: float = float('nan')
    tooth_step_t: float = float('inf')
    measured_gain: float = float('nan')

    def as_dict(self) -> dict:
        """Feature name -> value."""
        return asdict(self)


def staircase_ratios(n_teeth: int, order: int = 1) -> tuple[float, float]:
    """``(rho_+, rho_-)`` of a sharp staircase at order ``n`` (see the module docstring)."""
    z = float(n_teeth)
    base = np.sinc(order / z)
    return float(np.sinc((z + order) / z) / base), float(np.sinc((z - order) / z) / base)


#: the mesh line ``c_Z`` is the staircase's phase reference only when it stands this many
#: times out of the sideband floor (below it its phase is noise)
MESH_REFERENCE_FLOOR_MULTIPLE = 3.0

#: orders 2 and 3 measure the staircase gain (``measured_gain``, the nested run-out split) only
#: when their line stands this many times out of the sideband floor (fixed, not tuned: 30 and
#: 40 give the tuning half's best 198/203, 20 and 50 197, 10 196; docs/analysis.md, Calibration)
NESTED_GAIN_FLOOR_MULTIPLE = 30.0

#: orders whose staircase gain stands for order 1's (run-out is order 1 alone)
NESTED_GAIN_ORDERS = (2, 3)

#: ... and only when their line is at least this fraction of the order-1 line: a harmonic of
#: the index error (0.2-0.6 of its first in the labelled sets), not the mesh's own nonlinear
#: response to a once-per-turn error (0.17 % of it on the exact LTE of the paper's 7 um case at
#: 10 N m, noise-free, where 30 x the floor alone let order 2 in at a gain of 1.53 against 0.34)
NESTED_GAIN_ORDER1_FRACTION = 0.05


def coherent_gain(c: np.ndarray, n_teeth: int, order: int) -> complex:
    """``(q_n+ + q_n-)/2`` in the mesh line's frame: ``kappa`` (real) for a staircase [1].

    ``q_n+ = c_{Z+n} / (rho_n+ c_n)``, ``q_n- = c_{Z-n} / (rho_n- conj(c_n))``, turned by
    ``conj(-c_Z / |c_Z|)`` (module docstring); for a staircase at order ``n`` explaining the
    part ``x`` of ``c_n`` this is ``kappa x``.
    """
    z = int(n_teeth)
    rho_p, rho_m = staircase_ratios(z, order)
    frame = -np.conj(c[z]) / abs(c[z])
    q_plus = c[z + order] / (rho_p * c[order])
    q_minus = c[z - order] / (rho_m * np.conj(c[order]))
    # Re((q_+ + q_-) frame / 2) is the coherent staircase_ratio; the complex value keeps the
    # part in quadrature (q_- enters conjugated, so that a rotation of c_n turns both alike)
    return complex(0.5 * (q_plus * frame + np.conj(q_minus * frame)))


def measured_staircase_gain(c: np.ndarray, n_teeth: int, floor: float,
                            multiple: float = NESTED_GAIN_FLOOR_MULTIPLE,
                            fraction: float = NESTED_GAIN_ORDER1_FRACTION) -> float:
    """``kappa_hat`` from orders 2 and 3 (NaN where neither stands out, or it is not > 0) [1].

    The real parts of :func:`coherent_gain` at the orders of :data:`NESTED_GAIN_ORDERS` whose
    line ``|c_n|`` is at least ``multiple`` times ``floor`` and ``fraction`` times ``|c_1|``,
    weighted by ``|c_n|^2``.
    """
    use = [n for n in NESTED_GAIN_ORDERS if abs(c[n]) >= multiple * floor
           and abs(c[n]) >= fraction * abs(c[1]) and abs(c[n]) > 0]
    if not use:
        return float('nan')
    w = np.array([abs(c[n]) ** 2 for n in use])
    k = np.array([coherent_gain(c, n_teeth, n).real for n in use])
    kappa = float(np.sum(w * k) / np.sum(w))
    return kappa if kappa > 0 else float('nan')


def lte_features(lte_record_rad, *, n_teeth: int, base_radius_1_m: float,
                 staircase_gain=1.0,
                 floor_factor: float = 2.0,
                 mesh_force_n: float = float('nan'),
                 coherent: bool = True, tooth_revolutions=None,
                 tooth_floor_factor: float = 0.0,
                 nested_multiple: float = NESTED_GAIN_FLOOR_MULTIPLE) -> LteFeatures:
    """Features of a one-revolution TSA of the LTE (eq. 5, gear-1 radians, direction of rotation).

    Parameters
    ----------
    lte_record_rad : array_like, shape (N,)
        TSA of the LTE on the shaft of the gear under test [rad of gear 1].
    n_teeth : int
        Teeth of the gear on that shaft [1].
    base_radius_1_m : float
        Base radius of gear 1 [m].
    staircase_gain : float or callable
        ``kappa``: sideband gain of the real (smeared) staircase relative to a sharp one [1], or
        a function of ``mesh_um`` returning it (the smearing grows with the mesh deflection).
    floor_factor : float
        Multiple of the sideband noise floor subtracted before the staircase estimate [1].
    mesh_force_n : float
        Nominal mesh force along the line of action [N] (NaN: not known), passed through to
        the features for the classifier's load-following index threshold.
    coherent : bool
        Take the staircase part of the sidebands in the phase the mesh line ``c_Z`` gives it
        (module docstring); False: its modulus, whatever its phase (the rule before).
    tooth_revolutions : array_like, shape (R, Z), optional
        :func:`tooth_residuals` of the revolutions the TSA averages [rad]: their scatter is
        the standard error that ``tooth_step_um`` is taken less of.
    tooth_floor_factor : float
        Standard errors taken off each tooth's residual before ``tooth_step_um``
        (:func:`tooth_step_excess`; 0 or no ``tooth_revolutions``: the plain largest
        residual) [1].
    nested_multiple : float
        Floor multiple at which orders 2 and 3 measure the staircase gain for the nested
        run-out split (module docstring; infinite: never, the estimate before lte10) [1].
    """
    spec = order_spectrum(lte_record_rad)
    c = spec.coefficient
    z = int(n_teeth)
    if 2 * z + 2 >= c.size:
        raise AnalysisError('the LTE record has too few samples per revolution for the features.')
    scale_um = base_radius_1_m * 1e6
    c1 = c[1]
    c_plus, c_minus = c[z + 1], c[z - 1]
    rho_p, rho_m = staircase_ratios(z, 1)
    rho = np.sqrt(abs(rho_p * rho_m))
    half = max(3, int(np.ceil(z / 2.0)))
    near = [z + k for k in range(2, half)] + [z - k for k in range(2, half)]
    floor = float(np.median(np.abs(c[near]))) if near else 0.0
    once = float(abs(c1))
    # Staircase-consistent part of the sidebands: for a staircase q+ = q- (= kappa e^{-iZ psi});
    # a modulation of the mesh line (AM, or PM such as the mesh-phase shift of a displacement)
    # puts sidebands of the same sign on both sides, where rho_+ and rho_- have opposite signs,
    # and cancels in the sum.
    mesh_line = c[z]
    reference = (coherent and abs(mesh_line) > MESH_REFERENCE_FLOOR_MULTIPLE * floor
                 and abs(mesh_line) > 1e-9 * once)
    if once > 0:
        q_plus = c_plus / (rho_p * c1)
        q_minus = c_minus / (rho_m * np.conj(c1))
        if reference:
            # a staircase's (q_+ + q_-) / 2 is kappa e^{-iZ psi} = -kappa c_Z / |c_Z|
            symmetric = max(0.0, float(np.real(-0.5 * (q_plus + q_minus)
                                               * np.conj(mesh_line) / abs(mesh_line))))
        else:
            symmetric = 0.5 * abs(q_plus + q_minus)
        staircase_ratio = max(0.0, symmetric - floor_factor * floor / (rho * once))
    else:
        staircase_ratio = 0.0
    sideband = float(np.sqrt(abs(c_plus) * abs(c_minus)))
    excess = max(0.0, sideband - floor_factor * floor)
    mesh_um = float(abs(c[z])) * scale_um
    kappa = float(staircase_gain(mesh_um)) if callable(staircase_gain) else float(staircase_gain)
    # The staircase cannot explain more than the order-1 line there is: at high speed the
    # sidebands also carry mesh dynamics (seen: 7 um "index" on a healthy 21/37 gear at 2250 rpm
    # whose order-1 line was 0.2 um, which then left a 7 um "run-out" residual).
    index_amp = min(excess / (rho * kappa), once)
    # Complex order-1 line the staircase explains, up to sign, scaled to the floor-corrected size.
    root = np.sqrt(c_plus * np.conj(c_minus) / (rho_p * rho_m) + 0j)
    c1_index = root / abs(root) * index_amp if abs(root) > 0 else 0.0 * root
    runout = min(abs(c1 - c1_index), abs(c1 + c1_index))
    residual, tooth_orders = _tooth_sequence_parts(np.asarray(lte_record_rad, dtype=float), z)
    if float(np.max(np.abs(residual))) > 0:
        runout = min(runout, max(0.0, once - float(np.mean(tooth_orders[1:3]))))
    measured = float('nan')
    if reference and once > 0 and math.isfinite(nested_multiple):
        measured = measured_staircase_gain(c, z, floor, nested_multiple)
        if math.isfinite(measured):
            # nested: the index part c_1 k_1 / kappa_hat fitted out first, run-out the rest,
            # at most the order-1 line (a gain near 0 from lines that are no staircase, as a
            # healthy window's non-synchronous content gives, would make it any size)
            runout = once * min(1.0, abs(1.0 - coherent_gain(c, z, 1) / measured))
    tooth_step = tooth_step_excess(residual, tooth_revolutions, tooth_floor_factor)
    step_t = tooth_step_t(residual, tooth_revolutions)
    return LteFeatures(
        once_per_turn_um=once * scale_um,
        low_order_um=float(np.sqrt(np.sum(np.abs(c[1:4]) ** 2))) * scale_um,
        mesh_um=mesh_um,
        sideband_um=sideband * scale_um,
        sideband_floor_um=floor * scale_um,
        staircase_ratio=float(staircase_ratio),
        index_um=float(index_amp) * scale_um,
        runout_um=float(runout) * scale_um,
        tooth_step_um=float(tooth_step) * scale_um, mesh_force_n=float(mesh_force_n),
        tooth_step_t=float(step_t), measured_gain=measured)


def tooth_residuals(records, n_teeth: int) -> np.ndarray:
    """Per-tooth deviation of each record's tooth sequence from its mean and order-1 sinusoid.

    Parameters
    ----------
    records : array_like, shape (N,) or (R, N)
        One-revolution records (the TSA, or the revolutions it averages) [rad].
    n_teeth : int
        Teeth of the gear on that shaft [1].

    Returns
    -------
    ndarray, shape (Z,) or (R, Z)
        ``tooth mean - mean - order-1 fit`` per tooth [rad]. Linear in the record, so the
        residuals of the revolutions average to the residual of their TSA.
    """
    a = np.asarray(records, dtype=float)
    if a.ndim == 1:
        return _tooth_sequence_parts(a, int(n_teeth))[0]
    return np.array([_tooth_sequence_parts(r, int(n_teeth))[0] for r in a])


def tooth_step_excess(residual: np.ndarray, revolution_residuals, factor: float) -> float:
    """``max_k max(0, |r_k| - factor se_k)``: the tooth step less ``factor`` standard errors [rad].

    ``se_k`` is the standard error of tooth ``k``'s residual over the revolutions of the
    window (their scatter over ``sqrt(R)``). A tooth-wise error is synchronous with its shaft:
    the same in every revolution, so its standard error is that of the noise. Content that is
    not synchronous, but near enough to an order of the shaft that a short window does not
    average it out (the encoder count quantisation beating with the sample rate, a line of the
    other shaft or of the bearings a few hundredths of an order from an integer one), turns
    from one revolution to the next, and its scatter is of its own size.
    """
    r = np.abs(np.asarray(residual, dtype=float))
    revs = None if revolution_residuals is None else np.asarray(revolution_residuals, float)
    if factor <= 0 or revs is None or revs.ndim != 2 or revs.shape[0] < 2:
        return float(np.max(r))
    se = revs.std(axis=0, ddof=1) / np.sqrt(revs.shape[0])
    return float(np.max(np.maximum(0.0, r - factor * se)))


def tooth_step_t(residual: np.ndarray, revolution_residuals) -> float:
    """``|r_k| / se_k`` at the tooth of the largest residual ``r_k`` [1] (inf: not known).

    ``se_k`` as in :func:`tooth_step_excess`; infinite without two or more revolutions, or
    where the scatter is exactly 0.
    """
    r = np.abs(np.asarray(residual, dtype=float))
    revs = None if revolution_residuals is None else np.asarray(revolution_residuals, float)
    if revs is None or revs.ndim != 2 or revs.shape[0] < 2 or r.size == 0:
        return float('inf')
    k = int(np.argmax(r))
    se = float(revs[:, k].std(ddof=1)) / np.sqrt(revs.shape[0])
    return float(r[k] / se) if se > 0 else float('inf')


def _tooth_sequence_parts(record: np.ndarray, z: int) -> tuple[np.ndarray, np.ndarray]:
    """``(tooth mean - mean - order-1 fit per tooth, |c_1..c_3| of the tooth sequence)`` [rad]."""
    # Resample the (band-limited) record onto 32 points per tooth pitch so that every pitch
    # averages exactly as many points: unequal windows would leak a smooth error into orders 2+.
    n, per = record.size, 32
    m = z * per
    spec = np.fft.rfft(record)
    keep = np.zeros(m // 2 + 1, dtype=complex)
    k = min(keep.size, spec.size)
    keep[:k] = spec[:k]
    if m % 2 == 0 and k == keep.size:
        keep[-1] = keep[-1].real
    e = (np.fft.irfft(keep, n=m) * (m / n)).reshape(z, per).mean(axis=1)
    c = np.fft.rfft(e) * (2.0 / z)
    k = np.arange(z)
    smooth = np.mean(e) + np.real(c[1] * np.exp(2j * np.pi * k / z))
    return e - smooth, np.abs(c[1:4])


@dataclass(frozen=True)
class DemodFeatures:
    """Shaft-order content of the AM and PM of one mesh harmonic (the paper's Figs. 21-23).

    Attributes
    ----------
    am_order1 : float
        Order-1 amplitude of the AM [1].
    pm_order1_rad : float
        Order-1 amplitude of the PM [rad].
    pm_high_to_order1 : float
        ``sqrt(sum_{k=2..B} |PM_k|^2) / |PM_1|`` [1]: broadband (tooth-wise) versus
        once-per-turn phase modulation.
    am_high_to_order1 : float
        The same for the AM [1].
    """

    am_order1: float
    pm_order1_rad: float
    pm_high_to_order1: float
    am_high_to_order1: float

    def as_dict(self) -> dict:
        """Feature name -> value."""
        return asdict(self)


def demod_features(record=None, *, n_teeth: int = 0, harmonic: int = 2,
                   half_width_orders: int | None = None,
                   result: DemodResult | None = None) -> DemodFeatures:
    """AM/PM features of mesh harmonic ``m`` of a vibration TSA record.

    Pass ``result`` instead of the record to reuse a demodulation already made.
    """
    if result is None:
        result = demodulate(record, n_teeth=n_teeth, harmonic=harmonic,
                            half_width_orders=half_width_orders)
    am = result.am_spectrum().amplitude
    pm = result.pm_spectrum().amplitude
    b = result.half_width_orders

    def ratio(a):
        high = float(np.sqrt(np.sum(a[2:b + 1] ** 2)))
        return high / a[1] if a[1] > 0 else float('inf')

    return DemodFeatures(am_order1=float(am[1]), pm_order1_rad=float(pm[1]),
                         pm_high_to_order1=float(ratio(pm)), am_high_to_order1=float(ratio(am)))
