"""Python frame codec against every golden vector: decode, fields, re-encode, errors and byte mutations."""

from __future__ import annotations

import dataclasses
import json

import pytest
from conftest import load

from jamrig.protocol import FrameError, FrameReassembler, decode_frame, encode_frame
from jamrig.protocol import messages as m
from jamrig.protocol.frame import crc16
from jamrig.protocol.records import Records


def as_json(msg: object) -> dict:
    """The message's fields as JSON would hold them (tuples and records become lists)."""
    def records(o: object) -> list:
        assert isinstance(o, Records), type(o)
        return [dataclasses.asdict(x) for x in o]

    return json.loads(json.dumps(dataclasses.asdict(msg), default=records))  # type: ignore[call-overload]


def from_json(cls: type, fields: dict) -> object:
    """Builds a message or struct instance from its JSON fields (nested dicts and lists)."""
    kwargs = {}
    for f in dataclasses.fields(cls):
        v = fields[f.name]
        if isinstance(v, dict):
            v = from_json(getattr(m, f.type), v)
        elif isinstance(v, list):
            item = getattr(m, f.type[len("Sequence[") :].rstrip("]"))
            v = tuple(from_json(item, x) for x in v)
        kwargs[f.name] = v
    assert set(fields) == set(kwargs), f"{cls.__name__}: unexpected JSON fields {set(fields) - set(kwargs)}"
    return cls(**kwargs)


def cobs_code_positions(wire: bytes) -> set[int]:
    out, i = set(), 0
    while i < len(wire) - 1:
        out.add(i)
        i += wire[i]
    return out


def test_vectors_cover_every_message_and_error() -> None:
    assert {v["message"] for v in load("valid.json")} == {c.NAME for c in m.MESSAGES.values()}
    assert {v["error"] for v in load("invalid.json")} == set(m.DECODE_ERRORS)


def test_crc_check_value() -> None:
    assert crc16(b"123456789") == 0x29B1
    assert crc16(b"") == 0xFFFF


def test_size_limits() -> None:
    assert (m.HEADER_BYTES, m.MAX_PAYLOAD, m.MAX_FRAME, m.MAX_WIRE) == (3, 120, 125, 127)


def test_valid_vector_decodes_and_reencodes(valid_vector: dict) -> None:
    wire = bytes.fromhex(valid_vector["frame_hex"])
    frame = decode_frame(wire)
    assert valid_vector["message"] == frame.message.NAME
    assert frame.seq == valid_vector["seq"]
    assert as_json(frame.message) == valid_vector["fields"]
    assert encode_frame(frame.message, frame.seq) == wire
    # and from the JSON side: the fields alone encode to the same bytes
    built = from_json(m.BY_NAME[valid_vector["message"]], valid_vector["fields"])
    assert encode_frame(built, valid_vector["seq"]) == wire  # type: ignore[arg-type]


def test_valid_vector_through_reassembler(valid_vector: dict) -> None:
    wire = bytes.fromhex(valid_vector["frame_hex"])
    assert list(FrameReassembler().feed(wire)) == [decode_frame(wire)]
    rx = FrameReassembler()
    byte_by_byte = [x for i in range(len(wire)) for x in rx.feed(wire[i : i + 1])]
    assert byte_by_byte == [decode_frame(wire)]


def test_invalid_vector_fails_with_its_error(invalid_vector: dict) -> None:
    wire = bytes.fromhex(invalid_vector["frame_hex"])
    with pytest.raises(FrameError) as exc:
        decode_frame(wire)
    assert exc.value.kind == invalid_vector["error"]
    if wire.count(0) == 1 and wire.endswith(b"\x00"):
        (result,) = FrameReassembler().feed(wire)
        assert isinstance(result, FrameError)
        assert result.kind == invalid_vector["error"]


def test_every_single_byte_mutation_fails_or_changes(valid_vector: dict) -> None:
    """All 255 xor values at every byte: a data byte change must fail (the CRC covers it); a COBS
    code byte change must fail or decode to a different frame that re-encodes to itself."""
    wire = bytes.fromhex(valid_vector["frame_hex"])
    original = decode_frame(wire)
    codes = cobs_code_positions(wire)
    accepted = []
    for pos in range(len(wire)):
        for x in range(1, 256):
            mutated = bytearray(wire)
            mutated[pos] ^= x
            try:
                frame = decode_frame(bytes(mutated))
            except FrameError:
                continue
            accepted.append((pos, x))
            assert pos in codes, f"data byte {pos} ^ 0x{x:02x} accepted"
            assert frame != original
            assert encode_frame(frame.message, frame.seq) == bytes(mutated)
    assert accepted == []
