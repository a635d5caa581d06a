"""Locate a sim/real mismatch against the recording's own repeat scatter: signal, vacuum range, phase, repeats."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

from jamrig_analysis.reconcile.align import VENTED_KPA, Aligned, cycle_sigma, median_noise_n
from jamrig_analysis.reconcile.gp import fit_gp, noise_covariance

Z_CAP = 40.0
POINT_Z = 3.0
SUMMARY_ALPHA_Z = 3.0
# trace features compared with the simulation's: on 115 blind no-effect cases the largest read 2.5 sigma
TRACE_ALPHA_Z = 4.0
# features read against a physical zero that no grip moves (the vacuum lost in the lift, the vented reading, the
# load cell before contact and after the release, the phase-5 overshoot): a lower level, the false-alarm budget
# they need being small (on 115 blind no-effect cases the largest of the five read 2.3 sigma)
ZERO_REFERENCED_ALPHA_Z = 3.5
ZERO_REFERENCED = frozenset({"pressure_drop_kpa", "vented_pressure_kpa", "pre_force_slope_n_per_s",
                             "post_release_force_n", "overshoot_kpa"})
# ... and of those, the ones read where no grip acts at all: without a mismatch their repeat scatter is the
# instrument's, alike at every setpoint, so it is also pooled over the setpoints (the load cell after the release
# is not one: where the grip lets go sets how much of the lift is left to read it)
POOLED_SCATTER = ZERO_REFERENCED - {"post_release_force_n"}
CYCLE_ALPHA_Z = 3.5
# shares of the peak-force false-alarm budget (pooled: the lack-of-fit test with the pooled scatter model)
LOOK_WEIGHTS = {"omnibus": 0.15, "pooled": 0.15, "gp": 0.2, "gain": 0.35, "trend": 0.15}
# cycle-level peak-force tests (within-setpoint deviations against the cycle order), not trace features
CYCLE_FEATURES: dict[str, str] = {
    "peak_force_history": "previous cycle's vacuum",
    "peak_force_run_order": "run order",
    "peak_force_serial": "previous cycle's own deviation",
    "peak_force_alternation": "cycle's parity in run order (every other cycle)",
}

# feature -> (signal name, phase, absolute reference when the sim has no traces, resolution floor)
TRACE_FEATURES: dict[str, tuple[str, int, float | None, float]] = {
    "pressure_drop_kpa": ("pressure_kpa", 6, 0.0, 0.05),
    # read with the bag vented or free, so no grip scatters them: the floor is the dithered reading's resolution
    "vented_pressure_kpa": ("pressure_kpa", 2, 0.0, 0.005),
    "pre_force_slope_n_per_s": ("force_n", 3, 0.0, 2e-5),
    "post_release_force_n": ("force_n", 6, 0.0, 2e-4),
    "grip_stiffness_n_per_mm": ("force_n", 6, None, 0.03),  # ~1 % of a grip: slope resolution at 50 Hz
    "chord_stiffness_n_per_mm": ("force_n", 6, None, 0.03),  # force gained / travel between two common gains
    "release_displacement_mm": ("position_mm", 6, None, 0.01),
    "lift_speed_mm_s": ("position_mm", 6, None, 0.005),
    "peak_plateau_fraction": ("force_n", 6, 0.0, 0.03),  # flat-topped lifts (saturation)
    "overshoot_kpa": ("pressure_kpa", 5, 0.0, 0.1),  # two running-median peaks apart: ~0.05 kPa a cycle at 0.08 kPa
}
# stiffnesses scatter in proportion to their size (a bed's contacts): compared as log ratios, resolution 1 %
LOG_FEATURES = frozenset({"grip_stiffness_n_per_mm", "chord_stiffness_n_per_mm"})
LOG_FLOOR = 0.01
# operating conditions, reported but not mismatches by themselves
INFORMATIONAL = frozenset({"lift_speed_mm_s", "release_displacement_mm"})


def detection_level(feature: str) -> float:
    """The significance (sigma) at which a feature's difference counts as detected."""
    if feature == "peak_force_n":
        return SUMMARY_ALPHA_Z
    if feature in CYCLE_FEATURES:
        return CYCLE_ALPHA_Z
    return ZERO_REFERENCED_ALPHA_Z if feature in ZERO_REFERENCED else TRACE_ALPHA_Z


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
    direction: float = 0.0  # sign of the difference (recording minus reference) where it is significant

    @property
    def detected(self) -> bool:
        """Significant at this signal's threshold (operating conditions never count as a mismatch)."""
        if self.feature in INFORMATIONAL:
            return False
        return self.significance >= detection_level(self.feature)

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


