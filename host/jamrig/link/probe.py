"""Probe: a raw protocol client (own sequence numbers, raw frames) for conformance, device and timing tests."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import serial
from cobs import cobs

from jamrig.link.link import DEFAULT_TIMING
from jamrig.protocol import messages as m
from jamrig.protocol.frame import Frame, FrameError, FrameReassembler, crc16, encode_frame

SAFE_FLAGS = m.Flag.VENT_OPEN
UNSAFE_FLAGS = m.Flag.PUMP_ON | m.Flag.VALVE_OPEN | m.Flag.MOVING | m.Flag.MOTOR_ENABLED


def raw_frame(msg_id: int, seq: int, payload: bytes, version: int = m.PROTOCOL_VERSION) -> bytes:
    """A wire frame with any id, payload and version (valid CRC and COBS)."""
    body = bytes((version, msg_id, seq & 0xFF)) + payload
    return cobs.encode(body + crc16(body).to_bytes(2, "little")) + b"\x00"


def is_safe(flags: int) -> bool:
    """DEVICE.md safe state as STATUS/Sample flags show it: vent open, pump off, valve closed, not moving,
    motor driver disabled."""
    return bool(flags & SAFE_FLAGS) and not flags & UNSAFE_FLAGS


@dataclass
class Received:
    """Everything the probe has seen, in arrival order per kind."""

    replies: list[Frame] = field(default_factory=list)
    events: list[Frame] = field(default_factory=list)
    samples: list[m.Samples] = field(default_factory=list)
    errors: list[FrameError] = field(default_factory=list)


class Probe:
    """Sends commands with increasing sequence numbers; collects replies, events and samples.

    heartbeat_s: a HEARTBEAT is sent whenever nothing was sent for that long (None: never); by default the
    link's own keepalive.
    """

    def __init__(self, port: str, heartbeat_s: float | None = DEFAULT_TIMING.keepalive_s,
                 baudrate: int = 115200) -> None:
        self.ser = serial.serial_for_url(port, baudrate=baudrate, timeout=0.01)
        self.reasm = FrameReassembler()
        self.seq = 0
        self.got = Received()
        self.heartbeat_s = heartbeat_s
        self._last_sent = time.monotonic()

    def close(self) -> None:
        self.ser.close()

    # ---------------------------------------------------------------------------------------
    def poll(self, wait_s: float = 0.01) -> None:
        """Reads what is there (waiting up to wait_s for the first bytes) and sorts it."""
        if self.heartbeat_s is not None and time.monotonic() - self._last_sent > self.heartbeat_s:
            self.send(m.Heartbeat(), 0)  # seq 0: keepalives are outside the command numbering
        self.ser.timeout = wait_s
        data = self.ser.read(max(1, self.ser.in_waiting))
        while data:
            for item in self.reasm.feed(data):
                if isinstance(item, FrameError):
                    self.got.errors.append(item)
                elif isinstance(item.message, m.Samples):
                    self.got.samples.append(item.message)
                elif item.message.KIND == "event":
                    self.got.events.append(item)
                else:
                    self.got.replies.append(item)
            n = self.ser.in_waiting
            data = self.ser.read(n) if n else b""

    def pump(self, seconds: float) -> None:
        """Keeps reading (and heartbeating) for this long."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.poll(0.02)

    def send_raw(self, wire: bytes) -> None:
        self.ser.write(wire)
        self.ser.flush()
        self._last_sent = time.monotonic()

    def send(self, msg: m.Message, seq: int | None = None) -> int:
        if seq is None:
            self.seq = (self.seq + 1) & 0xFF
            seq = self.seq
        self.send_raw(encode_frame(msg, seq))
        return seq

    def next_seq(self) -> int:
        self.seq = (self.seq + 1) & 0xFF
        return self.seq

    def replies_to(self, seq: int, since: int = 0) -> list[Frame]:
        return [fr for fr in self.got.replies[since:] if fr.seq == seq]

    def reply_to(self, seq: int, timeout_s: float = 10.0, since: int = 0) -> m.Message:
        """The first reply with this sequence number among replies[since:]."""
        end = time.monotonic() + timeout_s
        while True:
            for fr in self.got.replies[since:]:
                if fr.seq == seq:
                    return fr.message
            if time.monotonic() > end:
                raise TimeoutError(f"no reply to seq {seq}")
            self.poll(0.02)

    def request(self, msg: m.Message, timeout_s: float = 10.0) -> m.Message:
        since = len(self.got.replies)
        seq = self.send(msg)
        return self.reply_to(seq, timeout_s, since)

    def ack(self, msg: m.Message, timeout_s: float = 10.0) -> None:
        r = self.request(msg, timeout_s)
        if not (isinstance(r, m.Ack) and r.command_id == msg.ID):
            raise AssertionError(f"{msg.NAME}: expected ACK, got {r}")

    def wait_event(self, pred: Callable[[m.Message], bool], timeout_s: float = 30.0, since: int = 0) -> m.Message:
        end = time.monotonic() + timeout_s
        while True:
            for fr in self.got.events[since:]:
                if pred(fr.message):
                    return fr.message
            if time.monotonic() > end:
                seen = [fr.message for fr in self.got.events[since:]]
                raise TimeoutError(f"event not seen within {timeout_s:g} s; events since: {seen[-8:]}")
            self.poll(0.02)

    def wait_status(self, pred: Callable[[m.Status], bool], timeout_s: float = 30.0) -> m.Status:
        end = time.monotonic() + timeout_s
        while True:
            st = self.status()
            if pred(st):
                return st
            if time.monotonic() > end:
                raise TimeoutError(f"status condition not met within {timeout_s:g} s; last {st}")
            self.pump(0.05)

    def status(self) -> m.Status:
        st = self.request(m.GetStatus())
        assert isinstance(st, m.Status), st
        return st

    def info(self) -> m.Info:
        info = self.request(m.Hello(schema_hash=m.SCHEMA_HASH))
        assert isinstance(info, m.Info), info
        return info

    def config(self) -> m.DeviceConfig:
        cfg = self.request(m.GetConfig())
        assert isinstance(cfg, m.Config), cfg
        return cfg.config

    def changed_config(self, **changes: int) -> m.DeviceConfig:
        """GET_CONFIG with some fields changed (nothing sent but the GET_CONFIG)."""
        return replace(self.config(), **changes)

    def configure(self, **changes: int) -> m.DeviceConfig:
        """GET_CONFIG, change some fields, SET_CONFIG (must be ACKed)."""
        new = self.changed_config(**changes)
        self.ack(m.SetConfig(config=new))
        return new
