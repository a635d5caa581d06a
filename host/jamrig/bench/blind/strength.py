"""Signal strength of an effect (force and trace delta-chi2) and the bisection that scales it to a target."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .effects import EffectModel
from .mods import Modifiers
from .physics import Solution, solve
from .rig import SideRig

BISECTION_STEPS = 40
REL_TOL = 0.002


def combined_mods(effects: Sequence[EffectModel], magnitudes: Sequence[float] | None = None) -> Modifiers:
    """Modifiers of several effects acting together."""
    mods = Modifiers()
    for i, eff in enumerate(effects):
        eff.apply(mods, None if magnitudes is None else magnitudes[i])
    return mods


def sigma_n(rig: SideRig) -> np.ndarray:
    """Real scatter SD of each cycle's holding force (relative scatter at the setpoint, load-cell noise floor)."""
    return np.hypot(rig.scatter_rel * rig.law(rig.setpoint_kpa) * rig.gripping, rig.force_noise_n)


def force_without(rig: SideRig) -> np.ndarray:
    """Noise-free holding force without any effect (the underlying law at the setpoint)."""
    return np.where(rig.gripping, rig.law(rig.setpoint_kpa), 0.0)


@dataclass
class Observables:
    """Per-cycle trace observables (nan where a cycle has none) and their measurement SDs."""

    values: dict[str, np.ndarray]
    sigmas: dict[str, np.ndarray]


def observables(rig: SideRig, sol: Solution, mods: Modifiers) -> Observables:
    """Observables that effects move in the traces: apparent stiffness, lift-pressure drop, vented gauge reading,
    baseline slope and phase-5 overshoot, each with an estimate of its per-cycle measurement noise."""
    fs = rig.sample_rate_hz
    f_eff = rig.effective_force_rate_hz
    sn, sg, h = rig.force_noise_n, rig.gauge_noise_kpa, rig.ripple_kpa
    grip = rig.gripping & (sol.holding_n > 10.0 * sn)
    # apparent grip stiffness (slope of force over motor lift from zero to the peak)
    span = np.maximum(sol.release_mm - sol.zero_mm, 1e-6)
    n_ramp = np.maximum(3.0, f_eff * span / rig.lift_speed_mm_s)
    k_nom = rig.grip_stiffness_n_mm
    sig_k = np.hypot(rig.stiffness_scatter_rel * k_nom, sn * np.sqrt(12.0 / n_ramp) / span)
    stiff = np.where(grip, sol.secant_n_mm, np.nan)
    # vacuum lost at the peak relative to the hold
    drop = np.where(rig.gripping, sol.hold_kpa - sol.peak_vacuum_kpa, np.nan)
    sig_drop = np.full(rig.n, np.sqrt(sg**2 / max(1.0, 0.5 * fs) + (0.5 * h) ** 2))
    # gauge reading while vented (phases 1-2)
    vented = mods.gauge.vented_reading_kpa if mods.gauge is not None else 0.0
    n_vent = np.maximum(1.0, (rig.home_dwell_s + rig.tare_s) * fs)
    sig_vent = np.sqrt(sg**2 / n_vent + np.std(rig.gauge_zero_kpa) ** 2 + 1e-6)
    # load-cell baseline slope before contact (phases 2-3 and the approach until contact)
    span_t = sol.durations_s[:, 1] + sol.durations_s[:, 2] + rig.gap_mm / rig.approach_speed_mm_s
    n_base = np.maximum(3.0, span_t * f_eff)
    sig_slope = sn * np.sqrt(12.0 / n_base) / span_t
    # phase-5 overshoot above the regulated hold
    over = np.where(rig.gripping, sol.overshoot_kpa, np.nan)
    sig_over = np.full(rig.n, np.sqrt(sg**2 + (0.5 * h) ** 2))
    return Observables(
        values={
            "stiffness": stiff,
            "pressure_drop": drop,
            "vented_reading": np.full(rig.n, vented),
            "baseline_slope": sol.drift_n_s.copy(),
            "overshoot": over,
        },
        sigmas={
            "stiffness": sig_k,
            "pressure_drop": sig_drop,
            "vented_reading": sig_vent,
            "baseline_slope": sig_slope,
            "overshoot": sig_over,
        },
    )


