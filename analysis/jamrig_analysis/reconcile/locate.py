"""Locate a sim/real mismatch against the recording's own repeat scatter: signal, vacuum range, phase, repeats."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

from jamrig_analysis.reconcile.align import Aligned

Z_CAP = 40.0
POINT_Z = 3.0
SUMMARY_ALPHA_Z = 3.0
TRACE_ALPHA_Z = 5.0

# feature -> (signal name, phase, absolute reference when the sim has no traces, resolution floor)
TRACE_FEATURES: dict[str, tuple[str, int, float | None, float]] = {
    "pressure_drop_kpa": ("pressure_kpa", 6, 0.0, 0.05),
    "vented_pressure_kpa": ("pressure_kpa", 2, 0.0, 0.05),
    "pre_force_slope_n_per_s": ("force_n", 3, 0.0, 2e-4),
    "post_release_force_n": ("force_n", 6, 0.0, 2e-3),
    "grip_stiffness_n_per_mm": ("force_n", 6, None, 0.01),
    "release_displacement_mm": ("position_mm", 6, None, 0.01),
    "lift_speed_mm_s": ("position_mm", 6, None, 0.005),
}
# operating conditions, reported but not mismatches by themselves
INFORMATIONAL = frozenset({"lift_speed_mm_s", "release_displacement_mm"})


@dataclass
class Signal:
    """One located difference between simulation and recording."""

    feature: str
    signal: str
    significance: float
    pressure_kpa: list[float] | None
    phase: int | None
    repeats: list[int] | None
    description: str
    per_setpoint: pd.DataFrame

    @property
    def detected(self) -> bool:
        """Significant at this signal's threshold (operating conditions never count as a mismatch)."""
        if self.feature in INFORMATIONAL:
            return False
        return self.significance >= (SUMMARY_ALPHA_Z if self.feature == "peak_force_n" else TRACE_ALPHA_Z)


def p_to_z(p: float) -> float:
    """One-sided normal quantile of a p-value, capped."""
    return float(np.clip(sps.norm.isf(max(p, 1e-300)), 0.0, Z_CAP))


def _combine_t(t: np.ndarray, dof: np.ndarray) -> tuple[float, np.ndarray]:
    """Per-setpoint t statistics -> normal scores and an overall chi-square significance (in sigma)."""
    pt = 2.0 * sps.t.sf(np.abs(t), np.maximum(dof, 1.0))
    z = sps.norm.isf(np.clip(pt / 2.0, 1e-300, 0.5)) * np.sign(t)
    chi2 = float(np.sum(z**2))
    return p_to_z(float(sps.chi2.sf(chi2, z.size))), z


def _range(sp: np.ndarray, z: np.ndarray) -> list[float] | None:
    hit = np.abs(z) >= POINT_Z
    if not hit.any():
        return None
    return [float(sp[hit].min()), float(sp[hit].max())]


def summary_signal(al: Aligned) -> Signal:
    """Peak-force mismatch per setpoint: Welch t of the mean residual against recording scatter + sim error."""
    c = al.cycles
    g = c.groupby("setpoint_kpa", sort=True)
    mean_res = g["residual_n"].mean()
    n = g["residual_n"].count().to_numpy(dtype=np.float64)
    s = g["peak_force_n"].std(ddof=1).to_numpy()
    pooled = al.repeat_std_n if np.isfinite(al.repeat_std_n) else 0.0
    s = np.where(np.isfinite(s) & (n > 1), s, pooled)
    noise_floor = float(np.nanmedian(c["noise_n"])) if c["noise_n"].notna().any() else 0.0
    s = np.maximum(s, max(noise_floor, 1e-6))
    sem_sim = al.curve.sem_at(mean_res.index.to_numpy())
    sim_n = np.interp(mean_res.index.to_numpy(), al.curve.setpoints_kpa, al.curve.count.astype(float))
    v_real, v_sim = s**2 / n, sem_sim**2
    se = np.sqrt(v_real + v_sim)
    dof = (v_real + v_sim) ** 2 / (v_real**2 / np.maximum(n - 1, 1) + v_sim**2 / np.maximum(sim_n - 1, 1) + 1e-300)
    t = mean_res.to_numpy() / se
    sig, z = _combine_t(t, dof)
    sp = mean_res.index.to_numpy()
    table = pd.DataFrame({"setpoint_kpa": sp, "mean_residual_n": mean_res.to_numpy(), "se_n": se, "z": z})
    c2 = c.assign(dev=c["residual_n"] - g["residual_n"].transform("mean"))
    rep = c2.groupby("repeat")["dev"].agg(["mean", "count"])
    rep_z = rep["mean"].to_numpy() / (pooled / np.sqrt(rep["count"].to_numpy()) + 1e-12)
    repeats = [int(r) for r, zz in zip(rep.index, rep_z, strict=True) if abs(zz) >= POINT_Z] or None
    rng = _range(sp, z)
    worst = int(np.argmax(np.abs(z)))
    desc = (
        f"peak force differs from the simulation by {mean_res.iloc[worst]:+.3g} N at {sp[worst]:g} kPa "
        f"({z[worst]:+.1f} sigma of the recording's repeat scatter); overall {sig:.1f} sigma"
    )
    return Signal("peak_force_n", "peak_force_n", sig, rng, 6, repeats, desc, table)


