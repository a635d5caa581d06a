"""Align a simulation with a recording: sim curve over vacuum, matched cycles and trace features."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats as sps

from jamrig.protocol.messages import Phase
from jamrig_analysis.io import CampaignData
from jamrig_analysis.reconcile.leak import SUM_COLUMNS, cycle_sums, hold_pressure_kpa
from jamrig_analysis.stats import pooled_repeat_std_n

FEATURE_COLUMNS: tuple[str, ...] = (
    "lift_speed_mm_s",
    "t_lift_peak_s",
    "t_since_tare_s",
    "pressure_lift_start_kpa",
    "pressure_at_peak_kpa",
    "pressure_drop_kpa",
    "pressure_hold_kpa",
    "vacuum_loss_kpa",
    "vented_pressure_kpa",
    "pre_force_slope_n_per_s",
    "post_release_force_n",
    "release_displacement_mm",
    "force_lift_start_n",
    "chord_stiffness_n_per_mm",
    "grip_stiffness_n_per_mm",
    "peak_plateau_fraction",
    "overshoot_kpa",
    "sample_rate_hz",
    "peak_sampling_deficit",
    *SUM_COLUMNS,
)
GRIPPED_NOISE_MULTIPLE = 20.0
EDGE_SAMPLES = 3
PLATEAU_BAND = 0.02  # the top band of a lift: within 2 % (or 3 noise sigmas) of its peak
OVERSHOOT_MEDIAN = 5  # samples in the running median of the phase-5 vacuum
DEFICIT_SAMPLES = 5  # samples before a peak whose slope says how far the sampled peak falls short of the true one
# the two sides' median sampling deficits must differ by this share of the peak before the simulation is read
# as the recording samples it (below it, the difference is the slopes' own scatter)
DEFICIT_MIN_DIFFERENCE = 0.005


def median_noise_n(cycles: pd.DataFrame, missing: float = float("nan")) -> float:
    """The median load-cell noise of the cycles (`missing` where none was measured: summaries)."""
    noise = cycles["noise_n"]
    return float(np.nanmedian(noise)) if noise.notna().any() else missing


def peak_sampling_deficit(t: np.ndarray, f: np.ndarray, lift: np.ndarray, k: int) -> float:
    """How far a lift's highest sample falls short of the force's true peak, as a share of it.

    A grip that lets go between two samples drops from its peak before the next one is taken: the highest
    sample lies on average half a sample interval of the rise below the peak (its rate just before, times
    dt / 2). A peak at the lift's last sample, or a flat top, has no such shortfall.
    """
    fpk = float(f[k])
    if fpk <= 0 or k >= int(lift[-1]):
        return 0.0
    before = lift[(lift <= k) & (lift > k - DEFICIT_SAMPLES)]
    if before.size < 3 or np.ptp(t[before]) <= 0:
        return 0.0
    slope = float(np.polyfit(t[before], f[before], 1)[0])
    dt = float(np.median(np.diff(t[lift])))
    return float(np.clip(slope * dt / 2.0 / fpk, 0.0, 0.2))


def _median_before(v: np.ndarray, i: int, n: int = EDGE_SAMPLES) -> float:
    """Median of the n samples up to and including sample i (the vacuum at the peak: once the bag lets go,
    a leak driven by the pull stops and the pump restores the vacuum)."""
    return float(np.median(v[max(i - n + 1, 0) : i + 1]))


def _first_crossing_mm(x_rise: np.ndarray, f_rise: np.ndarray, level_n: float) -> float:
    """Lift position where the force first reaches `level_n` (interpolated between samples); nan if it starts there
    or never does."""
    above = f_rise >= level_n
    i = int(np.argmax(above))
    if not above[i] or i == 0:
        return float("nan")
    a = (level_n - f_rise[i - 1]) / (f_rise[i] - f_rise[i - 1])
    return float(x_rise[i - 1] + a * (x_rise[i] - x_rise[i - 1]))


def chord_stiffness(x_rise: np.ndarray, f_rise: np.ndarray, levels_n: tuple[float, float]) -> float:
    """Force difference between two levels over the lift travel between where the force first reaches each: the bed
    and a frame in series each add their travel between two forces, whatever the bed's own force curve
    (`chord_stiffnesses` picks the levels both sides reach, below where a reading saturating near the peak
    bends)."""
    lo, hi = levels_n
    if not hi > lo:
        return float("nan")
    travel = _first_crossing_mm(x_rise, f_rise, lo) - _first_crossing_mm(x_rise, f_rise, hi)
    return (hi - lo) / travel if travel > 1e-9 else float("nan")


def chord_levels_n(start_n: float, peak_n: float) -> tuple[float, float]:
    """A quarter and three quarters of the way from `start_n` to `peak_n`."""
    return start_n + 0.25 * (peak_n - start_n), start_n + 0.75 * (peak_n - start_n)


def plateau_fraction(f_lift: np.ndarray, peak_n: float, noise_n: float) -> float:
    """Share of a lift's rise (from 10 % of the peak to the last conversion in its top band, before the release)
    spent in the top band, minus what a straight rise spends there: ~0 for a steady rise that lets go suddenly,
    large for a flat-topped (saturated) reading. Repeated samples of one held conversion count once; a clipped
    reading repeats the limit only up to the noise of the tare, so it still counts every conversion."""
    if peak_n <= 0:
        return float("nan")
    # one value per load-cell conversion: a sample repeating the previous one is the ADC's held reading
    f_lift = f_lift[np.concatenate([[True], np.diff(f_lift) != 0])]
    band = max(PLATEAU_BAND * peak_n, 3.0 * noise_n)
    top = np.flatnonzero(f_lift >= peak_n - band)
    start = np.flatnonzero(f_lift > 0.1 * peak_n)
    if top.size == 0 or start.size == 0 or top[-1] - start[0] < 4:
        return float("nan")
    rise = f_lift[start[0] : top[-1] + 1]
    observed = float(np.mean(rise >= peak_n - band))
    # a straight rise has the peak conversion itself in the band, and band / rise of the others
    return observed - min(max(band / (0.9 * peak_n), 1.0 / rise.size), 1.0)


def overshoot_kpa(p: np.ndarray, phase: np.ndarray) -> float:
    """Phase-5 vacuum overshoot: the running-median peak of the whole phase above that of its second half (the
    regulated hold). The gauge's noise and the regulator's ripple raise both peaks almost alike, so a noisier gauge
    or a faster sample rate alone reads next to none; a vacuum still rising through the first half reads none."""
    p5 = p[phase == Phase.JAM]
    if p5.size < 4 * OVERSHOOT_MEDIAN:
        return float("nan")
    k = OVERSHOOT_MEDIAN
    win = np.lib.stride_tricks.sliding_window_view(p5, k)
    med = np.median(win, axis=1)
    return float(med.max() - med[med.size // 2 :].max())


def _lift_and_peak(t: np.ndarray, ph: np.ndarray, t_peak: float) -> tuple[np.ndarray, int]:
    """The lift's sample indices and the peak's."""
    lift = np.flatnonzero(ph == Phase.LIFT)
    k = int(lift[np.searchsorted(t[lift], t_peak)]) if t_peak <= t[lift[-1]] else int(lift[-1])
    return lift, k


def _lift_start_force_n(f: np.ndarray, lift: np.ndarray) -> float:
    """The force just before the lift: what the frame held when it began."""
    return _median_before(f, int(lift[0]) - 1) if lift[0] > 0 else float(f[lift[0]])


def _post_release_force_n(f: np.ndarray, lift: np.ndarray, k: int) -> float:
    """The load cell's reading in the lift once the grip has let go: the median from EDGE_SAMPLES past the first
    sample after the peak below half of it (a flat-topped, clipped reading holds its peak level a while after the
    peak sample, and those samples are the grip's, not the load cell's zero); nan with fewer than 3 samples."""
    tail = lift[lift > k]
    below = tail[f[tail] < 0.5 * f[k]] if f[k] > 0 else tail
    start = int(below[0]) if below.size else k
    after = lift[lift > start + EDGE_SAMPLES]
    return float(np.median(f[after])) if after.size >= 3 else float("nan")


def trace_features(data: CampaignData) -> pd.DataFrame:
    """Per-cycle trace-level quantities on physical axes (lift displacement, time in phase). The chord stiffness
    needs the other side's rise too: `align` adds it (`chord_stiffnesses`)."""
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
        lift, k = _lift_and_peak(t, ph, peaks[(float(sp), int(rep))])
        t0 = float(t[lift[0]])
        dur = float(t[lift[-1]] - t0)
        speed = float((x[lift[0]] - x[lift[-1]]) / dur) if dur > 0 else np.nan
        p_start = float(np.median(p[lift[: 2 * EDGE_SAMPLES + 1]]))
        p_peak = _median_before(p, k)
        vented = ph == Phase.TARE
        t_tare = float(t[vented][-1]) if vented.any() else float(t[0])
        pre = (ph == Phase.TARE) | (ph == Phase.CONDITION)
        slope = float(np.polyfit(t[pre], f[pre], 1)[0]) if pre.sum() >= 4 and np.ptp(t[pre]) > 0 else np.nan
        post = _post_release_force_n(f, lift, k)
        rel = float(x[lift[0]] - x[k])
        fpk = float(f[k])
        f_start = _lift_start_force_n(f, lift)
        noise = float(cyc.loc[(cyc["setpoint_kpa"] == sp) & (cyc["repeat"] == rep), "noise_n"].iloc[0])
        gripped = sp > VENTED_KPA and fpk > GRIPPED_NOISE_MULTIPLE * max(noise, 1e-6)
        rise = lift[(lift <= k) & (f[lift] > 0.1 * fpk) & (f[lift] < 0.9 * fpk)] if gripped else lift[:0]
        k_grip = float(np.polyfit(x[lift[0]] - x[rise], f[rise], 1)[0]) if rise.size >= 5 else np.nan
        ambient = float(np.median(p[vented])) if vented.any() else np.nan
        hold = hold_pressure_kpa(t, p, ph)
        rate = float((t.size - 1) / np.ptp(t)) if t.size > 1 and np.ptp(t) > 0 else np.nan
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
                "pressure_hold_kpa": hold,
                "vacuum_loss_kpa": hold - p_peak,
                "vented_pressure_kpa": ambient,
                "pre_force_slope_n_per_s": slope,
                "post_release_force_n": post,
                "release_displacement_mm": rel if gripped else np.nan,
                "force_lift_start_n": f_start if gripped else np.nan,
                "chord_stiffness_n_per_mm": np.nan,  # by align: it needs both sides
                "grip_stiffness_n_per_mm": k_grip,
                "peak_plateau_fraction": plateau_fraction(f[lift], fpk, noise) if gripped else np.nan,
                "overshoot_kpa": overshoot_kpa(p, ph),
                "sample_rate_hz": rate,
                "peak_sampling_deficit": peak_sampling_deficit(t, f, lift, k) if gripped else np.nan,
                **cycle_sums(t, p, ph, k, ambient),
            }
        )
    feat = pd.DataFrame(rows)
    return out[["setpoint_kpa", "repeat"]].merge(feat, on=["setpoint_kpa", "repeat"], how="left")


