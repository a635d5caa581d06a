"""From a bare Uno to a verified jamrig device: build the hex if needed (`make firmware`), find the board, write it
with avrdude (the Uno's Optiboot bootloader), then HELLO it and report what it runs. Every failure is a FlashError
whose message is one line of cause and fix."""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from jamrig.boards import BoardError, permission_hint, pick_port

REPO = Path(__file__).resolve().parents[2]
DEFAULT_HEX = REPO / "firmware" / "build" / "uno" / "firmware.hex"
UNO_FLASH_BYTES = 32256  # 32 KiB less Optiboot's 512 B
BOOTLOADER_BAUD = 115200  # Optiboot on an Uno R3; old Nano/Duemilanove bootloaders use 57600


class FlashError(RuntimeError):
    """Flashing could not start or failed; the message says what to do."""


@dataclass(frozen=True)
class FlashReport:
    port: str
    hex_path: Path
    hex_bytes: int
    firmware_version: str
    schema_hash: int
    device_kind: str
    baudrate: int


def avrdude_args(port: str, hex_path: Path, avrdude: str = "avrdude",
                 bootloader_baud: int = BOOTLOADER_BAUD) -> list[str]:
    """The avrdude command line for an Uno's bootloader on `port` (write, then avrdude's own read-back verify)."""
    if not port:
        raise FlashError("no serial port given (e.g. --port /dev/ttyACM0)")
    return [avrdude, "-c", "arduino", "-p", "m328p", "-b", str(bootloader_baud), "-P", port, "-D",
            "-U", f"flash:w:{Path(hex_path)}:i"]


def hex_data_bytes(hex_path: Path) -> int:
    """Bytes of program data in an Intel hex file (its data records)."""
    total = 0
    for line in Path(hex_path).read_text().splitlines():
        if line.startswith(":") and len(line) >= 11 and line[7:9] == "00":
            total += int(line[1:3], 16)
    return total


def avrdude_cause(output: str, port: str, bootloader_baud: int) -> str:
    """avrdude's failure as one line of cause and fix."""
    low = output.lower()
    if "permission denied" in low:
        return permission_hint(port)
    if "device or resource busy" in low or "resource temporarily unavailable" in low:
        return f"{port} is held by another program (a serial monitor, the Arduino IDE, jamrig gui): close it"
    if "no such file or directory" in low or "can't open device" in low or "cannot open port" in low:
        return f"{port} does not exist: the board is unplugged or has another name (`jamrig ports`)"
    if "not in sync" in low or "not responding" in low or "getsync" in low or "protocol error" in low:
        return (f"the bootloader on {port} did not answer at {bootloader_baud} baud: not an Uno, the wrong port, or a "
                "clone with the old bootloader (try --bootloader-baud 57600); press reset just before flashing if "
                "it still fails")
    if "verification error" in low or "content mismatch" in low:
        return "what was read back differs from what was written: a bad cable or hub; flash again"
    if "expected signature" in low or ("device signature" in low and "invalid" in low):
        return "the chip is not an ATmega328P: this firmware is for the Uno"
    last = [ln for ln in output.strip().splitlines() if ln.strip()][-1:] or ["no output"]
    return f"avrdude failed: {last[0].strip()}"


def flash(port: str, hex_path: Path = DEFAULT_HEX, avrdude: str = "avrdude",
          bootloader_baud: int = BOOTLOADER_BAUD, timeout_s: float = 120.0) -> None:
    """Writes `hex_path` to the Uno on `port` with avrdude; raises FlashError with the cause and fix."""
    hex_path = Path(hex_path)
    if not hex_path.is_file():
        raise FlashError(f"{hex_path} does not exist: build it with `jamrig firmware build`")
    exe = shutil.which(avrdude)
    if exe is None:
        raise FlashError(f"{avrdude} is not installed: sudo apt-get install avrdude (make setup installs it)")
    try:
        result = subprocess.run(avrdude_args(port, hex_path, exe, bootloader_baud), capture_output=True, text=True,
                                timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise FlashError(f"avrdude did not finish in {timeout_s:g} s on {port}: unplug and replug the board, "
                         "then flash again") from None
    if result.returncode != 0:
        raise FlashError(avrdude_cause((result.stderr or "") + (result.stdout or ""), port, bootloader_baud))


def build_firmware(baudrate: int = 115200, repo: Path = REPO) -> tuple[Path, str]:
    """`make firmware` for the line rate; returns the hex and the size report the build printed."""
    make = shutil.which("make")
    if make is None:
        raise FlashError("make is not installed: sudo apt-get install build-essential")
    result = subprocess.run([make, "--no-print-directory", "firmware", f"FW_BAUD={baudrate}"], cwd=repo,
                            capture_output=True, text=True)
    if result.returncode != 0:
        tail = "\n".join((result.stderr or result.stdout).strip().splitlines()[-15:])
        raise FlashError(f"`make firmware FW_BAUD={baudrate}` failed (exit {result.returncode}):\n{tail}")
    hex_path = repo / "firmware" / "build" / "uno" / "firmware.hex"
    if not hex_path.is_file():
        raise FlashError(f"`make firmware` succeeded but {hex_path} is missing")
    size = next((ln for ln in result.stdout.splitlines() if ln.startswith("firmware: flash")), "")
    return hex_path, size


def verify(port: str, baudrate: int, wait_s: float = 1.5) -> tuple[str, int, str]:
    """HELLO the freshly flashed board: (firmware version, schema hash, device kind). A schema other than this
    host's, no reply or a busy port raise with the likely cause (jamrig.boards.diagnose)."""
    from jamrig.link import LinkError
    from jamrig.rigs.protocol import ProtocolRig

    time.sleep(wait_s)  # the bootloader starts the new firmware after its own timeout
    try:
        rig = ProtocolRig("serial", port, baudrate)
        try:
            info = rig.connect()
        finally:
            rig.close()
    except LinkError as exc:
        raise FlashError(f"flashed, but the board does not answer as a jamrig device: {exc}") from None
    return info.firmware_version, info.schema_hash, info.device_kind


def flash_board(port: str | None, baudrate: int = 115200, hex_path: Path | None = None, *,
                avrdude: str = "avrdude", bootloader_baud: int = BOOTLOADER_BAUD,
                say: Callable[[str], None] = print) -> FlashReport:
    """The whole path: build (unless a hex is given), find the board, flash, verify by handshake."""
    if hex_path is None:
        say(f"firmware: building for {baudrate} baud (make firmware FW_BAUD={baudrate}) ...")
        hex_path, size = build_firmware(baudrate)
        say(size or f"firmware: built {hex_path}")
    hex_path = Path(hex_path)
    if not hex_path.is_file():
        raise FlashError(f"{hex_path} does not exist: build it with `jamrig firmware build`")
    try:
        port = pick_port(port)
    except BoardError as exc:
        raise FlashError(str(exc)) from None
    n = hex_data_bytes(hex_path)
    say(f"firmware: writing {hex_path} ({n} B, {100 * n / UNO_FLASH_BYTES:.1f} % of the Uno) to {port} ...")
    flash(port, hex_path, avrdude, bootloader_baud)
    say(f"firmware: written; checking the handshake at {baudrate} baud ...")
    version, schema, kind = verify(port, baudrate)
    return FlashReport(port, hex_path, n, version, schema, kind, baudrate)