def lack_of_fit(
    al: Aligned, pred: np.ndarray, df: float, sigma_real: np.ndarray
) -> tuple[float, np.ndarray]:
    """Lack of fit of a model's per-setpoint means against the observed means, in sigma, and the per-setpoint
    normal scores of the mean residuals.

    r = observed mean - model mean per setpoint, V = diag(s^2 / n) + the sim curve's covariance, with s the
    recording's pooled scatter model rescaled by the within-setpoint chi-square (so a scatter model that is off
    by a factor cancels); r' V^-1 r / (g - df) against F(g - df, n - g). It pools the scatter over every
    setpoint, so it sees a shape the model misses where the per-setpoint t tests (few repeats each) do not.
    """
    c = al.cycles
    sp = c["setpoint_kpa"].to_numpy()
    y = c["peak_force_n"].to_numpy(dtype=np.float64)
    keys, inv = np.unique(sp, return_inverse=True)
    g, n = keys.size, y.size
    cnt = np.bincount(inv).astype(np.float64)
    ybar = np.bincount(inv, weights=y) / cnt
    mbar = np.bincount(inv, weights=pred) / cnt
    within = float(np.sum(((y - ybar[inv]) / sigma_real) ** 2))
    dof_w = n - g
    if dof_w <= 0 or g - df < 1.0:
        return 0.0, np.zeros(0)
    scale = max(within / dof_w, 1e-12)
    s2 = np.bincount(inv, weights=sigma_real**2) / cnt * scale
    v = np.diag(s2 / cnt) + al.curve.cov_at(keys)
    r = ybar - mbar
    try:
        stat = float(r @ np.linalg.solve(v, r))
    except np.linalg.LinAlgError:
        return 0.0, np.zeros(0)
    dof = g - df
    per = r / np.sqrt(np.diag(v))
    return p_to_z(float(sps.f.sf(stat / dof, dof, dof_w))), per


def lack_of_fit_z(al: Aligned, pred: np.ndarray, df: float, sigma_real: np.ndarray) -> float:
    """The lack-of-fit significance alone."""
    return lack_of_fit(al, pred, df, sigma_real)[0]


def _setpoint_errors(al: Aligned) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per setpoint: the setpoints, repeats, the variance of the recording's mean and the sim curve's covariance."""
    c = al.cycles
    g = c.groupby("setpoint_kpa", sort=True)
    n = g["residual_n"].count().to_numpy(dtype=np.float64)
    s = g["peak_force_n"].std(ddof=1).to_numpy()
    pooled = al.repeat_std_n if np.isfinite(al.repeat_std_n) else 0.0
    s = np.where(np.isfinite(s) & (n > 1), s, pooled)
    noise_floor = median_noise_n(c, 0.0)
    s = np.maximum(s, max(noise_floor, 1e-6))
    sp = g["residual_n"].mean().index.to_numpy()
    return sp, n, s**2 / n, al.curve.cov_at(sp)


def detection_limit(al: Aligned) -> pd.DataFrame:
    """Per gripping setpoint, the smallest peak-force change at that setpoint alone that the summary test's omnibus
    look would flag (the z whose square reaches its share of the false-alarm budget in a chi-square with one degree
    per setpoint, times the standard error of the mean residual there), and that change as a fraction of the
    simulated grip (force above the no-grip level). The recording's scatter is its pooled model (cycle_sigma):
    three repeats' own standard deviation is too uncertain to promise power with."""
    sp, n, _, cov_sim = _setpoint_errors(al)
    sigma = pd.Series(cycle_sigma(al, with_sim=False)).groupby(al.cycles["setpoint_kpa"].to_numpy()).mean()
    v_real = sigma.reindex(sp).to_numpy(dtype=np.float64) ** 2 / n
    p_flag = LOOK_WEIGHTS["omnibus"] * float(sps.norm.sf(SUMMARY_ALPHA_Z))
    z_flag = float(np.sqrt(sps.chi2.isf(p_flag, max(sp.size, 1))))
    d = z_flag * np.sqrt(v_real + np.diag(cov_sim))
    grip = np.maximum(al.curve.force_n(sp) - al.curve.no_grip_n, 0.0)
    keep = sp > VENTED_KPA
    share = np.where(grip > 0, d / np.where(grip > 0, grip, 1.0), np.inf)
    return pd.DataFrame({"setpoint_kpa": sp[keep], "repeats": n[keep], "detectable_n": d[keep],
                         "grip_n": grip[keep], "share_of_grip": share[keep]})