@dataclass
class SimCurve:
    """Simulated holding force over vacuum: per-setpoint mean with its standard error, interpolated.

    no_grip_n is the peak a lift reads when nothing holds the object (the simulation's vented cycles, else
    the recording's): a correction that removes the grip entirely tends to this level, not to zero.
    """

    setpoints_kpa: np.ndarray
    mean_n: np.ndarray
    sem_n: np.ndarray
    std_n: np.ndarray
    count: np.ndarray
    smoothing: str = "means"
    no_grip_n: float = 0.0
    cov_n: np.ndarray | None = None
    dof: np.ndarray | None = None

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

    def interpolation_weights(self, pressure_kpa: np.ndarray) -> np.ndarray:
        """Matrix W with force_n(p) = W @ mean_n inside the simulated range (clamped at its ends)."""
        p = np.clip(np.asarray(pressure_kpa, dtype=np.float64), self.setpoints_kpa[0], self.setpoints_kpa[-1])
        k = self.setpoints_kpa.size
        w = np.zeros((p.size, k))
        if k == 1:
            w[:, 0] = 1.0
            return w
        j = np.clip(np.searchsorted(self.setpoints_kpa, p, side="right") - 1, 0, k - 2)
        x0, x1 = self.setpoints_kpa[j], self.setpoints_kpa[j + 1]
        frac = (p - x0) / (x1 - x0)
        rows = np.arange(p.size)
        w[rows, j] = 1.0 - frac
        w[rows, j + 1] += frac
        return w

    def cov_at(self, pressure_kpa: np.ndarray) -> np.ndarray:
        """Covariance of the sim curve at the given vacuums (a fitted line's errors are shared)."""
        w = self.interpolation_weights(pressure_kpa)
        cov = self.cov_n if self.cov_n is not None else np.diag(self.sem_n**2)
        return w @ cov @ w.T

    def dof_at(self, pressure_kpa: np.ndarray) -> np.ndarray:
        """Degrees of freedom of the sim curve's error at the given vacuums."""
        dof = self.dof if self.dof is not None else np.maximum(self.count - 1.0, 1.0)
        return np.interp(np.asarray(pressure_kpa, dtype=np.float64), self.setpoints_kpa, dof.astype(np.float64))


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


