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
CYCLE_ALPHA_Z = 3.5
VENTED_KPA = 0.5
LOOK_WEIGHTS = {"omnibus": 0.25, "gain": 0.5, "trend": 0.25}  # shares of the peak-force false-alarm budget
# cycle-level peak-force tests (within-setpoint deviations against the cycle order), not trace features
CYCLE_FEATURES: dict[str, str] = {
    "peak_force_history": "previous cycle's vacuum",
    "peak_force_run_order": "run order",
}

# feature -> (signal name, phase, absolute reference when the sim has no traces, resolution floor)
TRACE_FEATURES: dict[str, tuple[str, int, float | None, float]] = {
    "pressure_drop_kpa": ("pressure_kpa", 6, 0.0, 0.05),
    "vented_pressure_kpa": ("pressure_kpa", 2, 0.0, 0.05),
    "pre_force_slope_n_per_s": ("force_n", 3, 0.0, 2e-4),
    "post_release_force_n": ("force_n", 6, 0.0, 2e-3),
    "grip_stiffness_n_per_mm": ("force_n", 6, None, 0.03),  # ~1 % of a grip: slope resolution at 50 Hz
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
        if self.feature in CYCLE_FEATURES:
            return self.significance >= CYCLE_ALPHA_Z
        return self.significance >= (SUMMARY_ALPHA_Z if self.feature == "peak_force_n" else TRACE_ALPHA_Z)

    @property
    def force_level(self) -> bool:
        """A peak-force signal (per setpoint or per cycle) rather than a trace feature."""
        return self.feature == "peak_force_n" or self.feature in CYCLE_FEATURES


def p_to_z(p: float) -> float:
    """One-sided normal quantile of a p-value, capped."""
    return float(np.clip(sps.norm.isf(max(p, 1e-300)), 0.0, Z_CAP))


def _combine_t(t: np.ndarray, dof: np.ndarray) -> tuple[float, np.ndarray]:
    """Per-setpoint t statistics -> normal scores and an overall chi-square significance (in sigma)."""
    pt = 2.0 * sps.t.sf(np.abs(t), np.maximum(dof, 1.0))
    z = sps.norm.isf(np.clip(pt / 2.0, 1e-300, 0.5)) * np.sign(t)
    chi2 = float(np.sum(z**2))
    return p_to_z(float(sps.chi2.sf(chi2, z.size))), z


def _two_sided_z(z: float) -> float:
    return p_to_z(float(2.0 * sps.norm.sf(abs(z))))


def combined_significance(
    sp: np.ndarray, r: np.ndarray, cov: np.ndarray, grip_n: np.ndarray
) -> tuple[float, dict[str, float]]:
    """Overall significance of per-setpoint mean residuals r with covariance cov (recording + sim curve).

    Three looks, combined by a weighted Bonferroni correction (LOOK_WEIGHTS): the omnibus chi-square
    r' cov^-1 r, and the generalised-least-squares score tests of two one-parameter deviations, a gain of the
    simulated grip grip_n (any multiplicative factor of the force law: friction, rate, suction, wear - the
    most common mismatch, hence the largest share of the false-alarm budget) and a gain that changes
    linearly with vacuum. The score tests are exactly N(0, 1) without a mismatch and catch a deviation spread
    over many setpoints that the omnibus test dilutes. The full covariance matters: a fitted sim line's
    error is shared by every setpoint.
    """
    k = r.size
    try:
        inv = np.linalg.inv(cov)
    except np.linalg.LinAlgError:
        inv = np.diag(1.0 / np.diag(cov))
    chi2 = float(r @ inv @ r)
    p_omni = float(sps.chi2.sf(chi2, k))
    looks = {"omnibus": p_omni}
    parts = {"omnibus": p_to_z(p_omni), "gain": 0.0, "trend": 0.0}
    gripping = (sp > VENTED_KPA).astype(np.float64)
    templates = {"gain": grip_n * gripping}
    c = sp - sp.mean()
    if k >= 3 and np.sum(c**2) > 0:
        templates["trend"] = grip_n * gripping * c
    for name, tmpl in templates.items():
        info = float(tmpl @ inv @ tmpl)
        if info <= 0:
            continue
        zc = float(tmpl @ inv @ r / np.sqrt(info))
        parts[name] = zc
        looks[name] = float(2.0 * sps.norm.sf(abs(zc)))
    p = min(1.0, min(v / LOOK_WEIGHTS[k] for k, v in looks.items()))
    return p_to_z(p), parts


def _range(sp: np.ndarray, z: np.ndarray) -> list[float] | None:
    """Vacuum range of the mismatch: the contiguous run of setpoints around the worst one that deviate
    (|z| >= POINT_Z) in the same direction."""
    hit = np.abs(z) >= POINT_Z
    if not hit.any():
        return None
    worst = int(np.argmax(np.abs(z)))
    same = hit & (np.sign(z) == np.sign(z[worst]))
    lo = hi = worst
    while lo > 0 and same[lo - 1]:
        lo -= 1
    while hi < z.size - 1 and same[hi + 1]:
        hi += 1
    return [float(sp[lo]), float(sp[hi])]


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
    sp = mean_res.index.to_numpy()
    cov_sim = al.curve.cov_at(sp)
    v_real, v_sim = s**2 / n, np.diag(cov_sim)
    se = np.sqrt(v_real + v_sim)
    sim_dof = al.curve.dof_at(sp)
    dof = (v_real + v_sim) ** 2 / (v_real**2 / np.maximum(n - 1, 1) + v_sim**2 / np.maximum(sim_dof, 1) + 1e-300)
    t = mean_res.to_numpy() / se
    _, z = _combine_t(t, dof)
    # Gaussianised residuals (t -> normal score per setpoint) with the full covariance
    grip = np.maximum(al.curve.force_n(sp) - al.curve.no_grip_n, 0.0)
    sig, parts = combined_significance(sp, z * se, np.diag(v_real) + cov_sim, grip)
    table = pd.DataFrame({"setpoint_kpa": sp, "mean_residual_n": mean_res.to_numpy(), "se_n": se, "z": z})
    c2 = c.assign(dev=c["residual_n"] - g["residual_n"].transform("mean"))
    rep = c2.groupby("repeat")["dev"].agg(["mean", "count"])
    rep_z = rep["mean"].to_numpy() / (pooled / np.sqrt(rep["count"].to_numpy()) + 1e-12)
    repeats = [int(r) for r, zz in zip(rep.index, rep_z, strict=True) if abs(zz) >= POINT_Z] or None
    rng = _range(sp, z)
    worst = int(np.argmax(np.abs(z)))
    desc = (
        f"peak force differs from the simulation by {mean_res.iloc[worst]:+.3g} N at {sp[worst]:g} kPa "
        f"({z[worst]:+.1f} sigma of the recording's repeat scatter); overall {sig:.1f} sigma "
        f"(gain score {parts['gain']:+.1f}, gain trend in vacuum {parts['trend']:+.1f})"
    )
    return Signal("peak_force_n", "peak_force_n", sig, rng, 6, repeats, desc, table)


def previous_vacuum_kpa(setpoint_kpa: np.ndarray, run_index: np.ndarray) -> np.ndarray:
    """Setpoint of the previous cycle that applied vacuum (run order); a vented (0 kPa) cycle forms no
    grip and leaves the packing alone. The first cycle gets its own setpoint."""
    sp = np.asarray(setpoint_kpa, dtype=np.float64)
    order = np.argsort(np.asarray(run_index, dtype=np.float64), kind="stable")
    prev = sp.copy()
    last = np.nan
    for i in order:
        prev[i] = sp[i] if np.isnan(last) else last
        if sp[i] > VENTED_KPA:
            last = sp[i]
    return prev


def within_setpoint_z(cycles: pd.DataFrame, residual: np.ndarray, covariate: np.ndarray) -> tuple[float, float]:
    """Correlation of within-setpoint standardised residuals with a within-setpoint-centred covariate.

    Returns (signed z, slope in residual sigma per covariate unit). Vented setpoints are left out. Under
    no cycle-level effect the standardised deviations are exchangeable within each setpoint.
    """
    df = pd.DataFrame({"sp": cycles["setpoint_kpa"].to_numpy(), "r": residual, "x": covariate})
    df = df[df["sp"] > VENTED_KPA]
    g = df.groupby("sp")
    sd = g["r"].transform(lambda v: v.std(ddof=1))
    keep = (g["r"].transform("count") >= 3) & (sd > 0) & np.isfinite(sd)
    df, sd = df[keep], sd[keep]
    if len(df) < 6:
        return 0.0, 0.0
    g = df.groupby("sp")
    u = (df["r"] - g["r"].transform("mean")) / sd
    x = df["x"] - g["x"].transform("mean")
    sxx = float(np.sum(x**2))
    if sxx <= 0:
        return 0.0, 0.0
    r = float(np.sum(u * x) / np.sqrt(sxx * np.sum(u**2)))
    dof = max(len(df) - g.ngroups - 1, 1)
    t = r * np.sqrt(dof / max(1.0 - r**2, 1e-12))
    z = float(sps.norm.isf(np.clip(sps.t.sf(abs(t), dof), 1e-300, 0.5))) * np.sign(t)
    return z, float(np.sum(u * x) / sxx)


def cycle_signals(al: Aligned, residual: np.ndarray | None = None) -> list[Signal]:
    """Peak force against the cycle order: the previous cycle's vacuum (packing memory) and run order (wear)."""
    c = al.cycles
    res = (c["peak_force_n"] - c["sim_force_n"]).to_numpy() if residual is None else residual
    sp = c["setpoint_kpa"].to_numpy(dtype=np.float64)
    run = c["run_index"].to_numpy(dtype=np.float64)
    out = []
    for feature, cov in (("peak_force_history", previous_vacuum_kpa(sp, run)), ("peak_force_run_order", run)):
        z, slope = within_setpoint_z(c, res, cov)
        sig = _two_sided_z(z)
        tab = pd.DataFrame({"z": [z], "slope_sigma_per_unit": [slope]})
        desc = (
            f"within-setpoint peak-force deviations correlate with the {CYCLE_FEATURES[feature]} "
            f"({z:+.1f} sigma, {slope:+.3g} repeat-sigma per unit)"
        )
        out.append(Signal(feature, "peak_force_n", sig, None, 6, None, desc, tab))
    return out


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
    out = [summary_signal(al), *cycle_signals(al)]
    if al.real_has_traces:
        for feat in TRACE_FEATURES:
            s = trace_signal(al, feat)
            if s is not None:
                out.append(s)
    return out
