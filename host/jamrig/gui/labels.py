"""Operator-facing names: phase names and colours, rig flags, and what each fault code means."""

from __future__ import annotations

from jamrig.link.probe import is_safe
from jamrig.palette import PHASE_COLORS, phase_label
from jamrig.protocol import messages as m
from jamrig.protocol.explain import FaultMeaning, explain_fault

__all__ = ["PHASE_COLORS", "PHASE_NAMES", "RIG_FLAGS", "FaultMeaning", "explain_fault", "flags_text", "is_safe",
           "phase_label", "phase_name"]

PHASE_NAMES: dict[int, str] = {int(p): p.name.lower() for p in m.Phase}

RIG_FLAGS: list[tuple[m.Flag, str]] = [
    (m.Flag.PUMP_ON, "pump"),
    (m.Flag.VALVE_OPEN, "valve"),
    (m.Flag.VENT_OPEN, "vent"),
    (m.Flag.MOVING, "moving"),
    (m.Flag.HOMED, "homed"),
    (m.Flag.TARED, "tared"),
]


def phase_name(phase: int) -> str:
    """The phase's name alone (`approach`); `phase_label` gives the number with it, as figures do."""
    return PHASE_NAMES.get(int(phase), f"phase {phase}")


def flags_text(flags: int) -> str:
    """E.g. 'pump off · valve closed · vent open · still · homed · tared'."""
    f = m.Flag(flags & 0xFF)
    parts = [
        "pump on" if m.Flag.PUMP_ON in f else "pump off",
        "valve open" if m.Flag.VALVE_OPEN in f else "valve closed",
        "vent open" if m.Flag.VENT_OPEN in f else "vent closed",
        "moving" if m.Flag.MOVING in f else "still",
    ]
    if m.Flag.HOMED in f:
        parts.append("homed")
    if m.Flag.TARED in f:
        parts.append("tared")
    return " · ".join(parts)
