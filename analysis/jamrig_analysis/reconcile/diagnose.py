"""Diagnose: fit every candidate with bounded least squares, compare by BIC, CV and trace signatures, choose."""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import spearmanr

from jamrig_analysis.reconcile.align import VENTED_KPA, Aligned, SimCurve
from jamrig_analysis.reconcile.candidates import CANDIDATES, Candidate, ModelContext
from jamrig_analysis.reconcile.leak import leak_rate_from_sums
from jamrig_analysis.reconcile.locate import Signal, cycle_signals, p_to_z, previous_vacuum_kpa, summary_signal

BIC_MIN_GAIN = 10.0
BIC_AMBIGUOUS = 2.0
STRUCTURE_Z = 3.5
TREND_Z = 3.5
CV_TOP = 3
LEAK_VISIBLE_KPA = 0.5
SIM_SHIFT_BOUND = 3.0  # the sim curve may move at most this many of its own standard deviations per direction


@dataclass
class CandidateFit:
    """One candidate fitted to the recording."""

    name: str
    values: np.ndarray
    stderr: np.ndarray
    rss: float
    chi2: float
    bic: float
    rmse_n: float
    observable: str
    prediction: np.ndarray
    cv_rmse: float = float("nan")
    cv_score: float = float("nan")
    structure_z: float = float("nan")
    trend_z: float = float("nan")
    signature_ok: bool = True
    extra_bic_gain: float = 0.0
    measured: bool = False


@dataclass
class JointFit:
    """The chosen correction with the simulation curve re-estimated from both campaigns.

    The sim curve is an estimate (a few seeds per setpoint) with covariance C = L L^T. With the effect's
    parameters fixed at the chosen fit, the corrected model is the effect applied to S + L z, z ~ N(0, I)
    bounded to +-SIM_SHIFT_BOUND: minimising sum(((model - y) / s_real)^2) + |z|^2 is the joint least squares
    of the recording and the simulation's seeds (Gaussian approximation) for the simulated law. s_real is the
    recording's own repeat scatter only: the sim curve's error is modelled by z, not added to the weights.
    The parameters stay those of the selection fit (whose weights carry the sim curve's error per cycle):
    refitting them with the tighter s_real weights would let the few-newton collapsed setpoints, where the
    peak of a noisy load cell is least like the model, dominate onset and decay.
    """

    values: np.ndarray
    stderr: np.ndarray
    sim_shift_z: np.ndarray
    sim_shift_n: np.ndarray
    prediction: np.ndarray
    rmse_n: float
    chi2: float
    penalty: float
    bic: float


@dataclass
class Diagnosis:
    """The honest choice and everything it was based on."""

    name: str
    chosen: CandidateFit | None
    fits: dict[str, CandidateFit]
    none_fit: CandidateFit
    reasons: list[str] = field(default_factory=list)
    alternatives: list[tuple[str, float]] = field(default_factory=list)
    after: JointFit | None = None