VENTED_KPA = 0.5  # setpoints at or below this vacuum vent the bag: no grip forms
RELATIVE_SCATTER_MIN_SHARE = 0.05  # setpoints above this share of the largest mean set the relative scatter
SMOOTH_P_MIN = 0.01  # a smooth curve replaces the means unless the means reject it at this level


def scatter_model(sp: np.ndarray, mean: np.ndarray, std: np.ndarray, cnt: np.ndarray, noise_n: float) -> np.ndarray:
    """Per-setpoint scatter from a pooled model: var = a + (r * mean)^2 (scatter relative to the force).

    Five repeats give a poor standard deviation per setpoint; a holding force scatters in proportion to
    itself (grain packing), so a pooled relative scatter r plus an absolute floor a (load-cell noise, the
    vented cycles) describes every setpoint with far fewer unknowns.
    """
    dof = np.maximum(cnt - 1, 0).astype(np.float64)
    big = (mean >= RELATIVE_SCATTER_MIN_SHARE * float(np.max(np.abs(mean)))) & (dof > 0) & (np.abs(mean) > 0)
    if big.sum() < 3:
        return std
    r2 = float(np.sum(dof[big] * (std[big] / mean[big]) ** 2) / np.sum(dof[big]))
    small = ~big & (dof > 0)  # no grip to speak of (vented cycles): their scatter is the absolute floor
    a = float(np.sum(dof[small] * std[small] ** 2) / np.sum(dof[small])) if small.any() else 0.0
    a = max(a, noise_n**2 if np.isfinite(noise_n) else 0.0)
    return np.sqrt(a + r2 * mean**2)


