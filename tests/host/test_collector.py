"""The cycle collector on hand-made device frames: undefined values are counted protocol errors, a cycle keeps
its own samples (also those that leave after its CYCLE_RESULT) and not the previous cycle's."""

from __future__ import annotations

import queue
from dataclasses import dataclass, field

import pytest

from jamrig.campaign.control import RunControl
from jamrig.link.link import Received
from jamrig.link.stats import LinkStats
from jamrig.protocol import messages as m
from jamrig.protocol.frame import Frame
from jamrig.rigs.base import CycleInterrupted, RawCycle
from jamrig.rigs.collector import CycleCollector


@dataclass
class FakeLink:
    """What the collector uses of a Link: the queue of device-initiated frames, the counters, liveness."""

    received: queue.Queue = field(default_factory=queue.Queue)
    stats: LinkStats = field(default_factory=LinkStats)
    alive: bool = True
    error: str = ""

    def put(self, msg: m.Message) -> None:
        self.received.put(Received(Frame(0, msg), 0.0))


def sample(t_us: int, phase: int) -> m.Sample:
    return m.Sample(t_us=t_us, position_steps=0, vacuum_pa=0, load_counts=100, phase=phase, flags=0)


def samples(first: int, *items: m.Sample) -> m.Samples:
    return m.Samples(first_counter=first, dropped_total=0, samples=items)


def collect(link: FakeLink, cycle_id: int = 1) -> RawCycle:
    col = CycleCollector(link, RunControl(), silence_s=0.5)  # type: ignore[arg-type]
    return col.collect(cycle_id, RawCycle(), abort=lambda: None, status=lambda: m.Status())


def test_an_undefined_cycle_status_is_a_counted_protocol_error() -> None:
    link = FakeLink()
    link.put(m.PhaseEvent(cycle_id=1, phase=m.Phase.HOME, entered=1, t_us=1000))
    link.put(samples(0, sample(1500, m.Phase.HOME)))
    link.put(m.CycleResult(cycle_id=1, status=9, fault=0, peak_counts=0, peak_position_steps=0, t_us=2000))
    with pytest.raises(CycleInterrupted, match="protocol error"):
        collect(link)
    assert link.stats.protocol_errors == 1


def test_an_undefined_fault_code_is_named_by_its_number_and_counted() -> None:
    link = FakeLink()
    link.put(m.PhaseEvent(cycle_id=1, phase=m.Phase.HOME, entered=1, t_us=1000))
    link.put(m.CycleResult(cycle_id=1, status=m.CycleStatus.FAULTED, fault=200, peak_counts=0, peak_position_steps=0,
                           t_us=2000))
    with pytest.raises(CycleInterrupted) as exc:
        collect(link)
    assert exc.value.fault == "unknown_cycle_result_fault_200" and link.stats.protocol_errors == 1


def test_a_cycle_keeps_its_late_samples_and_not_the_previous_cycles_tail() -> None:
    link = FakeLink()
    # the previous cycle's last lift sample, stamped before this cycle's first PHASE_EVENT
    link.put(m.PhaseEvent(cycle_id=2, phase=m.Phase.HOME, entered=1, t_us=10_000))
    link.put(samples(0, sample(9_000, m.Phase.LIFT), sample(10_500, m.Phase.HOME)))
    link.put(samples(2, sample(11_000, m.Phase.LIFT)))
    link.put(m.CycleResult(cycle_id=2, status=m.CycleStatus.COMPLETE, fault=0, peak_counts=100, peak_position_steps=0,
                           t_us=12_000))
    # sampled during the lift, sent after the CYCLE_RESULT (events go first on the line), then an idle one
    link.put(samples(3, sample(11_800, m.Phase.LIFT), sample(12_500, m.Phase.IDLE)))
    raw = collect(link, cycle_id=2)
    assert [r[1] for r in raw.rows] == [10_500, 11_000, 11_800]
    assert [r[-2] for r in raw.rows] == [m.Phase.HOME, m.Phase.LIFT, m.Phase.LIFT]


def test_a_samples_frame_seen_twice_is_recorded_once_and_gaps_still_count() -> None:
    link = FakeLink()
    link.put(m.PhaseEvent(cycle_id=1, phase=m.Phase.HOME, entered=1, t_us=1000))
    first = samples(10, sample(1100, m.Phase.LIFT), sample(1200, m.Phase.LIFT))
    link.put(first)
    link.put(first)  # the same frame again (a replaying line, a duplicating adapter)
    link.put(samples(14, sample(1500, m.Phase.LIFT)))  # counters 12 and 13 lost
    link.put(m.CycleResult(cycle_id=1, status=m.CycleStatus.COMPLETE, fault=0, peak_counts=0, peak_position_steps=0,
                           t_us=2000))
    raw = collect(link)
    assert [r[0] for r in raw.rows] == [10, 11, 14]
    assert raw.samples_repeated == 2 and raw.samples_lost == 2
