"""What a device fault means and what the operator does about it, from the schema (contract.FAULT_TEXT, FAULT_FIX)."""

from __future__ import annotations

import re
from dataclasses import dataclass

from jamrig.protocol import contract
from jamrig.protocol import messages as m

__all__ = ["FaultMeaning", "explain_fault", "fault_name"]


@dataclass(frozen=True)
class FaultMeaning:
    """A fault as the operator reads it: its name, what it means, its two values labelled, what to do."""

    name: str
    meaning: str
    details: str
    fix: str = ""

    @property
    def headline(self) -> str:
        return f"FAULT {self.name}: {self.meaning}"

    @property
    def sentence(self) -> str:
        """One line for a log, an error message or a recording: name, meaning, values, what to do."""
        values = f" ({self.details})" if self.details else ""
        fix = f"; what to do: {self.fix}" if self.fix else ""
        return f"{self.name}: {self.meaning}{values}{fix}"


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
    fix = contract.FAULT_FIX.get(number, "") if number is not None else ""
    return FaultMeaning(name, meaning, ", ".join(details), fix)