def _no_grip_level(sim: CampaignData, fallback: CampaignData | None) -> float:
    for data in (sim, fallback):
        if data is None:
            continue
        vented = data.cycles.loc[data.cycles["setpoint_kpa"] <= VENTED_KPA, "peak_force_n"]
        if vented.notna().any():
            return float(vented.mean())
    return 0.0


def sim_curve(sim: CampaignData, real: CampaignData | None = None) -> SimCurve:
    """Per-setpoint mean and standard error of the simulated peaks, smoothed in vacuum when the means allow.

    A straight line through the gripping setpoints' means replaces them when the means do
    not reject it (chi-square against the pooled scatter model): a DEM's few seeds per setpoint scatter, the
    underlying law is smooth in vacuum. Vented (0 kPa) setpoints keep their own mean: no grip forms there,
    the peak is the load cell's noise, not a point of the grip law.
    """
    g = sim.cycles.groupby("setpoint_kpa", sort=True)["peak_force_n"]
    mean = g.mean()
    std = g.std(ddof=1).fillna(0.0)
    cnt = g.count()
    pooled = pooled_repeat_std_n(sim.cycles)
    std_eff = np.where(cnt.to_numpy() > 1, std.to_numpy(), pooled if np.isfinite(pooled) else 0.0)
    sp = mean.index.to_numpy(dtype=np.float64)
    m = mean.to_numpy(dtype=np.float64)
    noise = median_noise_n(sim.cycles)
    std_model = scatter_model(sp, m, std_eff, cnt.to_numpy(), noise) if np.all(cnt.to_numpy() > 1) else std_eff
    sem = std_model / np.sqrt(cnt.to_numpy())
    cov = np.diag(sem**2)
    dof = np.maximum(cnt.to_numpy() - 1.0, 1.0)
    smoothing = "means"
    grip = sp > VENTED_KPA  # vented setpoints form no grip: they keep their own mean, off the grip law
    x, y, e = sp[grip], m[grip], sem[grip]
    # only the paper's law (a line): a parabola through a curved law is biased at its ends, where effects act
    for deg, name in ((1, "line"),):
        if x.size < deg + 3 or not np.all(e > 0):
            break
        coef, coef_cov = np.polyfit(x, y, deg, w=1.0 / e, cov="unscaled")
        fit = np.polyval(coef, x)
        chi2 = float(np.sum(((y - fit) / e) ** 2))
        if sps.chi2.sf(chi2, x.size - deg - 1) > SMOOTH_P_MIN:
            design = np.vstack([x**k for k in range(deg, -1, -1)]).T
            m = m.copy()
            m[grip] = fit
            cov[np.ix_(grip, grip)] = design @ coef_cov @ design.T
            sem = np.sqrt(np.diag(cov))
            dof = dof.copy()
            dof[grip] = max(float(cnt.to_numpy()[grip].sum()) - deg - 1.0, 1.0)
            smoothing = name
            break
    return SimCurve(
        setpoints_kpa=sp,
        mean_n=m,
        sem_n=sem,
        std_n=std_model,
        count=cnt.to_numpy(),
        smoothing=smoothing,
        no_grip_n=_no_grip_level(sim, real),
        cov_n=cov,
        dof=dof,
    )


