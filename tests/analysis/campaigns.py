"""Test campaigns with a given holding-force law (no jamrig.sim): run order, scatter, optional six-phase traces."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

SPS = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0)
NO_GRIP_N = 0.02


def linear_law(p: np.ndarray, slope_n_per_kpa: float = 0.3) -> np.ndarray:
    """The paper's simulated law: holding force rising linearly with vacuum (no grip when vented)."""
    return np.where(p > 0.5, slope_n_per_kpa * p, 0.0)


def saturating_law(p: np.ndarray, top_n: float = 30.0, scale_kpa: float = 40.0) -> np.ndarray:
    """A simulated law that bends over at high vacuum."""
    return np.where(p > 0.5, top_n * (1.0 - np.exp(-p / scale_kpa)), 0.0)


def plan(setpoints: tuple[float, ...], repeats: int, rng: np.random.Generator, order: str = "random") -> pd.DataFrame:
    """Cycles in run order: setpoint_kpa, repeat, run_index (1-based)."""
    sp = np.repeat(np.asarray(setpoints, dtype=np.float64), repeats)
    rep = np.tile(np.arange(1, repeats + 1), len(setpoints))
    if order == "random":
        perm = rng.permutation(sp.size)
        sp, rep = sp[perm], rep[perm]
    return pd.DataFrame({"setpoint_kpa": sp, "repeat": rep, "run_index": np.arange(1, sp.size + 1)})


def previous_gripping(sp: np.ndarray) -> np.ndarray:
    """Setpoint of the previous cycle that applied vacuum (own setpoint for the first)."""
    out = sp.copy()
    last = np.nan
    for i, p in enumerate(sp):
        out[i] = p if np.isnan(last) else last
        if p > 0.5:
            last = p
    return out


def peaks(
    cycles: pd.DataFrame,
    law: Callable[[np.ndarray], np.ndarray],
    rng: np.random.Generator,
    scatter_rel: float = 0.12,
    noise_n: float = 0.01,
    modify: Callable[[pd.DataFrame, np.ndarray], np.ndarray] | None = None,
) -> pd.DataFrame:
    """Measured peak per cycle: law(p) (modified by `modify(cycles, grip)`) x lognormal scatter + noise."""
    sp = cycles["setpoint_kpa"].to_numpy(dtype=np.float64)
    grip = law(sp)
    if modify is not None:
        grip = modify(cycles, grip)
    f = NO_GRIP_N + grip * np.exp(rng.normal(0.0, scatter_rel, sp.size)) + rng.normal(0.0, noise_n, sp.size)
    return cycles.assign(peak_force_n=np.abs(f) if (grip <= 0).all() else f)


def summary_frame(df: pd.DataFrame) -> pd.DataFrame:
    """The summary CSV columns, rows in run order."""
    return df[["setpoint_kpa", "repeat", "peak_force_n"]].reset_index(drop=True)


def traces(
    df: pd.DataFrame,
    rng: np.random.Generator,
    rate_hz: float = 50.0,
    lift_speed_mm_s: float = 1.0,
    stiffness_n_per_mm: float = 4.0,
    clip_n: float | None = None,
    overshoot_kpa: np.ndarray | None = None,
    lift_drop_kpa: np.ndarray | None = None,
    vented_reading_kpa: float = 0.0,
    noise_n: float = 0.005,
    gauge_noise_kpa: float = 0.08,
) -> pd.DataFrame:
    """Six-phase traces whose lift rises at stiffness x speed to each cycle's peak_force_n, then lets go; with
    lift_drop_kpa the vacuum falls that much (per cycle) while the lift pulls, in proportion to the pull."""
    parts = []
    for i, row in enumerate(df.itertuples(index=False)):
        sp, peak = float(row.setpoint_kpa), float(row.peak_force_n)
        over = 0.0 if overshoot_kpa is None else float(overshoot_kpa[i])
        rise_s = max(peak, 0.05) / (stiffness_n_per_mm * lift_speed_mm_s)
        dur = {1: 1.0, 2: 0.5, 3: 4.0, 4: 2.0, 5: 4.0, 6: rise_s + 1.5}
        ph = np.concatenate([np.full(max(int(d * rate_hz), 4), k, dtype=np.int64) for k, d in dur.items()])
        t = np.arange(ph.size) / rate_hz
        t_in = t - np.array([t[ph == k][0] for k in ph])
        pos = np.select([ph == 1, ph <= 3, ph == 4, ph == 5], [5.0 - 5.0 * t_in, 0.0 * t, 5.0 * t_in, 10.0 + 0 * t],
                        10.0 - lift_speed_mm_s * t_in)
        pos = np.clip(pos, 0.0, 10.0)
        p = np.zeros(t.size)
        m3 = ph == 3
        p[m3] = 40.0 * np.sin(np.pi * (t_in[m3] % 2.0) / 2.0) ** 2
        m5 = ph == 5
        rise = sp * (1.0 - np.exp(-t_in[m5] / 0.25))
        bump = over * np.exp(-(((t_in[m5] - 1.6) / 0.25) ** 2))  # once the rise has settled (6.4 time constants)
        p[m5] = rise + bump if sp > 0.5 else 0.0
        p[ph == 6] = sp
        f = np.zeros(t.size)
        drop = 0.0 if lift_drop_kpa is None else float(lift_drop_kpa[i])
        f[ph == 4] = -np.maximum(pos[ph == 4] - 8.0, 0.0) * 1.5
        f[m5] = -3.0
        m6 = ph == 6
        disp = lift_speed_mm_s * t_in[m6]
        pull = stiffness_n_per_mm * disp - 3.0
        f6 = np.where(pull < peak, np.maximum(pull, 0.0), 0.0)
        f6[np.argmax(pull >= peak) if (pull >= peak).any() else -1] = peak
        f[m6] = f6
        if drop:
            lost = np.maximum.accumulate(f6) / max(peak, 1e-6)
            p[m6] = sp - drop * np.clip(lost, 0.0, 1.0)
        f = f + rng.normal(0.0, noise_n, t.size)
        if clip_n is not None:
            f = np.minimum(f, clip_n)
        reading = p + rng.normal(0.0, gauge_noise_kpa, t.size) + np.where(ph <= 2, vented_reading_kpa, 0.0)
        parts.append(pd.DataFrame({
            "setpoint_kpa": sp, "repeat": int(row.repeat), "t_s": t, "position_mm": pos, "pressure_kpa": reading,
            "force_n": f, "phase": ph,
        }))
    return pd.concat(parts, ignore_index=True)
