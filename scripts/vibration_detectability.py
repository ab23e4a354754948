#!/usr/bin/env python3
r"""How much can vibration detect: an ideal-observer (clairvoyant) bound on the labelled set.

For every faulty target of the held-out half of set A and of set B of
``scripts/make_vibration_dataset.py`` (same cases, seeds and halves), the *deflection* of the
matched filter that knows the exact fault signature (Kay, *Fundamentals of Statistical Signal
Processing*, Vol. II: Detection Theory, 1998, sec. 4.3-4.5, the generalised matched filter and
its deflection coefficient; Neyman-Pearson detection of a known signal in Gaussian noise)::

    d^2 = Delta^T C^-1 Delta,        P_D = Q(Q^-1(P_FA) - d)

``Delta`` is the tachometer TSA of every accelerometer channel the rule uses, formed exactly as
:func:`gear_analysis.diagnosis.sources.analyze_vibration` forms it, of the case simulated
*without accelerometer noise* minus that of its *healthy twin* (the same case, the target's
fault removed; for a combined fault also the twin without only the run-out, the bound for
telling "combined" from "index error", and the twin without only the index error). ``C`` is the
TSA covariance of the case's white accelerometer noise through the same chain: the noise is
added after the housing response and the anti-alias filter
(:mod:`gear_sim.dynamics.measurement`, stage 3), independently per sample and channel, so a
noise-only signal through the same (linear) foreign-shaft subtraction and TSA, with the case's
own tachometer angles, is its TSA noise. Whitening: the TSA of stationary white noise is
(nearly) circulant, so it is diagonal in the record's DFT; the per-order variance ``v_k`` is
measured from ``K = 30`` seeded noise-only realisations (x the channels, which share the map),
and only the orders in the TSA's anti-alias passband (``v_k >= v_median / 2``) are used.
Checked per case on 10 further, independent realisations: the matched-filter statistic
``T = Delta^T C^-1 n / d`` of noise-only ``n`` must have unit variance. The ADC (24 bits, step
5.8e-4 m/s^2) is left out of the noise (its quantisation variance is < 1e-5 of the smallest
noise setting's).

A P_D is the most any detector working on that TSA record can reach at that false-alarm rate
(Neyman-Pearson): a detector that does not know the healthy twin cannot beat it. Printed: the
deflections per class, the rule's misses with their deflection, and the upper bound on the
overall accuracy (healthy targets all right, faulty ones detected with P_D, combined ones needing
both parts: ``min(P_D(run-out twin), P_D(index twin))``; discrimination assumed perfect) per
half, per noise level and per torque. Results per case are cached under ``--cache``. Usage::

    nice -n 10 .venv/bin/python scripts/vibration_detectability.py --jobs 2 \
        --cache /tmp/vibbound_cache
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.stats import chi2, norm

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'scripts')] + [str(ROOT / 'src' / p)
                                          for p in ('gear_analysis', 'gear_sim', 'gear_rig')]

import make_vibration_dataset as mvd  # noqa: E402
from gear_analysis.diagnosis import sources  # noqa: E402
from gear_analysis.diagnosis import vibration as vb  # noqa: E402
from gear_analysis.diagnosis.pipeline import AnalysisSettings  # noqa: E402
from gear_analysis.dsp.tsa import tsa  # noqa: E402

INDEX_KEYS = ('index_error_amplitudes_m', 'index_error_reference_tooth', 'index_error_phase_rad',
              'index_error_left_table_m', 'index_error_right_table_m')
RUNOUT_KEYS = ('runout_eccentricity_m', 'runout_angle_rad')
#: noise-only realisations for the covariance and for the unit-variance check
K_COV, K_CHECK = 30, 10
#: bumped when the method changes (older cached results are redone)
VERSION = 4


# ------------------------------------------------------------------------------- the TSA chain
@contextlib.contextmanager
def captured_tsas():
    """Record the TSA (``TsaResult``) that ``analyze_vibration`` hands to its feature step.

    Yields a dict ``n_teeth -> TsaResult`` filled as the rule runs (one per target); the
    feature function is called through unchanged, so the verdict is the rule's own.
    """
    seen = {}
    real = vb.vibration_features

    def spy(res, **kw):
        seen[len(seen)] = res
        return real(res, **kw)

    vb.vibration_features = spy
    try:
        yield seen
    finally:
        vb.vibration_features = real


class TsaChain:
    """The linear map from accelerometer samples to each target's TSA, as the rule forms it.

    Replays :func:`gear_analysis.diagnosis.sources.analyze_vibration` up to its TSA (the same
    private helpers, the same order tracking from the tachometers, window, foreign-shaft
    subtraction and resampling) for any matrix of accelerometer-like columns, so noise-only
    columns go through exactly the map the signal went through. :meth:`check` compares it with
    the TSA the rule itself formed.
    """

    def __init__(self, signals, geometry, settings: AnalysisSettings):
        self.signals, self.geometry, self.settings = signals, geometry, settings
        index = np.asarray(signals.sample_index, dtype=np.int64)
        z1, z2 = geometry.n_teeth_1, geometry.n_teeth_2
        w = settings.window_revolutions
        names = list(signals.accelerometer_names)
        self.targets = ([('pair', 1, sources.SHAFT_ALL)] if geometry.is_one_to_one else
                        [('gear_1', 1, vb.SHAFT_ACCELEROMETERS[1]),
                         ('gear_2', 2, vb.SHAFT_ACCELEROMETERS[2])])
        shafts = (1,) if geometry.is_one_to_one else (1, 2)
        span_rad = (w + 1.5) * 2.0 * np.pi
        angles, sel_all = sources._window_angles(signals, shafts, index, span_rad)
        phi1 = angles[1][0][sources._rows(sel_all)]
        sel_all = sel_all[phi1 >= phi1[-1] - span_rad]
        breaks = np.flatnonzero(np.diff(index[sel_all]) != 1) + 1
        edges = np.concatenate(([0], breaks, [sel_all.size]))
        self.segments = [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
        self.angles, self.sel = angles, sel_all
        self.rows = sources._rows(sel_all)
        every = [i for i, c in enumerate(names) if c in sources.ALL_ACCELEROMETERS]
        self.cols = {}
        for target, _, wanted in self.targets:
            own = [names.index(c) for c in wanted if c in names]
            self.cols[target] = own + [i for i in every if i not in own]
        self.names = names
        self.z = {'pair': z1, 'gear_1': z1, 'gear_2': z2}
        self.n_rev = {'pair': w, 'gear_1': w, 'gear_2': max(2, int(w * z1 / z2))}

    @property
    def n_rows(self) -> int:
        """Samples of the window (rows of a column matrix for :meth:`tsa_of`)."""
        return int(self.sel.size)

    def tsa_of(self, target: str, x: np.ndarray, *, full: bool = False):
        """TSA record (n_per_rev, columns) of ``x`` (n_rows, columns), one channel a column.

        With ``full`` the ``TsaResult`` (revolutions included).
        """
        gear = 2 if target == 'gear_2' else 1
        phi = self.angles[gear][0][self.rows]
        fs, st = self.signals.fs_hz, self.settings
        if not self.geometry.is_one_to_one:
            other = 1 if gear == 2 else 2
            z_self, z_other = (self.z['gear_1'], self.z['gear_2'])[::(1 if gear == 1 else -1)]
            x = x - sources._foreign(x, self.angles[other][0][self.rows], fs=fs, settings=st,
                                     segments=self.segments, z_self=z_self, z_other=z_other)
        res = tsa(x, phi, fs=fs, n_per_rev=st.n_per_rev, segments=self.segments,
                  n_revolutions=self.n_rev[target], check_finite=False)
        return res if full else res.average

    def signal_tsa(self, target: str, *, full: bool = False):
        """TSA (n_per_rev, channels) of the recorded accelerometers, the rule's channel order.

        With ``full`` the ``TsaResult``.
        """
        acc = np.asarray(self.signals.accelerometers, dtype=float)
        return self.tsa_of(target, np.ascontiguousarray(acc[self.rows][:, self.cols[target]]),
                           full=full)

    def channel_names(self, target: str) -> list:
        """Accelerometer channel of each TSA column of :meth:`signal_tsa`."""
        return [self.names[c] for c in self.cols[target]]


def rule_tsas(signals, geometry, settings) -> dict:
    """The TSA average the rule formed, per target (from :func:`captured_tsas`)."""
    with captured_tsas() as seen:
        d = sources.analyze_vibration(signals, geometry, settings=settings)
    return {g.target: seen[i].average for i, g in enumerate(d.gears)}


# ------------------------------------------------------------------------------ the statistics
def bin_weights(n_per_rev: int) -> np.ndarray:
    """Weight of each rfft bin in a quadratic form over the record (1 at DC, Nyquist; else 2)."""
    w = np.full(n_per_rev // 2 + 1, 2.0)
    w[0] = w[-1] = 1.0
    return w


def noise_spectra(chain: TsaChain, target: str, sigma: float, k: int, seed) -> np.ndarray:
    """The rfft of the TSA of ``k`` noise-only realisations, shape (k, bins, channels).

    White Gaussian noise of RMS ``sigma`` [m/s^2] per sample and channel (seeded), through
    :meth:`TsaChain.tsa_of` with the case's angles; realisations batched as columns.
    """
    rng = np.random.default_rng(seed)
    c = len(chain.cols[target])
    out = []
    per = max(1, 96 // c)                           # realisations per TSA call
    for start in range(0, k, per):
        m = min(per, k - start)
        x = sigma * rng.standard_normal((chain.n_rows, m * c))
        rec = chain.tsa_of(target, x)
        out.append(np.fft.rfft(rec, axis=0).T.reshape(m, c, -1).transpose(0, 2, 1))
    return np.concatenate(out, axis=0)


def whitening(spectra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-order noise variance and the passband.

    ``v_k = E|N_k|^2`` pooled over realisations and channels; the passband mask is
    ``v_k >= median(v) / 2`` (the TSA anti-alias filter's -3 dB band).
    """
    v = np.mean(np.abs(spectra) ** 2, axis=(0, 2))
    n = v.size
    ref = float(np.median(v[1: int(0.6 * n)]))
    return v, v >= 0.5 * ref