def _repeat_spread(rig: SideRig, values: np.ndarray) -> np.ndarray:
    """Per cycle: the SD of an observable over the repeats of its setpoint (0 where fewer than 2 are finite)."""
    out = np.zeros(rig.n)
    for sp in np.unique(rig.setpoint_kpa):
        at = rig.setpoint_kpa == sp
        v = values[at]
        v = v[np.isfinite(v)]
        if v.size > 1:
            out[at] = float(np.std(v, ddof=1))
    return out


@dataclass
class Reference:
    """The effect-free solution of the real rig, against which signals are measured.

    A trace observable's per-cycle SD is its measurement noise and, in quadrature, how much it varies from repeat
    to repeat at its setpoint (the drawn grip scatter moves the release, so a leak's drop varies with it): an
    analyst compares setpoints through that repeat scatter, not through the gauge noise alone. The stiffness is
    only compared where the simulation has traces (without them there is nothing to compare it with).
    """

    rig: SideRig
    sigma_n: np.ndarray
    force_n: np.ndarray
    obs: Observables
    compare_stiffness: bool = True

    @classmethod
    def of(cls, rig: SideRig, compare_stiffness: bool = True) -> Reference:
        mods = Modifiers()
        sol = solve(rig, mods)
        return cls(rig, sigma_n(rig), force_without(rig), observables(rig, sol, mods), compare_stiffness)

    def chi2(self, mods: Modifiers, base: Modifiers | None = None) -> tuple[float, float, Solution]:
        """(force delta-chi2, trace delta-chi2, solution) of the real rig under mods (noise-free), against the
        effect-free rig or, given base, against the rig under base's effects (what mods adds to them)."""
        sol = solve(self.rig, mods)
        if base is None:
            ref_force, ref_obs = self.force_n, self.obs.values
        else:
            base_sol = solve(self.rig, base)
            ref_force, ref_obs = base_sol.peak_n, observables(self.rig, base_sol, base).values
        d_force = float(np.sum(((sol.peak_n - ref_force) / self.sigma_n) ** 2))
        obs = observables(self.rig, sol, mods)
        spread = observables(self.rig, solve(self.rig, mods, actual=True), mods)
        d_trace = 0.0
        for key, ref in ref_obs.items():
            if key == "stiffness" and not self.compare_stiffness:
                continue
            val = obs.values[key]
            both = np.isfinite(ref) & np.isfinite(val)
            sig = np.hypot(self.obs.sigmas[key], _repeat_spread(self.rig, spread.values[key]))
            d_trace += float(np.sum(((val[both] - ref[both]) / sig[both]) ** 2))
        return d_force, d_trace, sol


def scale_to_target(ref: Reference, effect: EffectModel, target: float, traces_seen: bool) -> str:
    """Set effect.magnitude so that its delta-chi2 (force, plus trace where seen) hits target.

    Returns "ok", "clipped" (the target needs more than the plausible maximum, magnitude at it; or a step in the
    signal, e.g. a sharp threshold passing a setpoint, jumps over it by more than 10 %) or "unseen" (nothing of the
    effect can be seen in this case's data: magnitude drawn as if the real traces existed)."""

    def signal(m: float, with_trace: bool) -> float:
        mods = Modifiers()
        effect.apply(mods, m)
        f, t, _ = ref.chi2(mods)
        return f + (t if with_trace and effect.trace_observable else 0.0)

    with_trace = traces_seen
    status = "ok"
    top = signal(effect.mag_max, with_trace)
    if top <= 1e-9 and not with_trace:  # nothing observable here: draw the magnitude as if traces existed
        with_trace, status = True, "unseen"
        top = signal(effect.mag_max, with_trace)
    if top < target:
        effect.magnitude = effect.mag_max
        return "clipped"
    lo, hi = 0.0, effect.mag_max
    val_lo, val_hi = 0.0, top
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        val = signal(mid, with_trace)
        if abs(val - target) <= REL_TOL * target:
            effect.magnitude = mid
            return status
        if val < target:
            lo, val_lo = mid, val
        else:
            hi, val_hi = mid, val
    # a signal with a step (a sharp threshold passing a setpoint): keep the side nearer the target
    miss_lo, miss_hi = abs(np.log((val_lo + 1e-12) / target)), abs(np.log(val_hi / target))
    effect.magnitude = lo if miss_lo < miss_hi else hi
    return status if min(miss_lo, miss_hi) < np.log(1.1) else "clipped"