def summary_signal(al: Aligned) -> Signal:
    """Peak-force mismatch per setpoint: Welch t of the mean residual against recording scatter + sim error."""
    c = al.cycles
    g = c.groupby("setpoint_kpa", sort=True)
    mean_res = g["residual_n"].mean()
    sp, n, v_real, cov_sim = _setpoint_errors(al)
    v_sim = np.diag(cov_sim)
    se = np.sqrt(v_real + v_sim)
    sim_dof = al.curve.dof_at(sp)
    dof = (v_real + v_sim) ** 2 / (v_real**2 / np.maximum(n - 1, 1) + v_sim**2 / np.maximum(sim_dof, 1) + 1e-300)
    t = mean_res.to_numpy() / se
    _, z = _combine_t(t, dof)
    # Gaussianised residuals (t -> normal score per setpoint) with the full covariance
    grip = np.maximum(al.curve.force_n(sp) - al.curve.no_grip_n, 0.0)
    sig, parts = combined_significance(sp, z * se, np.diag(v_real) + cov_sim, grip)
    # the same residuals against the recording's pooled scatter model: few repeats per setpoint estimate their own
    # scatter poorly (t with 2 dof for 3 repeats), the pooled model borrows it from every setpoint
    model = (c["peak_force_n"] - c["residual_n"]).to_numpy(dtype=np.float64)
    pooled_z, z_pool = lack_of_fit(al, model, 0.0, cycle_sigma(al, with_sim=False))
    parts["pooled"] = pooled_z
    p_pooled = float(2.0 * sps.norm.sf(pooled_z)) if pooled_z > 0 else 1.0
    sig = max(sig, p_to_z(min(1.0, p_pooled / LOOK_WEIGHTS["pooled"])) if pooled_z > 0 else 0.0)
    # and a smooth discrepancy over vacuum of any shape (GP likelihood ratio, gp.py), the sim curve's error in its noise
    sigma_real = cycle_sigma(al, with_sim=False)
    gp_z = fit_gp(c["setpoint_kpa"].to_numpy(dtype=np.float64), c["residual_n"].to_numpy(dtype=np.float64),
                  noise_covariance(al, sigma_real, with_sim=True)).z
    p_gp = float(sps.norm.sf(gp_z)) if gp_z > 0 else 1.0
    sig = max(sig, p_to_z(min(1.0, p_gp / LOOK_WEIGHTS["gp"])) if gp_z > 0 else 0.0)
    parts["gp"] = gp_z
    if float(n.min()) < 5 and z_pool.size == z.size:
        z = np.where(np.abs(z_pool) > np.abs(z), z_pool, z)
    table = pd.DataFrame({"setpoint_kpa": sp, "mean_residual_n": mean_res.to_numpy(), "se_n": se, "z": z})
    c2 = c.assign(dev=c["residual_n"] - g["residual_n"].transform("mean"))
    rep = c2.groupby("repeat")["dev"].agg(["mean", "count"])
    pooled = al.repeat_std_n if np.isfinite(al.repeat_std_n) else 0.0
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


def serial_z(cycles: pd.DataFrame, residual: np.ndarray) -> float:
    """Lag-1 correlation, in run order, of the gripping cycles' within-setpoint standardised deviations (signed z).

    Independent cycles give ~N(0, 1); alternating bags or a periodic disturbance give |z| large. An unmodelled
    packing memory gives a negative value (consecutive vacuum steps are anti-correlated)."""
    df = pd.DataFrame({"sp": cycles["setpoint_kpa"].to_numpy(), "r": residual, "run": cycles["run_index"].to_numpy()})
    df = df[df["sp"] > VENTED_KPA]
    g = df.groupby("sp")["r"]
    sd = g.transform(lambda v: v.std(ddof=1))
    keep = (g.transform("count") >= 3) & (sd > 0) & np.isfinite(sd)
    df = df[keep]
    if len(df) < 8:
        return 0.0
    u = ((df["r"] - df.groupby("sp")["r"].transform("mean")) / sd[keep]).to_numpy()
    u = u[np.argsort(df["run"].to_numpy(), kind="stable")]
    a, b = u[:-1], u[1:]
    den = float(np.sqrt(np.sum(a**2) * np.sum(b**2)))
    if den <= 0:
        return 0.0
    return float(np.sum(a * b) / den * np.sqrt(a.size))


