"""Figures of a quasi-static sweep (the paper's Figs. 6-10 and 12), drawn with Agg.

Each function takes the arrays that ``gear-sim quasistatic`` writes (a mapping with a leading
torque axis, see docs/mesh.md) and writes one PNG; :func:`write_all` writes them all.
"""
from __future__ import annotations

import os
from typing import Mapping

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _angle_deg(d: Mapping) -> np.ndarray:
    return np.degrees(np.asarray(d['input_angle_rad']))


def _extreme_torques(d: Mapping) -> list[int]:
    n = len(d['torque_n_m'])
    return [0] if n == 1 else [0, n - 1]


def _save(fig, path: str) -> None:
    """Lay out, write the PNG at 120 dpi and free the figure."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_lte_vs_angle(d: Mapping, path: str) -> None:
    """Fig. 6: LTE along the line of action against input angle, one line per torque."""
    fig, ax = plt.subplots(figsize=(8, 4))
    ang = _angle_deg(d)
    for i, t in enumerate(d['torque_n_m']):
        ax.plot(ang, d['lte_loa_m'][i] * 1e6, lw=0.8, label=f'{t:g} N m')
    ax.set_xlabel('gear 1 angle [deg]')
    ax.set_ylabel('LTE along line of action [um]')
    ax.set_title(f'Quasi-static LTE, {d["label"]}')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    _save(fig, path)


def plot_lte_comparison(d: Mapping, path: str) -> None:
    """Fig. 7: LTE of this configuration against the healthy pair, lowest and highest torque."""
    rows = _extreme_torques(d)
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 3.2 * len(rows)), squeeze=False)
    ang = _angle_deg(d)
    for ax, i in zip(axes[:, 0], rows):
        ax.plot(ang, d['healthy_lte_loa_m'][i] * 1e6, lw=0.8, label='healthy')
        ax.plot(ang, d['lte_loa_m'][i] * 1e6, lw=0.8, label=str(d['label']))
        ax.plot(ang, (d['lte_loa_m'][i] - d['healthy_lte_loa_m'][i]) * 1e6, lw=1.2,
                label='difference')
        ax.set_title(f'{d["torque_n_m"][i]:g} N m')
        ax.set_ylabel('LTE [um]')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel('gear 1 angle [deg]')
    _save(fig, path)


def lte_order_spectrum(lte: np.ndarray, positions_per_revolution: int):
    """Single-sided amplitude spectrum of a whole-revolution record: (orders, amplitude)."""
    x = np.asarray(lte)[:positions_per_revolution]
    spec = np.fft.rfft(x - x.mean()) / x.size
    amp = 2.0 * np.abs(spec)
    return np.arange(amp.size), amp


def plot_lte_spectrum(d: Mapping, path: str) -> None:
    """Fig. 8: LTE order spectrum (shaft orders of gear 1), healthy and this configuration."""
    rows = _extreme_torques(d)
    n_rev = int(d['positions_per_revolution'])
    z1 = int(d['n_teeth_1'])
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 3.2 * len(rows)), squeeze=False)
    for ax, i in zip(axes[:, 0], rows):
        for key, lab in (('healthy_lte_loa_m', 'healthy'), ('lte_loa_m', str(d['label']))):
            o, a = lte_order_spectrum(d[key][i] * 1e6, n_rev)
            keep = o <= 5 * z1
            ax.semilogy(o[keep], np.maximum(a[keep], 1e-6), lw=0.8, label=lab)
        ax.set_title(f'{d["torque_n_m"][i]:g} N m')
        ax.set_ylabel('LTE amplitude [um]')
        ax.set_ylim(1e-4, None)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel('order of gear 1 rotation')
    _save(fig, path)


def plot_meshing_forces(d: Mapping, path: str, torque_index: int) -> None:
    """Figs. 9/10: contact forces normalised by their maximum, over four mesh periods."""
    ppm = int(d['positions_per_mesh_cycle'])
    z1 = int(d['n_teeth_1'])
    i = torque_index
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ang = _angle_deg(d)
    # two windows of four mesh periods half a revolution apart: asymmetry from index errors
    # shows as a change between them
    for ax, start_cycle in zip(axes, (0, z1 // 2)):
        sl = slice(start_cycle * ppm, (start_cycle + 4) * ppm)
        for key, style, lab in (('healthy_contact_forces_n', ':', 'healthy'),
                                ('contact_forces_n', '-', str(d['label']))):
            f = np.asarray(d[key][i])[sl]
            fmax = f.max() if f.max() > 0 else 1.0
            for c in range(f.shape[1]):
                if np.any(f[:, c] > 0):
                    ax.plot(ang[sl] - ang[sl][0], f[:, c] / fmax, style, lw=1.0,
                            label=lab if c == 0 else None)
        ax.set_ylabel('normalised force [1]')
        ax.set_title(f'{d["torque_n_m"][i]:g} N m, mesh cycles {start_cycle + 1}-'
                     f'{start_cycle + 4}')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1].set_xlabel('gear 1 angle within the window [deg]')
    _save(fig, path)


def plot_pressure_angle(d: Mapping, path: str) -> None:
    """Fig. 12: effective pressure angle, healthy and this configuration."""
    rows = _extreme_torques(d)
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 3.2 * len(rows)), squeeze=False)
    ang = _angle_deg(d)
    for ax, i in zip(axes[:, 0], rows):
        ax.plot(ang, np.degrees(d['healthy_pressure_angle_rad'][i]), lw=0.8, label='healthy')
        ax.plot(ang, np.degrees(d['pressure_angle_rad'][i]), lw=0.8, label=str(d['label']))
        ax.set_title(f'{d["torque_n_m"][i]:g} N m')
        ax.set_ylabel('pressure angle [deg]')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel('gear 1 angle [deg]')
    _save(fig, path)


def write_all(d: Mapping, out_dir: str) -> list[str]:
    """Write every figure into ``out_dir``; returns the paths."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []

    def target(name):
        p = os.path.join(out_dir, name)
        paths.append(p)
        return p

    plot_lte_vs_angle(d, target('fig06_lte_vs_angle.png'))
    plot_lte_comparison(d, target('fig07_lte_comparison.png'))
    plot_lte_spectrum(d, target('fig08_lte_spectrum.png'))
    for i in _extreme_torques(d):
        plot_meshing_forces(d, target(f'fig09_10_meshing_forces_{d["torque_n_m"][i]:g}Nm.png'),
                            i)
    plot_pressure_angle(d, target('fig12_pressure_angle.png'))
    return paths
