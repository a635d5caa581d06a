"""Writes every golden-vector wire frame as one file of a libFuzzer seed corpus directory."""

import json
import sys
from pathlib import Path

vectors, out = Path(sys.argv[1]), Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
n = 0
for name in ("valid.json", "invalid.json"):
    for v in json.loads((vectors / name).read_text()):
        (out / f"{v['name']}.bin").write_bytes(bytes.fromhex(v["frame_hex"]))
        n += 1
print(f"seed corpus: {n} frames in {out}")
