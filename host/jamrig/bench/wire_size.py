"""Wire bytes per telemetry sample: jamrig's SAMPLES frames vs Firmata SysEx vs MAVLink v2 (pymavlink)."""

from __future__ import annotations

import importlib
import sys
import tempfile
from pathlib import Path

from jamrig.bench.figure import Figure
from jamrig.protocol import messages as m
from jamrig.protocol.frame import encode_frame

SAMPLE = m.Sample(t_us=123_456_789, position_steps=16_000, vacuum_pa=40_000, load_counts=-52_000, phase=6,
                  flags=0b1100_0110)

# A MAVLink dialect with one message carrying the same fields as jamrig's Sample.
DIALECT = """<?xml version="1.0"?>
<mavlink><version>3</version><dialect>0</dialect>
<messages>
  <message id="42000" name="JAMRIG_SAMPLE">
    <description>One jamrig telemetry sample.</description>
    <field type="uint32_t" name="t_us">device time</field>
    <field type="int32_t" name="position_steps">position</field>
    <field type="int32_t" name="vacuum_pa">vacuum</field>
    <field type="int32_t" name="load_counts">load cell</field>
    <field type="uint8_t" name="phase">phase</field>
    <field type="uint8_t" name="flags">flags</field>
  </message>
</messages></mavlink>
"""


def jamrig_bytes_per_sample(per_frame: int = 6) -> float:
    frame = encode_frame(m.Samples(first_counter=1000, dropped_total=0, samples=(SAMPLE,) * per_frame), 1)
    return len(frame) / per_frame


def firmata_bytes_per_sample() -> float:
    """Firmata carries arbitrary bytes in a SysEx message as 7-bit pairs (LSB, MSB) per byte:
    START_SYSEX (0xF0), a command byte, 2 bytes per payload byte, END_SYSEX (0xF7). No CRC, no sequence."""
    payload = SAMPLE.pack()
    encoded = bytearray([0xF0, 0x71])
    for b in payload:
        encoded += bytes([b & 0x7F, b >> 7])
    encoded.append(0xF7)
    return float(len(encoded))


def mavlink_bytes_per_sample() -> float:
    from pymavlink.generator import mavgen

    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "jamrig.xml"
        xml.write_text(DIALECT)
        opts = mavgen.Opts(output=str(Path(tmp) / "jamrig_mav"), wire_protocol="2.0", language="Python3",
                           validate=False)
        mavgen.mavgen(opts, [str(xml)])
        sys.path.insert(0, tmp)
        try:
            mod = importlib.import_module("jamrig_mav")
            mav = mod.MAVLink(None, srcSystem=1, srcComponent=1)
            msg = mod.MAVLink_jamrig_sample_message(SAMPLE.t_us, SAMPLE.position_steps, SAMPLE.vacuum_pa,
                                                    SAMPLE.load_counts, SAMPLE.phase, SAMPLE.flags)
            return float(len(msg.pack(mav)))
        finally:
            sys.path.remove(tmp)
            sys.modules.pop("jamrig_mav", None)


def figures() -> list[Figure]:
    ours = jamrig_bytes_per_sample()
    firmata = firmata_bytes_per_sample()
    mav = mavlink_bytes_per_sample()
    note = "jamrig keeps CRC-16, sequence numbers and a loss counter; Firmata has none of them"
    return [
        Figure("wire bytes per sample, jamrig (6 per frame)", ours, "B", "MAVLink v2", mav,
               "fewest of the three", met=ours < min(firmata, mav), note=note),
        Figure("wire bytes per sample, MAVLink v2", mav, "B", "jamrig", ours, "", note="pymavlink, same fields"),
        Figure("wire bytes per sample, Firmata SysEx", firmata, "B", "jamrig", ours, "", note="7-bit pairs"),
    ]
