"""Out-of-vocabulary effects: physics none of the vocabulary describes (the analysis should answer `unexplained`)."""

from __future__ import annotations

import numpy as np

from .effects import EffectModel, sign
from .mods import Modifiers
from .rig import SideRig


def mid_band(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    """Grip enhanced or reduced only in a band of vacuum inside the campaign; normal on both sides."""
    sps = np.unique(rig.setpoint_kpa[rig.gripping])
    if sps.size >= 3:
        i = int(rng.integers(1, sps.size - 1))
        gap = float(min(sps[i] - sps[i - 1], sps[i + 1] - sps[i]))
        center = float(sps[i] + rng.uniform(-0.1, 0.1) * gap)
    else:
        gap, center = 20.0, float(np.median(sps))
    width = max(2.0, float(rng.uniform(0.2, 0.35)) * gap)
    sgn = sign(rng)

    def apply(mods: Modifiers, m: float) -> None:
        mods.vacuum_factors.append(lambda p: 1.0 + sgn * m * np.exp(-0.5 * ((p - center) / width) ** 2))

    def params(m: float) -> dict[str, float]:
        return {"center_kpa": center, "width_kpa": width, "amplitude": sgn * m}

    return EffectModel("oov:mid_band", "gaussian_band", 1.0 if sgn > 0 else 0.8, apply, params, False)


def intermittent_slip(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    """A random fraction of gripping cycles slip and let go early, at any vacuum and any time in the campaign."""
    grip_idx = np.flatnonzero(rig.gripping)
    fraction = float(rng.uniform(0.15, 0.4))
    n_slip = max(1, round(fraction * grip_idx.size))
    sp = rig.setpoint_kpa
    median = float(np.median(sp[grip_idx]))
    chosen = np.sort(rng.choice(grip_idx, size=n_slip, replace=False))
    for _ in range(50):  # spread over vacuum (both halves) so it is never a vacuum trend
        if n_slip < 2 or (np.any(sp[chosen] <= median) and np.any(sp[chosen] > median)):
            break
        chosen = np.sort(rng.choice(grip_idx, size=n_slip, replace=False))
    depth = rng.uniform(0.6, 1.0, size=n_slip)

    def apply(mods: Modifiers, m: float) -> None:
        f = np.ones(rig.n)
        f[chosen] = 1.0 - m * depth
        mods.multiply_cycles(f)

    def params(m: float) -> dict[str, float]:
        return {"slip_fraction": n_slip / grip_idx.size, "max_depth": m, "slipped_cycles": float(n_slip)}

    return EffectModel("oov:intermittent_slip", "random_cycles", 0.9, apply, params, False)


def thermal_cycling(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    """Grip oscillates with campaign time (room temperature cycling), 1.5-4 periods over the campaign."""
    t = rig.campaign_t_s
    total = float(t[-1] + np.mean(np.diff(t, prepend=0.0)))
    periods = float(rng.uniform(1.5, max(1.5, min(4.0, rig.n / 3.0))))
    period = total / periods
    phase = float(rng.uniform(0.0, 2.0 * np.pi))
    wave = np.sin(2.0 * np.pi * t / period + phase)

    def apply(mods: Modifiers, m: float) -> None:
        mods.multiply_cycles(1.0 + m * wave)

    def params(m: float) -> dict[str, float]:
        return {"amplitude": m, "period_s": period, "phase_rad": phase, "periods_in_campaign": periods}

    return EffectModel("oov:thermal_cycling", "sine", 0.45, apply, params, False)


def two_bags(rng: np.random.Generator, rig: SideRig) -> EffectModel:
    """Two filled bags used alternately (every other cycle in run order); the second holds a different fraction."""
    sgn = sign(rng)
    second = (np.arange(rig.n) % 2 == 1).astype(float)

    def apply(mods: Modifiers, m: float) -> None:
        mods.multiply_cycles(1.0 + sgn * m * second)

    def params(m: float) -> dict[str, float]:
        return {"second_bag_ratio": 1.0 + sgn * m}

    return EffectModel("oov:two_bags", "alternating", 0.6 if sgn > 0 else 0.5, apply, params, False)


def draw_oov(name: str, rng: np.random.Generator, rig: SideRig) -> EffectModel:
    """Draw one out-of-vocabulary effect for the real rig."""
    draws = {
        "oov:mid_band": mid_band,
        "oov:intermittent_slip": intermittent_slip,
        "oov:thermal_cycling": thermal_cycling,
        "oov:two_bags": two_bags,
    }
    return draws[name](rng, rig)
