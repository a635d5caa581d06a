"""The firmware's frame encoder as compiled for the AVR (its hand-written CRC + COBS loop) against the
golden vectors and long runs, executed cycle-exact in simavr.

The native C++ tests cover the portable C loop; on the Uno, `CobsCrcWriter::put_crc` is inline
assembly, so this test builds `firmware/src/protocol/frame.cpp` with avr-g++ (the firmware's
flags), runs it in simavr and compares every byte it sends with the expected frames.
"""

from __future__ import annotations

import binascii
import json
import subprocess
from pathlib import Path

import pytest
from cobs import cobs

from jamrig.hil.build import REPO
from jamrig.hil.timing import run_timing
from jamrig.protocol import messages as m

FW_SRC = REPO / "firmware" / "src"
VECTORS = REPO / "protocol" / "vectors" / "valid.json"


def avr_flags() -> list[str]:
    """The image's compile flags, as firmware/firmware.mk has them."""
    r = subprocess.run(["make", "--no-print-directory", "-s", "fw-cxxflags"], cwd=REPO, check=True,
                       capture_output=True, text=True)
    return [*r.stdout.split(), "-Werror"]


def vector_frames() -> list[tuple[int, int, bytes, bytes]]:
    """(message id, seq, payload, wire frame) of every valid vector."""
    out = []
    for v in json.loads(VECTORS.read_text()):
        wire = bytes.fromhex(v["frame_hex"])
        raw = cobs.decode(wire[:-1])
        out.append((raw[1], raw[2], raw[3:-2], wire))
    return out


def expected_wire(msg_id: int, seq: int, payload: bytes) -> bytes:
    raw = bytes([1, msg_id, seq]) + payload
    crc = binascii.crc_hqx(raw, 0xFFFF)
    return cobs.encode(raw + bytes([crc & 0xFF, crc >> 8])) + b"\x00"


# Longer than any frame the protocol allows: runs of 254 non-zero bytes take the code-byte path the
# short frames never reach; sent in three pieces to cross piece boundaries inside a run.
LONG = bytes((i * 7 + 1) % 255 + 1 for i in range(300)) + b"\x00\x05" + bytes(range(1, 256))
LONG_CUTS = (100, 360)


def c_bytes(data: bytes) -> str:
    return ", ".join(str(b) for b in data) or "0"


def program(frames: list[tuple[int, int, bytes, bytes]]) -> str:
    lines = ["#include <avr/io.h>", "#include <avr/pgmspace.h>", "#include <string.h>",
             '#include "protocol/frame.h"', "using namespace jamrig::proto;"]
    for i, (_, _, payload, _) in enumerate(frames):
        lines.append(f"const uint8_t kP{i}[] PROGMEM = {{{c_bytes(payload)}}};")
    lines.append(f"const uint8_t kLong[] PROGMEM = {{{c_bytes(LONG)}}};")
    lines += ["static void tx(const uint8_t* p, size_t n) {",
              "  for (size_t i = 0; i < n; ++i) { while (!(UCSR0A & _BV(UDRE0))) {} UDR0 = p[i]; }", "}",
              "static uint8_t buf[560], wire[600];",
              "static void one(uint8_t id, uint8_t seq, const uint8_t* p, size_t n) {",
              "  memcpy_P(buf, p, n);",
              "  tx(wire, finish_frame(buf, n, id, seq, wire));", "}",
              "int main() {",
              "  UCSR0A = _BV(U2X0); UBRR0 = 1; UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); UCSR0B = _BV(TXEN0);"]
    for i, (msg_id, seq, payload, _) in enumerate(frames):
        lines.append(f"  one({msg_id}, {seq}, kP{i}, {len(payload)});")
    a, b = LONG_CUTS
    lines += [f"  memcpy_P(buf, kLong, {len(LONG)});",
              f"  Piece pieces[3] = {{{{buf, {a}}}, {{buf + {a}, {b - a}}}, {{buf + {b}, {len(LONG) - b}}}}};",
              "  tx(wire, encode_gather(0x90, 77, pieces, 3, wire));",
              "  for (;;) {}", "}"]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def avr_output(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, bytes]:
    frames = vector_frames()
    tmp: Path = tmp_path_factory.mktemp("frame_avr")
    src = tmp / "frames.cpp"
    src.write_text(program(frames))
    elf = tmp / "frames.elf"
    subprocess.run(["avr-g++", *avr_flags(), f"-I{FW_SRC}", str(src), str(FW_SRC / "protocol" / "frame.cpp"),
                    "-o", str(elf)], check=True, capture_output=True, text=True)
    expected = b"".join(w for *_, w in frames) + expected_wire(0x90, 77, LONG)
    seconds = len(expected) * 10 / 1e6 + 0.05  # 1 Mbaud, plus the encoding time
    return run_timing(elf, seconds, [], quiet=True).tx, expected


def test_avr_encoder_reproduces_every_golden_vector(avr_output: tuple[bytes, bytes]) -> None:
    got, expected = avr_output
    frames = vector_frames()
    n = sum(len(w) for *_, w in frames)
    assert {msg_id for msg_id, *_ in frames} >= set(m.MESSAGES)  # every message of the schema is in there
    assert got[:n] == expected[:n]


def test_avr_encoder_handles_runs_of_254_across_pieces(avr_output: tuple[bytes, bytes]) -> None:
    got, expected = avr_output
    long_wire = expected_wire(0x90, 77, LONG)
    assert long_wire.count(b"\xff") >= 2  # the 254-byte run code appears
    assert got[-len(long_wire):] == long_wire
    assert got == expected
