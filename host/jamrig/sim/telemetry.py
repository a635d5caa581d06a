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
SAMPLES_PER_FRAME = D.samples_per_frame
FLUSH_US = D.sample_flush_ms * 1000


class SimTelemetry:
    """Schedule (`configure`, `due`), ring (`push`) and batching (`ready`, `batch`).

    The control loop asks `due` and `ready` every tick, so each is a comparison or two.
    """

    def __init__(self) -> None:
        self.ring: deque[tuple[int, m.Sample, int]] = deque()  # (counter, sample, virtual time in us)
        self.counter = 0
        self.dropped = 0
        self.period_us = 0.0
        self.next_us = float("inf")  # the next sample's time (never while sampling is off)

    def configure(self, rate_hz: int, now_us: int) -> None:
        """Restart the schedule at rate_hz (0 stops sampling); the counter keeps running."""
        self.period_us = 1e6 / rate_hz if rate_hz > 0 else 0.0
        self.next_us = float(now_us) + self.period_us if rate_hz > 0 else float("inf")

    def due(self, now_us: int) -> bool:
        """True once per sample period (never a backlog of sample times)."""
        if now_us < self.next_us:
            return False
        self.next_us += self.period_us
        if now_us >= self.next_us:
            self.next_us = now_us + self.period_us
        return True

    def push(self, sample: m.Sample, now_us: int) -> None:
        """Number the sample taken at now_us; keep it if the ring has room, else count it dropped."""
        if len(self.ring) < D.sample_ring:
            self.ring.append((self.counter, sample, now_us))
        else:
            self.dropped += 1
        self.counter = (self.counter + 1) & 0xFFFFFFFF

    def ready(self, now_us: int) -> bool:
        """A SAMPLES frame can leave: the ring holds a full one, or its oldest sample is old enough."""
        n = len(self.ring)
        return n >= SAMPLES_PER_FRAME or (n > 0 and now_us - self.ring[0][2] >= FLUSH_US)

    def batch(self, now_us: int) -> m.Samples:
        """The next SAMPLES frame, once `ready(now_us)`."""
        ring = self.ring
        first = ring[0][0]
        batch = [ring.popleft()[1]]
        expect = (first + 1) & 0xFFFFFFFF
        while ring and len(batch) < SAMPLES_PER_FRAME and ring[0][0] == expect:  # consecutive counters only
            batch.append(ring.popleft()[1])
            expect = (expect + 1) & 0xFFFFFFFF
        return m.Samples(first_counter=first, dropped_total=self.dropped, samples=tuple(batch))