def cycle_sigma(al: Aligned, with_sim: bool = True) -> np.ndarray:
    """Per-cycle standard deviation of the peak force: the recording's pooled scatter model (an absolute floor
    plus a scatter relative to the force, align.scatter_model) at the cycle's setpoint, with the sim curve's
    standard error added in quadrature unless with_sim is False."""
    c = al.cycles
    g = c.groupby("setpoint_kpa", sort=True)["peak_force_n"]
    mean, std, cnt = g.mean(), g.std(ddof=1), g.count()
    noise = median_noise_n(c)
    raw = std.to_numpy(dtype=np.float64)
    pooled = float(np.nanmedian(raw)) if np.isfinite(raw).any() else max(noise, 1e-3) if np.isfinite(noise) else 1.0
    raw = np.where(np.isfinite(raw), raw, pooled)
    model = scatter_model(mean.index.to_numpy(), mean.to_numpy(), raw, cnt.to_numpy(), noise)
    per = dict(zip(mean.index.to_numpy(), model, strict=True))
    s = np.array([per[v] for v in c["setpoint_kpa"].to_numpy()])
    floor = max(noise if np.isfinite(noise) else 0.0, 0.05 * pooled, 1e-6)
    sem = c["sim_sem_n"].to_numpy() if with_sim else 0.0
    return np.sqrt(np.maximum(s, floor) ** 2 + sem**2)


def _median_rises_n(data: CampaignData, feat: pd.DataFrame) -> pd.Series:
    """Median force rise from the lift's start to the peak of the gripping cycles, by setpoint."""
    c = feat[["setpoint_kpa", "repeat", "force_lift_start_n"]].merge(
        data.cycles[["setpoint_kpa", "repeat", "peak_force_n"]], on=["setpoint_kpa", "repeat"]).dropna()
    return (c["peak_force_n"] - c["force_lift_start_n"]).groupby(c["setpoint_kpa"]).median()


def chord_stiffnesses(data: CampaignData, feat: pd.DataFrame, other: CampaignData, other_feat: pd.DataFrame
                      ) -> np.ndarray:
    """Chord stiffness of each gripping cycle of `data` (rows of `feat`), between the force gains over its lift's
    start that both sides reach at its setpoint: a quarter and three quarters of the smaller median rise (the other
    side's interpolated in vacuum; its own where the other side has none that near). Gains rather than forces: a
    force added to the whole lift (a seal, a drifting zero) moves both levels with it."""
    mine, theirs = _median_rises_n(data, feat), _median_rises_n(other, other_feat)
    start = {(float(s), int(r)): v for s, r, v in feat[["setpoint_kpa", "repeat", "force_lift_start_n"]]
             .itertuples(index=False) if np.isfinite(v)}
    peaks = {(float(s), int(r)): float(t) for s, r, t in
             data.cycles[["setpoint_kpa", "repeat", "peak_t_s"]].itertuples(index=False)}
    chords: dict[tuple[float, int], float] = {}
    assert data.traces is not None
    for (sp, rep), g in data.traces.groupby(["setpoint_kpa", "repeat"], sort=True):
        key = (float(sp), int(rep))
        if key not in start:
            continue
        rise = float(mine.get(key[0], np.nan))
        if theirs.size and theirs.index.min() <= key[0] <= theirs.index.max():
            rise = min(rise, float(np.interp(key[0], theirs.index.to_numpy(), theirs.to_numpy())))
        x, f = g["position_mm"].to_numpy(), g["force_n"].to_numpy()
        lift, k = _lift_and_peak(g["t_s"].to_numpy(), g["phase"].to_numpy(), peaks[key])
        first = max(int(lift[0]) - 1, 0)  # from the last sample before the lift (a stiff bed unloads at once)
        chords[key] = chord_stiffness(x[first : k + 1], f[first : k + 1], chord_levels_n(start[key], start[key] + rise))
    keys = zip(feat["setpoint_kpa"].astype(float), feat["repeat"].astype(int), strict=True)
    return np.array([chords.get(key, np.nan) for key in keys])


