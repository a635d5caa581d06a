"""Noise-free (or scattered) solution of every cycle: vacuum, timing, lift-off force, release, measured peak."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .mods import Compliance, Modifiers
from .rig import SideRig

LEAK_GRID_STEPS = 256


@dataclass
class Solution:
    """Per-cycle physics of one campaign (arrays per cycle, run order)."""

    hold_kpa: np.ndarray  # true vacuum the regulator holds
    reach_s: np.ndarray  # phase-5 time to reach the hold
    cond_reach_s: float  # time to reach the 40 kPa conditioning hold
    cond_hold_kpa: float  # true vacuum of the conditioning hold
    durations_s: np.ndarray  # (n, 6); phase 1 and 6 left 0 (they depend on the previous / this release)
    tare_to_lift_s: np.ndarray
    push0_n: np.ndarray  # compression after the approach
    push_n: np.ndarray  # compression at the start of the lift (relaxed by jamming)
    stiffness_n_mm: np.ndarray  # stiffness of the bag during the lift (grip or soft bag)
    holding_n: np.ndarray  # true holding force (what the cube feels at release)
    release_s: np.ndarray  # from the start of phase 6
    release_mm: np.ndarray  # motor lift at release
    zero_mm: np.ndarray  # motor lift where the force crosses zero
    end_mm: np.ndarray  # motor lift at the end of the lift
    peak_vacuum_kpa: np.ndarray
    overshoot_kpa: np.ndarray
    drift_n_s: np.ndarray
    peak_n: np.ndarray  # noise-free measured peak (drift bias and clipping included)
    secant_n_mm: np.ndarray  # apparent stiffness from zero force to the peak (nan where no grip)
    leak_grid_kpa: np.ndarray | None  # (n, K) true vacuum in the lift on a per-cycle uniform time grid
    leak_dt_s: np.ndarray | None


def _col(a: np.ndarray, like: np.ndarray) -> np.ndarray:
    return a if like.ndim == 1 else a.reshape(-1, *([1] * (like.ndim - 1)))


def lift_for_force(force_n: np.ndarray, push_n: np.ndarray, k: np.ndarray, comp: Compliance | None) -> np.ndarray:
    """Motor lift (mm) from the start of the lift (force -push) to a force."""
    u = (force_n + push_n) / k
    if comp is not None:
        u = u + comp.deflection_mm(force_n) - comp.deflection_mm(-push_n)
    return u


def force_for_lift(lift_mm: np.ndarray, push_n: np.ndarray, k: np.ndarray, comp: Compliance | None) -> np.ndarray:
    """Force (N) after a motor lift from the start of the lift (inverse of lift_for_force)."""
    if comp is None:
        return -push_n + lift_mm * k
    if comp.form == "linear":
        return -push_n + lift_mm / (1.0 / k + comp.compliance_mm_n)
    lo = -push_n + lift_mm / (1.0 / k + comp.compliance_mm_n)
    hi = -push_n + lift_mm * k
    f = lo
    for _ in range(10):
        g = lift_for_force(f, push_n, k, comp) - lift_mm
        f = np.clip(f - g / (1.0 / k + comp.slope_mm_n(f)), lo, hi)
    return f


def compression_force(indent_mm: np.ndarray, k_bag: float, comp: Compliance | None) -> np.ndarray:
    """Compressive force (N, positive) of the soft bag pressed by indent_mm (frame spring in series)."""
    ind = np.maximum(indent_mm, 0.0)
    zero = np.zeros_like(ind)
    return force_for_lift(ind, zero, np.full_like(ind, k_bag), comp)


def _capacity_fn(rig: SideRig, mods: Modifiers, os_kpa: np.ndarray, actual: bool) -> Callable:
    grip = rig.gripping
    cf = mods.cycle_factor if mods.cycle_factor is not None else np.ones(rig.n)
    scat = rig.grip_scatter if actual else np.ones(rig.n)
    sscat = rig.suction_scatter if actual else np.ones(rig.n)
    bonus = mods.densify * os_kpa

    def capacity(p: np.ndarray) -> np.ndarray:
        base = rig.law(p + _col(bonus, p))
        for fn in mods.vacuum_factors:
            base = base * fn(p)
        base = base * _col(cf * scat, p)
        add = np.zeros_like(base)
        for fn in mods.additive:
            add = add + fn(p)
        total = base + add * _col(sscat, p)
        return np.where(_col(grip, p), np.maximum(total, 0.0), 0.0)

    return capacity


def solve(rig: SideRig, mods: Modifiers, actual: bool = False) -> Solution:
    """Solve every cycle; `actual` uses the drawn scatter and stiffness jitter, otherwise noise-free values."""
    sp = rig.setpoint_kpa
    grip = rig.gripping
    n = rig.n
    p_ult = rig.pump_ultimate_kpa
    gauge = mods.gauge
    hold = gauge.true_vacuum_kpa(sp) if gauge is not None else sp.copy()
    hold = np.where(grip, np.clip(hold, 0.0, p_ult - 2.0), 0.0)
    cond_hold = float(gauge.true_vacuum_kpa(np.array([40.0]))[0]) if gauge is not None else 40.0
    reach = -rig.pump_tau_s * np.log1p(-hold / p_ult)
    cond_reach = float(-rig.pump_tau_s * np.log1p(-cond_hold / p_ult))
    durations = np.zeros((n, 6))
    durations[:, 1] = rig.tare_s
    durations[:, 2] = 2.0 * (cond_reach + rig.cond_hold_s + rig.cond_vent_s)
    durations[:, 3] = (rig.gap_mm + rig.indent_mm) / rig.approach_speed_mm_s
    durations[:, 4] = reach + rig.settle_s
    tare_to_lift = 0.5 * durations[:, 1] + durations[:, 2:5].sum(axis=1)

    os_kpa = np.zeros(n) if mods.overshoot_kpa is None else np.asarray(mods.overshoot_kpa, dtype=float)
    if actual:
        os_kpa = os_kpa * rig.overshoot_jitter
    os_kpa = np.where(grip & (hold > 0), np.clip(os_kpa, 0.0, np.maximum(p_ult - 1.0 - hold, 0.0)), 0.0)

    comp = mods.compliance
    push0 = compression_force(rig.indent_mm, rig.bag_stiffness_n_mm, comp)
    push = np.where(grip, push0 * rig.push_relax, push0)
    k = np.where(grip, rig.grip_stiffness_n_mm * (rig.stiffness_jitter if actual else 1.0), rig.bag_stiffness_n_mm)
    v = rig.lift_speed_mm_s
    capacity = _capacity_fn(rig, mods, os_kpa, actual)
    zero_mm = lift_for_force(np.zeros(n), push, k, comp)

    grid: np.ndarray | None = None
    dt: np.ndarray | None = None
    if mods.leak is None:
        holding = capacity(hold)
        release_mm = lift_for_force(holding, push, k, comp)
        release_s = release_mm / v
        peak_vac = hold.copy()
    else:
        holding, release_s, release_mm, peak_vac, grid, dt = _solve_leak(rig, mods, hold, push, k, capacity)
    end_mm = release_mm + rig.after_mm

    drift = np.zeros(n) if mods.drift_n_s is None else np.asarray(mods.drift_n_s, dtype=float)
    t_peak = tare_to_lift + release_s
    t_end = tare_to_lift + end_mm / v + rig.vent_dwell_s
    t_zero = tare_to_lift + zero_mm / v
    cands = np.stack([holding + drift * t_peak, drift * t_end, drift * t_zero])
    if mods.saturation is not None:
        cands = mods.saturation.noise_free(cands)
    peak = cands.max(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        secant = np.where(holding > 0, holding / np.maximum(release_mm - zero_mm, 1e-12), np.nan)
    return Solution(
        hold_kpa=hold,
        reach_s=reach,
        cond_reach_s=cond_reach,
        cond_hold_kpa=cond_hold,
        durations_s=durations,
        tare_to_lift_s=tare_to_lift,
        push0_n=push0,
        push_n=push,
        stiffness_n_mm=k,
        holding_n=holding,
        release_s=release_s,
        release_mm=release_mm,
        zero_mm=zero_mm,
        end_mm=end_mm,
        peak_vacuum_kpa=peak_vac,
        overshoot_kpa=os_kpa,
        drift_n_s=drift,
        peak_n=peak,
        secant_n_mm=secant,
        leak_grid_kpa=grid,
        leak_dt_s=dt,
    )


def _solve_leak(
    rig: SideRig, mods: Modifiers, hold: np.ndarray, push: np.ndarray, k: np.ndarray, capacity: Callable
) -> tuple[np.ndarray, ...]:
    """Release with a leaking bag: vacuum on a time grid (pump makes part of the leak up), first force >= capacity."""
    assert mods.leak is not None
    comp = mods.compliance
    n = rig.n
    v = rig.lift_speed_mm_s
    p_ult = rig.pump_ultimate_kpa
    frac = np.linspace(0.0, 1.0, 33)
    bound = capacity(hold[:, None] * frac[None, :]).max(axis=1)
    t_max = (lift_for_force(bound, push, k, comp) + rig.after_mm.max() + 0.5) / v
    steps = LEAK_GRID_STEPS
    dt = t_max / (steps - 1)
    t = dt[:, None] * np.arange(steps)[None, :]
    lift = v * t
    force = force_for_lift(lift, push[:, None], k[:, None], comp)
    lam = mods.leak.rate_per_s(lift, force)
    a = lam + 1.0 / rig.pump_tau_s
    p_eq = (p_ult / rig.pump_tau_s) / a
    alpha = np.exp(-a * dt[:, None])
    p = np.empty((n, steps))
    p[:, 0] = hold
    for j in range(steps - 1):
        p[:, j + 1] = np.minimum(hold, p_eq[:, j] + (p[:, j] - p_eq[:, j]) * alpha[:, j])
    g = force - capacity(p)
    crossed = g >= 0.0
    idx = np.where(crossed.any(axis=1), crossed.argmax(axis=1), steps - 1)
    idx = np.maximum(idx, 1)
    rows = np.arange(n)
    g0, g1 = g[rows, idx - 1], g[rows, idx]
    w = np.clip(g0 / np.where(g0 != g1, g0 - g1, 1.0), 0.0, 1.0)
    holding = np.maximum(force[rows, idx - 1] * (1 - w) + force[rows, idx] * w, 0.0)
    holding = np.where(rig.gripping, holding, 0.0)
    peak_vac = p[rows, idx - 1] * (1 - w) + p[rows, idx] * w
    release_mm = lift_for_force(holding, push, k, comp)
    return holding, release_mm / v, release_mm, peak_vac, p, dt
