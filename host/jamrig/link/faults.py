"""Fault injection for links: bit flips, dropped and duplicated bytes, stalls and disconnects.

Use `FaultyPort(inner, FaultSpec(...))` around any port object, or the pyserial URL
`faulty://INNER_URL?ber=1e-3&drop=0&dup=0&stall=0&stall_s=0.05&disconnect_after=0&seed=1`
once `jamrig.link.faults.register()` has run (INNER_URL is any pyserial URL or a device path).
"""

from __future__ import annotations

import random
import threading
import time
import urllib.parse
from dataclasses import dataclass, fields
from typing import Any

import serial


@dataclass(frozen=True)
class FaultSpec:
    """Fault rates, applied independently to each byte in both directions."""

    ber: float = 0.0  # probability that a byte gets one random bit flipped
    drop: float = 0.0  # probability that a byte is dropped
    dup: float = 0.0  # probability that a byte is sent twice
    stall: float = 0.0  # probability per write/read chunk of a stall of stall_s
    stall_s: float = 0.05
    disconnect_after: int = 0  # close the link after this many bytes in total (0: never)
    seed: int = 1
    directions: str = "both"  # "both", "to_device", "to_host"

    @classmethod
    def from_query(cls, query: str) -> FaultSpec:
        values: dict[str, Any] = {}
        known = {f.name: f.type for f in fields(cls)}
        for key, vals in urllib.parse.parse_qs(query).items():
            if key not in known:
                raise ValueError(f"faulty://: unknown option {key!r}; known: {', '.join(known)}")
            raw = vals[-1]
            values[key] = raw if key == "directions" else (int(raw) if known[key] == "int" else float(raw))
        return cls(**values)


@dataclass
class FaultCounts:
    """What the injector did (for tests and benchmarks)."""

    flipped: int = 0
    dropped: int = 0
    duplicated: int = 0
    stalls: int = 0
    bytes_total: int = 0


class FaultyPort:
    """Wraps a port and corrupts the bytes passing through it."""

    def __init__(self, inner: Any, spec: FaultSpec) -> None:
        self.inner = inner
        self.spec = spec
        self.counts = FaultCounts()
        self._rng = random.Random(spec.seed)
        self._lock = threading.Lock()
        self._disconnected = False

    def _mangle(self, data: bytes) -> bytes:
        s = self.spec
        with self._lock:
            rng = self._rng
            if s.stall and rng.random() < s.stall:
                self.counts.stalls += 1
                time.sleep(s.stall_s)
            self.counts.bytes_total += len(data)
            if not (s.ber or s.drop or s.dup):
                return data
            out = bytearray()
            for b in data:
                if s.drop and rng.random() < s.drop:
                    self.counts.dropped += 1
                    continue
                if s.ber and rng.random() < s.ber:
                    b ^= 1 << rng.randrange(8)
                    self.counts.flipped += 1
                out.append(b)
                if s.dup and rng.random() < s.dup:
                    out.append(b)
                    self.counts.duplicated += 1
            return bytes(out)

    def _check_disconnect(self) -> None:
        limit = self.spec.disconnect_after
        if self._disconnected or (limit and self.counts.bytes_total >= limit):
            self._disconnected = True
            raise serial.SerialException("faulty://: injected disconnect")

    def write(self, data: bytes) -> int:
        self._check_disconnect()
        if self.spec.directions in ("both", "to_device"):
            data = self._mangle(data)
        self.inner.write(data)
        return len(data)

    def read(self, size: int = 1) -> bytes:
        self._check_disconnect()
        data = self.inner.read(size)
        if data and self.spec.directions in ("both", "to_host"):
            data = self._mangle(data)
        return data

    @property
    def in_waiting(self) -> int:
        return int(self.inner.in_waiting)

    def close(self) -> None:
        self.inner.close()


class Serial(serial.SerialBase):  # pyserial URL handler for faulty://
    """pyserial handler: `serial.serial_for_url("faulty://INNER?ber=...")`."""

    def open(self) -> None:
        if self._port is None:
            raise serial.SerialException("faulty://: no inner port given")
        parsed = urllib.parse.urlsplit(self._port)
        inner_url = urllib.parse.unquote(parsed.netloc + parsed.path)
        self._faulty = FaultyPort(
            serial.serial_for_url(inner_url, baudrate=self._baudrate, timeout=self._timeout),
            FaultSpec.from_query(parsed.query),
        )
        self.is_open = True

    def close(self) -> None:
        if self.is_open:
            self._faulty.close()
            self.is_open = False

    def read(self, size: int = 1) -> bytes:
        return self._faulty.read(size)

    def write(self, data: bytes) -> int:  # type: ignore[override]
        return self._faulty.write(bytes(data))

    @property
    def in_waiting(self) -> int:
        return self._faulty.in_waiting

    def _reconfigure_port(self) -> None:
        """Nothing to configure: the inner port carries the settings."""

    def reset_input_buffer(self) -> None:
        self._faulty.inner.reset_input_buffer()

    def reset_output_buffer(self) -> None:
        self._faulty.inner.reset_output_buffer()


def register() -> None:
    """Makes `faulty://` known to `serial.serial_for_url`."""
    import sys

    if "jamrig.link" not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append("jamrig.link")
    sys.modules.setdefault("jamrig.link.protocol_faulty", sys.modules[__name__])