def run_parity(run_index: np.ndarray) -> np.ndarray:
    """0, 1, 0, 1 ... along the run order (every other cycle), as floats in the cycles' own order."""
    rank = np.argsort(np.argsort(np.asarray(run_index, dtype=np.float64), kind="stable"), kind="stable")
    return (rank % 2).astype(np.float64)


def alternation_z(cycles: pd.DataFrame, residual: np.ndarray) -> float:
    """Signed z of a difference between every other cycle in run order (two bags or load cells used in turn, a
    back-and-forth in the drive), within setpoints. Where run order follows the repeats, a per-repeat effect
    aliases with it."""
    return within_setpoint_z(cycles, residual, run_parity(cycles["run_index"].to_numpy()))[0]


LOW_TAIL_Z = 3.0  # cycles that slip: a low tail this significant after a model is structure it leaves
LOW_TAIL_DRAWS = 4000
LOW_TAIL_MIN_CYCLES = 4


def low_tail_z(cycles: pd.DataFrame, observed_n: np.ndarray, model_n: np.ndarray) -> float:
    """Significance (in sigma, one-sided) that some gripping cycles hold far less than their repeats: within each
    setpoint, the log holding force relative to the model spreads further below its median than above it.

    Holding-force scatter is multiplicative (friction), so on a log scale it is symmetric whatever the model
    explains; cycles that slip and let go early pull the lower half out. The statistic is the log ratio of the
    pooled squared deviations below and above each setpoint's median, standardised by its distribution under
    Gaussian scatter with the same group sizes (drawn with a fixed seed). Setpoints with fewer than
    LOW_TAIL_MIN_CYCLES gripping cycles carry no median split and are left out; 0 when fewer than two remain."""
    sp = cycles["setpoint_kpa"].to_numpy(dtype=np.float64)
    y = np.asarray(observed_n, dtype=np.float64)
    m = np.asarray(model_n, dtype=np.float64)
    ok = (sp > VENTED_KPA) & (y > 0) & (m > 0)
    df = pd.DataFrame({"sp": sp[ok], "r": np.log(y[ok] / m[ok])})
    groups = [g.to_numpy() for _, g in df.groupby("sp")["r"] if g.size >= LOW_TAIL_MIN_CYCLES]
    if len(groups) < 2:
        return 0.0

    def log_ratio(gs: list[np.ndarray]) -> np.ndarray:
        below = np.zeros(gs[0].shape[:-1])
        above = np.zeros(gs[0].shape[:-1])
        for g in gs:
            d = g - np.median(g, axis=-1, keepdims=True)
            below = below + np.sum(np.where(d < 0, d * d, 0.0), axis=-1)
            above = above + np.sum(np.where(d > 0, d * d, 0.0), axis=-1)
        return np.log((below + 1e-300) / (above + 1e-300))

    stat = float(log_ratio(groups))
    rng = np.random.default_rng(0)
    null = log_ratio([rng.standard_normal((LOW_TAIL_DRAWS, g.size)) for g in groups])
    return float(max((stat - float(np.mean(null))) / float(np.std(null)), 0.0))


def cycle_signals(al: Aligned, residual: np.ndarray | None = None) -> list[Signal]:
    """Peak force against the cycle order: the previous cycle's vacuum (packing memory), run order (wear) and
    the previous cycle's own deviation (serial correlation)."""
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
        out.append(Signal(feature, "peak_force_n", sig, None, 6, None, desc, tab, float(np.sign(z))))
    z = serial_z(c, res)
    desc = f"consecutive cycles' peak-force deviations correlate ({z:+.1f} sigma, lag 1 in run order)"
    out.append(Signal("peak_force_serial", "peak_force_n", _two_sided_z(z), None, 6, None, desc,
                      pd.DataFrame({"z": [z]}), float(np.sign(z))))
    z = alternation_z(c, res)
    desc = f"every other cycle in run order holds differently, within setpoints ({z:+.1f} sigma)"
    out.append(Signal("peak_force_alternation", "peak_force_n", _two_sided_z(z), None, 6, None, desc,
                      pd.DataFrame({"z": [z]}), float(np.sign(z))))
    return out


