"""Align a simulation with a recording: sim curve over vacuum, matched cycles and trace features."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats as sps

from jamrig_analysis.io import CampaignData
from jamrig_analysis.stats import pooled_repeat_std_n

FEATURE_COLUMNS: tuple[str, ...] = (
    "lift_speed_mm_s",
    "t_lift_peak_s",
    "t_since_tare_s",
    "pressure_lift_start_kpa",
    "pressure_at_peak_kpa",
    "pressure_drop_kpa",
    "vented_pressure_kpa",
    "pre_force_slope_n_per_s",
    "post_release_force_n",
    "release_displacement_mm",
    "stiffness_n_per_mm",
    "grip_stiffness_n_per_mm",
)
GRIPPED_NOISE_MULTIPLE = 20.0
EDGE_SAMPLES = 3


def _median_window(v: np.ndarray, i: int, half: int = EDGE_SAMPLES) -> float:
    lo, hi = max(i - half, 0), min(i + half + 1, v.size)
    return float(np.median(v[lo:hi]))


def trace_features(data: CampaignData) -> pd.DataFrame:
    """Per-cycle trace-level quantities on physical axes (lift displacement, time in phase)."""
    cyc = data.cycles.sort_values(["setpoint_kpa", "repeat"]).reset_index(drop=True)
    out = cyc[["setpoint_kpa", "repeat"]].copy()
    for c in FEATURE_COLUMNS:
        out[c] = np.nan
    if not data.has_traces or data.traces is None:
        return out
    peaks = {
        (float(s), int(r)): float(t) for s, r, t in cyc[["setpoint_kpa", "repeat", "peak_t_s"]].itertuples(index=False)
    }
    rows = []
    for (sp, rep), g in data.traces.groupby(["setpoint_kpa", "repeat"], sort=True):
        t = g["t_s"].to_numpy()
        x = g["position_mm"].to_numpy()
        p = g["pressure_kpa"].to_numpy()
        f = g["force_n"].to_numpy()
        ph = g["phase"].to_numpy()
        lift = np.flatnonzero(ph == 6)
        t_peak = peaks[(float(sp), int(rep))]
        k = int(lift[np.searchsorted(t[lift], t_peak)]) if t_peak <= t[lift[-1]] else int(lift[-1])
        t0 = float(t[lift[0]])
        dur = float(t[lift[-1]] - t0)
        speed = float((x[lift[0]] - x[lift[-1]]) / dur) if dur > 0 else np.nan
        p_start = float(np.median(p[lift[: 2 * EDGE_SAMPLES + 1]]))
        p_peak = _median_window(p, k)
        vented = ph == 2
        t_tare = float(t[vented][-1]) if vented.any() else float(t[0])
        pre = (ph == 2) | (ph == 3)
        slope = float(np.polyfit(t[pre], f[pre], 1)[0]) if pre.sum() >= 4 and np.ptp(t[pre]) > 0 else np.nan
        after = lift[lift > k + EDGE_SAMPLES]
        post = float(np.median(f[after])) if after.size >= 3 else np.nan
        rel = float(x[lift[0]] - x[k])
        fpk = float(f[k])
        noise = float(cyc.loc[(cyc["setpoint_kpa"] == sp) & (cyc["repeat"] == rep), "noise_n"].iloc[0])
        gripped = fpk > GRIPPED_NOISE_MULTIPLE * max(noise, 1e-6)
        rise = lift[(lift <= k) & (f[lift] > 0.1 * fpk) & (f[lift] < 0.9 * fpk)] if gripped else lift[:0]
        k_grip = float(np.polyfit(x[lift[0]] - x[rise], f[rise], 1)[0]) if rise.size >= 5 else np.nan
        rows.append(
            {
                "setpoint_kpa": float(sp),
                "repeat": int(rep),
                "lift_speed_mm_s": speed,
                "t_lift_peak_s": float(t[k] - t0),
                "t_since_tare_s": float(t[k] - t_tare),
                "pressure_lift_start_kpa": p_start,
                "pressure_at_peak_kpa": p_peak,
                "pressure_drop_kpa": p_start - p_peak,
                "vented_pressure_kpa": float(np.median(p[vented])) if vented.any() else np.nan,
                "pre_force_slope_n_per_s": slope,
                "post_release_force_n": post,
                "release_displacement_mm": rel if gripped else np.nan,
                "stiffness_n_per_mm": fpk / rel if rel > 1e-9 and gripped else np.nan,
                "grip_stiffness_n_per_mm": k_grip,
            }
        )
    feat = pd.DataFrame(rows)
    return out[["setpoint_kpa", "repeat"]].merge(feat, on=["setpoint_kpa", "repeat"], how="left")


@dataclass
class SimCurve:
    """Simulated holding force over vacuum: per-setpoint mean with its standard error, interpolated."""

    setpoints_kpa: np.ndarray
    mean_n: np.ndarray
    sem_n: np.ndarray
    std_n: np.ndarray
    count: np.ndarray

    def force_n(self, pressure_kpa: np.ndarray | float) -> np.ndarray:
        """Piecewise-linear sim force; beyond the ends continued with the end slopes (model use only)."""
        p = np.asarray(pressure_kpa, dtype=np.float64)
        sp, m = self.setpoints_kpa, self.mean_n
        if sp.size == 1:
            return np.full_like(p, m[0])
        y = np.interp(p, sp, m)
        lo_slope = (m[1] - m[0]) / (sp[1] - sp[0])
        hi_slope = (m[-1] - m[-2]) / (sp[-1] - sp[-2])
        y = np.where(p < sp[0], m[0] + lo_slope * (p - sp[0]), y)
        return np.where(p > sp[-1], m[-1] + hi_slope * (p - sp[-1]), y)

    def sem_at(self, pressure_kpa: np.ndarray) -> np.ndarray:
        """Standard error of the interpolated sim mean."""
        return np.interp(np.asarray(pressure_kpa, dtype=np.float64), self.setpoints_kpa, self.sem_n)


@dataclass
class Aligned:
    """Recording cycles matched to the simulation curve, with trace features on both sides."""

    sim: CampaignData
    real: CampaignData
    curve: SimCurve
    cycles: pd.DataFrame
    sim_features: pd.DataFrame
    excluded_setpoints_kpa: list[float]
    messages: list[str] = field(default_factory=list)
    repeat_std_n: float = float("nan")

    @property
    def real_has_traces(self) -> bool:
        """Recording carries traces."""
        return self.real.has_traces

    @property
    def sim_has_traces(self) -> bool:
        """Simulation carries traces."""
        return self.sim.has_traces


def sim_curve(sim: CampaignData) -> SimCurve:
    """Per-setpoint mean and standard error of the simulated peaks."""
    g = sim.cycles.groupby("setpoint_kpa", sort=True)["peak_force_n"]
    mean = g.mean()
    std = g.std(ddof=1).fillna(0.0)
    cnt = g.count()
    pooled = pooled_repeat_std_n(sim.cycles)
    std_eff = np.where(cnt.to_numpy() > 1, std.to_numpy(), pooled if np.isfinite(pooled) else 0.0)
    sp = mean.index.to_numpy(dtype=np.float64)
    m = mean.to_numpy(dtype=np.float64)
    sem = std_eff / np.sqrt(cnt.to_numpy())
    if sp.size >= 4 and np.all(sem > 0):
        # a straight line is used when it describes the simulated means within their errors: less sim noise
        coef, cov = np.polyfit(sp, m, 1, w=1.0 / sem, cov="unscaled")
        line = np.polyval(coef, sp)
        chi2 = float(np.sum(((m - line) / sem) ** 2))
        if sps.chi2.sf(chi2, sp.size - 2) > 0.01:
            design = np.vstack([sp, np.ones_like(sp)]).T
            m = line
            sem = np.sqrt(np.einsum("ij,jk,ik->i", design, cov, design))
    return SimCurve(
        setpoints_kpa=sp,
        mean_n=m,
        sem_n=sem,
        std_n=std_eff,
        count=cnt.to_numpy(),
    )


def align(sim: CampaignData, real: CampaignData) -> Aligned:
    """Match recording cycles to the sim in vacuum; out-of-range setpoints are excluded (no extrapolation)."""
    curve = sim_curve(sim)
    lo, hi = float(curve.setpoints_kpa.min()), float(curve.setpoints_kpa.max())
    real_feat = trace_features(real)
    cyc = real.cycles.sort_values(["setpoint_kpa", "repeat"]).reset_index(drop=True)
    cyc = cyc.merge(real_feat, on=["setpoint_kpa", "repeat"], how="left", suffixes=("", "_trace"))
    if "release_displacement_mm_trace" in cyc:
        cyc = cyc.drop(columns=["release_displacement_mm_trace"])
    tol = 1e-9
    out_of_range = (cyc["setpoint_kpa"] < lo - tol) | (cyc["setpoint_kpa"] > hi + tol)
    excluded = sorted(float(s) for s in cyc.loc[out_of_range, "setpoint_kpa"].unique())
    messages: list[str] = []
    if excluded:
        messages.append(
            f"recording setpoints {excluded} kPa lie outside the simulated range [{lo:g}, {hi:g}] kPa: "
            "excluded (the simulation is interpolated in vacuum, never extrapolated)"
        )
    interpolated = sorted(
        float(s)
        for s in cyc.loc[~out_of_range, "setpoint_kpa"].unique()
        if not np.any(np.isclose(curve.setpoints_kpa, s))
    )
    if interpolated:
        messages.append(f"simulation linearly interpolated in vacuum at recording setpoints {interpolated} kPa")
    cyc = cyc.loc[~out_of_range].reset_index(drop=True)
    if cyc.empty:
        raise ValueError(f"{real.source}: no recording setpoint lies within the simulated range [{lo:g}, {hi:g}] kPa")
    cyc["sim_force_n"] = curve.force_n(cyc["setpoint_kpa"].to_numpy())
    cyc["sim_sem_n"] = curve.sem_at(cyc["setpoint_kpa"].to_numpy())
    cyc["residual_n"] = cyc["peak_force_n"] - cyc["sim_force_n"]
    if cyc["run_index"].isna().all():
        cyc["run_index"] = np.arange(1, len(cyc) + 1, dtype=np.float64)
    sim_feat = trace_features(sim)
    return Aligned(
        sim=sim,
        real=real,
        curve=curve,
        cycles=cyc,
        sim_features=sim_feat,
        excluded_setpoints_kpa=excluded,
        messages=messages,
        repeat_std_n=pooled_repeat_std_n(cyc),
    )
