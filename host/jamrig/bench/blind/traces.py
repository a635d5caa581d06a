"""Render one campaign's samples (position, gauge, load cell through its ADC) and its measured peaks."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .model import SUMMARY_COLUMNS, TRACE_COLUMNS
from .mods import Modifiers
from .physics import Solution, compression_force, force_for_lift
from .rig import SideRig


class _Timeline:
    """Phase starts of every cycle once the releases are known."""

    def __init__(self, rig: SideRig, sol: Solution) -> None:
        n = rig.n
        d = sol.durations_s.copy()
        self.bottom_mm = rig.gap_mm + rig.indent_mm
        end_pos = self.bottom_mm - sol.end_mm
        self.start_pos_mm = np.concatenate([[rig.start_position_mm], end_pos[:-1]])
        d[:, 0] = rig.home_dwell_s + self.start_pos_mm / rig.home_speed_mm_s
        self.lift_s = sol.end_mm / rig.lift_speed_mm_s
        d[:, 5] = self.lift_s + rig.vent_dwell_s
        self.starts = np.concatenate([np.zeros((n, 1)), np.cumsum(d, axis=1)], axis=1)
        self.tare_mid_s = self.starts[:, 1] + 0.5 * d[:, 1]


def _phase(starts: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(phase 1..6, time since the phase began) of samples given their cycles' phase starts (rows per sample)."""
    ph = np.ones(t.size, dtype=np.int64)
    for j in range(1, 6):
        ph += t >= starts[:, j]
    tau = t - np.take_along_axis(starts, (ph - 1)[:, None], axis=1)[:, 0]
    return ph, tau


