"""Builds the Uno firmware (`make firmware`) and flashes its hex with avrdude (arduino bootloader, 115200)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DEFAULT_HEX = REPO / "firmware" / "build" / "uno" / "firmware.hex"


class FlashError(RuntimeError):
    """Flashing could not start or avrdude failed; the message says what to do."""


def avrdude_args(port: str, hex_path: Path, avrdude: str = "avrdude") -> list[str]:
    """The avrdude command line for an Uno's Optiboot bootloader on `port`."""
    if not port:
        raise FlashError("no serial port given (e.g. --port /dev/ttyACM0)")
    hex_path = Path(hex_path)
    return [
        avrdude,
        "-c",
        "arduino",
        "-p",
        "m328p",
        "-b",
        "115200",
        "-P",
        port,
        "-D",
        "-U",
        f"flash:w:{hex_path}:i",
    ]


def flash(port: str, hex_path: Path = DEFAULT_HEX, avrdude: str = "avrdude") -> None:
    """Writes `hex_path` to the Uno on `port`; raises FlashError with a hint on every failure."""
    hex_path = Path(hex_path)
    if not hex_path.is_file():
        raise FlashError(f"{hex_path} does not exist: build it first with `make firmware`")
    exe = shutil.which(avrdude)
    if exe is None:
        raise FlashError(f"{avrdude!r} not found on PATH: install it (Debian: apt-get install avrdude)")
    args = avrdude_args(port, hex_path, exe)
    result = subprocess.run(args, capture_output=True, text=True)
    if result.returncode != 0:
        tail = "\n".join((result.stderr or result.stdout).strip().splitlines()[-8:])
        raise FlashError(
            f"avrdude failed (exit {result.returncode}) on {port}: check the port, that no serial "
            f"monitor holds it, and the board type.\n{tail}"
        )


def build_firmware(repo: Path = REPO) -> Path:
    """Runs `make firmware` in the repository and returns the hex it produced."""
    make = shutil.which("make")
    if make is None:
        raise FlashError("make not found on PATH (Debian: apt-get install build-essential)")
    result = subprocess.run([make, "firmware"], cwd=repo, capture_output=True, text=True)
    if result.returncode != 0:
        tail = "\n".join((result.stderr or result.stdout).strip().splitlines()[-15:])
        raise FlashError(f"`make firmware` failed (exit {result.returncode}):\n{tail}")
    hex_path = repo / "firmware" / "build" / "uno" / "firmware.hex"
    if not hex_path.is_file():
        raise FlashError(f"`make firmware` succeeded but {hex_path} is missing")
    return hex_path
