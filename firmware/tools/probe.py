#!/usr/bin/env python3
"""Runs firmware.elf in simavr (simavr_probe.c): checks replies, homing, step counts and telemetry; prints figures."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tempfile
from pathlib import Path

from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.protocol.frame import decode_frame, encode_frame

FW = Path(__file__).resolve().parent.parent
# the device's defaults, streaming at the 115200-baud image's INFO maximum (core/config.h)
DEFAULTS = dataclasses.replace(contract.DEFAULT_CONFIG, sample_rate_hz=520)


def main() -> int:
    elf = Path(sys.argv[1]) if len(sys.argv) > 1 else FW / "build" / "uno" / "firmware.elf"
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "probe"
        subprocess.run(
            [
                "cc",
                "-O2",
                str(FW / "tools" / "simavr_probe.c"),
                "-I/usr/include/simavr",
                "-lsimavr",
                "-lutil",
                "-o",
                str(exe),
            ],
            check=True,
        )
        frames = [
            encode_frame(m.Hello(schema_hash=m.SCHEMA_HASH), 0),  # the device refuses the rest before it
            # the longest watchdog: this script sends no heartbeats in its 6.5 emulated seconds
            encode_frame(m.SetConfig(config=dataclasses.replace(DEFAULTS, heartbeat_timeout_ms=60000)), 1),
            encode_frame(m.Home(), 2),
            encode_frame(m.Move(target_um=10000, speed_um_s=20000), 3),
            encode_frame(m.GetStatus(), 4),
            encode_frame(m.GetStatus(), 4),
        ]
        out = Path(tmp) / "uart.bin"
        run = subprocess.run(
            [str(exe), str(elf), str(out), "6.5", *(f.hex() for f in frames)],
            check=True,
            capture_output=True,
            text=True,
        )
        figures = dict(line.split() for line in run.stdout.split("\n") if len(line.split()) == 2)
        wire = out.read_bytes()
    replies, samples = [], []
    for chunk in wire.split(b"\x00")[:-1]:
        f = decode_frame(chunk + b"\x00")
        (samples if isinstance(f.message, m.Samples) else replies).append(f)
    problems = []
    kinds = [type(f.message).__name__ for f in replies]
    if kinds != ["Info", "Ack", "Ack", "Ack", "Status", "Status"]:
        problems.append(f"replies {kinds}")
    status = replies[-1].message if replies else None
    if status is None or status.position_steps != 4000 or not status.flags & m.Flag.HOMED:
        problems.append(f"status after HOME and MOVE 10 mm: {status}")
    if replies and replies[-1].message != replies[-2].message:
        problems.append("the duplicate GET_STATUS got a different reply")
    if int(figures["position"]) != 4000:
        problems.append(f"plant position {figures['position']} (switch at 0, MOVE to 4000 steps)")
    nxt, gaps, count = None, 0, 0
    for f in samples:
        s = f.message
        gaps += nxt is not None and s.first_counter != nxt
        nxt = s.first_counter + len(s.samples)
        count += len(s.samples)
    if gaps or (samples and samples[-1].message.dropped_total):
        problems.append(f"telemetry: {gaps} gaps, {samples[-1].message.dropped_total} dropped")
    print(f"probe: {count} samples at {DEFAULTS.sample_rate_hz} Hz without gaps, " + ", ".join(f"{k} {v}" for k, v in figures.items()))
    for p in problems:
        print(f"probe: FAIL {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
