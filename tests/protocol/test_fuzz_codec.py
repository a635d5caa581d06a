"""Hypothesis fuzzing of the Python codec: random and mutated frames, chunked streams, schema round trips."""

from __future__ import annotations

import dataclasses
import itertools

from cobs import cobs
from conftest import load
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jamrig.protocol import Frame, FrameError, FrameReassembler, decode_frame, encode_frame
from jamrig.protocol import messages as m
from jamrig.protocol.frame import crc16

VALID = [bytes.fromhex(v["frame_hex"]) for v in load("valid.json")]
INVALID = [bytes.fromhex(v["frame_hex"]) for v in load("invalid.json")]
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
RANGES = {"B": (0, 0xFF), "H": (0, 0xFFFF), "I": (0, 0xFFFFFFFF), "b": (-128, 127),
          "h": (-32768, 32767), "i": (-(2**31), 2**31 - 1)}


def check_decode(wire: bytes) -> Frame | None:
    """Decodes; only FrameError may escape, and an accepted frame must re-encode to `wire`."""
    try:
        frame = decode_frame(wire)
    except FrameError as err:
        assert err.kind in m.DECODE_ERRORS
        return None
    assert encode_frame(frame.message, frame.seq) == wire
    return frame


@FUZZ
@given(st.binary(max_size=300), st.booleans())
def test_random_bytes(data: bytes, delimit: bool) -> None:
    check_decode(data + b"\x00" if delimit else data)


@st.composite
def mutated_frames(draw: st.DrawFn) -> bytes:
    w = bytearray(draw(st.sampled_from(VALID)))
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["xor", "insert", "delete", "truncate"]))
        pos = draw(st.integers(0, len(w) - 1)) if w else 0
        if op == "xor" and w:
            w[pos] ^= draw(st.integers(1, 255))
        elif op == "insert":
            w.insert(pos, draw(st.integers(0, 255)))
        elif op == "delete" and w:
            del w[pos]
        elif op == "truncate":
            del w[pos:]
    return bytes(w)


@FUZZ
@given(mutated_frames())
def test_mutated_valid_frames(wire: bytes) -> None:
    check_decode(wire)


@FUZZ
@given(st.binary(min_size=3, max_size=m.HEADER_BYTES + m.MAX_PAYLOAD))
def test_random_body_with_correct_crc(body: bytes) -> None:
    """Past the CRC only version, id and payload length can reject a frame."""
    wire = cobs.encode(body + crc16(body).to_bytes(2, "little")) + b"\x00"
    try:
        frame = decode_frame(wire)
    except FrameError as err:
        assert err.kind in ("wrong_version", "unknown_message", "bad_length")
        assert err.kind != "wrong_version" or body[0] != m.PROTOCOL_VERSION
        return
    assert body[0] == m.PROTOCOL_VERSION
    assert encode_frame(frame.message, frame.seq) == wire


def outcome(x: Frame | FrameError) -> tuple:
    return ("error", x.kind) if isinstance(x, FrameError) else ("frame", x)


@FUZZ
@given(
    st.lists(st.one_of(st.sampled_from(VALID), st.sampled_from(INVALID), mutated_frames(), st.binary(max_size=200)),
             max_size=12),
    st.lists(st.integers(0, 4000), max_size=30),
)
def test_chunking_does_not_change_the_frames(pieces: list[bytes], cuts: list[int]) -> None:
    stream = b"".join(pieces)
    whole = [outcome(x) for x in FrameReassembler().feed(stream)]
    assert len(whole) == stream.count(0)
    rx = FrameReassembler()
    chunked: list[tuple] = []
    bounds = sorted({0, len(stream), *(c for c in cuts if c < len(stream))})
    for a, b in itertools.pairwise(bounds):
        chunked += [outcome(x) for x in rx.feed(stream[a:b])]
    assert chunked == whole
    for kind, value in whole:
        if kind == "frame":
            assert decode_frame(encode_frame(value.message, value.seq)) == value


def strategy_for(cls: type) -> st.SearchStrategy:
    """Every valid instance of a generated message or struct class, from its struct format."""
    codes = iter(cls._S.format.lstrip("<"))
    parts = {}
    for f in dataclasses.fields(cls):
        if f.type == "int":
            lo, hi = RANGES[next(codes)]
            parts[f.name] = st.integers(lo, hi)
        elif f.type == "str":
            parts[f.name] = st.text(st.characters(min_codepoint=0, max_codepoint=255), max_size=cls.MAX_ITEMS)
        elif f.type.startswith("Sequence["):
            item = getattr(m, f.type[len("Sequence[") :].rstrip("]"))
            parts[f.name] = st.lists(strategy_for(item), max_size=cls.MAX_ITEMS).map(tuple)
        else:
            sub = getattr(m, f.type)
            parts[f.name] = strategy_for(sub)
            for _ in range(len(sub._S.format) - 1):
                next(codes)
    return st.builds(cls, **parts)


ANY_MESSAGE = st.sampled_from(list(m.MESSAGES.values())).flatmap(strategy_for)


@settings(max_examples=500, deadline=None)
@given(ANY_MESSAGE, st.integers(0, 255))
def test_round_trip_of_every_message_type(msg: m.Message, seq: int) -> None:
    wire = encode_frame(msg, seq)
    assert len(wire) <= m.MAX_WIRE
    assert wire.count(0) == 1 and wire.endswith(b"\x00")
    frame = decode_frame(wire)
    assert frame.seq == seq
    assert frame.message == msg
    assert type(frame.message) is type(msg)
