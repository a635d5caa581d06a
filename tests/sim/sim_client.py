"""Minimal protocol client for the sim tests: frame.py + pyserial on the SimDevice's pty."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import serial

from jamrig.protocol import messages as m
from jamrig.protocol.frame import Frame, FrameError, FrameReassembler, encode_frame


@dataclass
class Received:
    """Everything the client has seen, in arrival order per kind."""

    replies: list[Frame] = field(default_factory=list)
    events: list[Frame] = field(default_factory=list)
    samples: list[m.Samples] = field(default_factory=list)
    errors: list[FrameError] = field(default_factory=list)


class Client:
    """Sends commands with increasing sequence numbers, collects replies, events and samples."""

    def __init__(self, port: str, heartbeat_s: float | None = 0.3) -> None:
        self.ser = serial.serial_for_url(port, baudrate=115200, timeout=0.01)
        self.reasm = FrameReassembler()
        self.seq = 0
        self.got = Received()
        self.heartbeat_s = heartbeat_s
        self._last_sent = time.monotonic()

    def close(self) -> None:
        self.ser.close()

    # ---------------------------------------------------------------------------------------
    def poll(self, wait_s: float = 0.01) -> None:
        """Read what is there (waiting up to wait_s for the first bytes) and sort it."""
        if self.heartbeat_s is not None and time.monotonic() - self._last_sent > self.heartbeat_s:
            self.send(m.Heartbeat())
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

    def send_raw(self, wire: bytes) -> None:
        self.ser.write(wire)
        self._last_sent = time.monotonic()

    def send(self, msg: m.Message, seq: int | None = None) -> int:
        if seq is None:
            self.seq = (self.seq + 1) & 0xFF
            seq = self.seq
        self.send_raw(encode_frame(msg, seq))
        return seq

    def reply_to(self, seq: int, timeout_s: float = 5.0, since: int = 0) -> m.Message:
        """The first reply with this sequence number among replies[since:]."""
        end = time.monotonic() + timeout_s
        while True:
            for fr in self.got.replies[since:]:
                if fr.seq == seq and not (isinstance(fr.message, m.Ack) and fr.message.command_id == m.Heartbeat.ID
                                          and seq != self.seq):
                    return fr.message
            if time.monotonic() > end:
                raise TimeoutError(f"no reply to seq {seq}")
            self.poll(0.02)

    def request(self, msg: m.Message, timeout_s: float = 5.0) -> m.Message:
        since = len(self.got.replies)
        seq = self.send(msg)
        end = time.monotonic() + timeout_s
        while True:
            for fr in self.got.replies[since:]:
                if fr.seq == seq:
                    return fr.message
            if time.monotonic() > end:
                raise TimeoutError(f"no reply to {msg.NAME} seq {seq}")
            self.poll(0.02)

    def wait_event(self, pred: Callable[[m.Message], bool], timeout_s: float = 30.0, since: int = 0) -> m.Message:
        end = time.monotonic() + timeout_s
        while True:
            for fr in self.got.events[since:]:
                if pred(fr.message):
                    return fr.message
            if time.monotonic() > end:
                raise TimeoutError("event not seen")
            self.poll(0.02)

    def status(self) -> m.Status:
        st = self.request(m.GetStatus())
        assert isinstance(st, m.Status)
        return st

    def configure(self, **changes: int) -> m.DeviceConfig:
        cfg = self.request(m.GetConfig())
        assert isinstance(cfg, m.Config)
        new = m.DeviceConfig(**{**{k: getattr(cfg.config, k) for k in m.DeviceConfig.LIMITS}, **changes})
        ack = self.request(m.SetConfig(config=new))
        assert isinstance(ack, m.Ack), ack
        return new


def cycle_params(**changes: int) -> m.CycleParams:
    """A short realistic cycle (the smoke campaign's shape)."""
    base = dict(target_vacuum_pa=40000, down_speed_um_s=5000, lift_speed_um_s=1000, contact_depth_um=35000,
                lift_travel_um=35000, settle_ms=2000, conditioning_pa=40000, conditioning_pulses=2, reapply_count=2,
                cycle_id=1)
    base.update(changes)
    return m.CycleParams(**base)