def deflection(delta_spec: np.ndarray, v: np.ndarray, band: np.ndarray) -> np.ndarray:
    """Per (bin, channel) contribution to ``d^2`` of a TSA difference spectrum (bins, channels)."""
    w = bin_weights(2 * (v.size - 1)) * band
    return w[:, None] * np.abs(delta_spec) ** 2 / v[:, None]


def mf_statistic(delta_spec, noise_spec, v, band) -> np.ndarray:
    """Matched-filter statistic ``Delta^T C^-1 n / d`` of each noise realisation (k,)."""
    w = bin_weights(2 * (v.size - 1)) * band
    d = math.sqrt(float(np.sum(deflection(delta_spec, v, band))))
    num = np.sum(w[None, :, None] * np.real(np.conj(delta_spec)[None] * noise_spec)
                 / v[None, :, None], axis=(1, 2))
    return num / d


def q_inv(p: float) -> float:
    """``Q^-1(p)``, the upper-tail standard normal quantile."""
    return float(norm.isf(p))


def p_detect(d, p_fa: float):
    """Neyman-Pearson detection probability of a known signal of deflection ``d`` at ``p_fa``."""
    return norm.sf(q_inv(p_fa) - np.asarray(d, dtype=float))


# ------------------------------------------------------------------------------------ per case
def target_gears(case: dict, target: str) -> tuple:
    """The gears whose faults belong to ``target`` (both for a 1:1 pair)."""
    return ('gear_1', 'gear_2') if target == 'pair' else (target,)


