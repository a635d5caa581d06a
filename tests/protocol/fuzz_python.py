"""Standalone fuzz loop for the Python decoder (`make fuzz`): >= 1e6 random and mutated frames, with counts.

Usage: python tests/protocol/fuzz_python.py [--frames N] [--seed S]
Every frame goes through decode_frame; every 64th batch also goes through a FrameReassembler in
random chunks. Only FrameError may be raised, every accepted frame must re-encode to its input, and
corrupted valid frames may pass the CRC no more often than 2^-16 allows. Exit status 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time
from collections import Counter
from pathlib import Path

from cobs import cobs

from jamrig.protocol import FrameError, FrameReassembler, decode_frame, encode_frame
from jamrig.protocol import messages as m
from jamrig.protocol.frame import crc16

VECTORS = Path(__file__).resolve().parents[2] / "protocol" / "vectors"
AFTER_CRC = {"wrong_version", "unknown_message", "bad_length"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    valid = [bytes.fromhex(v["frame_hex"]) for v in json.loads((VECTORS / "valid.json").read_text())]
    kinds: dict[str, Counter] = {"random": Counter(), "mutated": Counter(), "body": Counter(), "stream": Counter()}
    reached_crc = passed_crc = 0
    t0 = time.monotonic()

    def decode(mode: str, wire: bytes) -> str:
        try:
            frame = decode_frame(wire)
        except FrameError as err:
            kinds[mode][err.kind] += 1
            return err.kind
        if encode_frame(frame.message, frame.seq) != wire:
            raise AssertionError(f"accepted frame does not re-encode: {wire.hex()}")
        kinds[mode]["ok"] += 1
        return "ok"

    batch: list[bytes] = []
    for i in range(args.frames):
        r = rng.random()
        if r < 0.3:
            wire = rng.randbytes(rng.randint(0, 140))
            if rng.random() < 0.7:
                wire += b"\x00"
            decode("random", wire)
        elif r < 0.85:
            orig = rng.choice(valid)
            w = bytearray(orig)
            for _ in range(rng.randint(1, 4)):
                w[rng.randrange(len(w) - 1)] ^= rng.randint(1, 255)
            if rng.random() < 0.1:
                del w[rng.randrange(len(w)) :]
            wire = bytes(w)
            if wire == orig:
                continue
            e = decode("mutated", wire)
            if e in AFTER_CRC or e in ("ok", "bad_crc"):
                reached_crc += 1
                passed_crc += e != "bad_crc"
        else:
            body = rng.randbytes(rng.randint(3, m.HEADER_BYTES + m.MAX_PAYLOAD))
            if rng.random() < 0.8:
                body = bytes([m.PROTOCOL_VERSION, rng.choice(list(m.MESSAGES))]) + body[2:]
            wire = cobs.encode(body + crc16(body).to_bytes(2, "little")) + b"\x00"
            e = decode("body", wire)
            if e not in AFTER_CRC and e != "ok":
                raise AssertionError(f"{e} for a frame with a correct CRC")
        batch.append(wire)
        if len(batch) == 64:
            if i % 4096 < 64:
                stream = b"".join(batch)
                rx = FrameReassembler()
                at = 0
                while at < len(stream):
                    n = rng.randint(1, 300)
                    for x in rx.feed(stream[at : at + n]):
                        if isinstance(x, FrameError):
                            kinds["stream"][x.kind] += 1
                        else:
                            kinds["stream"]["ok"] += 1
                    at += n
            batch.clear()
    elapsed = time.monotonic() - t0
    total = sum(sum(c.values()) for mode, c in kinds.items() if mode != "stream")
    print(f"fuzz_python: {total} frames through decode_frame in {elapsed:.1f} s "
          f"({total / elapsed:.0f}/s), {sum(kinds['stream'].values())} more through FrameReassembler")
    for mode, c in kinds.items():
        print(f"  {mode:8s} " + " ".join(f"{k}={v}" for k, v in sorted(c.items())))
    expect = reached_crc / 65536
    limit = expect + 6 * math.sqrt(expect) + 6
    print(f"  corrupted frames reaching the CRC check: {reached_crc}, passing it: {passed_crc} "
          f"(rate {passed_crc / max(reached_crc, 1):.3g}, 2^-16 = {1 / 65536:.3g}, expected <= {expect:.1f}, "
          f"limit {limit:.1f})")
    ok = passed_crc <= limit
    print("fuzz_python: " + ("PASS" if ok else "FAIL: too many corrupted frames passed the CRC"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
