"""Finding the rig's board among the serial ports, and saying why one does not answer.

Boards are recognised by their USB vendor and product IDs (Arduino's own, arduino.org's, the CH340 and FTDI
USB-serial chips of clones); ports without a USB device behind them (a PC's `ttyS0`) are not boards.
"""

from __future__ import annotations

import errno
import grp
import os
import time
from dataclasses import dataclass
from pathlib import Path

import serial
from serial.tools import list_ports

from jamrig.protocol import messages as m
from jamrig.protocol.frame import Frame, FrameReassembler, encode_frame

# vendor id: (maker, {product id: board}); an unknown product of a known vendor is still a candidate
USB_BOARDS: dict[int, tuple[str, dict[int, str]]] = {
    0x2341: ("Arduino", {0x0043: "Uno", 0x0001: "Uno", 0x0243: "Uno (R3)", 0x0042: "Mega 2560", 0x0010: "Mega 2560",
                         0x8036: "Leonardo", 0x0069: "Uno R4 Minima"}),
    0x2A03: ("Arduino (arduino.org)", {0x0043: "Uno", 0x0001: "Uno", 0x0042: "Mega 2560"}),
    0x1A86: ("CH340 USB-serial", {0x7523: "clone (CH340)", 0x7522: "clone (CH340K)"}),
    0x0403: ("FTDI USB-serial", {0x6001: "FT232R", 0x6015: "FT231X"}),
    0x10C4: ("Silicon Labs USB-serial", {0xEA60: "CP210x"}),
}


class BoardError(RuntimeError):
    """No board, or more than one, where one was needed; the message says what to do."""


@dataclass(frozen=True)
class Port:
    device: str
    board: str  # "Arduino Uno", "CH340 USB-serial clone (CH340)", … or "" when not a known board
    vid: int | None
    pid: int | None
    serial_number: str
    description: str

    @property
    def usb_id(self) -> str:
        return f"{self.vid:04X}:{self.pid:04X}" if self.vid is not None and self.pid is not None else "-"


def board_name(vid: int | None, pid: int | None) -> str:
    if vid is None or vid not in USB_BOARDS:
        return ""
    maker, products = USB_BOARDS[vid]
    return f"{maker} {products.get(pid or -1, f'product 0x{pid or 0:04X}')}"


def list_serial_ports() -> list[Port]:
    out = []
    for p in list_ports.comports():
        out.append(Port(p.device, board_name(p.vid, p.pid), p.vid, p.pid, p.serial_number or "",
                        p.description if p.description and p.description != "n/a" else ""))
    return sorted(out, key=lambda p: (not p.board, p.device))


def pick_port(port: str | None) -> str:
    """The port given, or the only board connected; otherwise a BoardError that names the choices."""
    if port:
        return port
    boards = [p for p in list_serial_ports() if p.board]
    if len(boards) == 1:
        return boards[0].device
    if not boards:
        raise BoardError("no Arduino found on USB: plug the board in (a data cable, not a charge-only one), then "
                         "`jamrig ports`; or name the port with --port")
    names = ", ".join(f"{p.device} ({p.board})" for p in boards)
    raise BoardError(f"{len(boards)} boards connected ({names}): choose one with --port")


def permission_hint(device: str) -> str:
    """What to do when the port cannot be opened for lack of rights (Debian: the dialout group)."""
    try:
        group = grp.getgrgid(os.stat(device).st_gid).gr_name
    except (OSError, KeyError):
        group = "dialout"
    return (f"no permission to open {device}: add yourself to its group (sudo usermod -aG {group} $USER), "
            "then log out and in again")


@dataclass(frozen=True)
class Diagnosis:
    cause: str  # busy, permission, missing, silent, wrong_baud, other_firmware, not_a_port
    sentence: str


def diagnose(device: str, baudrate: int, listen_s: float = 1.5) -> Diagnosis:
    """Why a port did not answer HELLO, from what it does when opened and listened to (a few seconds).

    Opening an Uno resets it; its bootloader runs for about a second before the firmware starts, so the
    port is listened to for `listen_s` after a HELLO-free open: a jamrig firmware streams nothing before
    HELLO but answers it; bytes without a zero-delimited frame mean another baud rate or another program.
    """
    if "://" not in device and not Path(device).exists():
        return Diagnosis("missing", f"{device} does not exist: the board is unplugged or has another name "
                                    "(`jamrig ports`)")
    try:
        port = serial.serial_for_url(device, baudrate=baudrate, timeout=0.1, exclusive=True)
    except serial.SerialException as exc:
        err = getattr(exc, "errno", None)
        text = str(exc)
        if err in (errno.EACCES, errno.EPERM) or "Permission denied" in text:
            return Diagnosis("permission", permission_hint(device))
        if err == errno.EBUSY or "busy" in text.lower() or "exclusively lock" in text:
            return Diagnosis("busy", f"{device} is held by another program (a serial monitor, the Arduino IDE, "
                                     "another jamrig): close it")
        return Diagnosis("not_a_port", f"{device} cannot be opened as a serial port: {text}")
    try:
        got = bytearray()
        deadline = time.monotonic() + listen_s
        while time.monotonic() < deadline:
            got += port.read(256)
        port.write(encode_frame(m.Hello(schema_hash=m.SCHEMA_HASH), 1))
        reply = bytearray()
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and b"\0" not in reply[1:]:
            reply += port.read(256)
    finally:
        port.close()
    if not got and not reply:
        return Diagnosis("silent", f"{device} sends nothing at {baudrate} baud, not even to a HELLO: the board is "
                                   "not flashed with the jamrig firmware (`jamrig firmware flash`), or it is not "
                                   "an Uno")
    frames = [f for f in FrameReassembler().feed(bytes(got + reply)) if isinstance(f, Frame)]
    info = next((f.message for f in frames if isinstance(f.message, m.Info)), None)
    if info is not None:
        if info.schema_hash != m.SCHEMA_HASH:
            return Diagnosis("other_firmware", f"{device} runs jamrig firmware of schema 0x{info.schema_hash:08X}, "
                                               f"this host speaks 0x{m.SCHEMA_HASH:08X}: flash this checkout's "
                                               "(`jamrig firmware flash`)")
        return Diagnosis("late", f"{device} answers HELLO now: it was still starting after the reset that opening "
                                 "the port causes; try again")
    if not frames:
        return Diagnosis("wrong_baud", f"{device} sends bytes but no jamrig frame at {baudrate} baud: another baud "
                                       "rate (--baud 115200 or 1000000, as the firmware was built), or another "
                                       "firmware")
    return Diagnosis("other_firmware", f"{device} sends jamrig-like frames at {baudrate} baud but no INFO: another "
                                       "firmware or protocol version; flash this checkout's (`jamrig firmware "
                                       "flash`)")
