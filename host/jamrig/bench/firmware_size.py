"""Firmware size figures: flash and static RAM of the Uno image as fractions of the board's."""

from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path
from typing import Any

from jamrig.bench.figure import Figure, at_most

ROOT = Path(__file__).resolve().parents[3]
ELF = ROOT / "firmware" / "build" / "uno" / "firmware.elf"
FLASH_TARGET = 0.55  # headroom for what the device side still has to take (a schema check, policy tables)


def _check_size() -> Any:
    """firmware/tools/check_size.py: the firmware build's own size reader and limits."""
    spec = importlib.util.spec_from_file_location("check_size", ROOT / "firmware" / "tools" / "check_size.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def figures() -> list[Figure]:
    subprocess.run(["make", "-s", "firmware"], cwd=ROOT, check=True, capture_output=True)
    cs = _check_size()
    flash, ram = cs.sizes(str(ELF))
    f_frac, r_frac = flash / cs.FLASH_LIMIT, ram / cs.RAM_TOTAL
    return [
        Figure("firmware flash", f_frac, "fraction", f"the Uno's {cs.FLASH_LIMIT} B", FLASH_TARGET,
               f"<= {FLASH_TARGET:.2f}", ratio=f_frac, met=at_most(f_frac, FLASH_TARGET),
               note=f"{flash} B (.text + .data), {int(FLASH_TARGET * cs.FLASH_LIMIT) - flash} B below the target "
                    f"(the build's own budget is {cs.BUDGET:.0%})"),
        Figure("firmware static RAM", r_frac, "fraction", f"the Uno's {cs.RAM_TOTAL} B", 0.60, "<= 0.60",
               ratio=r_frac, met=at_most(r_frac, 0.60),
               note=f"{ram} B (.data + .bss + .noinit), {cs.RAM_TOTAL - ram} B left for the stack"),
    ]
