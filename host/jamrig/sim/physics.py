"""The rig's equations, written once: each function works on floats (the stepping plant) and numpy arrays (synth)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np

from jamrig.protocol import contract
from jamrig.sim.effects import Effects
from jamrig.sim.params import RigParams

Num: TypeAlias = float | np.ndarray

HX711_MAX = (1 << 23) - 1
HX711_MIN = -(1 << 23)
CONDITION_HOLD_S = contract.DEVICE.condition_hold_ms * 1e-3  # the hold at the conditioning vacuum
TARE_CONVERSIONS = contract.DEVICE.tare_conversions  # HX711 conversions TARE averages
MIN_LIFT_SPEED_MM_S = 0.05  # rate_dependence floor (a stationary bag is not infinitely weak)


def _is_scalar(x: object) -> bool:
    return isinstance(x, (float, int))


def _exp(x: Num) -> Num:
    return math.exp(x) if _is_scalar(x) else np.exp(x)


def _pos(x: Num) -> Num:
    """max(x, 0)."""
    if _is_scalar(x):
        return x if x > 0.0 else 0.0
    return np.maximum(x, 0.0)


def _minimum(a: Num, b: Num) -> Num:
    if _is_scalar(a) and _is_scalar(b):
        return a if a < b else b
    return np.minimum(a, b)


def _maximum(a: Num, b: Num) -> Num:
    if _is_scalar(a) and _is_scalar(b):
        return a if a > b else b
    return np.maximum(a, b)


# --------------------------------------------------------------------------------------------------
# Vacuum: dp/dt = drive - rate * p  (p = vacuum below ambient in kPa, first order in each valve state)
def pressure_coeffs(rig: RigParams, effects: Effects, pump_connected: Num, vent_open: Num,
                    lift_leak: Num = 0.0) -> tuple[Num, Num]:
    """(drive_kpa_s, rate_per_s) of the bag's first-order vacuum dynamics.

    pump_connected: 1 when the pump runs and the vacuum valve is open; vent_open: 1 when the vent
    valve is open; lift_leak: 1 while the pressure_leak effect's leak is open (gripped and lifted).
    """
    leak = effects.pressure_leak.leak_rate_per_s if effects.pressure_leak is not None else 0.0
    rate = (pump_connected / rig.pump_tau_s + vent_open / rig.vent_tau_s + 1.0 / rig.bag_leak_tau_s
            + lift_leak * leak)
    drive = pump_connected * (rig.pump_ultimate_kpa / rig.pump_tau_s)
    return drive, rate


def pressure_after_kpa(p0_kpa: Num, t_s: Num, drive_kpa_s: Num, rate_per_s: Num) -> Num:
    """Exact solution of dp/dt = drive - rate*p after t_s from p0_kpa."""
    p_eq = drive_kpa_s / rate_per_s
    return p_eq + (p0_kpa - p_eq) * _exp(-rate_per_s * t_s)


def time_to_reach_s(p0_kpa: Num, p_kpa: Num, drive_kpa_s: Num, rate_per_s: Num) -> Num:
    """First time the response from p0 (heading for drive/rate) reaches p: 0 if already there or
    beyond it in the direction of travel, inf if it never gets there."""
    p0 = np.asarray(p0_kpa, dtype=float)
    p = np.asarray(p_kpa, dtype=float)
    rate = np.asarray(rate_per_s, dtype=float)
    p_eq = np.asarray(drive_kpa_s, dtype=float) / rate
    rising = p_eq > p0
    falling = p_eq < p0
    done = (rising & (p <= p0)) | (falling & (p >= p0)) | (p == p0)
    reachable = (rising & (p < p_eq)) | (falling & (p > p_eq))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.log((p0 - p_eq) / (p - p_eq)) / rate
    t = np.where(done, 0.0, np.where(reachable, t, np.inf))
    return float(t) if t.ndim == 0 else t


def gauge_kpa(true_vacuum_kpa: Num, effects: Effects, noise_kpa: Num = 0.0) -> Num:
    """What the vacuum sensor reads: true vacuum + pressure_offset + noise."""
    off = effects.pressure_offset.offset_kpa if effects.pressure_offset is not None else 0.0
    return true_vacuum_kpa + off + noise_kpa


def true_vacuum_for_reading_kpa(reading_kpa: Num, effects: Effects) -> Num:
    """The true vacuum at which the gauge reads reading_kpa (noise-free inverse of gauge_kpa)."""
    return _pos(reading_kpa - gauge_kpa(0.0, effects))


# --------------------------------------------------------------------------------------------------
# Bag on cube
def effective_stiffness_n_per_mm(k_n_per_mm: float, effects: Effects) -> float:
    """A contact stiffness as seen through the frame (series spring when frame_compliance is on)."""
    if effects.frame_compliance is None:
        return k_n_per_mm
    k_f = effects.frame_compliance.frame_stiffness_n_per_mm
    return k_n_per_mm * k_f / (k_n_per_mm + k_f)


def contact_area_mm2(rig: RigParams, indent_mm: Num) -> Num:
    """Membrane area pressed onto the cube: top face plus the sides the soft bag flowed down."""
    e = rig.cube_edge_mm
    wrap = _minimum(rig.base_wrap_mm + rig.wrap_per_indent * _pos(indent_mm), e)
    return _minimum(e * e + 4.0 * e * wrap, rig.max_contact_area_mm2)


def pressed_force_n(rig: RigParams, effects: Effects, position_mm: Num) -> Num:
    """Force on the cube (pull positive) from the soft, unjammed bag pressed below the contact depth."""
    k = effective_stiffness_n_per_mm(rig.bag_stiffness_n_per_mm, effects)
    return -k * _pos(position_mm - rig.contact_depth_mm)


def grip_force_n(rig: RigParams, effects: Effects, preload_n: Num, lift_mm: Num) -> Num:
    """Force on the cube while the jammed bag sticks: preload plus grip stiffness x lift since jamming."""
    return preload_n + effective_stiffness_n_per_mm(rig.grip_stiffness_n_per_mm, effects) * lift_mm


def released_force_n(rig: RigParams, force_at_release_n: Num, t_since_release_s: Num) -> Num:
    """After the sudden release the force falls to zero with release_tau_s."""
    return force_at_release_n * _exp(-_pos(t_since_release_s) / rig.release_tau_s)


@dataclass(frozen=True)
class HoldTerms:
    """The holding force and each factor of it (floats or arrays)."""

    force_n: Num
    grain_n: Num
    seal_n: Num
    normal_n: Num
    stretch_factor: Num
    threshold_factor: Num
    history_factor: Num
    rate_factor: Num
    fatigue_factor: Num
    scatter_factor: Num


def holding_force(rig: RigParams, effects: Effects, vacuum_kpa: Num, area_mm2: Num, *,
                  lift_speed_mm_s: Num = 1.0, prev_vacuum_kpa: Num | None = None,
                  grips_before: Num = 0.0, scatter_factor: Num = 1.0) -> HoldTerms:
    """The force at which the jammed bag lets go of the cube (the force law).

    grain grip = vacuum x area x (friction_gain x mu_s + interlock_coeff), scaled by membrane
    stretch and the jamming threshold; plus seal suction; all scaled by packing history, lift rate,
    membrane fatigue and the cycle's scatter factor.
    """
    p = _pos(vacuum_kpa)
    normal = p * area_mm2 * 1e-3  # kPa x mm^2 = 1e-3 N
    grain = normal * (rig.friction_gain * rig.mu_s + rig.interlock_coeff)
    one = p * 0.0 + 1.0
    stretch = one
    if effects.membrane_stretch is not None:
        ms = effects.membrane_stretch
        stretch = _exp(-_pos(p - ms.onset_kpa) / ms.decay_kpa)
    threshold = one
    if effects.jamming_threshold is not None:
        jt = effects.jamming_threshold
        threshold = 1.0 / (1.0 + _exp(-(p - jt.threshold_kpa) / jt.width_kpa))
    seal = p * 0.0
    if effects.seal_suction is not None:
        seal = p * effects.seal_suction.sealed_area_mm2 * 1e-3
    history = one
    if effects.packing_history is not None and prev_vacuum_kpa is not None:
        history = _pos(1.0 + effects.packing_history.gain_per_kpa * (prev_vacuum_kpa - p))
    rate = one
    if effects.rate_dependence is not None:
        rd = effects.rate_dependence
        v = _maximum(lift_speed_mm_s, MIN_LIFT_SPEED_MM_S)
        rate = (v / rd.reference_speed_mm_s) ** rd.exponent
    fatigue = one
    if effects.membrane_fatigue is not None:
        fatigue = _exp(-grips_before / effects.membrane_fatigue.decay_cycles)
    grain_eff = grain * stretch * threshold
    total = (grain_eff + seal) * history * rate * fatigue * scatter_factor
    return HoldTerms(force_n=total, grain_n=grain_eff, seal_n=seal, normal_n=normal, stretch_factor=stretch,
                     threshold_factor=threshold, history_factor=history, rate_factor=rate,
                     fatigue_factor=fatigue, scatter_factor=scatter_factor)


# --------------------------------------------------------------------------------------------------
# Load cell
def load_offset_n(rig: RigParams, effects: Effects, t_s: Num) -> Num:
    """The load cell's zero in N at time t_s since power-up (cube weight + load_cell_drift)."""
    drift = effects.load_cell_drift.drift_n_per_s if effects.load_cell_drift is not None else 0.0
    return rig.load_zero_n + drift * t_s


def hx711_counts(rig: RigParams, force_n: Num, offset_n: Num, noise_n: Num) -> Num:
    """One HX711 conversion: (force + zero + noise) x sensitivity, rounded and clipped to 24 bits."""
    raw = (force_n + offset_n + noise_n) * rig.load_cell_counts_per_n
    if _is_scalar(raw):
        return int(min(max(round(raw), HX711_MIN), HX711_MAX))
    return np.clip(np.rint(raw), HX711_MIN, HX711_MAX)
