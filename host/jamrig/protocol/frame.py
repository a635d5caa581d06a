"""Frame codec: header + payload + CRC-16/CCITT-FALSE, COBS-encoded, 0x00-delimited (SPEC.md)."""

from __future__ import annotations

import binascii
from collections.abc import Iterator
from typing import NamedTuple

from cobs import cobs

from jamrig.protocol import messages as m

DELIMITER = b"\x00"
# A named tuple's own __new__ is a Python function; a frame's decode builds its tuples with tuple's (half the cost)
_tuple_new = tuple.__new__
MAX_ENCODED = m.MAX_WIRE - 1  # COBS bytes before the delimiter
HEADER_BYTES = m.HEADER_BYTES


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor."""
    return binascii.crc_hqx(data, 0xFFFF)


class FrameError(ValueError):
    """A frame that must be discarded; `kind` is one of messages.DECODE_ERRORS."""

    def __init__(self, kind: str, detail: str = "") -> None:
        if kind not in m.DECODE_ERRORS:
            raise AssertionError(f"unknown decode error {kind!r}")
        super().__init__(f"{kind}: {detail or m.DECODE_ERRORS[kind]}")
        self.kind = kind


class Frame(NamedTuple):
    """A decoded frame: sequence number and message (a named tuple: the reader thread makes one per frame)."""

    seq: int
    message: m.Message


def encode_frame(message: m.Message, seq: int, version: int = m.PROTOCOL_VERSION) -> bytes:
    """The whole wire frame of a message, including the trailing 0x00."""
    payload = message.pack_payload()
    if len(payload) > m.MAX_PAYLOAD:
        raise ValueError(f"{message.NAME}: payload {len(payload)} > {m.MAX_PAYLOAD} bytes")
    raw = bytes((version, message.ID, seq & 0xFF)) + payload
    raw += crc16(raw).to_bytes(2, "little")
    return cobs.encode(raw) + DELIMITER


class RawFrame(NamedTuple):
    """A frame that passed COBS and CRC: its header fields, payload and CRC bytes, not yet a message."""

    version: int
    msg_id: int
    seq: int
    payload: bytes
    crc: bytes


def split_body(encoded: bytes) -> RawFrame:
    """COBS and CRC of the bytes between two delimiters (without the 0x00); raises FrameError."""
    if not encoded:
        raise FrameError("empty")
    if len(encoded) > MAX_ENCODED:
        raise FrameError("oversized", f"{len(encoded)} > {MAX_ENCODED} bytes")
    try:
        raw = cobs.decode(encoded)
    except cobs.DecodeError as exc:
        raise FrameError("bad_cobs", str(exc)) from None
    if len(raw) < m.HEADER_BYTES + m.CRC_BYTES:
        raise FrameError("truncated", f"{len(raw)} bytes")
    body, crc_bytes = raw[:-2], raw[-2:]
    crc = int.from_bytes(crc_bytes, "little")
    if crc16(body) != crc:
        raise FrameError("bad_crc", f"got 0x{crc:04X}, computed 0x{crc16(body):04X}")
    return _tuple_new(RawFrame, (body[0], body[1], body[2], body[HEADER_BYTES:], crc_bytes))


def decode_raw(raw: RawFrame) -> Frame:
    """The message of a frame that passed COBS and CRC: version, id and length checks; raises FrameError."""
    if raw.version != m.PROTOCOL_VERSION:
        raise FrameError("wrong_version", f"version {raw.version}, expected {m.PROTOCOL_VERSION}")
    cls = m.MESSAGES.get(raw.msg_id)
    if cls is None:
        raise FrameError("unknown_message", f"id 0x{raw.msg_id:02X}")
    try:
        message = cls.unpack_payload(raw.payload)
    except m.LengthError:
        raise FrameError("bad_length", f"{cls.NAME} with {len(raw.payload)} payload bytes") from None
    return _tuple_new(Frame, (raw.seq, message))


def decode_body(encoded: bytes) -> Frame:
    """Decodes the bytes between two delimiters (without the 0x00); raises FrameError."""
    return decode_raw(split_body(encoded))


def decode_frame(wire: bytes) -> Frame:
    """Decodes one whole wire frame, which must end in its single 0x00 delimiter."""
    if not wire.endswith(DELIMITER):
        raise FrameError("truncated", "no 0x00 delimiter at the end")
    body = wire[:-1]
    if DELIMITER in body:
        raise FrameError("bad_cobs", "0x00 inside the frame")
    return decode_body(body)


class FrameSplitter:
    """Splits an arbitrary byte stream at its 0x00 delimiters into frames that passed COBS and CRC.

    `feed` yields a RawFrame or a FrameError for every delimiter seen. A run longer than `max_encoded` bytes (the
    largest frame's; a device's receiver holds the longest command's) is discarded as it arrives (memory stays
    bounded) and reported as `oversized` when its delimiter comes.
    """

    def __init__(self, max_encoded: int = MAX_ENCODED) -> None:
        self._buf = bytearray()
        self._overflow = False
        self._max = max_encoded

    def feed(self, chunk: bytes) -> Iterator[RawFrame | FrameError]:
        *complete, rest = chunk.split(DELIMITER)
        for part in complete:
            if self._buf or self._overflow:  # the end of a run that began in an earlier chunk
                self._append(part)
                body, overflow = bytes(self._buf), self._overflow
                self._buf.clear()
                self._overflow = False
            else:
                body, overflow = part, len(part) > self._max
            if overflow:
                yield FrameError("oversized", "frame longer than the maximum")
                continue
            try:
                yield split_body(body)
            except FrameError as err:
                yield err
        self._append(rest)

    def _append(self, data: bytes) -> None:
        if self._overflow:
            return
        self._buf += data
        if len(self._buf) > self._max:
            self._buf.clear()
            self._overflow = True


class FrameReassembler:
    """Splits an arbitrary byte stream into decoded frames; resynchronises on the next 0x00.

    `feed` yields a Frame or a FrameError for every delimiter seen (FrameSplitter, then decode_raw).
    """

    def __init__(self) -> None:
        self._split = FrameSplitter()

    def feed(self, chunk: bytes) -> Iterator[Frame | FrameError]:
        for item in self._split.feed(chunk):
            if isinstance(item, RawFrame):
                try:
                    yield decode_raw(item)
                except FrameError as err:
                    yield err
            else:
                yield item
