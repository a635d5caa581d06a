"""Operator-facing names: phase names and colours, rig flags, and what each fault code means."""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from jamrig.protocol import messages as m

MESSAGES_TOML = Path(__file__).resolve().parents[3] / "protocol" / "messages.toml"

PHASE_NAMES: dict[int, str] = {int(p): p.name.lower() for p in m.Phase}

# (r, g, b) per phase; shading uses them with a low alpha, the legend at full strength
PHASE_COLORS: dict[int, tuple[int, int, int]] = {
    1: (140, 140, 140),  # home
    2: (70, 150, 220),  # tare
    3: (160, 100, 200),  # condition
    4: (240, 150, 40),  # approach
    5: (60, 170, 90),  # jam
    6: (220, 70, 70),  # lift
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


def is_safe(flags: int) -> bool:
    """The safe state of DEVICE.md as far as the flags show it: pump off, valve closed, vent open, still."""
    f = m.Flag(flags & 0xFF)
    return (m.Flag.VENT_OPEN in f and m.Flag.PUMP_ON not in f and m.Flag.VALVE_OPEN not in f
            and m.Flag.MOVING not in f)


@cache
def _fault_docs() -> dict[str, str]:
    try:
        table = tomllib.loads(MESSAGES_TOML.read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return {}
    return {str(f["name"]): str(f.get("doc", "")) for f in table.get("fault_code", [])}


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
    """Meaning from protocol/messages.toml; the '(value_a = …)' note becomes labelled values."""
    name = fault_name(code)
    doc = _fault_docs().get(name, "")
    meaning = re.sub(r"\s*\(value_[ab] .*\)\s*$", "", doc) or name.replace("_", " ")
    labels = dict(re.findall(r"value_([ab]) = ([^,)]+)", doc))
    details = []
    for key, value in (("a", value_a), ("b", value_b)):
        if value is not None and key in labels:
            details.append(f"{labels[key].strip()}: {value}")
    return FaultMeaning(name, meaning, ", ".join(details))
