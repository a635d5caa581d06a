"""Report figures (matplotlib, Agg): holding force against vacuum as a jamming-gripper paper draws it, a typical
force-time trace with its phases, and several campaigns on one axis. Phase colours and names are the live
view's (`jamrig.palette`); legends sit outside the data so they never hide it."""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from jamrig.palette import phase_label, phase_rgb01
from jamrig.protocol.contract import CYCLE_PHASES
from jamrig_analysis.stats import LinearFit

SERIES_COLORS = ("#4c72b0", "#c44e52", "#55a868", "#8172b2", "#ccb974", "#64b5cd")


@dataclass(frozen=True)
class Series:
    """One campaign as drawn: its label, every cycle's peak, the per-setpoint table and its fit."""

    label: str
    cycles: pd.DataFrame
    setpoints: pd.DataFrame
    fit: LinearFit | None


def _draw_series(ax: plt.Axes, s: Series, color: str, offset_kpa: float, jitter_kpa: float, seed: int,
                 band_label: bool) -> None:
    rng = np.random.default_rng(seed)
    x = s.cycles["setpoint_kpa"].to_numpy() + offset_kpa + rng.uniform(-jitter_kpa, jitter_kpa, len(s.cycles))
    ax.scatter(x, s.cycles["peak_force_n"], s=10, color=color, alpha=0.35, lw=0, zorder=2, label="_nolegend_")
    sp = s.setpoints["setpoint_kpa"].to_numpy() + offset_kpa
    med = s.setpoints["median_n"].to_numpy()
    yerr = np.vstack([med - s.setpoints["q1_n"].to_numpy(), s.setpoints["q3_n"].to_numpy() - med])
    ax.errorbar(sp, med, yerr=yerr, fmt="o", ms=5, color=color, ecolor=color, capsize=3, zorder=3,
                label=f"{s.label}: repeats, median and interquartile range")
    if s.fit is not None:
        xs = np.linspace(float(s.setpoints["setpoint_kpa"].min()), float(s.setpoints["setpoint_kpa"].max()), 100)
        y = s.fit.predict_n(xs)
        band = s.fit.band_n(xs)
        kind = "weighted by repeat scatter" if s.fit.weighted else "least squares"
        ax.plot(xs, y, color=color, lw=1.5, zorder=1, label=f"fit, {kind}: {s.fit.equation()}")
        ax.fill_between(xs, y - band, y + band, color=color, alpha=0.15, lw=0, zorder=0,
                        label="95 % confidence band of the fit" if band_label else "_nolegend_")


def _finish(fig: plt.Figure, ax: plt.Axes, title: str) -> plt.Figure:
    ax.set_xlabel("vacuum below ambient [kPa]")
    ax.set_ylabel("holding force [N]")
    ax.set_title(textwrap.fill(title, 90), fontsize=9)
    ax.grid(alpha=0.3)
    fig.legend(loc="outside lower center", fontsize=7, ncol=1, frameon=False)
    return fig


def save(fig: plt.Figure, path: Path) -> Path:
    fig.savefig(path)
    plt.close(fig)
    return path


def holding_force_fig(cycles: pd.DataFrame, setpoints: pd.DataFrame, fit: LinearFit | None,
                      title: str = "holding force vs vacuum") -> plt.Figure:
    """Repeats as points, the median with its interquartile range per setpoint, the fit with its band."""
    fig, ax = plt.subplots(figsize=(7.0, 5.2), dpi=110, layout="constrained")
    step = float(np.min(np.diff(setpoints["setpoint_kpa"]))) if len(setpoints) > 1 else 10.0
    _draw_series(ax, Series("cycles", cycles, setpoints, fit), SERIES_COLORS[0], 0.0, 0.12 * step, 0, True)
    return _finish(fig, ax, title)


def holding_force_figure(cycles: pd.DataFrame, setpoints: pd.DataFrame, fit: LinearFit | None, path: Path,
                         title: str = "holding force vs vacuum") -> Path:
    return save(holding_force_fig(cycles, setpoints, fit, title), path)


def compare_figure(series: list[Series], path: Path, title: str = "holding force vs vacuum") -> Path:
    return save(compare_fig(series, title), path)


def compare_fig(series: list[Series], title: str = "holding force vs vacuum") -> plt.Figure:
    """Several campaigns (polished vs matte, DEM vs rig) on one axis, each with its points, medians and fit."""
    fig, ax = plt.subplots(figsize=(7.5, 5.6), dpi=110, layout="constrained")
    all_sp = np.unique(np.concatenate([s.setpoints["setpoint_kpa"].to_numpy() for s in series]))
    step = float(np.min(np.diff(all_sp))) if all_sp.size > 1 else 10.0
    n = len(series)
    for i, s in enumerate(series):
        offset = (i - (n - 1) / 2) * 0.18 * step  # side by side at shared setpoints
        _draw_series(ax, s, SERIES_COLORS[i % len(SERIES_COLORS)], offset, 0.05 * step, i, i == 0)
    return _finish(fig, ax, title)


def trace_figure(trace: pd.DataFrame, peak_t_s: float, peak_force_n: float, path: Path, title: str,
                 labels: dict[int, str] | None = None) -> Path:
    return save(trace_fig(trace, peak_t_s, peak_force_n, title, labels), path)


def trace_fig(trace: pd.DataFrame, peak_t_s: float, peak_force_n: float, title: str,
              labels: dict[int, str] | None = None) -> plt.Figure:
    """Force over time for one cycle with the phases shaded (named by `labels`, default the rig's) and the peak
    marked; vacuum on a twin axis."""
    names = labels or {}
    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=110, layout="constrained")
    t = trace["t_s"].to_numpy()
    ph = trace["phase"].to_numpy()
    for p in CYCLE_PHASES:
        m = ph == p
        if m.any():
            ax.axvspan(t[m].min(), t[m].max(), color=phase_rgb01(p), alpha=0.18, lw=0,
                       label=names.get(int(p), phase_label(p)))
    ax.plot(t, trace["force_n"], color="black", lw=1, label="force")
    ax.plot([peak_t_s], [peak_force_n], "o", color="#c44e52", label=f"holding force {peak_force_n:.3g} N")
    ax.set_xlabel("time in cycle [s]")
    ax.set_ylabel("force [N] (positive = pulling up)")
    ax2 = ax.twinx()
    ax2.plot(t, trace["pressure_kpa"], color="#4c72b0", lw=0.8, alpha=0.7, label="vacuum")
    ax2.set_ylabel("vacuum [kPa]", color="#4c72b0")
    ax.set_title(textwrap.fill(title, 90), fontsize=9)
    fig.legend(loc="outside lower center", fontsize=7, ncol=5, frameon=False)
    return fig
