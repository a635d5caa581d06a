"""The twelve vocabulary effects: each draws a form and fixed parameters, and maps one magnitude onto Modifiers."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .mods import Compliance, GaugeError, Leak, Modifiers, Saturation
from .rig import SideRig
from .shape import MAX_VACUUM_KPA


@dataclass
class EffectModel:
    """One drawn effect: `magnitude` in [0, mag_max] is what the strength scaling tunes."""

    name: str
    form: str
    mag_max: float
    apply_fn: Callable[[Modifiers, float], None]
    params_fn: Callable[[float], dict[str, float]]
    trace_observable: bool  # part of its signal is a trace observable (scaled on force + trace)
    magnitude: float = 0.0

    def apply(self, mods: Modifiers, magnitude: float | None = None) -> None:
        m = self.magnitude if magnitude is None else magnitude
        if m > 0:
            self.apply_fn(mods, m)

    def params(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.params_fn(self.magnitude).items()}


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(x, dtype=float)))


def pick(rng: np.random.Generator, options: tuple[str, ...]) -> str:
    return options[int(rng.integers(len(options)))]


def sign(rng: np.random.Generator, p_plus: float = 0.5) -> float:
    return 1.0 if rng.random() < p_plus else -1.0


def _top_setpoint(rig: SideRig) -> float:
    return float(rig.setpoint_kpa.max())


def membrane_stretch(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("exponential", "rational", "logistic", "ramp"))
    onset = float(rng.uniform(10.0, max(12.0, min(50.0, _top_setpoint(rig) - 15.0))))
    scale = float(rng.uniform(8.0, 30.0) if form != "ramp" else rng.uniform(15.0, 45.0))
    expo = float(rng.uniform(1.0, 3.0))

    def shape(p: np.ndarray) -> np.ndarray:
        x = np.maximum(p - onset, 0.0)
        if form == "exponential":
            return np.exp(-x / scale)
        if form == "rational":
            return 1.0 / (1.0 + (x / scale) ** expo)
        if form == "logistic":
            mid, width = onset + scale, scale / 3.0
            return sigmoid(-(p - mid) / width) / sigmoid(mid / width)
        return np.clip(1.0 - x / scale, 0.0, 1.0)

    def apply(mods: Modifiers, m: float) -> None:
        mods.vacuum_factors.append(lambda p: 1.0 - m * (1.0 - shape(p)))

    def params(m: float) -> dict[str, float]:
        out = {"onset_kpa": onset, "scale_kpa": scale, "depth": m}
        if form == "rational":
            out["exponent"] = expo
        return out

    return EffectModel("membrane_stretch", form, 1.0, apply, params, False)


def seal_suction(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("constant", "onset", "saturating"))
    onset = float(rng.uniform(5.0, 40.0)) if form != "constant" else 0.0
    width = float(rng.uniform(10.0, 40.0))

    def area_fraction(p: np.ndarray) -> np.ndarray:
        if form == "constant":
            return np.ones_like(p)
        if form == "onset":
            return np.clip((p - onset) / (MAX_VACUUM_KPA - onset), 0.0, 1.0)
        return -np.expm1(-np.maximum(p - onset, 0.0) / width)

    def apply(mods: Modifiers, m: float) -> None:
        mods.additive.append(lambda p: p * m * area_fraction(p) * 1e-3)

    def params(m: float) -> dict[str, float]:
        out = {"sealed_area_mm2": m}
        if form != "constant":
            out["onset_kpa"] = onset
        if form == "saturating":
            out["width_kpa"] = width
        return out

    return EffectModel("seal_suction", form, 400.0, apply, params, False)


def pressure_leak(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("constant", "displacement", "tension"))
    p_top = _top_setpoint(rig)
    f_top = float(rig.law(p_top))
    k_top = float(rig.law.stiffness_n_mm(p_top))
    lift_top = (rig.bag_stiffness_n_mm * float(np.mean(rig.indent_mm)) * rig.push_relax + f_top) / k_top
    mag_max = {"constant": 6.0, "displacement": 6.0 / lift_top, "tension": 6.0 / max(f_top, 0.5)}[form]
    key = {"constant": "leak_rate_per_s", "displacement": "leak_rate_per_s_mm", "tension": "leak_rate_per_s_n"}[form]

    def apply(mods: Modifiers, m: float) -> None:
        mods.leak = Leak(form, m)

    def params(m: float) -> dict[str, float]:
        return {key: m, "pump_ultimate_kpa": rig.pump_ultimate_kpa, "pump_tau_s": rig.pump_tau_s}

    return EffectModel("pressure_leak", form, mag_max, apply, params, True)


def pressure_offset(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("constant", "gain", "onset"))
    sgn = sign(rng)
    onset = float(rng.uniform(10.0, 40.0))
    mag_max = {"constant": 4.0, "gain": 0.25, "onset": 0.4}[form]

    def gauge(m: float) -> GaugeError:
        if form == "constant":
            return GaugeError("constant", offset_kpa=sgn * m)
        if form == "gain":
            return GaugeError("gain", gain=sgn * m)
        return GaugeError("onset", gain=sgn * m, onset_kpa=onset)

    def apply(mods: Modifiers, m: float) -> None:
        mods.gauge = gauge(m)

    def params(m: float) -> dict[str, float]:
        if form == "constant":
            return {"offset_kpa": sgn * m}
        if form == "gain":
            return {"gain": sgn * m}
        return {"gain": sgn * m, "onset_kpa": onset}

    return EffectModel("pressure_offset", form, mag_max, apply, params, True)


def frame_compliance(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("linear", "progressive"))
    f_ref = float(rig.law(_top_setpoint(rig))) * 1.3 + 1.0
    stiffen = float(rng.uniform(1.0, 6.0))
    linear_max = min(0.6, 10.0 / f_ref)
    mag_max = linear_max if form == "linear" else min(1.0, 10.0 / (stiffen * np.log1p(f_ref / stiffen)))

    def apply(mods: Modifiers, m: float) -> None:
        mods.compliance = Compliance(form, m, stiffen)

    def params(m: float) -> dict[str, float]:
        out = {"compliance_mm_per_n": m, "frame_stiffness_n_mm": 1.0 / m if m > 0 else float("inf")}
        if form == "progressive":
            out["stiffen_n"] = stiffen
        return out

    return EffectModel("frame_compliance", form, float(mag_max), apply, params, True)


def jamming_threshold(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("sharp", "logistic", "ramp"))
    rel_width = float(rng.uniform(0.1, 0.5))
    residual = 0.0 if rng.random() < 0.5 else float(rng.uniform(0.05, 0.2))
    mag_max = min(50.0, 0.7 * _top_setpoint(rig))

    def jammed(p: np.ndarray, th: float) -> np.ndarray:
        if form == "sharp":
            return (p >= th).astype(float)
        width = rel_width * th
        if form == "logistic":
            return sigmoid((p - th) / width)
        return np.clip((p - th * (1.0 - 0.5 * rel_width)) / width, 0.0, 1.0)

    def apply(mods: Modifiers, m: float) -> None:
        mods.vacuum_factors.append(lambda p: jammed(p, m))
        if residual > 0:
            mods.additive.append(lambda p: residual * (1.0 - jammed(p, m)) * (p > 0))

    def params(m: float) -> dict[str, float]:
        out = {"threshold_kpa": m, "residual_n": residual}
        if form != "sharp":
            out["width_kpa"] = rel_width * m
        return out

    return EffectModel("jamming_threshold", form, float(mag_max), apply, params, False)


def packing_history(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("gain", "memory", "saturating"))
    sgn = sign(rng, 0.6)
    ratio = float(rng.uniform(0.4, 0.8))
    width = float(rng.uniform(8.0, 25.0))
    sp = rig.setpoint_kpa
    if form == "memory":
        hist = sp.copy()
        grips = [i for i in range(rig.n) if sp[i] > 0]
        for pos, i in enumerate(grips):
            prev = [sp[j] for j in reversed(grips[max(0, pos - 10) : pos])]
            if prev:
                w = ratio ** np.arange(len(prev))
                hist[i] = float(np.sum(w * np.asarray(prev)) / np.sum(w))
        delta = hist - sp
    else:
        delta = rig.previous_grip_vacuum() - sp

    def factor(m: float) -> np.ndarray:
        if form == "saturating":
            return 1.0 + sgn * m * np.tanh(delta / width)
        return np.clip(1.0 + sgn * m * delta / 50.0, 0.2, 3.0)

    def apply(mods: Modifiers, m: float) -> None:
        mods.multiply_cycles(factor(m))

    def params(m: float) -> dict[str, float]:
        out = {"gain_per_50kpa" if form != "saturating" else "gain": sgn * m}
        if form == "memory":
            out["memory_ratio"] = ratio
        if form == "saturating":
            out["width_kpa"] = width
        return out

    return EffectModel("packing_history", form, 1.2 if form != "saturating" else 0.6, apply, params, False)


def load_cell_drift(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("constant", "warmup"))
    sgn = sign(rng)
    total = float(rig.campaign_t_s[-1] + np.mean(np.diff(rig.campaign_t_s, prepend=0.0)) + 30.0)
    tau = float(rng.uniform(0.15, 0.5)) * total
    shape = np.ones(rig.n) if form == "constant" else np.exp(-rig.campaign_t_s / tau)

    def apply(mods: Modifiers, m: float) -> None:
        mods.drift_n_s = sgn * m * shape

    def params(m: float) -> dict[str, float]:
        out = {"drift_n_per_s": sgn * m}
        if form == "warmup":
            out["warmup_tau_s"] = tau
        return out

    return EffectModel("load_cell_drift", form, 0.004, apply, params, True)


def rate_dependence(rng: np.random.Generator, rig: SideRig, speed_ratio: float) -> EffectModel:
    form = pick(rng, ("power", "log"))
    sgn = sign(rng, 0.7)
    log_ratio = float(np.log(speed_ratio))

    def factor(m: float) -> float:
        if form == "power":
            return float(np.exp(sgn * m * log_ratio))
        return max(1.0 + sgn * m * log_ratio, 0.1)

    def apply(mods: Modifiers, m: float) -> None:
        mods.multiply_cycles(np.full(rig.n, factor(m)))

    def params(m: float) -> dict[str, float]:
        key = "exponent" if form == "power" else "log_gain"
        return {key: sgn * m, "speed_ratio": speed_ratio, "force_factor": factor(m)}

    return EffectModel("rate_dependence", form, 0.5 if form == "power" else 0.4, apply, params, False)


def load_cell_saturation(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("hard", "soft"))
    knee = float(rng.uniform(0.6, 0.85)) if form == "soft" else 1.0
    top = float(np.max(rig.law(rig.setpoint_kpa))) * 1.02
    hi = top / knee
    lo = max(0.25 * top, 0.8)
    lo = lo if lo < 0.9 * hi else 0.5 * hi

    def limit(m: float) -> float:
        return hi - m * (hi - lo)

    def apply(mods: Modifiers, m: float) -> None:
        mods.saturation = Saturation(form, limit(m), knee)

    def params(m: float) -> dict[str, float]:
        out = {"limit_n": limit(m)}
        if form == "soft":
            out["knee_fraction"] = knee
        return out

    return EffectModel("load_cell_saturation", form, 1.0, apply, params, False)


def vacuum_overshoot(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("proportional", "constant"))
    densify = float(rng.uniform(0.3, 1.0))
    grip = rig.gripping

    def apply(mods: Modifiers, m: float) -> None:
        os_kpa = m * rig.setpoint_kpa if form == "proportional" else np.where(grip, m, 0.0)
        mods.overshoot_kpa = os_kpa
        mods.densify = densify

    def params(m: float) -> dict[str, float]:
        key = "overshoot_fraction" if form == "proportional" else "overshoot_kpa"
        return {key: m, "densify_fraction": densify}

    return EffectModel("vacuum_overshoot", form, 0.12 if form == "proportional" else 6.0, apply, params, True)


def wear(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    form = pick(rng, ("linear", "exponential", "saturating"))
    grips = rig.grips_before()
    total = max(float(rig.gripping.sum()), 1.0)
    scale = float(rng.uniform(0.15, 0.5)) * total

    def factor(m: float) -> np.ndarray:
        x = grips / total
        if form == "linear":
            return 1.0 - m * x
        if form == "exponential":
            return (1.0 - m) ** x
        return 1.0 - m * (-np.expm1(-grips / scale)) / (-np.expm1(-total / scale))

    def apply(mods: Modifiers, m: float) -> None:
        mods.multiply_cycles(factor(m))

    def params(m: float) -> dict[str, float]:
        out = {"total_decline": m, "grips": total}
        if form == "saturating":
            out["scale_grips"] = scale
        return out

    return EffectModel("wear", form, 0.8, apply, params, False)


def draw_vocabulary(name: str, rng: np.random.Generator, rig: SideRig, speed_ratio: float) -> EffectModel:
    """Draw the form and fixed parameters of one vocabulary effect for the real rig."""
    if name == "rate_dependence":
        return rate_dependence(rng, rig, speed_ratio)
    draws: dict[str, Callable[[np.random.Generator, SideRig], EffectModel]] = {
        "membrane_stretch": membrane_stretch,
        "seal_suction": seal_suction,
        "pressure_leak": pressure_leak,
        "pressure_offset": pressure_offset,
        "frame_compliance": frame_compliance,
        "jamming_threshold": jamming_threshold,
        "packing_history": packing_history,
        "load_cell_drift": load_cell_drift,
        "load_cell_saturation": load_cell_saturation,
        "vacuum_overshoot": vacuum_overshoot,
        "wear": wear,
    }
    return draws[name](rng, rig)
