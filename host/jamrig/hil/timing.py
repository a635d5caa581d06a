"""Runs the firmware in the cycle-exact simavr program timing.c: scripted frames in, pin/ISR/pass events, UART out."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from jamrig.hil.build import BUILD_DIR, CFLAGS, LIBS, REPO, BuildError, _run
from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.protocol.frame import Frame, FrameError, FrameReassembler, encode_frame

TIMING_SRC = Path(__file__).resolve().parent / "timing.c"
TIMING_DEPS = (TIMING_SRC, *(REPO / "firmware" / "tools" / h for h in ("simavr_input.h", "simavr_idle.h")))
TIMING_BIN = BUILD_DIR / "timing"
F_CPU = 16_000_000
PIN_PUMP, PIN_VENT = 2, 4  # PORTB bits (vent: low = open)

# The device's defaults with a faster motion limit (20 kHz at 400 steps/mm is 50 mm/s); the
# benchmarks replace sample_rate_hz with the image's INFO maximum (device_info).
BASE_CONFIG = dataclasses.replace(contract.DEFAULT_CONFIG, max_speed_um_s=100_000, accel_um_s2=1_000_000,
                                  sample_rate_hz=500)


def firmware_elf(baud: int) -> Path:
    """The firmware image at this baud rate: the tree's `make firmware` image at 115200, else a build of
    its own under build/bench/fw-BAUD (so the shared firmware/build/uno stays at 115200)."""
    if baud == 115200:
        from jamrig.hil.build import build_firmware

        return build_firmware()
    out = REPO / "build" / "bench" / f"fw-{baud}"
    _run(["make", "--no-print-directory", "firmware", f"FW_BAUD={baud}", f"FW_BUILD={out.relative_to(REPO)}"],
         f"make firmware FW_BAUD={baud}")
    return out / "firmware.elf"


def build_timing() -> Path:
    if TIMING_BIN.exists() and all(TIMING_BIN.stat().st_mtime >= d.stat().st_mtime for d in TIMING_DEPS):
        return TIMING_BIN
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    tmp = TIMING_BIN.with_name(f".timing.{os.getpid()}")
    _run([os.environ.get("CC", "cc"), *CFLAGS, "-o", str(tmp), str(TIMING_SRC), *LIBS], "timing build")
    tmp.replace(TIMING_BIN)
    return TIMING_BIN


@dataclass
class TimingRun:
    """What one timing.c run saw; every time is in emulated cycles (16 per microsecond)."""

    seconds: float
    wall_s: float
    byte_cycles: int
    tx: bytes
    pass_count: int = 0  # control-loop passes in the whole run (also in quiet runs)
    pass_max_cycles: int = 0  # the longest of them
    delims: list[int] = field(default_factory=list)  # host frame ends (last byte arrived)
    steps: list[int] = field(default_factory=list)  # STEP rising edges
    isrs: list[tuple[int, int, int]] = field(default_factory=list)  # (vector, entry cycle, cycles)
    passes: list[int] = field(default_factory=list)  # control-loop passes (wdr)
    pins: list[tuple[int, int, int]] = field(default_factory=list)  # (PORTB bit, level, cycle)
    tx_ends: list[int] = field(default_factory=list)  # cycles at which a 0x00 left the UART

    def frames(self) -> list[tuple[int, Frame]]:
        """The device's frames decoded by the host's link layer, each with the cycle its last byte left."""
        reasm = FrameReassembler()
        out: list[tuple[int, Frame]] = []
        chunks = self.tx.split(b"\x00")
        for i, chunk in enumerate(chunks[:-1]):
            for item in reasm.feed(chunk + b"\x00"):
                if not isinstance(item, FrameError):
                    out.append((self.tx_ends[i] if i < len(self.tx_ends) else -1, item))
        return out

    def frame_errors(self) -> int:
        return sum(isinstance(x, FrameError) for x in FrameReassembler().feed(self.tx))


def run_timing(elf: Path, seconds: float, script: Sequence[tuple[int, bytes]], quiet: bool = False,
               timeout_s: float | None = None) -> TimingRun:
    """Runs `elf` for `seconds` of emulated time; script = (cycle, wire frame) queued at that cycle."""
    exe = build_timing()
    with tempfile.TemporaryDirectory() as tmp:
        sp, txp, evp = Path(tmp, "script.txt"), Path(tmp, "tx.bin"), Path(tmp, "events.txt")
        sp.write_text("".join(f"{c} {b.hex()}\n" for c, b in sorted(script, key=lambda x: x[0])))
        cmd = [str(exe), str(elf), f"{seconds:g}", str(sp), str(txp), str(evp)] + (["quiet"] if quiet else [])
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        if r.returncode != 0:
            raise BuildError(f"timing run failed (rc {r.returncode}): {r.stderr[-2000:]}{r.stdout[-2000:]}")
        stats = dict(line.split() for line in r.stdout.splitlines() if len(line.split()) == 2)
        run = TimingRun(seconds, float(stats["wall_s"]), int(stats["byte_cycles"]), txp.read_bytes(),
                        pass_count=int(stats["passes"]), pass_max_cycles=int(stats["pass_max_cycles"]))
        with evp.open() as fh:
            for line in fh:
                p = line.split()
                k = p[0]
                if k == "T":
                    run.tx_ends.append(int(p[1]))
                elif k == "S":
                    run.steps.append(int(p[1]))
                elif k == "W":
                    run.passes.append(int(p[1]))
                elif k == "I":
                    run.isrs.append((int(p[1]), int(p[2]), int(p[3])))
                elif k == "D":
                    run.delims.append(int(p[1]))
                elif k == "P":
                    run.pins.append((int(p[1]), int(p[2]), int(p[3])))
    return run


def device_info(elf: Path) -> m.Info:
    """The image's INFO (HELLO 20 ms after reset, 50 ms emulated): what it advertises, e.g. the
    maximum sample rate its baud rate allows."""
    run = run_timing(elf, 0.05, [(at_s(0.02), frame(m.Hello(schema_hash=m.SCHEMA_HASH), 1))], quiet=True)
    infos = [f.message for _, f in run.frames() if isinstance(f.message, m.Info)]
    if not infos:
        raise BuildError(f"{elf}: no INFO in reply to HELLO")
    return infos[0]


def ring_samples() -> int:
    """The device's sample ring depth (the schema's [device] sample_ring)."""
    return contract.DEVICE.sample_ring


def at_s(seconds: float) -> int:
    return int(seconds * F_CPU)


def frame(msg: m.Message, seq: int) -> bytes:
    return encode_frame(msg, seq & 0xFF)


def as_host_sends(script: Sequence[tuple[int, bytes]], seconds: float,
                  keepalive_s: float = 0.1) -> list[tuple[int, bytes]]:
    """The script as jamrig's host sends it: a HELLO with this schema's hash 20 ms after reset (the device
    refuses motion, vacuum and configuration before it), then a HEARTBEAT (seq 0) every keepalive_s."""
    out = [(at_s(0.02), frame(m.Hello(schema_hash=m.SCHEMA_HASH), 0)), *script]
    beat = encode_frame(m.Heartbeat(), 0)
    t = 0.02 + keepalive_s
    while t < seconds:
        out.append((at_s(t), beat))
        t += keepalive_s
    return out
