"""Writes the golden vectors protocol/vectors/*.json with the host codec (then frozen in git).

Usage: python protocol/make_vectors.py [--check]
Every message type gets frames at its field minimum, maximum and a typical value; the invalid
set covers each decode error. `--check` fails if the committed vectors differ from a fresh run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import random
import sys
from pathlib import Path

from cobs import cobs

from jamrig.protocol import frame as fr
from jamrig.protocol import messages as m

OUT = Path(__file__).with_name("vectors")
TYPE_RANGES = {"B": (0, 0xFF), "H": (0, 0xFFFF), "I": (0, 0xFFFFFFFF), "b": (-128, 127),
               "h": (-32768, 32767), "i": (-(2**31), 2**31 - 1)}


def fields_of(msg: object) -> dict:
    return dataclasses.asdict(msg)  # type: ignore[arg-type]


def build(cls: type, pick: str, rng: random.Random) -> object:
    """An instance of a message or struct class with every integer at min, max or random."""
    kwargs = {}
    codes = iter(cls._S.format.lstrip("<"))
    for f in dataclasses.fields(cls):
        if f.type == "int":
            lo, hi = TYPE_RANGES[next(codes)]
            kwargs[f.name] = {"min": lo, "max": hi}.get(pick, rng.randint(lo, hi))
        elif f.type == "str":
            n = cls.MAX_ITEMS if pick == "max" else (0 if pick == "min" else 24)
            kwargs[f.name] = "".join(chr(rng.randint(32, 126)) for _ in range(n))
        elif f.type.startswith("Sequence["):
            item = getattr(m, f.type[len("Sequence[") :].rstrip("]"))
            n = cls.MAX_ITEMS if pick == "max" else (0 if pick == "min" else 3)
            kwargs[f.name] = tuple(build(item, pick, rng) for _ in range(n))
        else:
            sub = getattr(m, f.type)
            kwargs[f.name] = build(sub, pick, rng)
            for _ in dataclasses.fields(sub):
                next(codes)
    return cls(**kwargs)


def valid_vectors() -> list[dict]:
    rng = random.Random(20261213)
    out = []
    for cls in m.MESSAGES.values():
        for pick, seq in (("min", 0), ("max", 255), ("typical", rng.randint(1, 254))):
            msg = build(cls, pick, rng)
            wire = fr.encode_frame(msg, seq)  # type: ignore[arg-type]
            out.append({"name": f"{cls.NAME.lower()}_{pick}", "frame_hex": wire.hex(), "valid": True,
                        "message": cls.NAME, "seq": seq, "fields": fields_of(msg)})
    return out


def raw_frame(body: bytes) -> bytes:
    return cobs.encode(body + fr.crc16(body).to_bytes(2, "little")) + b"\x00"


def invalid_vectors() -> list[dict]:
    hb = fr.encode_frame(m.Heartbeat(), 7)
    mv = fr.encode_frame(m.Move(target_um=12345, speed_um_s=5000), 9)
    cases = [
        ("empty", b"\x00", "empty"),
        ("bad_crc_flipped_payload_bit", mv[:5] + bytes([mv[5] ^ 0x04]) + mv[6:], "bad_crc"),
        ("bad_crc_swapped_crc_bytes",
         cobs.encode(b"\x01\x0b\x07" + fr.crc16(b"\x01\x0b\x07").to_bytes(2, "big")) + b"\x00", "bad_crc"),
        ("truncated_two_bytes", cobs.encode(b"\x01\x0b") + b"\x00", "truncated"),
        ("truncated_header_only", cobs.encode(b"\x01\x0b\x07") + b"\x00", "truncated"),
        ("cut_frame", mv[:6] + b"\x00", "bad_crc"),
        ("oversized", bytes([0xFE] * 130) + b"\x00", "oversized"),
        ("wrong_version_2", raw_frame(b"\x02\x0b\x07"), "wrong_version"),
        ("wrong_version_0", raw_frame(b"\x00\x01\x01"), "wrong_version"),
        ("unknown_message_0x7f", raw_frame(b"\x01\x7f\x01"), "unknown_message"),
        ("unknown_message_0xff", raw_frame(b"\x01\xff\x01\x00"), "unknown_message"),
        ("bad_length_hello_with_payload", raw_frame(b"\x01\x01\x01\x00"), "bad_length"),
        ("bad_length_move_short", raw_frame(b"\x01\x06\x01" + bytes(7)), "bad_length"),
        ("bad_length_samples_partial_item", raw_frame(b"\x01\x90\x01" + bytes(8 + 17)), "bad_length"),
        ("bad_length_log_too_long", raw_frame(b"\x01\x94\x01\x01" + b"x" * 101), "bad_length"),
        ("bad_cobs_code_past_end", b"\x09\x01\x0b\x07\x00", "bad_cobs"),
        ("bad_cobs_zero_inside", hb[:2] + b"\x00" + hb[2:], "bad_cobs"),
        ("no_delimiter", hb[:-1], "truncated"),
    ]
    return [{"name": n, "frame_hex": w.hex(), "valid": False, "error": e} for n, w, e in cases]


def outputs() -> dict[Path, str]:
    def dump(v: list[dict]) -> str:
        return json.dumps(v, indent=1) + "\n"

    return {OUT / "valid.json": dump(valid_vectors()), OUT / "invalid.json": dump(invalid_vectors())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    bad = []
    for path, text in outputs().items():
        if args.check:
            if not path.exists() or path.read_text() != text:
                bad.append(path.name)
        else:
            path.parent.mkdir(exist_ok=True)
            path.write_text(text)
            print(f"wrote {path}")
    if bad:
        print("golden vectors differ from the codec's output: " + ", ".join(bad))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