def _deficit_by_setpoint(feat: pd.DataFrame) -> pd.Series:
    d = feat.dropna(subset=["peak_sampling_deficit"])
    return d.groupby("setpoint_kpa", sort=True)["peak_sampling_deficit"].median()


def read_as_recording_samples(sim: CampaignData, sim_feat: pd.DataFrame,
                              real_feat: pd.DataFrame) -> tuple[CampaignData, str | None]:
    """The simulation's peaks as the recording's sampling would read them, where the two sample a lift's
    rise differently (sample rate, lift speed): each simulated peak gains its own sampling deficit back and
    loses the recording's at that vacuum. Unchanged where the sides' deficits agree."""
    d_sim, d_real = _deficit_by_setpoint(sim_feat), _deficit_by_setpoint(real_feat)
    if d_sim.empty or d_real.empty:
        return sim, None
    if abs(float(d_real.median()) - float(d_sim.median())) < DEFICIT_MIN_DIFFERENCE:
        return sim, None
    cyc = sim.cycles.copy()
    sp = cyc["setpoint_kpa"].to_numpy(dtype=np.float64)
    own = sim_feat.set_index(["setpoint_kpa", "repeat"])["peak_sampling_deficit"]
    own = own.reindex(pd.MultiIndex.from_frame(cyc[["setpoint_kpa", "repeat"]])).to_numpy(dtype=np.float64)
    own = np.where(np.isfinite(own), own, 0.0)
    theirs = np.interp(sp, d_real.index.to_numpy(dtype=np.float64), d_real.to_numpy(dtype=np.float64))
    grip = sp > VENTED_KPA
    cyc["peak_force_n"] = np.where(grip, cyc["peak_force_n"] * (1.0 + own) * (1.0 - theirs), cyc["peak_force_n"])
    note = (f"peaks are read from samples, which fall short of a grip's true peak by half a sample interval of "
            f"its rise: the recording's by {100 * float(d_real.median()):.1f} %, the simulation's by "
            f"{100 * float(d_sim.median()):.1f} % (median); the simulation is compared as the recording samples it")
    return dataclasses.replace(sim, cycles=cyc), note


def align(sim: CampaignData, real: CampaignData) -> Aligned:
    """Match recording cycles to the sim in vacuum; out-of-range setpoints are excluded (no extrapolation)."""
    real_feat, sim_feat = trace_features(real), trace_features(sim)
    sim, sampling_note = read_as_recording_samples(sim, sim_feat, real_feat)
    curve = sim_curve(sim, real)
    lo, hi = float(curve.setpoints_kpa.min()), float(curve.setpoints_kpa.max())
    if real.has_traces and sim.has_traces:  # both sides' chords between the same two force gains
        real_feat["chord_stiffness_n_per_mm"] = chord_stiffnesses(real, real_feat, sim, sim_feat)
        sim_feat["chord_stiffness_n_per_mm"] = chord_stiffnesses(sim, sim_feat, real, real_feat)
    cyc = real.cycles.sort_values(["setpoint_kpa", "repeat"]).reset_index(drop=True)
    cyc = cyc.merge(real_feat, on=["setpoint_kpa", "repeat"], how="left", suffixes=("", "_trace"))
    if "release_displacement_mm_trace" in cyc:
        cyc = cyc.drop(columns=["release_displacement_mm_trace"])
    tol = 1e-9
    out_of_range = (cyc["setpoint_kpa"] < lo - tol) | (cyc["setpoint_kpa"] > hi + tol)
    excluded = sorted(float(s) for s in cyc.loc[out_of_range, "setpoint_kpa"].unique())
    messages: list[str] = [*sim.quality_notes("simulation"), *real.quality_notes("recording")]
    if sampling_note is not None:
        messages.append(sampling_note)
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
