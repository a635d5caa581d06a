"""Builds what the HIL backend runs: the Uno firmware (`make firmware`) and the simavr harness (cc)."""

from __future__ import annotations

import fcntl
import os
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
HARNESS_SRC = Path(__file__).resolve().parent / "harness.c"
HARNESS_DEPS = (HARNESS_SRC, REPO / "firmware" / "tools" / "simavr_idle.h")
BUILD_DIR = REPO / "build" / "hil"
HARNESS_BIN = BUILD_DIR / "harness"
FIRMWARE_ELF = REPO / "firmware" / "build" / "uno" / "firmware.elf"
SIMAVR_INCLUDE = "/usr/include/simavr"
CFLAGS = ["-std=gnu11", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{SIMAVR_INCLUDE}"]
LIBS = ["-lsimavr"]


class BuildError(RuntimeError):
    """The firmware or the harness did not build; the message carries the compiler's output."""


@dataclass(frozen=True)
class Built:
    harness: Path
    elf: Path


def _run(cmd: list[str], what: str) -> None:
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"{what} failed ({' '.join(cmd)}):\n{r.stdout[-4000:]}{r.stderr[-4000:]}")


def _quiet(what: str) -> None:
    """No build messages wanted."""


def build_harness(say: Callable[[str], None] = _quiet) -> Path:
    """Compiles harness.c into build/hil/harness when the binary is missing or older than its sources."""
    if HARNESS_BIN.exists() and HARNESS_BIN.stat().st_mtime >= max(d.stat().st_mtime for d in HARNESS_DEPS):
        return HARNESS_BIN
    say("hil: compiling the simavr harness (a few seconds) ...")
    if not Path(SIMAVR_INCLUDE, "sim_avr.h").exists():
        raise BuildError("simavr headers missing: apt-get install simavr libsimavr-dev (see .ci/apt-packages.txt)")
    tmp = HARNESS_BIN.with_name(f".harness.{os.getpid()}")
    _run([os.environ.get("CC", "cc"), *CFLAGS, "-o", str(tmp), str(HARNESS_SRC), *LIBS], "harness build")
    tmp.replace(HARNESS_BIN)
    return HARNESS_BIN


def build_firmware(say: Callable[[str], None] = _quiet) -> Path:
    """`make firmware` (make decides what is stale); the ELF can be given instead with JAMRIG_HIL_ELF."""
    given = os.environ.get("JAMRIG_HIL_ELF")
    if given:
        if not Path(given).is_file():
            raise BuildError(f"JAMRIG_HIL_ELF={given}: no such file")
        return Path(given)
    dry = subprocess.run(["make", "-n", "--no-print-directory", "firmware"], cwd=REPO, capture_output=True, text=True)
    stale = "avr-g++" in dry.stdout  # something to compile or link
    if stale:
        say("hil: building the firmware (make firmware) ...")
    _run(["make", "--no-print-directory", "firmware"], "make firmware")
    if not FIRMWARE_ELF.is_file():
        raise BuildError(f"make firmware did not produce {FIRMWARE_ELF}")
    return FIRMWARE_ELF


def ensure_built(say: Callable[[str], None] = _quiet) -> Built:
    """Firmware and harness, built once at a time across processes (tests and runs share the tree)."""
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with open(BUILD_DIR / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            elf = build_firmware(say)
            harness = build_harness(say)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return Built(harness, elf)