def _sim_reference_at(
    sims: pd.DataFrame, feature: str, sim_sp: np.ndarray, sp: float, floor: float
) -> tuple[float, float, float, float] | None:
    """(mean, variance of the mean, dof, variance factor) of the simulation's feature at setpoint sp: its own
    cycles there, else interpolated between the two simulated setpoints around it; None outside the simulated
    range. The variance factor times a per-cycle variance is the variance of that mean (1 / cycles there)."""

    def at(x: float) -> tuple[float, float, float, float]:
        w = sims.loc[np.isclose(sims["setpoint_kpa"], x), feature].to_numpy()
        sd = max(float(np.std(w, ddof=1)) if w.size > 1 else 0.0, floor)
        return float(np.mean(w)), sd**2 / w.size, float(max(w.size - 1, 1)), 1.0 / w.size

    hit = np.flatnonzero(np.isclose(sim_sp, sp))
    if hit.size:
        return at(float(sim_sp[hit[0]]))
    if sim_sp.size < 2 or sp < sim_sp[0] or sp > sim_sp[-1]:
        return None
    j = int(np.searchsorted(sim_sp, sp)) - 1
    (m0, v0, d0, f0), (m1, v1, d1, f1) = at(float(sim_sp[j])), at(float(sim_sp[j + 1]))
    a = (sp - sim_sp[j]) / (sim_sp[j + 1] - sim_sp[j])
    return (1 - a) * m0 + a * m1, (1 - a) ** 2 * v0 + a**2 * v1, min(d0, d1), (1 - a) ** 2 * f0 + a**2 * f1


def _pooled_variance(df: pd.DataFrame, feature: str, floor: float) -> tuple[float, float]:
    """(per-cycle variance, dof) of a feature pooled over its setpoints' repeats (each setpoint's own mean
    removed, its SD floored at the resolution)."""
    ss, dof = 0.0, 0
    for _, g in df.groupby("setpoint_kpa"):
        v = g[feature].to_numpy(dtype=np.float64)
        if v.size > 1:
            ss += (v.size - 1) * max(float(np.var(v, ddof=1)), floor**2)
            dof += v.size - 1
    return (ss / dof, float(dof)) if dof else (floor**2, 1.0)


def _logged(df: pd.DataFrame, feature: str) -> pd.DataFrame:
    """The feature's positive values as natural logs."""
    out = df.loc[df[feature] > 0].copy()
    out[feature] = np.log(out[feature].to_numpy(dtype=np.float64))
    return out


def _with_common_shift(omnibus_z: float, z: np.ndarray, pooled_z: float | None = None) -> float:
    """The omnibus chi-square's significance and Stouffer's (sum z / sqrt k, two-sided) of the same per-setpoint
    scores, under half the false-alarm budget each: a trace signature moves a feature the same way at every
    setpoint (a leak's drop, an overshoot, an offset in the gauge), which the omnibus test dilutes over k degrees
    of freedom and a common shift does not. With pooled_z (the omnibus test on the pooled repeat scatter) the
    budget is split in three."""
    if z.size < 2:
        return omnibus_z
    ps = [float(sps.norm.sf(omnibus_z)), float(2.0 * sps.norm.sf(abs(float(np.sum(z))) / np.sqrt(z.size)))]
    if pooled_z is not None:
        ps.append(float(sps.norm.sf(pooled_z)))
    return p_to_z(min(1.0, len(ps) * min(ps)))