def variant(case: dict, target: str, remove: tuple) -> dict:
    """``case`` without accelerometer noise, the ``remove`` keys of the target's faults dropped."""
    c = copy.deepcopy(case)
    c['accelerometer_noise_m_s2'] = 0.0
    for g in target_gears(case, target):
        c['faults'][g] = {k: v for k, v in c['faults'][g].items() if k not in remove}
    return c


def order_masks(n_bins: int, z: int, n_per_rev: int) -> dict:
    """Order subsets (bool over rfft bins).

    ``rule``: the rule's mesh bands (harmonics ``m = 1..M`` of
    :func:`vibration.n_mesh_harmonics`, orders ``m Z +- B``) without the carriers ``m Z``;
    ``sidebands``: every order but DC and the carriers ``m Z`` (what a detector that does not
    know the healthy carrier amplitudes can use); ``pm1``: the first sidebands ``m Z +- 1`` of
    every mesh harmonic in the passband (a once-per-turn modulation), ``pm1_rule`` those of
    the rule's harmonics ``m <= M``.
    """
    k = np.arange(n_bins)
    half = int(math.ceil(z / 2.0)) - 1
    m_max = vb.n_mesh_harmonics(z, n_per_rev)
    carrier = (k % z == 0)
    rule = (k >= z - half) & (k <= m_max * z + half) & ~carrier
    pm1 = (k >= z - 1) & ((k % z == 1) | (k % z == z - 1))
    return {'rule': rule, 'sidebands': (k > 0) & ~carrier, 'pm1': pm1,
            'pm1_rule': pm1 & (k <= m_max * z + 1)}


