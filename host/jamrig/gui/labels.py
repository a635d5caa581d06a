"""Operator-facing names: phase names and colours, rig flags, and what each fault code means."""

from __future__ import annotations

import re
from dataclasses import dataclass

from jamrig.link.probe import is_safe
from jamrig.protocol import contract
from jamrig.protocol import messages as m

__all__ = ["PHASE_COLORS", "PHASE_NAMES", "RIG_FLAGS", "explain_fault", "flags_text", "is_safe", "phase_name"]

PHASE_NAMES: dict[int, str] = {int(p): p.name.lower() for p in m.Phase}

# (r, g, b) per phase; shading uses them with a low alpha, the legend at full strength
PHASE_COLORS: dict[int, tuple[int, int, int]] = {
    m.Phase.HOME: (140, 140, 140),
    m.Phase.TARE: (70, 150, 220),
    m.Phase.CONDITION: (160, 100, 200),
    m.Phase.APPROACH: (240, 150, 40),
    m.Phase.JAM: (60, 170, 90),
    m.Phase.LIFT: (220, 70, 70),
}

RIG_FLAGS: list[tuple[m.Flag, str]] = [
    (m.Flag.PUMP_ON, "pump"),
    (m.Flag.VALVE_OPEN, "valve"),
    (m.Flag.VENT_OPEN, "vent"),
    (m.Flag.MOVING, "moving"),
    (m.Flag.HOMED, "homed"),
    (m.Flag.TARED, "tared"),
]


def phase_name(phase: int) -> str:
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


@dataclass(frozen=True)
class FaultMeaning:
    """A fault as the operator reads it: its name, what it means, and its two values labelled."""

    name: str
    meaning: str
    details: str

    @property
    def headline(self) -> str:
        return f"FAULT {self.name}: {self.meaning}"


def fault_name(code: int | str) -> str:
    if isinstance(code, str):
        return code
    try:
        return m.FaultCode(code).name.lower()
    except ValueError:
        return f"unknown fault {code}"


def explain_fault(code: int | str, value_a: int | None = None, value_b: int | None = None) -> FaultMeaning:
    """Meaning from the schema's fault doc (contract.FAULT_TEXT); the '(value_a = …)' note becomes labelled
    values."""
    name = fault_name(code)
    number = next((int(c) for c in m.FaultCode if c.name.lower() == name), None)
    doc = contract.FAULT_TEXT.get(number, "") if number is not None else ""
    meaning = re.sub(r"\s*\(value_[ab] .*\)\s*$", "", doc) or name.replace("_", " ")
    labels = dict(re.findall(r"value_([ab]) = ([^,)]+)", doc))
    details = []
    for key, value in (("a", value_a), ("b", value_b)):
        if value is not None and key in labels:
            details.append(f"{labels[key].strip()}: {value}")
    return FaultMeaning(name, meaning, ", ".join(details))
