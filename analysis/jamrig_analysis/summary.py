"""`analyze`: per-cycle table, per-setpoint statistics, linear fit and figures for one campaign."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from jamrig.palette import phase_labels
from jamrig_analysis.figures import holding_force_figure, trace_figure
from jamrig_analysis.io import CampaignData, load, write_csv
from jamrig_analysis.stats import LinearFit, campaign_fits, pooled_repeat_std_n, setpoint_table

TYPICAL_TRACE_KPA = 40.0


@dataclass
class AnalysisResult:
    """What `analyze` computed and where it wrote it."""

    data: CampaignData
    cycles: pd.DataFrame
    setpoints: pd.DataFrame
    fit: LinearFit | None
    repeat_std_n: float
    paths: dict[str, Path] = field(default_factory=dict)
    weighted_fit: LinearFit | None = None  # each cycle weighted by its setpoint's repeat scatter (the figure's)


def typical_cycle(cycles: pd.DataFrame, target_kpa: float = TYPICAL_TRACE_KPA) -> tuple[float, int]:
    """(setpoint, repeat) of the cycle whose peak is closest to the median at the setpoint nearest target."""
    sps = np.sort(cycles["setpoint_kpa"].unique())
    sp = float(sps[np.argmin(np.abs(sps - target_kpa))])
    at = cycles[cycles["setpoint_kpa"] == sp]
    med = float(at["peak_force_n"].median())
    row = at.iloc[int(np.argmin(np.abs(at["peak_force_n"].to_numpy() - med)))]
    return sp, int(row["repeat"])


ANALYZE_STEPS = ("reading", "statistics and fit", "figures")


def analyze(recording_path: str | Path, out_dir: str | Path,
            on_step: Callable[[str], None] = lambda step: None) -> AnalysisResult:
    """Analyse one recording (HDF5, trace CSV or summary CSV) and write tables, fit and figures.
    `on_step` hears each of ANALYZE_STEPS as it starts."""
    on_step(ANALYZE_STEPS[0])
    data = load(recording_path)
    on_step(ANALYZE_STEPS[1])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cycles = data.cycles.sort_values(["setpoint_kpa", "repeat"]).reset_index(drop=True)
    table = setpoint_table(cycles)
    fit, wfit = campaign_fits(cycles)
    rstd = pooled_repeat_std_n(cycles)
    paths: dict[str, Path] = {}
    paths["cycles"] = out / "cycles.csv"
    write_csv(cycles, paths["cycles"])
    paths["setpoints"] = out / "setpoints.csv"
    write_csv(table, paths["setpoints"])
    paths["fit"] = out / "fit.json"
    fit_doc = {
        "source": data.source,
        "model": "peak_force_n = intercept_n + slope_n_per_kpa * setpoint_kpa",
        "fit": fit.to_dict() if fit is not None else None,  # ordinary least squares over all cycles
        # each cycle weighted by 1 / (its setpoint's repeat scatter)^2: what the figure draws
        "weighted_fit": wfit.to_dict() if wfit is not None else None,
        "n_cycles": len(cycles),
        "n_setpoints": int(table.shape[0]),
        "repeat_std_n": None if not np.isfinite(rstd) else rstd,
        "excluded_cycles": data.excluded.to_dict(orient="records"),
        "flagged_cycles": data.flagged.to_dict(orient="records"),
    }
    paths["fit"].write_text(json.dumps(fit_doc, indent=2) + "\n")
    on_step(ANALYZE_STEPS[2])
    name = Path(recording_path).name
    what = describe(data)
    paths["holding_force"] = holding_force_figure(
        cycles, table, wfit, out / "holding_force.png", title=f"holding force vs vacuum: {what}"
    )
    if data.has_traces:
        sp, rep = typical_cycle(cycles)
        tr = data.cycle_trace(sp, rep)
        row = cycles[(cycles["setpoint_kpa"] == sp) & (cycles["repeat"] == rep)].iloc[0]
        paths["trace"] = trace_figure(
            tr,
            float(row["peak_t_s"]),
            float(row["peak_force_n"]),
            out / "trace.png",
            title=f"typical cycle: {sp:g} kPa, repeat {rep} ({what}, {name})",
            labels=phase_labels(data.meta.get("backend", "")),
        )
    return AnalysisResult(data=data, cycles=cycles, setpoints=table, fit=fit, repeat_std_n=rstd, paths=paths,
                          weighted_fit=wfit)


def describe(data: CampaignData) -> str:
    """What a campaign is, as a figure title says it: the grain and the campaign's name, else the file."""
    grain = data.meta.get("grain_type", "")
    name = data.meta.get("campaign_name", "")
    diameter = data.meta.get("grain_diameter_mm", "")
    grain_text = f"{diameter} mm {grain}".strip() if grain and diameter else grain
    parts = [p for p in (grain_text, name) if p]
    return " · ".join(parts) if parts else Path(data.source).name
