"""What the traces measure directly (offset, leak rate, drift, saturation level, frame stiffness, overshoot) and
the ModelContext the effect families are fitted in."""

from __future__ import annotations

import numpy as np
import pandas as pd

from jamrig_analysis.reconcile.align import VENTED_KPA, Aligned
from jamrig_analysis.reconcile.context import ModelContext
from jamrig_analysis.reconcile.leak import leak_rate_from_sums
from jamrig_analysis.reconcile.locate import Signal, previous_vacuum_kpa
from jamrig_analysis.reconcile.shapes import vacuum_knots

LEAK_VISIBLE_KPA = 0.5
PLATEAU_SATURATED = 0.15  # a lift whose top band holds 15 % more of its rise than a straight rise is flat-topped
DRIFT_WINDOW = 5  # cycles in the run-order running median of the per-cycle drift rate
SE_FROM_MAD = 1.2533  # standard error of a median relative to that of a mean


def _median_and_se(v: np.ndarray) -> tuple[float, float]:
    v = v[np.isfinite(v)]
    if v.size < 3:
        return float("nan"), float("nan")
    return float(np.median(v)), float(SE_FROM_MAD * np.std(v, ddof=1) / np.sqrt(v.size))


def _sim_reference(al: Aligned, feature: str) -> float:
    if al.sim_has_traces and feature in al.sim_features and al.sim_features[feature].notna().any():
        return float(np.nanmedian(al.sim_features[feature]))
    return 0.0


def offset_from_traces(al: Aligned) -> tuple[float, float]:
    """Gauge offset from the vented reading (phase 2, at ambient) of the recording minus the simulation's."""
    c = al.cycles
    if "vented_pressure_kpa" not in c:
        return float("nan"), float("nan")
    val, se = _median_and_se(c["vented_pressure_kpa"].to_numpy(dtype=np.float64))
    return val - _sim_reference(al, "vented_pressure_kpa"), se


def apparent_leak_rate(al: Aligned) -> tuple[float, float]:
    """Apparent relative vacuum loss rate ln(p_start / p_peak) / t_peak of the losing lifts: a lower bound of
    the leak rate (the pump makes part of the leak up); used only when the pump-down cannot be fitted."""
    c = al.cycles
    ok = (c["pressure_lift_start_kpa"] > 1.0) & (c["t_lift_peak_s"] > 0) & (c["pressure_at_peak_kpa"] > 0)
    if ok.sum() < 3:
        return float("nan"), float("nan")
    rate = np.log(c.loc[ok, "pressure_lift_start_kpa"] / c.loc[ok, "pressure_at_peak_kpa"]) / c.loc[ok, "t_lift_peak_s"]
    r = rate.to_numpy()
    losing = (c.loc[ok, "vacuum_loss_kpa"] > LEAK_VISIBLE_KPA).to_numpy()
    if losing.sum() >= 3:
        r = r[losing]
    return float(np.median(r)), float(SE_FROM_MAD * np.std(r, ddof=1) / np.sqrt(r.size))


def leak_rate_from_traces(al: Aligned) -> tuple[float, float]:
    """Lift leak rate from the pressure traces: the phase-6 decay rate of the losing lifts minus the phase-5
    pump-down rate, both with the pump's drive (leak.py); the apparent loss rate when that cannot be fitted."""
    val, se = leak_rate_from_sums(al.cycles)
    if np.isfinite(val) and np.isfinite(se):
        return val, max(se, 1e-6)
    return apparent_leak_rate(al)


def drift_from_traces(al: Aligned) -> tuple[float, float]:
    """Load-cell drift rate from the pre-contact force slope after the tare (phases 2-3), recording minus sim."""
    c = al.cycles
    if "pre_force_slope_n_per_s" not in c:
        return float("nan"), float("nan")
    val, se = _median_and_se(c["pre_force_slope_n_per_s"].to_numpy(dtype=np.float64))
    return val - _sim_reference(al, "pre_force_slope_n_per_s"), se


def local_drift(al: Aligned) -> np.ndarray:
    """Each cycle's pre-contact slope (minus the sim's), as a running median over neighbouring cycles in run
    order: a drift rate that changes over the campaign (warm-up) is followed."""
    c = al.cycles
    slope = c["pre_force_slope_n_per_s"].to_numpy(dtype=np.float64) - _sim_reference(al, "pre_force_slope_n_per_s")
    order = np.argsort(c["run_index"].to_numpy(), kind="stable")
    smooth = pd.Series(slope[order]).rolling(DRIFT_WINDOW, center=True, min_periods=1).median().to_numpy()
    out = np.empty_like(slope)
    out[order] = smooth
    return out


def saturation_level(al: Aligned, signals: list[Signal]) -> tuple[float, float]:
    """Saturation level: the level the peaks pile up at (saturated_peaks), else the median peak of the
    flat-topped lifts (at least 3)."""
    ties = next((s for s in signals if s.feature == "saturated_peaks"), None)
    if ties is not None and ties.detected:
        return float(ties.per_setpoint["level_n"].iloc[0]), 0.0
    c = al.cycles
    if "peak_plateau_fraction" not in c or not al.real_has_traces:
        return float("nan"), float("nan")
    flat = c["peak_plateau_fraction"].to_numpy(dtype=np.float64) - _sim_reference(al, "peak_plateau_fraction")
    pk = c["peak_force_n"].to_numpy(dtype=np.float64)[np.nan_to_num(flat) > PLATEAU_SATURATED]
    return _median_and_se(pk)