def build_context(al: Aligned) -> ModelContext:
    """Per-cycle inputs of the candidate models."""
    c = al.cycles
    n = len(c)
    sp = c["setpoint_kpa"].to_numpy(dtype=np.float64)
    prev = previous_vacuum_kpa(sp, c["run_index"].to_numpy(dtype=np.float64))
    sf = al.sim_features
    sim_speed = float(np.nanmedian(sf["lift_speed_mm_s"])) if al.sim_has_traces else np.nan
    real_speed = c["lift_speed_mm_s"].to_numpy(dtype=np.float64) if al.real_has_traces else np.full(n, np.nan)
    ratio = real_speed / sim_speed if np.isfinite(sim_speed) and sim_speed > 0 else np.ones(n)
    ratio = np.where(np.isfinite(ratio), ratio, 1.0)
    comp, icpt = 0.0, 0.0
    if al.sim_has_traces and sf["grip_stiffness_n_per_mm"].notna().any():
        comp = 1.0 / float(np.nanmedian(sf["grip_stiffness_n_per_mm"]))
    extra: dict[str, np.ndarray] = {}
    if al.real_has_traces:
        extra["vacuum_loss_kpa"] = c["vacuum_loss_kpa"].to_numpy(dtype=np.float64)
    t_pk = c["t_lift_peak_s"].to_numpy(dtype=np.float64) if al.real_has_traces else np.zeros(n)
    t_tare = c["t_since_tare_s"].to_numpy(dtype=np.float64) if al.real_has_traces else np.zeros(n)
    return ModelContext(
        curve=al.curve,
        pressure_kpa=sp,
        repeat=c["repeat"].to_numpy(dtype=np.float64),
        run_index=c["run_index"].to_numpy(dtype=np.float64),
        t_lift_peak_s=np.nan_to_num(t_pk),
        t_since_tare_s=np.nan_to_num(t_tare),
        lift_speed_ratio=ratio,
        real_force_n=c["peak_force_n"].to_numpy(dtype=np.float64),
        prev_pressure_kpa=prev,
        sim_compliance_mm_per_n=float(comp),
        sim_release_intercept_mm=float(icpt),
        has_real_traces=al.real_has_traces,
        has_sim_traces=al.sim_has_traces,
        extra=extra,
    )


def cycle_sigma(al: Aligned, observable: str, with_sim: bool = True) -> np.ndarray:
    """Per-cycle standard deviation of the observable: the recording's per-setpoint repeat scatter (for the
    peak force with the sim curve's standard error added in quadrature unless with_sim is False)."""
    c = al.cycles
    g = c.groupby("setpoint_kpa")[observable]
    s = g.transform(lambda v: v.std(ddof=1) if v.count() > 1 else np.nan).to_numpy(dtype=np.float64)
    pooled = float(np.nanmedian(s)) if np.isfinite(s).any() else 1.0
    floor = max(0.05 * pooled, 1e-6)
    if observable == "peak_force_n" and c["noise_n"].notna().any():
        floor = max(floor, float(np.nanmedian(c["noise_n"])))
    s = np.where(np.isfinite(s), s, pooled)
    sem = al.cycles["sim_sem_n"].to_numpy() if observable == "peak_force_n" and with_sim else 0.0
    return np.sqrt(np.maximum(s, floor) ** 2 + sem**2)