def trace_signal(al: Aligned, feature: str) -> Signal | None:
    """Difference of one per-cycle trace feature between recording and simulation (or its physical zero)."""
    if feature not in al.cycles or al.cycles[feature].isna().all():
        return None
    signal, phase, absolute, floor = TRACE_FEATURES[feature]
    real = al.cycles[["setpoint_kpa", feature]].dropna()
    sims = al.sim_features[["setpoint_kpa", feature]].dropna() if al.sim_has_traces else None
    logged = feature in LOG_FEATURES
    if logged:
        real = _logged(real, feature)
        sims = _logged(sims, feature) if sims is not None else None
        floor = LOG_FLOOR
    if sims is not None and sims.empty:
        sims = None
    if sims is None and absolute is None:
        return None
    rows = []
    sim_sp = np.sort(sims["setpoint_kpa"].unique()) if sims is not None else np.zeros(0)
    for sp, g in real.groupby("setpoint_kpa", sort=True):
        v = g[feature].to_numpy()
        n = v.size
        s = max(float(np.std(v, ddof=1)) if n > 1 else 0.0, floor)
        if sims is not None:
            ref_var = _sim_reference_at(sims, feature, sim_sp, float(sp), floor)
            if ref_var is None:
                continue  # outside the simulated setpoints with this feature: nothing to compare with
            ref, vs, dof_s, factor = ref_var
            vr = s**2 / n
            dof = (vr + vs) ** 2 / (vr**2 / max(n - 1, 1) + vs**2 / max(dof_s, 1.0))
        else:
            ref = float(absolute if absolute is not None else 0.0)
            vr, vs, factor = s**2 / n, 0.0, 0.0
            dof = max(n - 1, 1)
        diff = float(np.mean(v) - ref)
        rows.append((float(sp), diff, np.sqrt(vr + vs), dof, n, factor, vr, vs))
    if not rows:
        return None
    cols = np.array(rows, dtype=np.float64)
    tab = pd.DataFrame(cols[:, :4], columns=["setpoint_kpa", "difference", "se", "dof"])
    n_real, factor_sim, var_real, var_sim = cols[:, 4:].T  # repeats, sim variance factor, variances of the means
    sig, z = _combine_t(tab["difference"].to_numpy() / tab["se"].to_numpy(), tab["dof"].to_numpy())
    pooled_z = None
    if feature in POOLED_SCATTER and len(tab) >= 2:
        # the pooled scatter has the degrees of freedom of every repeat where each setpoint has a few; a setpoint
        # whose own scatter is larger keeps its own (an erratic reading there is not made significant)
        var_r, dof_r = _pooled_variance(real, feature, floor)
        a = np.maximum(var_r / n_real, var_real)
        if sims is not None:
            var_s, dof_s = _pooled_variance(sims, feature, floor)
            b = np.maximum(var_s * factor_sim, var_sim)
            dof_p = (a + b) ** 2 / (a**2 / dof_r + b**2 / dof_s)
        else:
            b, dof_p = np.zeros_like(a), np.full_like(a, dof_r)
        pooled_z, _ = _combine_t(tab["difference"].to_numpy() / np.sqrt(a + b), dof_p)
    sig = _with_common_shift(sig, z, pooled_z)
    tab["z"] = z
    worst = int(np.argmax(np.abs(z)))
    ref_name = "simulation" if sims is not None else "its physical zero"
    change = (f"x {np.exp(tab['difference'].iloc[worst]):.3g}" if logged
              else f"{tab['difference'].iloc[worst]:+.3g}")
    desc = (
        f"{feature} (phase {phase}) differs from {ref_name} by {change} at "
        f"{tab['setpoint_kpa'].iloc[worst]:g} kPa ({z[worst]:+.1f} sigma); overall {sig:.1f} sigma"
    )
    direction = float(np.sign(np.sum(z * np.abs(z))))
    return Signal(feature, signal, sig, _range(tab["setpoint_kpa"].to_numpy(), z), phase, None, desc, tab, direction)


def saturation_signal(al: Aligned) -> Signal:
    """Peaks piling up at one level: how many gripping cycles peak within the load cell's noise of the largest
    peak, against the count expected if the top peaks were spread continuously over their range (Poisson).
    A saturated load cell (or amplifier) reads its limit for every grip that exceeds it."""
    c = al.cycles
    y = np.sort(c.loc[c["setpoint_kpa"] > VENTED_KPA, "peak_force_n"].to_numpy(dtype=np.float64))[::-1]
    noise = median_noise_n(c, 0.0)
    sig, k, level, tol = 0.0, 0, float("nan"), float("nan")
    if y.size >= 6:
        tol = max(3.0 * noise, 1e-4 * abs(y[0]), 1e-9)
        k = int(np.sum(y >= y[0] - tol))
        top = y[: min(k + max(10, y.size // 5), y.size)]
        spread = float(top[0] - top[-1])
        if k >= 3 and spread > tol:
            lam = (top.size - 1) * tol / spread
            sig = p_to_z(float(sps.poisson.sf(k - 2, lam)))
        level = float(y[0])
    table = pd.DataFrame({"ties": [k], "level_n": [level], "tol_n": [tol]})
    desc = f"{k} gripping cycles peak within the load-cell noise of the largest peak ({level:.4g} N): {sig:.1f} sigma"
    return Signal("saturated_peaks", "force_n", sig, None, 6, None, desc, table, 1.0)


def locate(al: Aligned) -> list[Signal]:
    """All signals (summary first, then trace features), each with its significance in sigma."""
    out = [summary_signal(al), *cycle_signals(al), saturation_signal(al)]
    if al.real_has_traces:
        for feat in TRACE_FEATURES:
            s = trace_signal(al, feat)
            if s is not None:
                out.append(s)
    return out