def trace_signal(al: Aligned, feature: str) -> Signal | None:
    """Difference of one per-cycle trace feature between recording and simulation (or its physical zero)."""
    if feature not in al.cycles or al.cycles[feature].isna().all():
        return None
    signal, phase, absolute, floor = TRACE_FEATURES[feature]
    real = al.cycles[["setpoint_kpa", feature]].dropna()
    sims = al.sim_features[["setpoint_kpa", feature]].dropna() if al.sim_has_traces else None
    if sims is not None and sims.empty:
        sims = None
    if sims is None and absolute is None:
        return None
    rows = []
    for sp, g in real.groupby("setpoint_kpa", sort=True):
        v = g[feature].to_numpy()
        n = v.size
        s = max(float(np.std(v, ddof=1)) if n > 1 else 0.0, floor)
        if sims is not None:
            w = sims.loc[np.isclose(sims["setpoint_kpa"], sp), feature].to_numpy()
            if w.size == 0:
                w = sims.loc[
                    sims["setpoint_kpa"]
                    == sims["setpoint_kpa"].iloc[int(np.argmin(np.abs(sims["setpoint_kpa"].to_numpy() - sp)))],
                    feature,
                ].to_numpy()
            m = float(np.mean(w))
            sw = max(float(np.std(w, ddof=1)) if w.size > 1 else 0.0, floor)
            vr, vs = s**2 / n, sw**2 / w.size
            dof = (vr + vs) ** 2 / (vr**2 / max(n - 1, 1) + vs**2 / max(w.size - 1, 1))
            ref = m
        else:
            ref = float(absolute if absolute is not None else 0.0)
            vr, vs = s**2 / n, 0.0
            dof = max(n - 1, 1)
        diff = float(np.mean(v) - ref)
        rows.append((float(sp), diff, np.sqrt(vr + vs), dof))
    tab = pd.DataFrame(rows, columns=["setpoint_kpa", "difference", "se", "dof"])
    sig, z = _combine_t(tab["difference"].to_numpy() / tab["se"].to_numpy(), tab["dof"].to_numpy())
    tab["z"] = z
    worst = int(np.argmax(np.abs(z)))
    ref_name = "simulation" if sims is not None else "its physical zero"
    desc = (
        f"{feature} (phase {phase}) differs from {ref_name} by {tab['difference'].iloc[worst]:+.3g} at "
        f"{tab['setpoint_kpa'].iloc[worst]:g} kPa ({z[worst]:+.1f} sigma); overall {sig:.1f} sigma"
    )
    return Signal(feature, signal, sig, _range(tab["setpoint_kpa"].to_numpy(), z), phase, None, desc, tab)


def locate(al: Aligned) -> list[Signal]:
    """All signals (summary first, then trace features), each with its significance in sigma."""
    out = [summary_signal(al)]
    if al.real_has_traces:
        for feat in TRACE_FEATURES:
            s = trace_signal(al, feat)
            if s is not None:
                out.append(s)
    return out