def _fit_one(
    cand: Candidate, ctx: ModelContext, y: np.ndarray, sigma: np.ndarray, starts: list[np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    lo, hi = cand.bounds
    if starts is None:
        starts = [
            np.clip(np.array(s, dtype=np.float64), lo, hi) for s in itertools.product(*[p.starts for p in cand.params])
        ]
    best = None
    for x0 in starts:
        try:
            r = least_squares(lambda th: (cand.predict(th, ctx) - y) / sigma, x0, bounds=(lo, hi), method="trf")
        except ValueError:
            continue
        if best is None or r.cost < best.cost:
            best = r
    if best is None:
        raise RuntimeError(f"candidate {cand.name}: no start converged")
    dof = max(y.size - len(cand.params), 1)
    s2 = max(2.0 * best.cost / dof, 1.0)
    jac = best.jac
    cov = np.linalg.pinv(jac.T @ jac) * s2
    return best.x, np.sqrt(np.clip(np.diag(cov), 0.0, None)), float(2.0 * best.cost)


def _bic(chi2: float, k: int, n: int) -> float:
    return chi2 + k * np.log(n)


def _trend_z(al: Aligned, resid: np.ndarray, sigma: np.ndarray) -> float:
    """Significance of a trend of the residuals with run order (e.g. wear): the larger of a rank
    correlation of the normalised residuals and the within-setpoint run-order test."""
    run = al.cycles["run_index"].to_numpy()
    rho, p = spearmanr(run, resid / sigma)
    rank = 0.0 if not np.isfinite(p) else p_to_z(float(p) / 2.0) * (1.0 if np.isfinite(rho) else 0.0)
    within = next(s for s in cycle_signals(al, resid) if s.feature == "peak_force_run_order").significance
    return max(rank, within)


def _structure_z(al: Aligned, pred: np.ndarray) -> float:
    """Summary-level mismatch left after the correction, in sigma (same test as locate)."""
    c = al.cycles.copy()
    c["residual_n"] = c["peak_force_n"] - pred
    sub = Aligned(
        sim=al.sim,
        real=al.real,
        curve=al.curve,
        cycles=c,
        sim_features=al.sim_features,
        excluded_setpoints_kpa=al.excluded_setpoints_kpa,
        repeat_std_n=al.repeat_std_n,
    )
    history = next(s for s in cycle_signals(al, c["residual_n"].to_numpy()) if s.feature == "peak_force_history")
    return max(summary_signal(sub).significance, history.significance)


def _cv_errors(
    cand: Candidate,
    ctx: ModelContext,
    y: np.ndarray,
    sigma: np.ndarray,
    x0: np.ndarray,
    groups: np.ndarray,
    measured: bool,
) -> np.ndarray:
    """Leave-one-group-out prediction errors (groups: setpoints, then repeats); measured parameters
    (from the traces, not from the force) are kept."""
    err = np.empty_like(y)
    for gval in np.unique(groups):
        test = groups == gval
        train = ~test
        if train.sum() <= len(cand.params) or measured:
            th = x0
        else:
            th, _, _ = _fit_one(cand, ctx.subset(train), y[train], sigma[train], starts=[x0])
        err[test] = cand.predict(th, ctx.subset(test)) - y[test]
    return err


def _offset_from_traces(al: Aligned) -> tuple[float, float]:
    """Gauge offset from the vented reading (phase 2, at ambient) of the recording minus the simulation's."""
    c = al.cycles
    if "vented_pressure_kpa" not in c or c["vented_pressure_kpa"].notna().sum() < 3:
        return float("nan"), float("nan")
    v = c["vented_pressure_kpa"].dropna().to_numpy()
    ref = 0.0
    if al.sim_has_traces and al.sim_features["vented_pressure_kpa"].notna().any():
        ref = float(np.nanmedian(al.sim_features["vented_pressure_kpa"]))
    return float(np.median(v) - ref), float(1.2533 * np.std(v, ddof=1) / np.sqrt(v.size))


def _apparent_leak_rate(al: Aligned) -> tuple[float, float]:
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
    return float(np.median(r)), float(1.2533 * np.std(r, ddof=1) / np.sqrt(r.size))


def _leak_rate_from_traces(al: Aligned) -> tuple[float, float]:
    """Lift leak rate from the pressure traces: the phase-6 decay rate of the losing lifts minus the phase-5
    pump-down rate, both with the pump's drive (leak.py); the apparent loss rate when that cannot be fitted."""
    val, se = leak_rate_from_sums(al.cycles)
    if np.isfinite(val) and np.isfinite(se):
        return val, max(se, 1e-6)
    return _apparent_leak_rate(al)


def _drift_from_traces(al: Aligned) -> tuple[float, float]:
    """Load-cell drift rate from the pre-contact force slope after the tare (phases 2-3), recording minus sim."""
    c = al.cycles
    if "pre_force_slope_n_per_s" not in c or c["pre_force_slope_n_per_s"].notna().sum() < 3:
        return float("nan"), float("nan")
    v = c["pre_force_slope_n_per_s"].dropna().to_numpy()
    ref = 0.0
    if al.sim_has_traces and al.sim_features["pre_force_slope_n_per_s"].notna().any():
        ref = float(np.nanmedian(al.sim_features["pre_force_slope_n_per_s"]))
    return float(np.median(v) - ref), float(1.2533 * np.std(v, ddof=1) / np.sqrt(v.size))


TRACE_ESTIMATES = {
    "pressure_leak": _leak_rate_from_traces,
    "pressure_offset": _offset_from_traces,
    "load_cell_drift": _drift_from_traces,
}


def fit_candidates(al: Aligned, signals: list[Signal]) -> tuple[CandidateFit, dict[str, CandidateFit]]:
    """Fit 'none' and every usable candidate; returns (none_fit, fits by name)."""
    ctx = build_context(al)
    detected = {s.feature for s in signals if s.detected}
    y = al.cycles["peak_force_n"].to_numpy(dtype=np.float64)
    sig_f = cycle_sigma(al, "peak_force_n")
    n = y.size
    base = al.cycles["sim_force_n"].to_numpy(dtype=np.float64)
    chi0 = float(np.sum(((base - y) / sig_f) ** 2))
    none_fit = CandidateFit(
        "none",
        np.array([]),
        np.array([]),
        float(np.sum((base - y) ** 2)),
        chi0,
        _bic(chi0, 0, n),
        float(np.sqrt(np.mean((base - y) ** 2))),
        "peak_force_n",
        base,
    )
    none_fit.cv_rmse = none_fit.rmse_n
    none_fit.cv_score = float(np.sqrt(np.mean(((base - y) / sig_f) ** 2)))
    none_fit.trend_z = _trend_z(al, y - base, sig_f)
    none_fit.structure_z = signals[0].significance
    fits: dict[str, CandidateFit] = {}
    for cand in CANDIDATES:
        if not cand.usable(ctx):
            continue
        if cand.observable != "peak_force_n":
            if cand.observable not in detected:
                continue
            okm = np.isfinite(al.cycles[cand.observable].to_numpy(dtype=np.float64))
            yo = al.cycles[cand.observable].to_numpy(dtype=np.float64)[okm]
            so = cycle_sigma(al, cand.observable)[okm]
            sub = ctx.subset(okm)
            x, se, chi = _fit_one(cand, sub, yo, so)
            pred_o = cand.predict(x, sub)
            rss_o = float(np.sum((pred_o - yo) ** 2))
            chi_none = float(np.sum(((cand.predict(np.array([cand.params[0].hi]), sub) - yo) / so) ** 2))
            f = CandidateFit(cand.name, x, se, rss_o, chi, _bic(chi, len(x), n), none_fit.rmse_n, cand.observable, base)
            f.cv_rmse = float(np.sqrt(rss_o / n))
            f.structure_z = none_fit.structure_z
            f.trend_z = none_fit.trend_z
            f.signature_ok = True
            f.extra_bic_gain = _bic(chi_none, 0, n) - f.bic
            fits[cand.name] = f
            continue
        measured = False
        estimate = TRACE_ESTIMATES.get(cand.name)
        if estimate is not None and al.real_has_traces:
            val, val_se = estimate(al)
            lo, hi = cand.bounds
            measured = bool(np.isfinite(val))
        if measured:
            x, se = np.clip(np.array([val]), lo, hi), np.array([val_se])
            pred = cand.predict(x, ctx)
            chi = float(np.sum(((pred - y) / sig_f) ** 2))
        else:
            x, se, chi = _fit_one(cand, ctx, y, sig_f)
            pred = cand.predict(x, ctx)
        resid = y - pred
        f = CandidateFit(
            cand.name,
            x,
            se,
            float(np.sum(resid**2)),
            chi,
            _bic(chi, 0 if measured else len(x), n),
            float(np.sqrt(np.mean(resid**2))),
            "peak_force_n",
            pred,
            measured=measured,
        )
        f.signature_ok = all(s in detected for s in cand.trace_signals if s != "lift_speed_mm_s") or not (
            al.real_has_traces
        )
        fits[cand.name] = f
    ranked = sorted(
        (f for f in fits.values() if f.observable == "peak_force_n" and f.signature_ok), key=lambda f: f.bic
    )
    sp_groups = al.cycles["setpoint_kpa"].to_numpy()
    rep_groups = al.cycles["repeat"].to_numpy() % 3
    for f in ranked[:CV_TOP]:
        cand = next(c for c in CANDIDATES if c.name == f.name)
        errs = [_cv_errors(cand, ctx, y, sig_f, f.values, g, f.measured) for g in (sp_groups, rep_groups)]
        f.cv_rmse = float(np.mean([np.sqrt(np.mean(e**2)) for e in errs]))
        f.cv_score = float(np.mean([np.sqrt(np.mean((e / sig_f) ** 2)) for e in errs]))
        f.structure_z = _structure_z(al, f.prediction)
        f.trend_z = _trend_z(al, y - f.prediction, sig_f)
    return none_fit, fits


def sim_error_directions(curve: SimCurve) -> np.ndarray:
    """L with L L^T = the sim curve's covariance (its non-degenerate eigen-directions, one column each)."""
    cov = curve.cov_n if curve.cov_n is not None else np.diag(curve.sem_n**2)
    lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
    keep = lam > 1e-9 * max(float(lam.max()), 1e-300)
    return vec[:, keep] * np.sqrt(lam[keep])


def shifted_curve(curve: SimCurve, shift_n: np.ndarray) -> SimCurve:
    """The sim curve with its per-setpoint means moved by shift_n (the no-grip level follows the vented mean
    when it was taken from the simulation's vented cycles)."""
    no_grip = curve.no_grip_n
    vented = np.flatnonzero(curve.setpoints_kpa <= VENTED_KPA)
    if vented.size and np.isclose(no_grip, float(np.mean(curve.mean_n[vented])), rtol=0.0, atol=1e-12):
        no_grip = no_grip + float(np.mean(shift_n[vented]))
    return dataclasses.replace(curve, mean_n=curve.mean_n + shift_n, no_grip_n=no_grip)


def joint_fit(al: Aligned, cand: Candidate | None, fit: CandidateFit | None) -> JointFit:
    """The corrected peak-force model (cand with fit's parameters; None: the simulation as is) with the sim
    curve re-estimated jointly from the simulation's seeds and the recording (see JointFit)."""
    ctx = build_context(al)
    y = al.cycles["peak_force_n"].to_numpy(dtype=np.float64)
    sig = cycle_sigma(al, "peak_force_n", with_sim=False)
    lmat = sim_error_directions(al.curve)
    theta = fit.values if (cand is not None and fit is not None) else np.array([])

    def predict(z: np.ndarray) -> np.ndarray:
        c = dataclasses.replace(ctx, curve=shifted_curve(al.curve, lmat @ z))
        return c.curve.force_n(c.pressure_kpa) if cand is None else cand.predict(theta, c)

    bound = np.full(lmat.shape[1], SIM_SHIFT_BOUND)
    r = least_squares(
        lambda z: np.concatenate([(predict(z) - y) / sig, z]), np.zeros(bound.size), bounds=(-bound, bound)
    )
    pred = predict(r.x)
    chi2 = float(np.sum(((pred - y) / sig) ** 2))
    penalty = float(r.x @ r.x)
    k = 0 if fit is None or fit.measured else theta.size
    return JointFit(
        values=theta,
        stderr=fit.stderr if fit is not None else np.array([]),
        sim_shift_z=r.x,
        sim_shift_n=lmat @ r.x,
        prediction=pred,
        rmse_n=float(np.sqrt(np.mean((pred - y) ** 2))),
        chi2=chi2,
        penalty=penalty,
        bic=_bic(chi2 + penalty, k, y.size),
    )


def diagnose(al: Aligned, signals: list[Signal]) -> Diagnosis:
    """Choose none / one candidate / unexplained, then refit the chosen correction with the sim's own error."""
    dg = _choose(al, signals)
    if dg.name not in ("none", "unexplained") and dg.chosen is not None:
        peak = dg.chosen.observable == "peak_force_n"
        cand = next(c for c in CANDIDATES if c.name == dg.chosen.name) if peak else None
        dg.after = joint_fit(al, cand, dg.chosen if peak else None)
    return dg


def _choose(al: Aligned, signals: list[Signal]) -> Diagnosis:
    """Choose none / one candidate / unexplained from the fits, the signatures and out-of-sample checks."""
    none_fit, fits = fit_candidates(al, signals)
    summary = signals[0]
    detected = [s for s in signals if s.detected]
    reasons: list[str] = []
    alts = sorted(
        ((f.name, f.bic - none_fit.bic) for f in fits.values() if f.observable == "peak_force_n"), key=lambda t: t[1]
    )
    if not detected:
        reasons.append(
            f"no signal exceeds its threshold (peak force {summary.significance:.1f} sigma against the "
            "recording's repeat scatter; trace features within scatter)"
        )
        return Diagnosis("none", None, fits, none_fit, reasons, alts[:3])
    trace_only = [f for f in fits.values() if f.observable != "peak_force_n"]
    if trace_only and not any(s.force_level for s in detected):
        best = max(trace_only, key=lambda f: f.extra_bic_gain)
        reasons.append(f"trace-level signal {best.observable} explained by {best.name}")
        return Diagnosis(best.name, best, fits, none_fit, reasons, alts[:3])
    eligible = sorted(
        (f for f in fits.values() if f.observable == "peak_force_n" and f.signature_ok), key=lambda f: f.bic
    )
    trace_backed = [
        f
        for f in eligible
        if next(c for c in CANDIDATES if c.name == f.name).trace_signals and f.name != "rate_dependence"
    ]
    if trace_backed:
        eligible = trace_backed + [f for f in eligible if f not in trace_backed]
    if not eligible:
        reasons.append("no candidate is consistent with the trace-level signatures")
        return Diagnosis("unexplained", None, fits, none_fit, reasons, alts[:3])
    best = eligible[0]
    gain = none_fit.bic - best.bic
    ok = True
    backed = best in trace_backed
    need = -BIC_AMBIGUOUS if backed else BIC_MIN_GAIN
    if best.measured:
        # a parameter measured on the traces is not fitted to the force: the force need only agree with it
        # within its noise (3 sigma of the chi-square change the correction can make by chance)
        shift = (best.prediction - none_fit.prediction) / cycle_sigma(al, "peak_force_n")
        need = -max(BIC_AMBIGUOUS, 3.0 * 2.0 * float(np.sqrt(np.sum(shift**2))))
    if gain < need:
        ok = False
        reasons.append(f"best candidate {best.name} improves BIC by only {gain:.1f} (< {need:g})")
    if np.isfinite(best.cv_score) and best.cv_score >= none_fit.cv_score * (1.05 if backed else 1.0):
        ok = False
        reasons.append(f"{best.name} does not predict held-out setpoints/repeats better than the simulation")
    if np.isfinite(best.structure_z) and best.structure_z >= STRUCTURE_Z:
        ok = False
        reasons.append(f"{best.name} leaves structured residuals ({best.structure_z:.1f} sigma)")
    if np.isfinite(best.trend_z) and abs(best.trend_z) >= TREND_Z:
        ok = False
        reasons.append(f"residuals after {best.name} trend with run order ({best.trend_z:.1f} sigma): wear/drift")
    if ok and best not in trace_backed and len(eligible) > 1:
        second = eligible[1]
        if second.bic - best.bic < BIC_AMBIGUOUS:
            ok = False
            reasons.append(f"data cannot tell {best.name} from {second.name} (delta BIC {second.bic - best.bic:.1f})")
    alternatives = [(f.name, f.bic - best.bic) for f in eligible[1:4]]
    if ok:
        reasons.append(
            f"{best.name} improves BIC by {gain:.1f}, CV RMSE {best.cv_rmse:.3g} N vs {none_fit.cv_rmse:.3g} N, "
            f"no residual structure ({best.structure_z:.1f} sigma)"
        )
        return Diagnosis(best.name, best, fits, none_fit, reasons, alternatives)
    return Diagnosis("unexplained", best, fits, none_fit, reasons, [(best.name, 0.0), *alternatives])
