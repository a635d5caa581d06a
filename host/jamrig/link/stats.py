"""Link counters: everything that can be lost or repeated is counted."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, fields


@dataclass
class LinkStats:
    """Counters of one link; `snapshot()` gives a consistent copy."""

    frames_ok: int = 0
    crc_errors: int = 0
    framing_errors: int = 0  # empty, bad COBS, oversized, truncated, bad length, unknown id
    version_errors: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    commands: int = 0
    heartbeats: int = 0  # keepalives sent (not answered, not counted as commands)
    retransmits: int = 0
    timeouts: int = 0
    duplicates: int = 0  # replies that matched no pending command (late or repeated)
    naks: int = 0
    samples: int = 0
    samples_lost: int = 0  # gaps in the device's sample counter (link loss + device drops)
    device_dropped: int = 0  # samples the device reported it had to discard
    events: int = 0
    events_lost: int = 0
    protocol_errors: int = 0  # a frame that decodes but carries a value the schema does not define
    rtt_s: float = 0.0
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def add(self, **counts: int) -> None:
        with self._lock:
            for key, value in counts.items():
                setattr(self, key, getattr(self, key) + value)

    def snapshot(self) -> dict[str, float]:
        with self._lock:
            return {f.name: getattr(self, f.name) for f in fields(self) if not f.name.startswith("_")}
