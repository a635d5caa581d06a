"""The simulated device's telemetry: sample schedule, the bounded ring of numbered samples, SAMPLES batching, drops.

As DEVICE.md's Telemetry and the firmware's core/telemetry: a sample every 1/rate s, at most
contract.DEVICE.sample_ring buffered (new samples dropped and counted when full), a SAMPLES frame of up to
samples_per_frame consecutive samples as soon as it is full or sample_flush_ms after its first sample.
"""

from __future__ import annotations

from collections import deque

from jamrig.protocol import contract
from jamrig.protocol import messages as m

D = contract.DEVICE


class SimTelemetry:
    """Schedule (`configure`, `due`), ring (`push`) and batching (`batch`)."""

    def __init__(self) -> None:
        self.ring: deque[tuple[int, m.Sample]] = deque()  # (counter, sample)
        self.counter = 0
        self.dropped = 0
        self.period_us = 0.0
        self.next_us = 0.0

    def configure(self, rate_hz: int, now_us: int) -> None:
        """Restart the schedule at rate_hz (0 stops sampling); the counter keeps running."""
        self.period_us = 1e6 / rate_hz if rate_hz > 0 else 0.0
        self.next_us = float(now_us) + self.period_us

    def due(self, now_us: int) -> bool:
        """True once per sample period (never a backlog of sample times)."""
        if not self.period_us or now_us < self.next_us:
            return False
        self.next_us += self.period_us
        if now_us >= self.next_us:
            self.next_us = now_us + self.period_us
        return True

    def push(self, sample: m.Sample) -> None:
        """Number the sample; keep it if the ring has room, else count it dropped."""
        if len(self.ring) < D.sample_ring:
            self.ring.append((self.counter, sample))
        else:
            self.dropped += 1
        self.counter = (self.counter + 1) & 0xFFFFFFFF

    def batch(self, now_us: int) -> m.Samples | None:
        """The next SAMPLES frame when one is ready (full, or its first sample old enough), else None."""
        ring = self.ring
        if not ring:
            return None
        first, oldest = ring[0]
        if len(ring) < D.samples_per_frame and (now_us - oldest.t_us) & 0xFFFFFFFF < D.sample_flush_ms * 1000:
            return None
        batch = [ring.popleft()[1]]
        expect = (first + 1) & 0xFFFFFFFF
        while ring and len(batch) < D.samples_per_frame and ring[0][0] == expect:  # consecutive counters only
            batch.append(ring.popleft()[1])
            expect = (expect + 1) & 0xFFFFFFFF
        return m.Samples(first_counter=first, dropped_total=self.dropped, samples=tuple(batch))