def order_groups(contrib: np.ndarray, z: int) -> dict:
    """Share of ``d^2`` (summed over channels) by order group, and the five largest orders.

    Groups: shaft orders 1-3, mesh harmonics with their +-3 sidebands, the rest.
    """
    per = contrib.sum(axis=1)
    total = float(per.sum()) or 1.0
    k = np.arange(per.size)
    low = (k >= 1) & (k <= 3)
    dist = np.abs(((k + z // 2) % z) - z // 2)
    mesh = (k >= z - 3) & (dist <= 3)
    top = np.argsort(per)[::-1][:5]
    return {'low_1_3': float(per[low].sum() / total), 'mesh_pm3': float(per[mesh].sum() / total),
            'other': float(per[~low & ~mesh].sum() / total),
            'top_orders': [int(i) for i in top],
            'top_share': [round(float(per[i] / total), 3) for i in top]}


def run_case(args) -> dict:
    """Deflections of every faulty target of one case (cached as JSON)."""
    case, cache = args
    path = Path(cache) / f'set{case["seed_set"]}_case_{case["id"]:04d}.json'
    if path.exists():
        out = json.loads(path.read_text())
        if out.get('version') == VERSION:
            return out
    t0 = time.process_time()
    settings = AnalysisSettings(window_revolutions=case.get('window', mvd.WINDOW),
                                vibration_window_revolutions=case.get('window', mvd.WINDOW))
    truth = mvd.target_labels(case)
    sigma = float(case['accelerometer_noise_m_s2'])
    out = {'version': VERSION, 'seed_set': case['seed_set'], 'id': case['id'], 'targets': {}}
    faulty = {t: lab for t, lab in truth.items() if lab != 'healthy'}
    if not faulty:
        path.write_text(json.dumps(out))
        return out
    try:
        sig, geo = mvd.simulate(variant(case, 'pair', ()))
    except Exception as exc:                      # the simulator cannot run it: left out
        out['error'] = f'{type(exc).__name__}: {exc}'
        path.write_text(json.dumps(out))
        return out
    chain = TsaChain(sig, geo, settings)
    rule = rule_tsas(sig, geo, settings)
    for ti, (target, lab) in enumerate(sorted(faulty.items())):
        res = chain.signal_tsa(target, full=True)
        base = res.average
        # the noise-free run's own revolution-to-revolution scatter of the mean (its
        # asynchronous content: what a scatter-referenced test such as the rule's sees besides
        # the sensor noise), per (order, channel), in the units of rfft(average)
        revs = np.fft.rfft(res.revolutions, axis=1)
        scatter = np.var(revs, axis=0, ddof=1) / revs.shape[0]
        rec = {'label': lab, 'chain_vs_rule_max_abs': float(np.max(np.abs(base - rule[target]))),
               'rms_m_s2': float(np.sqrt(np.mean(base ** 2)))}
        twins = {'full': INDEX_KEYS + RUNOUT_KEYS}
        if lab == 'index_error+runout':
            twins.update(no_runout=RUNOUT_KEYS, no_index=INDEX_KEYS)
        deltas, twin_spec = {}, None
        for name, keys in twins.items():
            s2, g2 = mvd.simulate(variant(case, target, keys))
            twin = TsaChain(s2, g2, settings).signal_tsa(target)
            deltas[name] = np.fft.rfft(base - twin, axis=0)
            if name == 'full':
                twin_spec = np.fft.rfft(twin, axis=0)
        spectra = noise_spectra(chain, target, sigma, K_COV + K_CHECK,
                                [case['seed'], ti, 4242])
        v, band = whitening(spectra[:K_COV])
        rec['n_band_orders'] = int(band.sum())
        rec['channels'] = chain.channel_names(target)
        rec['shaft_hz'] = float(res.mean_shaft_frequency_hz)
        rec['z'] = int(chain.z[target])
        rec['m_max'] = int(vb.n_mesh_harmonics(chain.z[target], settings.n_per_rev))
        z = chain.z[target]
        masks = order_masks(v.size, z, settings.n_per_rev)
        wts = bin_weights(settings.n_per_rev) * band
        # the healthy twin's own content at those orders (the clutter a detector that does
        # not know the twin must tell the fault from), whitened the same way
        hc = deflection(twin_spec, v, band)
        for mname, mask in masks.items():
            rec[f'h_{mname}'] = math.sqrt(float(hc[mask].sum()))
        for name, dsp in deltas.items():
            contrib = deflection(dsp, v, band)
            d = math.sqrt(float(contrib.sum()))
            r = {'d': d, 'd_channel': [math.sqrt(float(x)) for x in contrib.sum(axis=0)]}
            for mname, mask in masks.items():
                r[f'd_{mname}'] = math.sqrt(float(contrib[mask].sum()))
            r['d_with_scatter'] = math.sqrt(float(np.sum(
                wts[:, None] * np.abs(dsp) ** 2 / (v[:, None] + scatter))))
            if d > 0:
                r['mf_check'] = [float(x) for x in mf_statistic(dsp, spectra[K_COV:], v, band)]
                r.update(order_groups(contrib, z))
            rec[name] = r
        out['targets'][target] = rec
    out['cpu_s'] = time.process_time() - t0
    path.write_text(json.dumps(out))
    return out


# ----------------------------------------------------------------------------------- reporting
def halves(seed: int, n_cases: int, holdout_seed: int, holdout_cases: int, rule_cache: str):
    """The held-out half of set A and set B: the rule's cached results.

    Split as ``make_vibration_dataset.main`` splits them (``split_halves``, by case id).
    """
    cases = mvd.make_cases(n_cases, seed) + mvd.make_cases(holdout_cases, holdout_seed)
    res = [mvd.run_case((c, rule_cache)) for c in cases]
    res = [r for r in res if 'sim_error' not in r]
    set_a = sorted([r for r in res if r['seed_set'] == seed], key=lambda r: r['id'])
    set_b = [r for r in res if r['seed_set'] == holdout_seed]
    _, hold = mvd.split_halves(set_a, n_cases, seed)
    return hold, set_b


#: the deflections reported: clairvoyant (all passband orders); without the mesh carriers, in
#: the rule's mesh bands only; and with the noise-free run's own revolution scatter added to the
#: noise (what a scatter-referenced test faces)
D_KEYS = (('d', 'clairvoyant, all orders'),
          ('d_sidebands', 'no carriers m Z'),
          ('d_rule', 'rule bands m <= M, no carriers'),
          ('d_with_scatter', 'all orders, noise + run scatter'))


def bound_rows(part, bounds):
    """One row per target: label, rule verdict and the deflections of each twin."""
    rows = []
    for r in part:
        verdicts = mvd.vib_verdicts(r, vb.VIBRATION_CALIBRATED)
        b = bounds[(r['seed_set'], r['id'])]
        for target, lab in r['truth'].items():
            row = {'case': r, 'target': target, 'label': lab, 'verdict': verdicts[target],
                   'noise': r['accelerometer_noise_m_s2'], 'torque': r['torque_n_m']}
            if lab != 'healthy':
                t = b['targets'][target]
                row['rec'] = t
                for key, _ in D_KEYS:
                    row[key] = t['full'][key]
                    if lab == 'index_error+runout':
                        row[key + '/runout'] = t['no_runout'][key]
                        row[key + '/index'] = t['no_index'][key]
            rows.append(row)
    return rows


def bound_p(row, p_fa, key='d') -> float:
    """Upper bound on the probability that this target is read right (deflection ``key``)."""
    if row['label'] == 'healthy':
        return 1.0
    p = float(p_detect(row[key], p_fa))
    if row['label'] == 'index_error+runout':
        p = min(p, float(p_detect(row[key + '/runout'], p_fa)),
                float(p_detect(row[key + '/index'], p_fa)))
    return p


def kind_of(row) -> str:
    """Class for the tables: index eq.3 / index table / runout / combined."""
    lab = row['label']
    if lab == 'runout':
        return 'runout'
    if lab == 'index_error+runout':
        return 'combined'
    kinds = row['case']['kinds'].values()
    return 'index table' if any(k == 'table' for k in kinds) else 'index eq.3'


CLASSES = ('index eq.3', 'index table', 'runout', 'combined')


def _bins(ds) -> str:
    ds = np.asarray(ds)
    return (f'{np.sum(ds < 2)} | {np.sum((ds >= 2) & (ds < 4))} | '
            f'{np.sum((ds >= 4) & (ds < 6))} | {np.sum(ds >= 6)} | {np.median(ds):.1f}')


def print_report(name, rows, p_fas):
    """The per-half tables."""
    faulty = [r for r in rows if r['label'] != 'healthy']
    print(f'\n=== {name}: {len(rows)} targets, {len(rows) - len(faulty)} healthy, '
          f'{len(faulty)} faulty')
    print("\ndeflection per class (full twin: the target's fault removed; combined: also the "
          'run-out twin = combined vs index error):')
    print('| class | deflection | n | d < 2 | 2-4 | 4-6 | > 6 | median |')
    print('|---|---|---|---|---|---|---|---|')
    for key, desc in D_KEYS:
        for cl in CLASSES:
            sub = [r for r in faulty if kind_of(r) == cl]
            if sub:
                print(f'| {cl} | {desc} | {len(sub)} | {_bins([r[key] for r in sub])} |')
        comb = [r for r in faulty if r['label'] == 'index_error+runout']
        if comb:
            print(f'| combined, run-out twin | {desc} | {len(comb)} | '
                  f'{_bins([r[key + "/runout"] for r in comb])} |')
    print("\nthe fault signature against the healthy twin's own content at the same orders "
          '(whitened norms; median and range of the ratio d / h):')
    print('| class | orders | n | median d / h | min | max |')
    print('|---|---|---|---|---|---|')
    for cl in CLASSES:
        sub = [r for r in faulty if kind_of(r) == cl]
        for key in ('sidebands', 'rule'):
            q = [r['rec']['full'][f'd_{key}'] / max(r['rec'][f'h_{key}'], 1e-300) for r in sub]
            if q:
                print(f'| {cl} | {key} | {len(q)} | {np.median(q):.3g} | {np.min(q):.3g} | '
                      f'{np.max(q):.3g} |')
    for label, p_fa in p_fas:
        print(f'\nP_FA = {p_fa:.3g} per test ({label}), Q^-1 = {q_inv(p_fa):.3f}; bound = '
              f'healthy right + sum of P_D (clairvoyant d; in brackets the other deflections '
              f'in the order {", ".join(k for k, _ in D_KEYS[1:])}):')
        print('| subset | targets | healthy | faulty | expected misses (bound) | rule: faulty '
              'read wrong | accuracy bound | rule accuracy |')
        print('|---|---|---|---|---|---|---|---|')
        subsets = [('all', rows)]
        subsets += [(f'noise {s:g} m/s^2', [r for r in rows if r['noise'] == s])
                    for s in (0.05, 0.5, 2.0)]
        subsets += [('torque < 40 N m', [r for r in rows if r['torque'] < 40.0]),
                    ('torque >= 40 N m', [r for r in rows if r['torque'] >= 40.0])]
        subsets += [(f'class {cl}', [r for r in faulty if kind_of(r) == cl]) for cl in CLASSES]
        for sname, sub in subsets:
            fl = [r for r in sub if r['label'] != 'healthy']
            rule_wrong = sum(1 for r in fl if r['verdict'] != r['label'])
            rule_ok = sum(1 for r in sub if r['verdict'] == r['label'])
            miss, acc = [], []
            for key, _ in D_KEYS:
                ps = [bound_p(r, p_fa, key) for r in sub]
                miss.append(sum(1.0 - p for r, p in zip(sub, ps) if r['label'] != 'healthy'))
                acc.append(100.0 * sum(ps) / max(1, len(sub)))
            ms = f'{miss[0]:.1f} (' + ', '.join(f'{m:.1f}' for m in miss[1:]) + ')'
            ac = f'{acc[0]:.1f} % (' + ', '.join(f'{a:.1f}' for a in acc[1:]) + ')'
            print(f'| {sname} | {len(sub)} | {len(sub) - len(fl)} | {len(fl)} | {ms} | '
                  f'{rule_wrong} | {ac} | {100.0 * rule_ok / max(1, len(sub)):.1f} % |')


def top_order(rec: dict) -> tuple:
    """The order carrying most of ``d^2``: (order, mesh harmonic m, offset j, frequency [Hz])."""
    k = rec['full']['top_orders'][0]
    z = rec['z']
    m = int(round(k / z))
    return k, m, k - m * z, k * rec['shaft_hz']


def fault_um(case: dict, target: str) -> str:
    """The target's fault amplitudes [um], as text.

    ``e``: run-out eccentricity; ``i``: index amplitude (the first eq. 3 harmonic, or the
    largest tooth of a table).
    """
    out = []
    for g in target_gears(case, target):
        f = case['faults'][g]
        if 'index_error_amplitudes_m' in f:
            out.append(f'i {f["index_error_amplitudes_m"][0] * 1e6:.1f}')
        if 'index_error_left_table_m' in f:
            out.append(f'i {max(abs(x) for x in f["index_error_left_table_m"]) * 1e6:.1f}')
        if 'runout_eccentricity_m' in f:
            out.append(f'e {f["runout_eccentricity_m"] * 1e6:.1f}')
    return ', '.join(out)


def print_misses(name, rows, p_fa):
    """The rule's misses of faulty targets with their deflections."""
    print(f"\n{name}: the rule's misses of faulty targets (P_D at P_FA {p_fa:g}); d: "
          f'clairvoyant / no carriers / rule bands / with run scatter; d and the healthy twin h '
          f'at m Z +- 1 (all m in the passband / m <= M); channels: the two largest per-channel '
          f'd; d^2 share in shaft orders 1-3 / mesh orders m Z +-3 / other; the largest order')
    print('| case | pair | target | truth | rule | kind | um | rpm | N m | noise | d | d run-out '
          'twin | d, h at m Z +- 1 | P_D | channels (d) | d^2 share | top order |')
    print('|---' * 17 + '|')
    for r in rows:
        if r['label'] == 'healthy' or r['verdict'] == r['label']:
            continue
        c, t = r['case'], r['rec']
        full = t['full']
        ch = sorted(zip(full['d_channel'], t['channels']), reverse=True)[:2]
        chs = ', '.join(f'{n} {d:.0f}' for d, n in ch)
        kinds = ','.join(f'{g[-1]}:{k}' for g, k in c['kinds'].items()) or '-'
        ds = ' / '.join(f'{r[k]:.1f}' for k, _ in D_KEYS)
        dr = (' / '.join(f'{r[k + "/runout"]:.1f}' for k, _ in D_KEYS)
              if r['label'] == 'index_error+runout' else '-')
        pm = (f'{full["d_pm1"]:.0f} / {full["d_pm1_rule"]:.0f}; {t["h_pm1"]:.0f} / '
              f'{t["h_pm1_rule"]:.0f}')
        grp = (f'{full.get("low_1_3", 0):.2f} / {full.get("mesh_pm3", 0):.2f} / '
               f'{full.get("other", 0):.2f}')
        k, m, j, hz = top_order(t)
        rpm = abs(c['speed_rad_s']) * 60 / 2 / math.pi
        print(f'| {c["seed_set"]}/{c["id"]} | {c["z1"]}/{c["z2"]} | {r["target"]} | '
              f'{r["label"]} | {r["verdict"]} | {kinds} | {fault_um(c, r["target"])} | '
              f'{rpm:.0f} | {c["torque_n_m"]:.0f} | '
              f'{c["accelerometer_noise_m_s2"]:g} | {ds} | {dr} | {pm} | '
              f'{bound_p(r, p_fa):.3f} | {chs} | {grp} | {k} = {m} Z {j:+d}, {hz:.0f} Hz '
              f'(M = {t["m_max"]}) |')


def print_runout_detail(name, rows):
    """Run-out targets by the rule's verdict: where their deflection lies."""
    ro = [r for r in rows if r['label'] == 'runout']
    print(f"\n{name}: run-out targets by the rule's verdict (medians; the top order is the "
          f'one carrying most of d^2, in Hz; "above M": its mesh harmonic is above the rule\'s '
          f"M; d/h: the signature against the healthy twin's own content at m Z +- 1)")
    print('| rule verdict | n | d | d at m Z +- 1, all m | same, m <= M | top order Hz | top '
          'order above M | d/h at m Z +- 1, all m | d/h, m <= M | e [um] | rpm | N m | noise '
          '0.05 / 0.5 / 2 | pairs 28/28, 25/31, 21/37 |')
    print('|---' * 14 + '|')
    for verdict in ('runout', 'healthy', 'index_error'):
        sub = [r for r in ro if r['verdict'] == verdict]
        if not sub:
            continue
        t = [r['rec'] for r in sub]
        tops = [top_order(x) for x in t]
        above = sum(1 for (k, m, j, hz), x in zip(tops, t) if m > x['m_max'])

        def med(f):
            return float(np.median([f(x) for x in t]))
        print(f'| {verdict} | {len(sub)} | {med(lambda x: x["full"]["d"]):.0f} | '
              f'{med(lambda x: x["full"]["d_pm1"]):.0f} | '
              f'{med(lambda x: x["full"]["d_pm1_rule"]):.1f} | '
              f'{np.median([hz for *_, hz in tops]):.0f} | {above} of {len(sub)} | '
              f'{med(lambda x: x["full"]["d_pm1"] / max(x["h_pm1"], 1e-300)):.2f} | '
              f'{med(lambda x: x["full"]["d_pm1_rule"] / max(x["h_pm1_rule"], 1e-300)):.2f} | '
              f'{np.median([_ecc_um(r) for r in sub]):.1f} | '
              f'{np.median([abs(r["case"]["speed_rad_s"]) * 30 / math.pi for r in sub]):.0f} | '
              f'{np.median([r["torque"] for r in sub]):.0f} | '
              + ' / '.join(str(sum(1 for r in sub if r['noise'] == n)) for n in (0.05, 0.5, 2.0))
              + ' | ' + ', '.join(str(sum(1 for r in sub if r['case']['z1'] == z))
                                  for z in (28, 25, 21)) + ' |')


def _ecc_um(row) -> float:
    """Run-out eccentricity of a run-out target [um]."""
    return max(row['case']['faults'][g].get('runout_eccentricity_m', 0.0)
               for g in target_gears(row['case'], row['target'])) * 1e6


def print_checks(bounds):
    """Whitening check: unit variance of the matched-filter statistic of noise-only TSAs."""
    t_all, per_case, worst = [], [], 0.0
    for b in bounds.values():
        for t in b.get('targets', {}).values():
            worst = max(worst, t['chain_vs_rule_max_abs'] / max(t['rms_m_s2'], 1e-300))
            for name in ('full', 'no_runout', 'no_index'):
                if name in t and 'mf_check' in t[name]:
                    x = np.array(t[name]['mf_check'])
                    if name == 'full':
                        t_all.append(x)
                    per_case.append(float(np.mean(x ** 2)))
    t_all = np.concatenate(t_all)
    n = t_all.size
    print(f"\nchain check: TSA replayed vs the rule's own TSA, max |diff| / rms over all "
          f'targets: {worst:.2e}')
    print(f'whitening check (full twins): matched-filter statistic of {n} noise-only '
          f'realisations (not used for C): mean {np.mean(t_all):+.3f}, variance '
          f'{np.var(t_all):.3f} (expected 1 +- {math.sqrt(2.0 / n):.3f} one sigma)')
    lo, hi = np.percentile(per_case, [5, 95])
    ref_lo, ref_hi = chi2.ppf([0.05, 0.95], K_CHECK) / K_CHECK
    print(f'per twin (K = {K_CHECK} each, {len(per_case)} twins): mean square 5-95 % range '
          f'{lo:.2f}-{hi:.2f} (chi2_{K_CHECK} / {K_CHECK}: {ref_lo:.2f}-{ref_hi:.2f})')


def _probe_case(rpm: float, window: int, faults: dict) -> dict:
    """A 28/28 Table 1 case at 60 N m without accelerometer noise (for :func:`diagnose`)."""
    return {'id': 0, 'seed_set': 0, 'z1': 28, 'z2': 28, 'label': 'x', 'torque_n_m': 60.0,
            'speed_rad_s': rpm * 2 * math.pi / 60.0, 'accelerometer_noise_m_s2': 0.0,
            'seed': 12345, 'faults': {'gear_1': faults, 'gear_2': {}}, 'kinds': {},
            'window': window}


def diagnose() -> None:
    """Two probes behind the bound's reading (printed; about a minute).

    1. The healthy rig's own revolution-to-revolution scatter (no sensor noise), 28/28 at
       60 N m, 10 revolutions: per-revolution RMS deviation from the TSA, the orders of the
       residual (resolution 1/10 order) and the scatter of the mean per order against the TSA
       noise variance of 0.05 m/s^2.
    2. d against the run-out amplitude (28/28, 3000 rpm, 3 revolutions, noise 0.5 m/s^2):
       linear in the amplitude if d per um is constant.
    """
    for rpm in (3000.0, 900.0):
        st = AnalysisSettings(window_revolutions=10, vibration_window_revolutions=10)
        sig, geo = mvd.simulate(_probe_case(rpm, 10, {}))
        chain = TsaChain(sig, geo, st)
        res = chain.signal_tsa('pair', full=True)
        dev = res.revolutions - res.average[None]
        rev_rms = np.sqrt(np.mean(dev ** 2, axis=(1, 2)))
        x = dev[:, :, 1].reshape(-1)                      # channel 1b1_y, revolutions in turn
        spec = np.abs(np.fft.rfft(x * np.hanning(x.size)))
        top = np.argsort(spec)[::-1][:6] / 10.0
        revs = np.fft.rfft(res.revolutions, axis=1)
        scatter = np.var(revs, axis=0, ddof=1) / revs.shape[0]
        v, band = whitening(noise_spectra(chain, 'pair', 0.05, K_COV, seed=[9, 9]))
        k = np.arange(v.size)
        dist = np.abs(((k + 14) % 28) - 14)
        ratio = np.mean(scatter / v[:, None], axis=1)
        groups = {'carriers': (dist == 0) & (k > 0), 'm Z +- 1': dist == 1,
                  'm Z +- 2..3': (dist >= 2) & (dist <= 3), 'other': dist > 3}
        print(f'healthy 28/28, 60 N m, {rpm:.0f} rpm, no sensor noise: per-revolution RMS '
              f'deviation from the TSA {np.min(rev_rms):.2f}-{np.max(rev_rms):.2f} m/s^2 (TSA '
              f'RMS {np.sqrt(np.mean(res.average ** 2)):.2f}); residual orders '
              f'{", ".join(f"{o:.1f} ({o * rpm / 60:.0f} Hz)" for o in top)}')
        print('   scatter of the mean / TSA noise variance at 0.05 m/s^2, median per order: '
              + ', '.join(f'{g} {np.median(ratio[m & band]):.3g}' for g, m in groups.items()))
    st = AnalysisSettings(window_revolutions=3, vibration_window_revolutions=3)
    sig, geo = mvd.simulate(_probe_case(3000.0, 3, {}))
    chain = TsaChain(sig, geo, st)
    h = chain.signal_tsa('pair')
    v, band = whitening(noise_spectra(chain, 'pair', 0.5, K_COV, seed=[3, 4]))
    for a in (1e-9, 1e-8, 3e-8, 1e-7, 1e-6, 2e-6, 4e-6, 8e-6):
        s2, g2 = mvd.simulate(_probe_case(3000.0, 3, {'runout_eccentricity_m': a,
                                                      'runout_angle_rad': 0.7}))
        delta = np.fft.rfft(TsaChain(s2, g2, st).signal_tsa('pair') - h, axis=0)
        d = math.sqrt(float(np.sum(deflection(delta, v, band))))
        print(f'run-out {a * 1e6:g} um (28/28, 3000 rpm, 3 rev, 0.5 m/s^2): d = {d:.4g}, '
              f'd per um {d / (a * 1e6):.4g}')


def main(argv=None) -> int:
    """Compute (or reuse) the deflections and print the bound."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--cases', type=int, default=240)
    p.add_argument('--seed', type=int, default=20261216)
    p.add_argument('--holdout-seed', type=int, default=777)
    p.add_argument('--holdout-cases', type=int, default=120)
    p.add_argument('--jobs', type=int, default=1)
    p.add_argument('--cache', default='/tmp/vibbound_cache')
    p.add_argument('--rule-cache', default=None,
                   help="the dataset script's cache (default CACHE/rule)")
    p.add_argument('--limit', type=int, default=None, help='first N cases of each part only')
    p.add_argument('--diagnose', action='store_true',
                   help='print the scatter and linearity probes instead (see diagnose())')
    args = p.parse_args(argv)
    if args.diagnose:
        diagnose()
        return 0
    cache = Path(args.cache)
    (cache / 'bound').mkdir(parents=True, exist_ok=True)
    rule_cache = args.rule_cache or str(cache / 'rule')
    Path(rule_cache).mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    hold, set_b = halves(args.seed, args.cases, args.holdout_seed, args.holdout_cases,
                         rule_cache)
    if args.limit:
        hold, set_b = hold[: args.limit], set_b[: args.limit]
    print(f'rule results ready in {time.perf_counter() - t0:.0f} s ({len(hold)} held-out, '
          f'{len(set_b)} set B cases)')
    fields = [f for f in mvd.make_cases(1, 0)[0] if f != 'features_version']
    work = [({k: r[k] for k in fields if k in r}, str(cache / 'bound')) for r in hold + set_b]
    work.sort(key=lambda w: (w[0]['z1'], w[0]['id']))
    t0 = time.perf_counter()
    if args.jobs > 1:
        with ProcessPoolExecutor(min(2, args.jobs)) as pool:
            out = list(pool.map(run_case, work, chunksize=4))
    else:
        out = [run_case(w) for w in work]
    bounds = {(b['seed_set'], b['id']): b for b in out}
    errs = [b for b in out if 'error' in b]
    cpu = [b['cpu_s'] for b in out if 'cpu_s' in b]
    print(f'deflections ready in {time.perf_counter() - t0:.0f} s'
          + (f' (CPU per case with faults, median {np.median(cpu):.1f} s)' if cpu else ''))
    for b in errs:
        print(f'  left out: set {b["seed_set"]} case {b["id"]}: {b["error"][:100]}')
    print_checks(bounds)
    parts = [('held-out half of set A', [r for r in hold if 'error' not in
                                          bounds[(r['seed_set'], r['id'])]]),
             (f'set B (seed {args.holdout_seed})', [r for r in set_b if 'error' not in
                                                    bounds[(r['seed_set'], r['id'])]])]
    for name, part in parts:
        n_healthy = sum(1 for r in part for lab in r['truth'].values() if lab == 'healthy')
        p_clean = 1.0 - 0.95 ** (1.0 / max(1, n_healthy))
        p_fas = [("the rule's order1_log10p = 4", 1e-4),
                 (f'all {n_healthy} healthy targets clean with 95 % confidence', p_clean)]
        rows = bound_rows(part, bounds)
        print_report(name, rows, p_fas)
        print_misses(name, rows, 1e-4)
        print_runout_detail(name, rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
