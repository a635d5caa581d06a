"""Fast vectorised campaign generator (reconcile benchmark): the plant's physics.py on arrays, open-loop cycle.

Simplifications against SimDevice (the physics functions are the same; only the sequencing is open loop):
- phase durations are computed in closed form from the first-order vacuum response (time_to_reach_s)
  instead of a closed-loop regulator: the regulated vacuum sits exactly at the target (no +-tolerance/2
  bang-bang ripple), waits end when the noise-free reading enters the tolerance band;
- moves run at constant speed (the 100 mm/s^2 ramps, ~0.05 s, are ignored);
- each cycle starts vented (the device's lift phase ends after venting below the tolerance);
- the HX711 converts on a fixed grid; a trace sample holds the latest conversion (zero-order hold);
- tare = mean of the 8 conversions before the end of phase 2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from jamrig.protocol.messages import Phase as P
from jamrig.sim import physics as ph
from jamrig.sim.effects import Effects
from jamrig.sim.params import RigParams

TRACE_COLUMNS = ["setpoint_kpa", "repeat", "t_s", "position_mm", "pressure_kpa", "force_n", "phase"]
SUMMARY_COLUMNS = ["setpoint_kpa", "repeat", "peak_force_n"]
LIFT_GRID = 2000  # points per lift for locating the release


@dataclass
class SynthCampaign:
    """A generated campaign: long traces, per-cycle peaks, and the hidden truth."""

    traces: pd.DataFrame | None
    summary: pd.DataFrame
    truth: pd.DataFrame
    settings: dict[str, object] = field(default_factory=dict)


def synthesize_campaign(
    rig: RigParams,
    setpoints_kpa: Sequence[float],
    repeats: int = 9,
    effects: Effects | None = None,
    seed: int = 0,
    *,
    lift_speed_mm_s: float = 1.0,
    down_speed_mm_s: float = 5.0,
    home_speed_mm_s: float = 5.0,
    approach_depth_mm: float | None = None,
    lift_travel_mm: float | None = None,
    settle_s: float = 2.0,
    conditioning_kpa: float = 40.0,
    conditioning_pulses: int = 2,
    reapply_count: int = 2,
    tolerance_kpa: float = 1.0,
    sample_rate_hz: float = 50.0,
    hx711_rate_hz: float = 80.0,
    order: str = "as_written",
    traces: bool = True,
) -> SynthCampaign:
    """One campaign: every setpoint x repeat cycle, in written order (repeats consecutive) or shuffled.

    approach_depth_mm defaults to 5 mm below rig.contact_depth_mm; lift_travel_mm to the approach
    depth (back to home). Returns traces (TRACE_COLUMNS), summary (SUMMARY_COLUMNS, peak = largest
    measured force in phase 6) and truth (true peak, true vacuum and every force-law factor).
    """
    eff = effects if effects is not None else Effects()
    if repeats < 1 or not len(setpoints_kpa):
        raise ValueError("synthesize_campaign: need at least one setpoint and one repeat")
    if order not in ("as_written", "random"):
        raise ValueError(f"synthesize_campaign: order must be 'as_written' or 'random' (got {order!r})")
    rng = np.random.default_rng(seed)
    approach = rig.contact_depth_mm + 5.0 if approach_depth_mm is None else float(approach_depth_mm)
    travel = approach if lift_travel_mm is None else float(lift_travel_mm)
    sp_cycle = np.repeat(np.asarray(setpoints_kpa, dtype=float), repeats)
    rep_cycle = np.tile(np.arange(1, repeats + 1), len(setpoints_kpa))
    if order == "random":
        perm = rng.permutation(sp_cycle.size)
        sp_cycle, rep_cycle = sp_cycle[perm], rep_cycle[perm]
    n = sp_cycle.size
    tol = tolerance_kpa

    # ---- vacuum coefficients (the plant's equations) -------------------------------------------
    pump_d, pump_r = ph.pressure_coeffs(rig, eff, 1.0, 0.0, 0.0)
    leak_d, leak_r = ph.pressure_coeffs(rig, eff, 1.0, 0.0, 1.0)
    vent_d, vent_r = ph.pressure_coeffs(rig, eff, 0.0, 1.0, 0.0)
    target_true = ph.true_vacuum_for_reading_kpa(sp_cycle, eff)
    cond_true = float(ph.true_vacuum_for_reading_kpa(float(conditioning_kpa), eff))
    # a gauge offset >= the tolerance would make the device's vent waits time out; synth assumes they end
    tol_true = max(float(ph.true_vacuum_for_reading_kpa(tol, eff)), 0.1)

    # ---- phase durations --------------------------------------------------------------------
    lift_end = max(approach - travel, 0.0)
    start_pos = np.full(n, lift_end)
    start_pos[0] = rig.start_position_mm
    d_home = start_pos / home_speed_mm_s
    d_tare = np.full(n, ph.TARE_CONVERSIONS / hx711_rate_hz)
    if conditioning_pulses > 0 and conditioning_kpa > 0:
        up_first = ph.time_to_reach_s(0.0, max(cond_true - tol, 0.0), pump_d, pump_r)
        up_next = ph.time_to_reach_s(tol_true, max(cond_true - tol, 0.0), pump_d, pump_r)
        vent_t = ph.time_to_reach_s(cond_true, tol_true, vent_d, vent_r)
        pulse_starts = [0.0]
        for j in range(conditioning_pulses):
            up = up_first if j == 0 else up_next
            pulse_starts.append(pulse_starts[-1] + up + ph.CONDITION_HOLD_S + vent_t)
        d_cond = np.full(n, pulse_starts[-1])
        p_after_cond = tol_true
    else:
        pulse_starts, up_first, up_next, vent_t = [0.0], 0.0, 0.0, 0.0
        d_cond = np.zeros(n)
        p_after_cond = 0.0
    d_appr = np.full(n, approach / down_speed_mm_s)
    p_jam_start = float(ph.pressure_after_kpa(p_after_cond, approach / down_speed_mm_s, vent_d, vent_r))
    jam_on = sp_cycle > 0
    t_reach = np.where(jam_on, ph.time_to_reach_s(p_jam_start, np.maximum(target_true - tol, 0.0), pump_d, pump_r),
                       0.0)
    if not np.all(np.isfinite(t_reach)):
        raise ValueError("synthesize_campaign: a setpoint is beyond what the pump can reach")
    d_jam = t_reach + np.where(jam_on, (1 + reapply_count) * settle_s, settle_s)
    d_lift_move = np.full(n, (approach - lift_end) / lift_speed_mm_s)

    # ---- grip and release (the plant's force law on a fine lift grid) --------------------------
    indent = approach - rig.contact_depth_mm
    in_contact = indent > 0
    p_jam = np.where(jam_on, target_true, ph.pressure_after_kpa(p_jam_start, settle_s, vent_d, vent_r))
    gripped = in_contact & (p_jam >= rig.jam_onset_kpa)
    area = float(ph.contact_area_mm2(rig, indent))
    preload = float(ph.pressed_force_n(rig, eff, approach))
    scatter = np.exp(rng.normal(0.0, rig.scatter_rel, n)) if rig.scatter_rel > 0 else np.ones(n)
    prev = np.full(n, np.nan)
    grips_before = np.zeros(n)
    last, count = np.nan, 0
    for i in range(n):
        prev[i], grips_before[i] = last, count
        if gripped[i]:
            last, count = p_jam[i], count + 1
    prev_arg = None if eff.packing_history is None else np.where(np.isnan(prev), p_jam, prev)[:, None]
    frac = np.linspace(0.0, 1.0, LIFT_GRID)[None, :]
    tau = frac * d_lift_move[:, None]  # time in the lift move
    leak_on = 1.0 if eff.pressure_leak is not None else 0.0
    d_l = leak_d if leak_on else pump_d
    r_l = leak_r if leak_on else pump_r
    p_lift = np.minimum(p_jam[:, None], ph.pressure_after_kpa(p_jam[:, None], tau, d_l, r_l))
    hold = ph.holding_force(rig, eff, p_lift, area, lift_speed_mm_s=lift_speed_mm_s, prev_vacuum_kpa=prev_arg,
                            grips_before=grips_before[:, None], scatter_factor=scatter[:, None])
    hold_n = np.broadcast_to(hold.force_n, p_lift.shape)
    f_grip = ph.grip_force_n(rig, eff, preload, lift_speed_mm_s * tau)
    over = (f_grip >= hold_n) & (f_grip > 0.0) & gripped[:, None]
    released = over.any(axis=1)
    k = np.where(released, over.argmax(axis=1), LIFT_GRID - 1)
    km = np.maximum(k - 1, 0)
    rows = np.arange(n)
    g0, g1 = f_grip[rows, km] - hold_n[rows, km], f_grip[rows, k] - hold_n[rows, k]
    w = np.where(released & (k > 0) & (g1 != g0), -g0 / np.where(g1 != g0, g1 - g0, 1.0), 1.0)
    t_rel = np.where(released, tau[rows, km] + w * (tau[rows, k] - tau[rows, km]), np.inf)
    f_rel = np.where(released, ph.grip_force_n(rig, eff, preload, lift_speed_mm_s * np.where(released, t_rel, 0.0)),
                     np.nan)
    p_rel = np.where(released, np.minimum(p_jam, ph.pressure_after_kpa(p_jam, np.where(released, t_rel, 0.0), d_l,
                                                                       r_l)), np.nan)
    f_end = ph.grip_force_n(rig, eff, preload, lift_speed_mm_s * d_lift_move)
    soft_peak = np.maximum(ph.pressed_force_n(rig, eff, np.full(n, lift_end)), 0.0 * preload)
    true_peak = np.where(gripped, np.where(released, f_rel, f_end), soft_peak)
    p_end = np.where(released, np.minimum(p_jam, ph.pressure_after_kpa(
        np.nan_to_num(p_rel), np.maximum(d_lift_move - np.nan_to_num(t_rel, posinf=0.0), 0.0), pump_d, pump_r)),
        p_lift[:, -1])
    p_end = np.where(jam_on, p_end, p_lift[:, -1] * 0.0 + ph.pressure_after_kpa(p_jam, d_lift_move, vent_d, vent_r))
    d_vent = ph.time_to_reach_s(p_end, np.full(n, tol_true), vent_d, vent_r)
    d_lift = d_lift_move + d_vent
    durations = np.stack([d_home, d_tare, d_cond, d_appr, d_jam, d_lift], axis=1)
    bounds = np.cumsum(durations, axis=1)

    truth = pd.DataFrame({
        "order": np.arange(n), "setpoint_kpa": sp_cycle, "repeat": rep_cycle,
        "true_vacuum_kpa": np.where(released, p_rel, p_jam), "target_true_kpa": target_true,
        "true_peak_force_n": true_peak, "released": released,
        "release_lift_mm": np.where(released, lift_speed_mm_s * np.where(released, t_rel, 0.0), np.nan),
        "release_position_mm": np.where(released, approach - lift_speed_mm_s * np.where(released, t_rel, 0.0), np.nan),
        "hold_force_n": hold_n[rows, k], "scatter_factor": scatter, "grips_before": grips_before,
        "prev_vacuum_kpa": prev, "gripped": gripped, "lift_start_s": bounds[:, 4], "cycle_s": bounds[:, 5],
    })
    for name in ("grain_n", "seal_n", "stretch_factor", "threshold_factor", "history_factor", "rate_factor",
                 "fatigue_factor"):
        val = np.broadcast_to(getattr(hold, name), p_lift.shape)
        truth[name] = val[rows, k]

    # ---- traces ---------------------------------------------------------------------------------
    def state_at(t: np.ndarray, cyc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(phase, position_mm, true vacuum_kpa, true force_n) at cycle time t of cycle cyc."""
        b = bounds[cyc]
        phase = np.minimum(1 + (t >= b[:, 0]) + (t >= b[:, 1]) + (t >= b[:, 2]) + (t >= b[:, 3]) + (t >= b[:, 4]), 6)
        starts = np.concatenate([np.zeros((n, 1)), bounds[:, :5]], axis=1)[cyc, phase - 1]
        t_in = t - starts
        tau_l = np.minimum(t_in, d_lift_move[cyc])
        pos = np.select(
            [phase == P.HOME, phase <= P.CONDITION, phase == P.APPROACH, phase == P.JAM],
            [np.maximum(start_pos[cyc] - home_speed_mm_s * t_in, 0.0), 0.0 * t,
             np.minimum(down_speed_mm_s * t_in, approach), approach + 0.0 * t],
            approach - lift_speed_mm_s * tau_l)
        p = np.zeros_like(t)
        m3 = phase == P.CONDITION
        for j in range(len(pulse_starts) - 1):
            up = up_first if j == 0 else up_next
            tj = t_in - pulse_starts[j]
            seg = m3 & (tj >= 0) & (t_in < pulse_starts[j + 1])
            ramp = np.minimum(ph.pressure_after_kpa(0.0 if j == 0 else tol_true, np.maximum(tj, 0.0), pump_d, pump_r),
                              cond_true)
            vented = ph.pressure_after_kpa(cond_true, np.maximum(tj - up - ph.CONDITION_HOLD_S, 0.0), vent_d, vent_r)
            p = np.where(seg, np.where(tj < up + ph.CONDITION_HOLD_S, ramp, vented), p)
        p = np.where(phase == P.APPROACH, ph.pressure_after_kpa(p_after_cond, t_in, vent_d, vent_r), p)
        jc = jam_on[cyc]
        p5 = np.where(jc, np.minimum(ph.pressure_after_kpa(p_jam_start, t_in, pump_d, pump_r), target_true[cyc]),
                      ph.pressure_after_kpa(p_jam_start, t_in, vent_d, vent_r))
        p = np.where(phase == P.JAM, p5, p)
        m6 = phase == P.LIFT
        rel_c = released[cyc]
        t_rel_c = np.where(rel_c, t_rel[cyc], np.inf)
        before_rel = tau_l < t_rel_c
        since_rel = np.maximum(tau_l - np.where(rel_c, t_rel_c, 0.0), 0.0)
        p6_hold = np.minimum(p_jam[cyc], ph.pressure_after_kpa(p_jam[cyc], tau_l, d_l, r_l))
        p6_after = np.minimum(p_jam[cyc], ph.pressure_after_kpa(np.nan_to_num(p_rel[cyc]), since_rel, pump_d, pump_r))
        p6 = np.where(jc, np.where(gripped[cyc] & before_rel, p6_hold, np.where(rel_c, p6_after, p_jam[cyc])),
                      ph.pressure_after_kpa(p_jam[cyc], tau_l, vent_d, vent_r))
        venting = t_in > d_lift_move[cyc]
        p6 = np.where(venting, ph.pressure_after_kpa(p_end[cyc], t_in - d_lift_move[cyc], vent_d, vent_r), p6)
        p = np.where(m6, p6, p)
        f = np.where((phase >= P.APPROACH) & (phase <= P.JAM), ph.pressed_force_n(rig, eff, pos), 0.0)
        f_stuck = ph.grip_force_n(rig, eff, preload, lift_speed_mm_s * tau_l)
        f_after = ph.released_force_n(rig, np.nan_to_num(f_rel[cyc]), since_rel)
        f6 = np.where(gripped[cyc], np.where(before_rel, f_stuck, f_after), ph.pressed_force_n(rig, eff, pos))
        f = np.where(m6, f6, f)
        return phase, pos, p, f

    dt = 1.0 / sample_rate_hz
    n_samp = np.floor(bounds[:, 5] / dt).astype(int) + 1
    cyc = np.repeat(rows, n_samp)
    first = np.concatenate([[0], np.cumsum(n_samp)[:-1]])
    t = (np.arange(cyc.size) - first[cyc]) * dt
    phase, pos, p, _ = state_at(t, cyc)
    reading = ph.gauge_kpa(p, eff, rng.normal(0.0, rig.gauge_noise_kpa, t.size))

    # HX711: conversions on a fixed grid per cycle; each sample holds the latest conversion
    conv_dt = 1.0 / hx711_rate_hz
    t_conv = np.floor(t / conv_dt) * conv_dt
    _, _, _, f_conv = state_at(t_conv, cyc)
    t_abs0 = np.concatenate([[0.0], np.cumsum(bounds[:, 5])[:-1]])  # campaign clock at each cycle start
    noise_sd = rig.load_noise_n(hx711_rate_hz)
    counts = ph.hx711_counts(rig, f_conv, ph.load_offset_n(rig, eff, t_abs0[cyc] + t_conv),
                             rng.normal(0.0, noise_sd, t.size))
    tare_t = bounds[:, 1] - conv_dt * (ph.TARE_CONVERSIONS + 1) / 2.0
    tare_n = ph.load_offset_n(rig, eff, t_abs0 + tare_t) + rng.normal(0.0, noise_sd / np.sqrt(ph.TARE_CONVERSIONS), n)
    force_meas = (counts - rig.load_cell_counts_per_n * tare_n[cyc]) / rig.load_cell_counts_per_n
    m6 = phase == P.LIFT

    peak = pd.Series(np.where(m6, force_meas, -np.inf)).groupby(cyc).max().reindex(rows).to_numpy()
    summary = pd.DataFrame({"setpoint_kpa": sp_cycle, "repeat": rep_cycle, "peak_force_n": peak})
    truth["measured_peak_force_n"] = peak
    tr = None
    if traces:
        tr = pd.DataFrame({"setpoint_kpa": sp_cycle[cyc], "repeat": rep_cycle[cyc], "t_s": t, "position_mm": pos,
                           "pressure_kpa": reading, "force_n": force_meas, "phase": phase.astype(np.int64)})
    settings = {"lift_speed_mm_s": lift_speed_mm_s, "down_speed_mm_s": down_speed_mm_s,
                "approach_depth_mm": approach, "lift_travel_mm": travel, "settle_s": settle_s,
                "conditioning_kpa": conditioning_kpa, "conditioning_pulses": conditioning_pulses,
                "reapply_count": reapply_count, "tolerance_kpa": tolerance_kpa,
                "sample_rate_hz": sample_rate_hz, "hx711_rate_hz": hx711_rate_hz, "order": order, "seed": seed,
                "effects": {k: vars(v) for k, v in eff.active().items()}}
    return SynthCampaign(traces=tr, summary=summary, truth=truth, settings=settings)
