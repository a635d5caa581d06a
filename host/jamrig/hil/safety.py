"""Safety timings of the firmware in simavr (emulated time): abort, heartbeat loss, over-vacuum to the safe state."""

from __future__ import annotations

import time
from dataclasses import dataclass

from jamrig.hil.device import TICK_CYCLES, HilDevice
from jamrig.link.probe import Probe
from jamrig.protocol import messages as m

CYCLES_PER_MS = TICK_CYCLES  # 16 MHz
ABORT_TARGET_MS = 1.0  # ABORT to vent valve open
OVER_VACUUM_TARGET_MS = 5.0
HEARTBEAT_MARGIN_MS = 5.0
RESTORE_TRIES = 5  # CLEAR_FAULT + SET_CONFIG rounds to put the watchdog back after the heartbeat test


@dataclass(frozen=True)
class Timing:
    name: str
    ms: float  # emulated milliseconds
    target_ms: float

    @property
    def met(self) -> bool:
        return self.ms <= self.target_ms


def _new_vent_edge(dev: HilDevice, known: int, timeout_s: float, probe: Probe) -> dict[str, int]:
    end = time.monotonic() + timeout_s
    while True:
        edges = dev.safety()["vent_edges"]
        fresh = [e for e in edges if e["cycle"] > known]
        if fresh:
            return fresh[0]
        if time.monotonic() > end:
            raise TimeoutError("no vent-open edge seen")
        probe.pump(0.02)


def _last_vent_cycle(dev: HilDevice) -> int:
    edges = dev.safety()["vent_edges"]
    return edges[-1]["cycle"] if edges else 0


def _hold_vacuum(probe: Probe, target_pa: int) -> None:
    probe.ack(m.SetVacuum(target_pa=target_pa))
    probe.wait_status(lambda st: not st.flags & m.Flag.VENT_OPEN and st.vacuum_pa > target_pa // 2, 20.0)


def abort_to_vent(dev: HilDevice, probe: Probe) -> Timing:
    """ABORT while a vacuum target holds the vent shut: from the frame's last byte to the vent opening."""
    _hold_vacuum(probe, 30000)
    known = _last_vent_cycle(dev)
    hb, probe.heartbeat_s = probe.heartbeat_s, None  # the ABORT must be the last frame before the edge
    try:
        probe.ack(m.Abort())
        edge = _new_vent_edge(dev, known, 10.0, probe)
    finally:
        probe.heartbeat_s = hb
    return Timing("abort command to vent valve open", (edge["cycle"] - edge["delim_cycle"]) / CYCLES_PER_MS,
                  ABORT_TARGET_MS)


def _restore_heartbeat(probe: Probe, timeout_ms: int, tries: int = RESTORE_TRIES) -> None:
    """Clear the heartbeat fault and put the previous watchdog timeout back. On a loaded machine the host's
    keepalive can stall past the short timeout again between CLEAR_FAULT and SET_CONFIG (the device then NAKs
    the SET_CONFIG as faulted): each try clears the new fault and sends the SET_CONFIG again."""
    for _ in range(tries):
        probe.ack(m.ClearFault())
        r = probe.request(m.SetConfig(config=probe.changed_config(heartbeat_timeout_ms=timeout_ms)))
        if isinstance(r, m.Ack) and r.command_id == m.SetConfig.ID:
            return
        if not (isinstance(r, m.Nak) and r.error == m.NakCode.FAULTED):
            raise AssertionError(f"SET_CONFIG: expected ACK, got {r}")
    raise AssertionError(f"the heartbeat watchdog tripped again on each of {tries} tries to restore it")


def heartbeat_to_safe(dev: HilDevice, probe: Probe, timeout_ms: int = 500) -> Timing:
    """Host silent while a vacuum target holds: from its last frame's last byte to the safe state.
    Leaves the device idle with its previous heartbeat timeout."""
    before = probe.config().heartbeat_timeout_ms
    probe.configure(heartbeat_timeout_ms=timeout_ms)
    probe.info()  # HELLO arms the watchdog
    _hold_vacuum(probe, 30000)
    known = max((e["cycle"] for e in dev.safety()["safe_entries"]), default=0)
    hb, probe.heartbeat_s = probe.heartbeat_s, None
    try:
        since = len(probe.got.events)
        probe.send(m.Heartbeat(), 0)
        probe.wait_event(lambda e: isinstance(e, m.Fault) and e.code == m.FaultCode.HEARTBEAT_LOST, 20.0, since)
    finally:
        probe.heartbeat_s = hb
    _restore_heartbeat(probe, before)
    entries = [e for e in dev.safety()["safe_entries"] if e["cycle"] > known]
    if not entries:
        raise AssertionError("heartbeat_lost reported but no safe-state entry seen on the pins")
    e = entries[0]
    return Timing(f"heartbeat loss ({timeout_ms} ms) to safe state", (e["cycle"] - e["delim_cycle"]) / CYCLES_PER_MS,
                  timeout_ms + HEARTBEAT_MARGIN_MS)


def over_vacuum_to_vent(dev: HilDevice, probe: Probe, trip_pa: int = 20000) -> Timing:
    """A target above the trip level: from the first sensor reading above the trip to the vent opening."""
    probe.ack(m.Vent())
    probe.wait_status(lambda st: st.vacuum_pa < trip_pa // 2, 20.0)  # a lower trip level must not trip at once
    probe.configure(max_vacuum_pa=trip_pa)
    known = _last_vent_cycle(dev)
    since = len(probe.got.events)
    probe.ack(m.SetVacuum(target_pa=trip_pa + 10000))
    probe.wait_event(lambda e: isinstance(e, m.Fault) and e.code == m.FaultCode.OVER_VACUUM, 20.0, since)
    edge = _new_vent_edge(dev, known, 10.0, probe)
    first = dev.first_above(trip_pa, edge["cycle"])
    if first is None:
        raise AssertionError("vent opened without a reading above the trip level")
    return Timing("over-vacuum to vent valve open", (edge["cycle"] - first) / CYCLES_PER_MS, OVER_VACUUM_TARGET_MS)
