"""How long a campaign keeps the rig busy, from its plan, before anything moves.

Moves, settles, holds and tare conversions come from the campaign and the device limits; pump-down and
venting from the rig's first-order vacuum model (`jamrig.sim.physics`, the campaign's `[rig]` parameters),
so the figure is an estimate for a real rig and exact up to the host's pauses for the simulated one.
"""

from __future__ import annotations

from dataclasses import asdict

from jamrig.campaign.config import Campaign
from jamrig.campaign.plan import PlannedCycle
from jamrig.protocol import contract

D = contract.DEVICE


def _move_s(distance_mm: float, speed_mm_s: float, accel_mm_s2: float) -> float:
    """A trapezoidal move's duration (triangular when it never reaches speed)."""
    distance_mm = abs(distance_mm)
    if distance_mm == 0 or speed_mm_s <= 0:
        return 0.0
    ramp_mm = speed_mm_s**2 / accel_mm_s2
    if distance_mm <= ramp_mm:
        return 2.0 * (distance_mm / accel_mm_s2) ** 0.5
    return distance_mm / speed_mm_s + speed_mm_s / accel_mm_s2


def cycle_s(c: Campaign, setpoint_kpa: float) -> float:
    """One six-phase cycle at setpoint_kpa, from the end of the previous one."""
    from jamrig.sim import Effects, RigParams
    from jamrig.sim import physics as ph

    rig = RigParams(**asdict(c.rig))
    mo, va, cal, acq = c.motion, c.vacuum, c.calibration, c.acquisition
    pump_drive, pump_rate = ph.pressure_coeffs(rig, Effects(), 1.0, 0.0)
    _, vent_rate = ph.pressure_coeffs(rig, Effects(), 0.0, 1.0)

    def pump_to(kpa: float) -> float:
        if kpa <= va.tolerance_kpa:
            return 0.0
        return float(ph.time_to_reach_s(0.0, kpa - va.tolerance_kpa, pump_drive, pump_rate))

    def vent_from(kpa: float) -> float:
        if kpa <= va.tolerance_kpa:
            return 0.0
        return float(ph.time_to_reach_s(kpa, va.tolerance_kpa, 0.0, vent_rate))

    home = _move_s(mo.approach_travel_mm - mo.lift_travel_mm, cal.home_speed_mm_s, cal.accel_mm_s2)
    tare = D.tare_conversions / acq.hx711_rate_hz
    pulse = pump_to(va.conditioning_kpa) + D.condition_hold_ms / 1000.0 + vent_from(va.conditioning_kpa)
    approach = _move_s(mo.approach_travel_mm, mo.down_speed_mm_s, cal.accel_mm_s2)
    jam = pump_to(setpoint_kpa) + va.settle_s * (1 + va.reapply_count)
    lift = _move_s(mo.lift_travel_mm, mo.lift_speed_mm_s, cal.accel_mm_s2) + vent_from(setpoint_kpa)
    return home + tare + va.conditioning_pulses * pulse + approach + jam + lift


def campaign_s(c: Campaign, plan: list[PlannedCycle]) -> float:
    """The plan's cycles end to end (rig time; the host's pauses between cycles not counted)."""
    per = {sp: cycle_s(c, sp) for sp in {pc.setpoint_kpa for pc in plan}}
    return sum(per[pc.setpoint_kpa] for pc in plan)


def format_s(s: float) -> str:
    """`1 h 02 min`, `3 min 05 s`, `42 s`."""
    if s != s or s == float("inf"):
        return "unknown (a setpoint the pump cannot reach)"
    s = max(0, round(s))
    h, rem = divmod(s, 3600)
    mi, sec = divmod(rem, 60)
    if h:
        return f"{h} h {mi:02d} min"
    return f"{mi} min {sec:02d} s" if mi else f"{sec} s"
