"""Figures and a summary page of one diagnosis (matplotlib, Agg backend; plots only, no analysis).

Figures (PNG): the LTE over the window and its spectrum, the TSA of the LTE and of the vibration
channel, AM and PM of the demodulated mesh harmonic against angle and in shaft orders (as the
paper's Figs. 21-23), the vibration channel's spectrum, the metrics and the verdict; plus
``index.md`` linking them.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

import numpy as np  # noqa: E402

from gear_analysis.diagnosis.pipeline import Diagnosis  # noqa: E402
from gear_analysis.dsp.demod import analytic_band  # noqa: E402
from gear_analysis.dsp.spectra import amplitude_spectrum, order_spectrum  # noqa: E402


def _save(fig, out: Path, name: str) -> str:
    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def write_report(diagnosis: Diagnosis, output_dir, *, fs_hz: float, title: str = '',
                 n_teeth: int = 28, truth: str | None = None,
                 vibration: Diagnosis | None = None) -> Path:
    """Write the PNG figures and ``index.md`` of ``diagnosis`` into ``output_dir``.

    Parameters
    ----------
    diagnosis : Diagnosis
        From :func:`gear_analysis.diagnosis.pipeline.analyze` with ``keep_products=True``.
    output_dir : path-like
        Created if missing.
    fs_hz : float
        Sample rate of the record [Hz].
    title : str
        Heading of the summary page (e.g. the bag name).
    n_teeth : int
        Teeth of gear 1 (mesh orders marked on the order plots) [1].
    truth : str, optional
        Ground-truth fault label, shown beside the verdict when known.
    vibration : Diagnosis, optional
        The vibration-source verdict (:func:`gear_analysis.diagnosis.sources.analyze_vibration`
        with ``keep_products=True``): its TSA, GMF band, AM and PM and their order spectra are
        drawn per target, and its verdict listed next to the LTE one.

    Returns
    -------
    Path
        The summary page.
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    prod = diagnosis.products
    if prod is None:
        raise ValueError('the diagnosis has no products: call analyze(..., keep_products=True)')
    figs = []
    gmf_orders = n_teeth * np.arange(1, 10)

    if prod.lte_window is not None:
        lte_urad = 1e6 * prod.lte_window
        t = np.arange(lte_urad.size) / fs_hz
        fig, ax = plt.subplots(2, 1, figsize=(9, 6))
        ax[0].plot(t, lte_urad - np.mean(lte_urad), lw=0.6)
        ax[0].set(xlabel='time in window [s]', ylabel='LTE - mean [urad]',
                  title='Loaded transmission error (eq. 5), gear 1 direction of rotation')
        spec = amplitude_spectrum(prod.lte_window, fs=fs_hz, detrend='constant')
        shaft_hz = diagnosis.window.revolutions / max(t[-1], 1e-12)
        keep = spec.frequency_hz <= 12 * n_teeth * shaft_hz
        ax[1].semilogy(spec.frequency_hz[keep], 1e6 * spec.amplitude[keep] + 1e-9, lw=0.7)
        ax[1].set(xlabel='frequency [Hz]', ylabel='amplitude [urad]', title='LTE spectrum (Hann)')
        figs.append(('LTE and its spectrum', _save(fig, out, 'lte.png')))

    for target, res in prod.lte_tsa.items():
        fig, ax = plt.subplots(2, 1, figsize=(9, 6))
        ax[0].plot(np.rad2deg(res.angle_rad), 1e6 * (res.average - np.mean(res.average)), lw=0.8)
        ax[0].set(xlabel='shaft angle [deg]', ylabel='LTE TSA - mean [urad]',
                  title=f'TSA of the LTE ({target}, {res.n_revolutions} revolutions)')
        osp = order_spectrum(res.average)
        ax[1].semilogy(osp.orders[1:300], 1e6 * osp.amplitude[1:300] + 1e-9, '.-', lw=0.5, ms=2)
        for g in gmf_orders[gmf_orders < 300]:
            ax[1].axvline(g, color='0.8', lw=0.5, zorder=0)
        ax[1].set(xlabel='shaft order', ylabel='amplitude [urad]', title='order spectrum')
        figs.append((f'TSA of the LTE ({target})', _save(fig, out, f'tsa_lte_{target}.png')))

    if prod.vibration_tsa is not None:
        res = prod.vibration_tsa
        fig, ax = plt.subplots(2, 1, figsize=(9, 6))
        ax[0].plot(np.rad2deg(res.angle_rad), res.average - np.mean(res.average), lw=0.8)
        ax[0].set(xlabel='shaft angle [deg]', ylabel='TSA - mean',
                  title=f'TSA of {diagnosis.metrics_source}')
        spec = amplitude_spectrum(prod.vibration_window, fs=fs_hz, detrend='constant')
        shaft_hz = res.mean_shaft_frequency_hz
        keep = spec.frequency_hz <= 10 * n_teeth * shaft_hz
        ax[1].semilogy(spec.frequency_hz[keep], spec.amplitude[keep] + 1e-12, lw=0.7)
        ax[1].set(xlabel='frequency [Hz]', ylabel='amplitude',
                  title='spectrum of the vibration channel over the window (Hann)')
        figs.append(('Vibration TSA and spectrum', _save(fig, out, 'vibration.png')))

    if prod.vibration_demod is not None:
        dm = prod.vibration_demod
        deg = np.rad2deg(dm.angle_rad)
        fig, ax = plt.subplots(2, 2, figsize=(10, 6))
        ax[0, 0].plot(deg, dm.amplitude, lw=0.8)
        ax[0, 0].set(xlabel='shaft angle [deg]', ylabel='AM [1]',
                     title=f'AM of orders {dm.carrier_order} +- {dm.half_width_orders}')
        ax[1, 0].plot(deg, dm.phase_rad, lw=0.8)
        ax[1, 0].set(xlabel='shaft angle [deg]', ylabel='PM [rad]', title='PM')
        b = dm.half_width_orders
        am, pm = dm.am_spectrum(), dm.pm_spectrum()
        ax[0, 1].bar(am.orders[1:b + 1], am.amplitude[1:b + 1])
        ax[0, 1].set(xlabel='shaft order', ylabel='|AM|', title='AM spectrum')
        ax[1, 1].bar(pm.orders[1:b + 1], pm.amplitude[1:b + 1])
        ax[1, 1].set(xlabel='shaft order', ylabel='|PM| [rad]', title='PM spectrum')
        figs.append(('AM and PM demodulation (paper Figs. 21-23)',
                     _save(fig, out, 'demodulation.png')))

    vib_prod = vibration.products if vibration is not None else None
    for target, res in (vib_prod.tsa.items() if vib_prod is not None else ()):
        dm = vib_prod.demod[target]
        z = vib_prod.n_teeth[target]
        harmonic = dm.carrier_order // z
        band = np.real(analytic_band(res.average, n_teeth=z, harmonic=harmonic,
                                     half_width_orders=dm.half_width_orders))
        deg = np.rad2deg(res.angle_rad)
        fig, ax = plt.subplots(3, 2, figsize=(11, 8))
        ax[0, 0].plot(deg, res.average - np.mean(res.average), lw=0.7)
        ax[0, 0].set(xlabel='shaft angle [deg]', ylabel='[m/s^2]',
                     title=f'TSA of {vib_prod.channel[target]} ({target}, '
                           f'{res.n_revolutions} rev)')
        osp = order_spectrum(res.average)
        top = min(osp.orders.size, 8 * z)
        ax[0, 1].semilogy(osp.orders[1:top], osp.amplitude[1:top] + 1e-12, '.-', lw=0.5, ms=2)
        for g in z * np.arange(1, 8):
            ax[0, 1].axvline(g, color='0.8', lw=0.5, zorder=0)
        ax[0, 1].set(xlabel='shaft order', ylabel='[m/s^2]', title='TSA order spectrum')
        ax[1, 0].plot(deg, band, lw=0.7)
        ax[1, 0].set(xlabel='shaft angle [deg]', ylabel='[m/s^2]',
                     title=f'GMF band: orders {dm.carrier_order} +- {dm.half_width_orders}')
        b = dm.half_width_orders
        am, pm = dm.am_spectrum(), dm.pm_spectrum()
        ax[1, 1].bar(am.orders[1:b + 1], am.amplitude[1:b + 1])
        ax[1, 1].set(xlabel='shaft order', ylabel='|AM| [1]', title='AM order spectrum')
        ax[2, 0].plot(deg, dm.amplitude, lw=0.7, label='AM [1]')
        ax[2, 0].plot(deg, dm.phase_rad, lw=0.7, label='PM [rad]')
        ax[2, 0].legend(fontsize=8)
        ax[2, 0].set(xlabel='shaft angle [deg]', title='AM and PM (Hilbert)')
        ax[2, 1].bar(pm.orders[1:b + 1], pm.amplitude[1:b + 1])
        ax[2, 1].set(xlabel='shaft order', ylabel='|PM| [rad]', title='PM order spectrum')
        figs.append((f'Vibration source: TSA, GMF band, AM and PM ({target})',
                     _save(fig, out, f'vibration_source_{target}.png')))

    names = list(diagnosis.metrics.keys())
    if names:
        fig, ax = plt.subplots(figsize=(9, 4))
        vals = [diagnosis.metrics[k] for k in names]
        ax.barh(names, vals)
        ax.set_xscale('symlog', linthresh=1.0)
        ax.set(title=f'metrics of {diagnosis.metrics_source}', xlabel='value')
        figs.append(('Metrics', _save(fig, out, 'metrics.png')))

    fig, ax = plt.subplots(figsize=(7, 3))
    labels, idx, ro = [], [], []
    for g in diagnosis.gears:
        labels.append(f'{g.target}: {g.fault}')
        idx.append(g.index_error_score)
        ro.append(g.runout_score)
    y = np.arange(len(labels))
    ax.barh(y - 0.18, idx, 0.35, label='index_error score')
    ax.barh(y + 0.18, ro, 0.35, label='runout score')
    ax.axvline(1.0, color='k', ls='--', lw=0.8)
    ax.set_yticks(y, labels)
    ax.set(xlabel='score (>= 1: detected)', title='verdict')
    ax.legend(loc='lower right', fontsize=8)
    figs.append(('Verdict', _save(fig, out, 'verdict.png')))

    lines = [f'# Gear diagnosis{": " + title if title else ""}', '']
    w = diagnosis.window
    lines += [f'- window: {w.revolutions:g} revolutions, stream samples {w.first_sample_index} .. '
              f'{w.first_sample_index + w.n_samples - 1}, t = {w.start_time_s:.4f} .. '
              f'{w.end_time_s:.4f} s; gaps in the record: {len(w.gaps)}',
              f'- operating point: {diagnosis.output_torque_n_m:g} N m, '
              f'{diagnosis.input_speed_rad_s:g} rad/s; LTE from: {diagnosis.source_topic}',
              f'- thresholds: {diagnosis.thresholds_source}', '']
    if truth is not None:
        lines += [f'- ground truth: **{truth}**', '']
    lines += ['| target | fault | index_error (score) | runout (score) |', '|---|---|---|---|']
    for g in diagnosis.gears:
        lines.append(f'| {g.target} | **{g.fault}** | {g.index_error_detected} '
                     f'({g.index_error_score:.3g}) | {g.runout_detected} ({g.runout_score:.3g}) |')
    if vibration is not None:
        lines += ['', f'Vibration source ({vibration.source_topic}; thresholds: '
                      f'{vibration.thresholds_source}):', '',
                  '| target | fault | index_error (score) | runout (score) |', '|---|---|---|---|']
        for g in vibration.gears:
            lines.append(f'| {g.target} | **{g.fault}** | {g.index_error_detected} '
                         f'({g.index_error_score:.3g}) | {g.runout_detected} '
                         f'({g.runout_score:.3g}) |')
        for g in vibration.gears:
            lines += ['', f'## Vibration features ({g.target})', '', '| feature | value |',
                      '|---|---|']
            lines += [f'| {k} | {v:.5g} |' for k, v in g.features().items()]
    lines += ['', '## Metrics', '', '| metric | value |', '|---|---|']
    lines += [f'| {k} | {v:.5g} |' for k, v in diagnosis.metrics.items()]
    for g in diagnosis.gears:
        lines += ['', f'## Features ({g.target})', '', '| feature | value |', '|---|---|']
        lines += [f'| {k} | {v:.5g} |' for k, v in g.features().items()]
    lines += ['', '## Figures', '']
    lines += [f'- [{label}]({name})' for label, name in figs]
    lines += [''] + [f'![{label}]({name})' for label, name in figs]
    page = out / 'index.md'
    page.write_text('\n'.join(lines) + '\n')
    return page
