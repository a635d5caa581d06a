"""One side's rig (simulation or real): run order, per-cycle mechanics, pneumatics, sensors and scatter draws."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .law import ForceLaw
from .shape import Shape


@dataclass
class SideRig:
    """Everything about one campaign that does not depend on the effects (arrays are per cycle, in run order)."""

    real: bool
    law: ForceLaw
    setpoint_kpa: np.ndarray
    repeat: np.ndarray
    # sensors
    sample_rate_hz: float
    adc_rate_hz: float  # 0: the force is read at every sample (simulation)
    force_noise_n: float
    gauge_noise_kpa: float
    gauge_zero_kpa: np.ndarray  # per-cycle zero wander of the gauge
    tare_error_n: np.ndarray
    adc_phase_s: np.ndarray
    position_step_mm: float
    # pneumatics
    pump_tau_s: float
    pump_ultimate_kpa: float
    vent_tau_s: float
    ripple_kpa: float
    ripple_period_s: float
    ripple_phase: np.ndarray
    cond_hold_s: float
    cond_vent_s: float
    settle_s: float
    overshoot_rise_s: float
    overshoot_settle_s: float
    overshoot_jitter: np.ndarray
    # mechanics
    start_position_mm: float
    home_speed_mm_s: float
    home_dwell_s: float
    tare_s: np.ndarray
    gap_mm: float
    indent_mm: np.ndarray
    approach_speed_mm_s: float
    bag_stiffness_n_mm: float
    push_relax: float
    grip_stiffness_n_mm: np.ndarray  # noise-free, from the law at the setpoint
    stiffness_jitter: np.ndarray
    stiffness_scatter_rel: float
    lift_speed_mm_s: float
    after_mm: np.ndarray
    vent_dwell_s: float
    release_tau_s: float
    # scatter of the holding force
    scatter_rel: float
    grip_scatter: np.ndarray
    suction_scatter: np.ndarray
    # campaign clock (s, at each cycle start, nominal) and run-order facts
    campaign_t_s: np.ndarray

    @property
    def n(self) -> int:
        """Number of cycles."""
        return int(self.setpoint_kpa.size)

    @property
    def gripping(self) -> np.ndarray:
        """Cycles with a non-zero setpoint (the bag is jammed)."""
        return self.setpoint_kpa > 0

    @property
    def effective_force_rate_hz(self) -> float:
        """Rate of distinct force values in the trace (conversions that reach a sample)."""
        return min(self.sample_rate_hz, self.adc_rate_hz) if self.adc_rate_hz > 0 else self.sample_rate_hz

    def previous_grip_vacuum(self) -> np.ndarray:
        """Setpoint of the previous gripping cycle in run order (the cycle's own setpoint where there is none)."""
        sp = self.setpoint_kpa
        out = sp.copy()
        last = np.nan
        for i, p in enumerate(sp):
            out[i] = p if np.isnan(last) else last
            if p > 0:
                last = p
        return out

    def grips_before(self) -> np.ndarray:
        """Number of gripping cycles run before each cycle."""
        g = self.gripping.astype(float)
        return np.cumsum(g) - g


def run_order(setpoints_kpa: tuple[float, ...], repeats: int, order: str, rng: np.random.Generator) -> tuple:
    """(setpoint, repeat) arrays in run order; repeat k is the k-th time a setpoint ran."""
    sp = np.repeat(np.asarray(setpoints_kpa, dtype=float), repeats)
    if order == "random":
        sp = sp[rng.permutation(sp.size)]
    rep = np.zeros(sp.size, dtype=np.int64)
    counts: dict[float, int] = {}
    for i, p in enumerate(sp):
        counts[float(p)] = counts.get(float(p), 0) + 1
        rep[i] = counts[float(p)]
    return sp, rep


def _lognormal(rng: np.random.Generator, rel: float, n: int) -> np.ndarray:
    z = np.clip(rng.standard_normal(n), -3.0, 3.0)
    return np.exp(rel * z - 0.5 * rel * rel)


def draw_side(rng: np.random.Generator, shape: Shape, law: ForceLaw, real: bool) -> SideRig:
    """Draw one side's rig; the simulation runs as written with its own seeds, speed and sample rate."""
    if real:
        sp, rep = run_order(shape.setpoints_kpa, shape.real_repeats, shape.order, rng)
    else:
        sp, rep = run_order(shape.setpoints_kpa, shape.sim_seeds, "as_written", rng)
    n = sp.size
    u = rng.uniform
    adc = shape.adc_rate_hz if real else 0.0
    force_noise = float(np.exp(u(np.log(0.002), np.log(0.01)))) if real else float(u(0.001, 0.004))
    tare = u(0.3, 1.0) * u(0.97, 1.03, size=n)
    conv_in_tare = np.maximum(1.0, tare * (adc if adc > 0 else 50.0))
    pump_tau = float(u(0.3, 0.9))
    s_k = float(u(0.04, 0.10)) if real else 0.03
    scatter = shape.scatter_rel if real else shape.sim_scatter_rel
    rig = SideRig(
        real=real,
        law=law,
        setpoint_kpa=sp,
        repeat=rep,
        sample_rate_hz=shape.real_sample_rate_hz if real else shape.sim_sample_rate_hz,
        adc_rate_hz=adc,
        force_noise_n=force_noise,
        gauge_noise_kpa=float(u(0.05, 0.15)) if real else 0.01,
        gauge_zero_kpa=rng.normal(0.0, u(0.005, 0.03), size=n) if real else np.zeros(n),
        tare_error_n=rng.normal(0.0, 1.0, size=n) * force_noise / np.sqrt(conv_in_tare) if real else np.zeros(n),
        adc_phase_s=u(0.0, 1.0, size=n) / adc if adc > 0 else np.zeros(n),
        position_step_mm=0.0025 if real else 0.0,
        pump_tau_s=pump_tau,
        pump_ultimate_kpa=float(u(89.0, 97.0)),
        vent_tau_s=float(u(0.08, 0.15)),
        ripple_kpa=float(u(0.1, 0.45)) if real else 0.0,
        ripple_period_s=float(u(0.4, 1.5)),
        ripple_phase=u(0.0, 1.0, size=n),
        cond_hold_s=float(u(0.5, 1.0)),
        cond_vent_s=float(u(1.2, 1.8)),
        settle_s=float(u(2.0, 3.5)),
        overshoot_rise_s=float(u(0.05, 0.15)),
        overshoot_settle_s=float(u(0.2, 0.4)),
        overshoot_jitter=_lognormal(rng, 0.08, n),
        start_position_mm=float(u(0.0, 3.0)),
        home_speed_mm_s=float(u(4.0, 8.0)),
        home_dwell_s=float(u(0.3, 0.6)),
        tare_s=tare,
        gap_mm=float(u(8.0, 16.0)),
        indent_mm=u(3.0, 6.0) + rng.normal(0.0, 0.15, size=n),
        approach_speed_mm_s=float(u(2.0, 5.0)),
        bag_stiffness_n_mm=float(u(1.0, 2.0)),
        push_relax=float(u(0.4, 0.8)),
        grip_stiffness_n_mm=law.stiffness_n_mm(sp),
        stiffness_jitter=_lognormal(rng, s_k, n),
        stiffness_scatter_rel=s_k,
        lift_speed_mm_s=shape.real_lift_speed_mm_s if real else shape.sim_lift_speed_mm_s,
        after_mm=u(2.0, 5.0) + u(-0.3, 0.3, size=n),
        vent_dwell_s=float(u(1.2, 1.6)),
        release_tau_s=float(u(0.005, 0.025)),
        scatter_rel=scatter,
        grip_scatter=_lognormal(rng, scatter, n),
        suction_scatter=_lognormal(rng, scatter / 3.0, n),
        campaign_t_s=np.zeros(n),
    )
    rig.campaign_t_s = nominal_clock(rig)
    return rig


def nominal_clock(rig: SideRig) -> np.ndarray:
    """Campaign time at each cycle start (s) from nominal, effect-free cycle durations."""
    sp = rig.setpoint_kpa
    p_ult = rig.pump_ultimate_kpa
    reach = -rig.pump_tau_s * np.log1p(-np.minimum(sp, p_ult - 2.0) / p_ult)
    reach40 = -rig.pump_tau_s * np.log1p(-40.0 / p_ult)
    cond = 2.0 * (reach40 + rig.cond_hold_s + rig.cond_vent_s)
    approach = (rig.gap_mm + rig.indent_mm) / rig.approach_speed_mm_s
    push = rig.bag_stiffness_n_mm * rig.indent_mm * np.where(sp > 0, rig.push_relax, 1.0)
    k = np.where(sp > 0, rig.grip_stiffness_n_mm, rig.bag_stiffness_n_mm)
    lift = ((push + rig.law(sp)) / k + rig.after_mm) / rig.lift_speed_mm_s + rig.vent_dwell_s
    home = rig.home_dwell_s + 0.5 * (rig.gap_mm + rig.indent_mm) / rig.home_speed_mm_s
    duration = home + rig.tare_s + cond + approach + reach + rig.settle_s + lift
    return np.concatenate([[0.0], np.cumsum(duration)[:-1]])
