"""Collects one cycle's telemetry and events from a jamrig-protocol link: samples in counter order with their gaps
counted, phase events, the result or the fault."""

from __future__ import annotations

import contextlib
import dataclasses
import queue
import time
from collections.abc import Callable

from jamrig.campaign.control import RunControl
from jamrig.link import Link, LinkError
from jamrig.link.link import Received
from jamrig.protocol import messages as m
from jamrig.protocol.explain import explain_fault
from jamrig.rigs.base import CycleInterrupted, RawCycle
from jamrig.samples import row_of

TAIL_S = 0.5  # how long the samples still in flight after a CYCLE_RESULT are waited for
IDLE = int(m.Phase.IDLE)


def _after(t_us: int, ref_us: int) -> bool:
    """t_us later than ref_us on the wrapping device clock."""
    return 0 < ((t_us - ref_us) & 0xFFFFFFFF) < 0x80000000


def event_dict(msg: m.Message, t0_us: int | None) -> dict:
    d: dict = {"kind": msg.NAME}
    for f in dataclasses.fields(msg):
        d[f.name] = getattr(msg, f.name)
    t_us = d.get("t_us")
    if t_us is not None and t0_us is not None:
        d["t_s"] = ((t_us - t0_us) & 0xFFFFFFFF) * 1e-6
    for key, enum in (("phase", m.Phase), ("fault", m.FaultCode), ("code", m.FaultCode), ("status", m.CycleStatus)):
        if key in d and isinstance(d[key], int):
            with contextlib.suppress(ValueError):
                d[key + "_name"] = enum(d[key]).name.lower()
    return d


def _fault_reason(fault: str, raw: RawCycle) -> str:
    """The fault as the operator reads it, with the values of the FAULT event when it arrived."""
    ev = next((e for e in reversed(raw.events) if e.get("kind") == "FAULT" and e.get("code_name") == fault), {})
    return "device fault " + explain_fault(fault, ev.get("value_a"), ev.get("value_b")).sentence


