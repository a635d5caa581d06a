"""A byte-level man in the middle between the host and a device's pty, independent of jamrig.link.faults.

The host opens `Mitm.port` (a pty of its own); a thread copies bytes between it and the device's pty and, per
byte and per direction with probability `ber`, flips one of its bits, drops it or sends it twice. During an
outage every byte in both directions is dropped. It also decodes the clean device-to-host stream (before any
corruption) to know which sample counters the device really sent.
"""

from __future__ import annotations

import contextlib
import os
import random
import select
import threading
import time
import tty
from dataclasses import dataclass, field

from jamrig.protocol import messages as m
from jamrig.protocol.frame import Frame, FrameReassembler


@dataclass
class Damage:
    """What was done to the bytes, per direction."""

    flipped: int = 0
    dropped: int = 0
    duplicated: int = 0
    outage_bytes: int = 0
    bytes: int = 0


@dataclass
class Outage:
    start_s: float
    duration_s: float


@dataclass
class MitmSpec:
    ber: float = 0.0
    directions: tuple[str, ...] = ("to_device", "to_host")
    outages: list[Outage] = field(default_factory=list)
    seed: int = 0


def _raw_fd(path: str) -> int:
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(fd)
    return fd


class Mitm:
    """host <-> [our pty] <-> thread (corrupts) <-> [the device's pty]."""

    def __init__(self, device_port: str, spec: MitmSpec) -> None:
        self.spec = spec
        self.rng = random.Random(spec.seed)
        self.dev_fd = _raw_fd(device_port)
        self.master, slave = os.openpty()
        tty.setraw(slave)
        tty.setraw(self.master)
        self.port = os.ttyname(slave)
        self._slave = slave  # kept open so the master never reads EIO between host opens
        os.set_blocking(self.master, False)
        self.damage = {"to_device": Damage(), "to_host": Damage()}
        self.sent_counters: list[int] = []  # every sample counter the device put on its line
        self._clean = FrameReassembler()
        self._stop = threading.Event()
        self._t0 = 0.0
        self._thread = threading.Thread(target=self._run, name="mitm", daemon=True)

    def start(self) -> str:
        self._t0 = time.monotonic()
        self._thread.start()
        return self.port

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        for fd in (self.dev_fd, self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def _in_outage(self) -> bool:
        t = time.monotonic() - self._t0
        return any(o.start_s <= t < o.start_s + o.duration_s for o in self.spec.outages)

    def _corrupt(self, data: bytes, direction: str) -> bytes:
        d = self.damage[direction]
        d.bytes += len(data)
        if self._in_outage():
            d.outage_bytes += len(data)
            return b""
        if direction not in self.spec.directions or self.spec.ber <= 0:
            return data
        out = bytearray()
        for b in data:
            if self.rng.random() >= self.spec.ber:
                out.append(b)
                continue
            kind = self.rng.randrange(3)
            if kind == 0:
                out.append(b ^ (1 << self.rng.randrange(8)))
                d.flipped += 1
            elif kind == 1:
                d.dropped += 1
            else:
                out += bytes((b, b))
                d.duplicated += 1
        return bytes(out)

    def _note_clean(self, data: bytes) -> None:
        for item in self._clean.feed(data):
            if isinstance(item, Frame) and isinstance(item.message, m.Samples):
                first = item.message.first_counter
                self.sent_counters.extend((first + i) & 0xFFFFFFFF for i in range(len(item.message.samples)))

    def _run(self) -> None:
        pending = {self.master: bytearray(), self.dev_fd: bytearray()}  # bytes waiting to be written to fd
        while not self._stop.is_set():
            wants = [fd for fd, buf in pending.items() if buf]
            try:
                readable, writable, _ = select.select([self.master, self.dev_fd], wants, [], 0.02)
            except (OSError, ValueError):
                return
            for fd in readable:
                try:
                    data = os.read(fd, 4096)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:  # the host closed its end (EIO): wait for it to open again
                    time.sleep(0.01)
                    continue
                if fd == self.dev_fd:
                    self._note_clean(data)
                    pending[self.master] += self._corrupt(data, "to_host")
                else:
                    pending[self.dev_fd] += self._corrupt(data, "to_device")
            for fd in writable:
                buf = pending[fd]
                try:
                    n = os.write(fd, bytes(buf[:4096]))
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:
                    buf.clear()  # nobody reads that end: like a cable pulled, the bytes are gone
                    continue
                del buf[:n]