def frame_stiffness_from_traces(al: Aligned) -> tuple[float, float]:
    """Frame stiffness in series: 1/k_frame = 1/k_real - 1/k_sim from the median chord stiffnesses (force gained
    over the travel between the same two gains over the lift's start on both sides: exact for a spring in series
    whatever the bed's own force curve), or from the grip stiffnesses (the slope of the rise) where the chord is not
    measured."""
    if not al.sim_has_traces:
        return float("nan"), float("nan")
    for feature in ("chord_stiffness_n_per_mm", "grip_stiffness_n_per_mm"):
        kr, ser = _median_and_se(al.cycles[feature].to_numpy(dtype=np.float64))
        ks, ses = _median_and_se(al.sim_features[feature].to_numpy(dtype=np.float64))
        if np.isfinite(kr) and np.isfinite(ks) and kr > 0 and ks > 0:
            break
    else:
        return float("nan"), float("nan")
    inv = 1.0 / kr - 1.0 / ks
    if inv <= 0:
        return float("inf"), float("nan")
    d_inv = np.hypot(ser / kr**2, ses / ks**2)
    return float(1.0 / inv), float(d_inv / inv**2)


def _order_covariates(sp: np.ndarray, run: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """grips before each cycle, whether the previous gripping cycle had another setpoint, and the run-order lag
    (in gripping cycles) from each earlier gripping cycle (inf elsewhere)."""
    n = sp.size
    order = np.argsort(run, kind="stable")
    grip = sp > VENTED_KPA
    before = np.zeros(n)
    changed = np.zeros(n)
    count, last = 0, np.nan
    for i in order:
        before[i] = count
        changed[i] = float(np.isfinite(last) and not np.isclose(last, sp[i]))
        if grip[i]:
            count += 1
            last = sp[i]
    earlier = run[None, :] < run[:, None]
    lag = np.where(earlier & grip[None, :], before[:, None] - before[None, :], np.inf)
    lag = np.where(lag >= 1, lag, np.inf)
    return before, changed, lag


def build_context(al: Aligned, signals: list[Signal]) -> ModelContext:
    """Per-cycle inputs of the candidate models, with every trace measurement the forms use."""
    c = al.cycles
    n = len(c)
    sp = c["setpoint_kpa"].to_numpy(dtype=np.float64)
    run = c["run_index"].to_numpy(dtype=np.float64)
    before, changed, lag = _order_covariates(sp, run)
    sf = al.sim_features
    ratio = float("nan")
    if al.real_has_traces and al.sim_has_traces:
        vr = float(np.nanmedian(c["lift_speed_mm_s"])) if c["lift_speed_mm_s"].notna().any() else np.nan
        vs = float(np.nanmedian(sf["lift_speed_mm_s"])) if sf["lift_speed_mm_s"].notna().any() else np.nan
        ratio = vr / vs if np.isfinite(vr) and np.isfinite(vs) and vs > 0 and vr > 0 else float("nan")
    speed = next((s for s in signals if s.feature == "lift_speed_mm_s"), None)
    measured: dict[str, np.ndarray] = {}
    estimates: dict[str, tuple[float, float]] = {}
    if al.real_has_traces:
        measured["vacuum_loss_kpa"] = c["vacuum_loss_kpa"].to_numpy(dtype=np.float64)
        measured["overshoot_kpa"] = c["overshoot_kpa"].to_numpy(dtype=np.float64) - _sim_reference(al, "overshoot_kpa")
        measured["drift_local_n_per_s"] = local_drift(al)
        estimates["offset_kpa"] = offset_from_traces(al)
        estimates["leak_rate_per_s"] = leak_rate_from_traces(al)
        estimates["drift_n_per_s"] = drift_from_traces(al)
        estimates["frame_stiffness_n_per_mm"] = frame_stiffness_from_traces(al)

    estimates["saturation_n"] = saturation_level(al, signals)

    def col(name: str) -> np.ndarray:
        if not al.real_has_traces or name not in c:
            return np.zeros(n)
        return np.nan_to_num(c[name].to_numpy(dtype=np.float64))

    return ModelContext(
        curve=al.curve,
        pressure_kpa=sp,
        repeat=c["repeat"].to_numpy(dtype=np.float64),
        run_index=run,
        grips_before=before,
        prev_pressure_kpa=previous_vacuum_kpa(sp, run),
        changed=changed,
        t_lift_peak_s=col("t_lift_peak_s"),
        t_since_tare_s=col("t_since_tare_s"),
        real_force_n=c["peak_force_n"].to_numpy(dtype=np.float64),
        vacuum_knots=vacuum_knots(sp),
        lift_speed_ratio=ratio,
        lift_speed_z=float(speed.significance) if speed is not None else 0.0,
        has_real_traces=al.real_has_traces,
        has_sim_traces=al.sim_has_traces,
        measured=measured,
        estimates=estimates,
        memory_lag=lag,
        memory_vacuum_kpa=sp.copy(),
    )