class CycleCollector:
    """Drains the link's queue for one cycle: samples, phase events, result or fault."""

    def __init__(self, link: Link, control: RunControl, *, silence_s: float = 3.0,
                 on_phase: Callable[[int], None] | None = None,
                 on_rows: Callable[[list], None] | None = None) -> None:
        self.link = link
        self.control = control
        self.silence_s = silence_s
        self.on_phase = on_phase
        self.on_rows = on_rows

    def drain(self) -> None:
        """Discards what arrived between cycles (idle telemetry)."""
        while True:
            try:
                self.link.received.get_nowait()
            except queue.Empty:
                return

    def collect(self, cycle_id: int, raw: RawCycle, abort: Callable[[], None],
                status: Callable[[], m.Status]) -> RawCycle:
        """Blocks until the cycle ends; raises CycleInterrupted unless it completed.

        Events are not retransmitted, so a CYCLE_RESULT lost on the line is not waited for: when
        the telemetry shows the device back in phase 0, STATUS says how the cycle ended.
        """
        last_rx = time.monotonic()
        abort_sent_s: float | None = None
        while True:
            if self.control.abort_requested.is_set() and abort_sent_s is None:
                abort_sent_s = time.monotonic()
                try:
                    abort()
                except LinkError as exc:
                    raise CycleInterrupted("aborted", f"abort requested; link failed: {exc}", "aborted") from exc
            if abort_sent_s is not None and time.monotonic() - abort_sent_s > 2.0:
                raise CycleInterrupted("aborted", "abort requested (no CYCLE_RESULT after ABORT)", "aborted")
            try:
                item = self.link.received.get(timeout=0.05)
            except queue.Empty:
                if not self.link.alive:
                    raise CycleInterrupted("interrupted", f"link lost: {self.link.error}") from None
                if time.monotonic() - last_rx > self.silence_s:
                    reason = f"link lost: device silent for {self.silence_s:g} s"
                    raise CycleInterrupted("interrupted", reason) from None
                continue
            last_rx = time.monotonic()
            self._handle(item, cycle_id, raw)
            if raw.result is None and raw.idle_after >= 3:
                try:
                    st = status()
                except LinkError as exc:
                    raise CycleInterrupted("interrupted", f"link lost: {exc}") from exc
                if st.state in (m.State.CYCLE, m.State.BUSY):  # not over after all: keep collecting
                    raw.idle_after = 0
                    continue
                raw.result_lost = True
                raw.events.append({"kind": "cycle_result_lost", "state": int(st.state)})
                if st.state == m.State.FAULTED:
                    fault = self._code_name(m.FaultCode, st.fault, "STATUS.fault")
                    raise CycleInterrupted("faulted", _fault_reason(fault, raw), fault)
                if abort_sent_s is not None:
                    raise CycleInterrupted("aborted", "cycle aborted", "aborted")
                return raw
            if raw.result is not None:
                try:
                    status = m.CycleStatus(raw.result.status)
                except ValueError:
                    self.link.stats.add(protocol_errors=1)
                    raise CycleInterrupted("interrupted", f"protocol error: CYCLE_RESULT status {raw.result.status} "
                                           "is not a cycle status of this schema") from None
                if status == m.CycleStatus.COMPLETE:
                    self._tail(raw)
                    return raw
                fault = self._code_name(m.FaultCode, raw.result.fault, "CYCLE_RESULT.fault")
                if status == m.CycleStatus.ABORTED:
                    raise CycleInterrupted("aborted", "cycle aborted", fault)
                raise CycleInterrupted("faulted", _fault_reason(fault, raw), fault)

    def _code_name(self, enum: type, value: int, where: str) -> str:
        """The enum name of a device value; an undefined one is a counted protocol error, named by its number."""
        try:
            return str(enum(value).name.lower())
        except ValueError:
            self.link.stats.add(protocol_errors=1)
            return f"unknown_{where.lower().replace('.', '_')}_{value}"

    def _tail(self, raw: RawCycle) -> None:
        """The samples taken before CYCLE_RESULT that leave after it (events go first on the line): collected
        until a sample stamped after the result arrives, or TAIL_S passes."""
        assert raw.result is not None
        end_us = raw.result.t_us
        deadline = time.monotonic() + TAIL_S
        while raw.last_t_us is None or not _after(raw.last_t_us, end_us):
            try:
                item = self.link.received.get(timeout=max(deadline - time.monotonic(), 0.0))
            except queue.Empty:
                return
            if not isinstance(item.frame.message, m.Samples):
                self.link.received.put(item)  # not the cycle's: leave it for the next one
                return
            self._handle(item, raw.result.cycle_id, raw)

    def _handle(self, item: Received, cycle_id: int, raw: RawCycle) -> None:
        msg = item.frame.message
        if isinstance(msg, m.Samples):
            rows = []
            t0_us = raw.t0_us
            end_us = raw.result.t_us if raw.result is not None else None
            last_counter = raw.last_counter
            for i, s in enumerate(msg.samples):
                t_us = s.t_us
                if t0_us is not None and not _after(t_us, t0_us - 1):
                    continue  # taken before this cycle's first PHASE_EVENT: the previous cycle's tail
                if end_us is not None and _after(t_us, end_us):
                    continue  # after the CYCLE_RESULT: idle
                if s.phase == IDLE:
                    if raw.rows or rows:
                        raw.idle_after += 1
                    continue
                if t0_us is None:  # PHASE_EVENT(home) lost on the line
                    t0_us = raw.t0_us = t_us
                if s.phase != raw.last_phase:
                    raw.last_phase = s.phase
                    if self.on_phase is not None:
                        self.on_phase(s.phase)
                counter = (msg.first_counter + i) & 0xFFFFFFFF
                if last_counter is not None:
                    if not _after(counter, last_counter):
                        raw.samples_repeated += 1  # a frame seen twice: its samples are recorded once
                        continue
                    raw.samples_lost += (counter - last_counter - 1) & 0xFFFFFFFF
                last_counter = counter
                rows.append(row_of(counter, s))
            if msg.samples:
                raw.last_t_us = msg.samples[-1].t_us
            raw.last_counter = last_counter
            raw.rows.extend(rows)
            if rows and self.on_rows is not None:
                self.on_rows(rows)
            return
        if isinstance(msg, m.PhaseEvent):
            if msg.cycle_id != cycle_id:
                return
            if msg.phase == m.Phase.HOME and msg.entered and raw.t0_us is None:
                raw.t0_us = msg.t_us
        elif isinstance(msg, m.CycleResult):
            if msg.cycle_id != cycle_id:
                return
            raw.result = msg
        elif isinstance(msg, m.Fault):
            raw.fault = msg
        raw.events.append(event_dict(msg, raw.t0_us))
