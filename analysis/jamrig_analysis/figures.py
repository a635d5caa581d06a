"""Paper-style holding-force figure and a typical force-time trace (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from jamrig.protocol.contract import CYCLE_PHASES, PHASE_LABELS
from jamrig_analysis.stats import LinearFit


def holding_force_figure(
    cycles: pd.DataFrame, setpoints: pd.DataFrame, fit: LinearFit | None, path: Path, title: str = ""
) -> Path:
    """Bars = median per setpoint, whiskers = std, repeats as grey points, fit line with its equation."""
    fig, ax = plt.subplots(figsize=(7.0, 4.5), dpi=110)
    sp = setpoints["setpoint_kpa"].to_numpy()
    step = float(np.min(np.diff(sp))) if sp.size > 1 else 10.0
    width = 0.6 * step
    ax.bar(sp, setpoints["median_n"], width=width, color="#4c72b0", alpha=0.75, label="median per setpoint")
    ax.errorbar(
        sp,
        setpoints["median_n"],
        yerr=setpoints["std_n"],
        fmt="none",
        ecolor="black",
        capsize=4,
        label="± standard deviation",
    )
    rng = np.random.default_rng(0)
    jitter = rng.uniform(-0.15, 0.15, len(cycles)) * width
    ax.scatter(cycles["setpoint_kpa"] + jitter, cycles["peak_force_n"], s=12, color="0.35", zorder=3, label="repeats")
    if fit is not None:
        xs = np.linspace(float(sp.min()), float(sp.max()), 100)
        ax.plot(xs, fit.predict_n(xs), color="#c44e52", lw=2, label=fit.equation())
    ax.set_xlabel("vacuum below ambient [kPa]")
    ax.set_ylabel("holding force [N]")
    if title:
        ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def trace_figure(trace: pd.DataFrame, peak_t_s: float, peak_force_n: float, path: Path, title: str) -> Path:
    """Force over time for one cycle with the phases shaded and the peak marked; pressure on a twin axis."""
    fig, ax = plt.subplots(figsize=(7.0, 4.0), dpi=110)
    t = trace["t_s"].to_numpy()
    ph = trace["phase"].to_numpy()
    colors = plt.get_cmap("Pastel1")
    for i, p in enumerate(CYCLE_PHASES):
        m = ph == p
        if m.any():
            ax.axvspan(t[m].min(), t[m].max(), color=colors(i), alpha=0.5, lw=0, label=PHASE_LABELS[p])
    ax.plot(t, trace["force_n"], color="black", lw=1, label="force")
    ax.plot([peak_t_s], [peak_force_n], "o", color="#c44e52", label=f"holding force {peak_force_n:.3g} N")
    ax.set_xlabel("time in cycle [s]")
    ax.set_ylabel("force [N] (positive = pulling up)")
    ax2 = ax.twinx()
    ax2.plot(t, trace["pressure_kpa"], color="#4c72b0", lw=0.8, alpha=0.7)
    ax2.set_ylabel("vacuum [kPa]", color="#4c72b0")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper left", ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