def _true_force(
    rig: SideRig, sol: Solution, mods: Modifiers, cyc: np.ndarray, ph: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """Force on the cube (N, positive = pull) at samples in phases 4-6 (0 elsewhere)."""
    f = np.zeros(tau.size)
    comp = mods.compliance
    m4 = ph == 4
    ind = rig.approach_speed_mm_s * tau[m4] - rig.gap_mm
    f[m4] = -np.where(ind > 0, compression_force(ind, rig.bag_stiffness_n_mm, comp), 0.0)
    m5 = ph == 5
    c5 = cyc[m5]
    p0, p1 = sol.push0_n[c5], sol.push_n[c5]
    f[m5] = -(p0 - (p0 - p1) * -np.expm1(-tau[m5] / rig.pump_tau_s))
    m6 = ph == 6
    c6 = cyc[m6]
    t6 = tau[m6]
    lift = np.minimum(rig.lift_speed_mm_s * t6, sol.end_mm[c6])
    before = t6 < sol.release_s[c6]
    ramp = force_for_lift(lift, sol.push_n[c6], sol.stiffness_n_mm[c6], comp)
    decay = sol.holding_n[c6] * np.exp(-np.maximum(t6 - sol.release_s[c6], 0.0) / rig.release_tau_s)
    f[m6] = np.where(before, np.minimum(ramp, sol.holding_n[c6]), decay)
    return f


def _tri(x: np.ndarray) -> np.ndarray:
    return 2.0 * np.abs(2.0 * (x - np.floor(x + 0.5))) - 1.0


def _lift_vacuum(rig: SideRig, sol: Solution, mods: Modifiers, cyc: np.ndarray, t6: np.ndarray) -> np.ndarray:
    """True vacuum (kPa) during the lift, t6 seconds after it began."""
    hold = sol.hold_kpa[cyc]
    if sol.leak_grid_kpa is None or sol.leak_dt_s is None or mods.leak is None:
        return hold
    grid, dt = sol.leak_grid_kpa, sol.leak_dt_s[cyc]
    x = t6 / dt
    k0 = np.clip(np.floor(x).astype(np.int64), 0, grid.shape[1] - 2)
    w = np.clip(x - k0, 0.0, 1.0)
    p = grid[cyc, k0] * (1.0 - w) + grid[cyc, k0 + 1] * w
    if mods.leak.form == "tension":  # the leak closes when the bag lets go; the pump recovers the hold
        after = t6 > sol.release_s[cyc]
        p_ult = rig.pump_ultimate_kpa
        rec = p_ult - (p_ult - sol.peak_vacuum_kpa[cyc]) * np.exp(-(t6 - sol.release_s[cyc]) / rig.pump_tau_s)
        p = np.where(after, np.minimum(hold, rec), p)
    return np.where(rig.gripping[cyc], p, 0.0)


def _bump_shape(rig: SideRig, x: np.ndarray) -> np.ndarray:
    ts, tr = rig.overshoot_settle_s, rig.overshoot_rise_s
    x_star = np.log(ts / tr) * ts * tr / (ts - tr)
    norm = np.exp(-x_star / ts) - np.exp(-x_star / tr)
    return (np.exp(-x / ts) - np.exp(-x / tr)) / norm


def _pressure(
    rig: SideRig,
    sol: Solution,
    mods: Modifiers,
    tl: _Timeline,
    cyc: np.ndarray,
    ph: np.ndarray,
    tau: np.ndarray,
    t: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """True vacuum (kPa) and whether the regulator is holding (ripple) at samples."""
    p = np.zeros(t.size)
    reg = np.zeros(t.size)
    tv = rig.vent_tau_s
    grip = rig.gripping[cyc]
    lift_end = _lift_vacuum(rig, sol, mods, np.arange(rig.n), tl.lift_s)
    carry = np.concatenate([[0.0], lift_end[:-1]])
    m12 = ph <= 2
    p[m12] = carry[cyc[m12]] * np.exp(-(rig.vent_dwell_s + t[m12]) / tv)
    m3 = ph == 3
    pulse = sol.cond_reach_s + rig.cond_hold_s + rig.cond_vent_s
    pump_s = sol.cond_reach_s + rig.cond_hold_s
    tj = tau[m3] - np.where(tau[m3] >= pulse, pulse, 0.0)
    pumping = tj < pump_s
    rise = np.minimum(rig.pump_ultimate_kpa * -np.expm1(-tj / rig.pump_tau_s), sol.cond_hold_kpa)
    p[m3] = np.where(pumping, rise, sol.cond_hold_kpa * np.exp(-np.maximum(tj - pump_s, 0.0) / tv))
    reg[m3] = pumping & (tj >= sol.cond_reach_s)
    m4 = ph == 4
    p[m4] = sol.cond_hold_kpa * np.exp(-(rig.cond_vent_s + tau[m4]) / tv)
    m5 = (ph == 5) & grip
    c5, t5 = cyc[m5], tau[m5]
    reach = sol.reach_s[c5]
    rise = rig.pump_ultimate_kpa * -np.expm1(-t5 / rig.pump_tau_s)
    held = sol.hold_kpa[c5] + sol.overshoot_kpa[c5] * _bump_shape(rig, np.maximum(t5 - reach, 0.0))
    p[m5] = np.where(t5 < reach, np.minimum(rise, sol.hold_kpa[c5]), held)
    reg[m5] = t5 >= reach
    m6 = (ph == 6) & grip
    c6, t6 = cyc[m6], tau[m6]
    lifting = t6 < tl.lift_s[c6]
    p_lift = _lift_vacuum(rig, sol, mods, c6, np.minimum(t6, tl.lift_s[c6]))
    p[m6] = np.where(lifting, p_lift, lift_end[c6] * np.exp(-np.maximum(t6 - tl.lift_s[c6], 0.0) / tv))
    h = max(rig.ripple_kpa, 1e-9)
    reg[m6] = lifting * np.exp(-np.maximum(sol.hold_kpa[c6] - p_lift, 0.0) / h)
    return p, reg


def render(
    rig: SideRig, sol: Solution, mods: Modifiers, rng: np.random.Generator, keep_samples: bool
) -> tuple[pd.DataFrame | None, pd.DataFrame]:
    """(long traces or None, summary) of one campaign; without samples only phase 6 is rendered, for the peaks."""
    n, fs = rig.n, rig.sample_rate_hz
    tl = _Timeline(rig, sol)
    total = tl.starts[:, 6]
    k_lo = np.zeros(n, dtype=np.int64) if keep_samples else np.ceil(tl.starts[:, 5] * fs).astype(np.int64)
    k_hi = np.floor(total * fs).astype(np.int64)
    count = k_hi - k_lo + 1
    cyc = np.repeat(np.arange(n), count)
    first = np.cumsum(count) - count
    t = (np.arange(cyc.size) - first[cyc] + k_lo[cyc]) / fs
    starts = tl.starts[cyc]
    ph, tau = _phase(starts, t)

    # load cell: the force at the latest ADC conversion, its noise, drift after the tare, clipping
    if rig.adc_rate_hz > 0:
        f_adc = rig.adc_rate_hz
        phi = rig.adc_phase_s
        conv = np.floor((t - phi[cyc]) * f_adc)
        t_conv = np.maximum(phi[cyc] + conv / f_adc, 0.0)
        n_conv = np.floor((total - phi) * f_adc).astype(np.int64) + 2
        conv_first = np.cumsum(n_conv) - n_conv
        noise = rng.standard_normal(int(n_conv.sum()))[conv_first[cyc] + conv.astype(np.int64) + 1]
        ph_c, tau_c = _phase(starts, t_conv)
    else:  # one value per sample of the full grid, so that a summary-only rendering reads the same noise
        t_conv, ph_c, tau_c = t, ph, tau
        full = k_hi + 1
        full_first = np.cumsum(full) - full
        noise = rng.standard_normal(int(full.sum()))[full_first[cyc] + np.round(t * fs).astype(np.int64)]
    force = _true_force(rig, sol, mods, cyc, ph_c, tau_c)
    drift = sol.drift_n_s[cyc]
    carry = np.concatenate([[0.0], total[:-1] - tl.tare_mid_s[:-1]])[cyc]
    since_tare = np.where(ph_c >= 2, t_conv - tl.tare_mid_s[cyc], t_conv + carry)
    x = force + drift * since_tare + rig.tare_error_n[cyc]
    if mods.saturation is not None:
        x = mods.saturation.reading(mods.saturation.compress(x) + rig.force_noise_n * noise)
    else:
        x = x + rig.force_noise_n * noise

    six = np.flatnonzero(ph == 6)
    c6 = cyc[six]
    bounds = np.flatnonzero(np.r_[True, c6[1:] != c6[:-1]])
    peaks = np.maximum.reduceat(x[six], bounds)
    summary = pd.DataFrame(
        {"setpoint_kpa": rig.setpoint_kpa.astype(float), "repeat": rig.repeat.astype(np.int64), "peak_force_n": peaks},
        columns=list(SUMMARY_COLUMNS),
    )
    if not keep_samples:
        return None, summary

    # gauge: true vacuum through the gauge error, zero wander, regulator ripple, noise
    p_true, reg = _pressure(rig, sol, mods, tl, cyc, ph, tau, t)
    reading = p_true + (mods.gauge.error_kpa(p_true) if mods.gauge is not None else 0.0)
    ripple = rig.ripple_kpa * _tri(t / rig.ripple_period_s + rig.ripple_phase[cyc])
    reading = reading + rig.gauge_zero_kpa[cyc] + reg * ripple + rig.gauge_noise_kpa * rng.standard_normal(t.size)

    # motor position (mm down from the top reference)
    pos = np.zeros(t.size)
    m1 = ph == 1
    pos[m1] = np.maximum(tl.start_pos_mm[cyc[m1]] - rig.home_speed_mm_s * tau[m1], 0.0)
    m4 = ph == 4
    pos[m4] = rig.approach_speed_mm_s * tau[m4]
    m5 = ph == 5
    pos[m5] = tl.bottom_mm[cyc[m5]]
    m6 = ph == 6
    c6 = cyc[m6]
    pos[m6] = tl.bottom_mm[c6] - np.minimum(rig.lift_speed_mm_s * tau[m6], sol.end_mm[c6])
    if rig.position_step_mm > 0:
        pos = np.round(pos / rig.position_step_mm) * rig.position_step_mm

    traces = pd.DataFrame(
        {
            "setpoint_kpa": rig.setpoint_kpa[cyc].astype(float),
            "repeat": rig.repeat[cyc].astype(np.int64),
            "t_s": t,
            "position_mm": pos,
            "pressure_kpa": reading,
            "force_n": x,
            "phase": ph.astype(np.int64),
        },
        columns=list(TRACE_COLUMNS),
    )
    return traces, summary
