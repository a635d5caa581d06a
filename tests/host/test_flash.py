"""`jamrig firmware flash` where no board is present: avrdude is a stand-in script (what it is asked to do is
checked), the handshake afterwards is made with the real firmware running in simavr on a pty."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from jamrig.boards import BoardError, board_name, diagnose, pick_port
from jamrig.hil import HilDevice, ensure_built
from jamrig.protocol import messages as m
from jamrig.sim import RigParams

HEX_LINE = ":100000000C9434000C943E000C943E000C943E0082\n:00000001FF\n"


def fake_avrdude(tmp_path: Path, rc: int = 0, stderr: str = "") -> Path:
    """An `avrdude` that records its arguments, prints what avrdude prints, and exits with rc."""
    d = tmp_path / "bin"
    d.mkdir(exist_ok=True)
    exe = d / "avrdude"
    exe.write_text(f"""#!{sys.executable}
import sys
open({str(tmp_path / 'avrdude-args')!r}, 'w').write('\\n'.join(sys.argv[1:]))
sys.stderr.write({stderr!r})
sys.exit({rc})
""")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


def jamrig(*args: str, path_dir: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "PATH": f"{path_dir}{os.pathsep}{os.environ['PATH']}"}
    return subprocess.run([sys.executable, "-m", "jamrig", *args], capture_output=True, text=True, env=env,
                          timeout=timeout)


@pytest.fixture(scope="module")
def hil_board() -> Iterator[str]:
    """The firmware in simavr, reached at a pty as a board would be at /dev/ttyACM0."""
    dev = HilDevice(RigParams(contact_depth_mm=3.0, start_position_mm=2.0), seed=1, built=ensure_built())
    url = dev.start()
    yield url
    dev.stop()


def test_flash_writes_with_the_bootloader_then_verifies_the_handshake(tmp_path: Path, hil_board: str) -> None:
    hex_path = tmp_path / "firmware.hex"
    hex_path.write_text(HEX_LINE)
    avrdude = fake_avrdude(tmp_path)
    proc = jamrig("firmware", "flash", "--port", hil_board, "--hex", str(hex_path), path_dir=avrdude.parent)
    assert proc.returncode == 0, proc.stderr
    args = (tmp_path / "avrdude-args").read_text().split("\n")
    assert args[args.index("-p") + 1] == "m328p" and args[args.index("-c") + 1] == "arduino"
    assert args[args.index("-P") + 1] == hil_board and args[args.index("-b") + 1] == "115200"
    assert args[args.index("-U") + 1] == f"flash:w:{hex_path}:i"
    assert "16 B" in proc.stdout  # the hex's program bytes
    assert f"schema 0x{m.SCHEMA_HASH:08X}" in proc.stdout and "firmware 0.1.0 (firmware)" in proc.stdout


@pytest.mark.parametrize(("stderr", "says"), [
    ("avrdude: stk500_recv(): programmer is not responding\navrdude: stk500_getsync() attempt 10 of 10: not in "
     "sync: resp=0x00\n", "bootloader on"),
    ("avrdude: ser_open(): can't open device \"/dev/ttyACM0\": Permission denied\n", "usermod -aG"),
    ("avrdude: ser_open(): can't open device \"/dev/ttyACM0\": Device or resource busy\n", "held by another program"),
    ("avrdude: verification error, first mismatch at byte 0x0000\n", "bad cable"),
])
def test_each_avrdude_failure_is_one_line_of_cause_and_fix(tmp_path: Path, stderr: str, says: str) -> None:
    hex_path = tmp_path / "firmware.hex"
    hex_path.write_text(HEX_LINE)
    avrdude = fake_avrdude(tmp_path, rc=1, stderr=stderr)
    proc = jamrig("firmware", "flash", "--port", "/dev/ttyACM0", "--hex", str(hex_path), path_dir=avrdude.parent)
    assert proc.returncode == 1
    assert says in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_flashed_board_that_stays_silent_is_diagnosed_in_seconds(tmp_path: Path) -> None:
    import pty

    master, slave = pty.openpty()
    try:
        found = diagnose(os.ttyname(slave), 115200, listen_s=0.5)
    finally:
        os.close(master)
        os.close(slave)
    assert found.cause == "silent" and "jamrig firmware flash" in found.sentence
    assert diagnose(str(tmp_path / "ttyACM7"), 115200).cause == "missing"


def test_boards_are_known_by_usb_id_and_one_is_picked_only_when_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    from types import SimpleNamespace

    import jamrig.boards as boards

    assert board_name(0x2341, 0x0043) == "Arduino Uno"
    assert board_name(0x1A86, 0x7523).startswith("CH340")
    assert board_name(None, None) == "" and board_name(0x8086, 0x1234) == ""

    def ports(*specs: tuple[str, int | None, int | None]) -> list[SimpleNamespace]:
        return [SimpleNamespace(device=d, vid=v, pid=p, serial_number=None, description="n/a") for d, v, p in specs]

    monkeypatch.setattr(boards.list_ports, "comports", lambda: ports(("/dev/ttyS0", None, None),
                                                                     ("/dev/ttyACM0", 0x2341, 0x0043)))
    assert pick_port(None) == "/dev/ttyACM0" and pick_port("/dev/ttyUSB3") == "/dev/ttyUSB3"
    monkeypatch.setattr(boards.list_ports, "comports", lambda: ports(("/dev/ttyS0", None, None)))
    with pytest.raises(BoardError, match="no Arduino found"):
        pick_port(None)
    monkeypatch.setattr(boards.list_ports, "comports", lambda: ports(("/dev/ttyACM0", 0x2341, 0x0043),
                                                                     ("/dev/ttyUSB0", 0x1A86, 0x7523)))
    with pytest.raises(BoardError, match=r"2 boards connected.*ttyACM0.*ttyUSB0"):
        pick_port(None)


def test_build_reports_the_hex_and_its_size(tmp_path: Path) -> None:
    proc = jamrig("firmware", "build", path_dir=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "firmware: flash" in proc.stdout and "firmware.hex for 115200 baud" in proc.stdout
