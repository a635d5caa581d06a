#!/usr/bin/env python3
"""Checks the Uno image's flash and static RAM against the board's limits and the 60 % budgets."""

from __future__ import annotations

import subprocess
import sys

FLASH_LIMIT = 32256  # 32 KiB less the 512-byte Optiboot bootloader
RAM_TOTAL = 2048
STACK_RESERVE = 512
BUDGET = 0.60


def sizes(elf: str) -> tuple[int, int]:
    """(flash, static RAM) from avr-size -A: flash = .text + .data, RAM = .data + .bss + .noinit."""
    out = subprocess.run(["avr-size", "-A", elf], check=True, capture_output=True, text=True).stdout
    sec = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sec[parts[0]] = int(parts[1])
    flash = sec.get(".text", 0) + sec.get(".data", 0)
    ram = sec.get(".data", 0) + sec.get(".bss", 0) + sec.get(".noinit", 0)
    return flash, ram


def main() -> int:
    flash, ram = sizes(sys.argv[1])
    ok = True
    print(
        f"firmware: flash {flash} / {FLASH_LIMIT} bytes ({100 * flash / FLASH_LIMIT:.1f} %, budget "
        f"{100 * BUDGET:.0f} %), static RAM {ram} / {RAM_TOTAL} bytes ({100 * ram / RAM_TOTAL:.1f} %), "
        f"{RAM_TOTAL - ram} bytes left for the stack"
    )
    if flash > FLASH_LIMIT:
        print(f"firmware: flash {flash} exceeds the Uno's {FLASH_LIMIT} bytes", file=sys.stderr)
        ok = False
    if RAM_TOTAL - ram < STACK_RESERVE:
        print(f"firmware: only {RAM_TOTAL - ram} bytes of RAM left for the stack (< {STACK_RESERVE})", file=sys.stderr)
        ok = False
    if flash > BUDGET * FLASH_LIMIT or ram > BUDGET * RAM_TOTAL:
        print("firmware: warning: above the 60 % budget held by make bench", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
