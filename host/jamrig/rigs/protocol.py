"""ProtocolRig: the `Rig` interface over the jamrig serial protocol (the simulated rig, HIL, a real board).

It owns the link (with its keepalive thread), the typed commands (`jamrig.device.Device`) and the cycle's
stream: samples in counter order, gaps counted once, here.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

import serial

from jamrig.boards import diagnose
from jamrig.campaign.control import RunControl
from jamrig.device import Device, DeviceInfo
from jamrig.link import Link, LinkError, LinkTimeout, LinkTiming, NakError
from jamrig.link.faults import FaultSpec, FaultyPort
from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.protocol.explain import explain_fault
from jamrig.rigs.base import CycleInterrupted, RawCycle
from jamrig.rigs.collector import CycleCollector


class ProtocolRig:
    """A device reached at a pyserial URL. `close_backend` shuts down what serves the URL (a simulator)."""

    def __init__(self, name: str, url: str, baudrate: int = 115200, *, sim: Any = None,
                 close_backend: Callable[[], None] = lambda: None, link_faults: FaultSpec | None = None) -> None:
        self.name = name
        self.url = url
        self.baudrate = baudrate
        self.sim = sim
        self._close_backend = close_backend
        self._link_faults = link_faults
        try:
            self.link = self._open_link()
        except Exception:
            close_backend()
            raise
        self.device = Device(self.link)
        self.info: DeviceInfo | None = None

    def _open_link(self) -> Link:
        try:
            # a real port is held exclusively: two programs on one line garble each other's frames
            exclusive = self.name == "serial" and "://" not in self.url
            port: Any = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=0.02,
                                              **({"exclusive": True} if exclusive else {}))
        except serial.SerialException:
            if self.name == "serial":  # a missing port, one without rights, one another program holds
                raise LinkError(f"cannot open {self.url}: {diagnose(self.url, self.baudrate).sentence}") from None
            raise
        if self._link_faults is not None:
            port = FaultyPort(port, self._link_faults)
        return Link(port, baudrate=self.baudrate)

    # ------------------------------------------------------------------ identity and configuration

    def connect(self) -> DeviceInfo:
        """HELLO, with the keepalive already running: HELLO arms the device's watchdog. A board that does not
        answer is listened to for a few seconds to say why (wrong port, baud, firmware; busy; no rights)."""
        self.device.start_heartbeat()
        try:
            self.info = self.device.hello()
        except LinkTimeout as exc:
            if self.name != "serial":
                raise
            self.device.stop_heartbeat()
            self.link.close()
            found = diagnose(self.url, self.baudrate)
            if found.cause != "late":
                raise LinkError(f"no reply to HELLO on {self.url} at {self.baudrate} baud ({exc}); "
                                f"likely cause: {found.sentence}") from None
            self.link = self._open_link()  # it was still starting after the reset: once more
            self.device = Device(self.link)
            self.device.start_heartbeat()
            self.info = self.device.hello()
        return self.info

    def configure(self, config: m.DeviceConfig) -> m.DeviceConfig:
        if self.device.status().state == m.State.FAULTED:
            self.device.clear_fault()
        self.device.set_config(config)
        held = self.device.get_config()
        if held.heartbeat_timeout_ms != config.heartbeat_timeout_ms:
            raise LinkError(f"device reports a {held.heartbeat_timeout_ms} ms watchdog after being set to "
                            f"{config.heartbeat_timeout_ms} ms")
        self.link.set_timing(LinkTiming.for_watchdog(contract.physical(held, "heartbeat_timeout_ms")))
        return held

    # ------------------------------------------------------------------ cycles

    def run_cycle(self, params: m.CycleParams, control: RunControl, on_phase: Callable[[int], None] | None,
                  on_rows: Callable[[list], None] | None) -> RawCycle:
        collector = CycleCollector(self.link, control, on_phase=on_phase, on_rows=on_rows)
        raw = RawCycle()
        collector.drain()
        try:
            self._start_cycle(params)
            return collector.collect(params.cycle_id, raw, self.device.abort, self.device.status)
        except (CycleInterrupted, LinkError) as exc:
            if isinstance(exc, NakError):
                exc = CycleInterrupted("interrupted", self._refusal(exc))
            elif isinstance(exc, LinkError):
                exc = CycleInterrupted("interrupted", f"link lost: {exc}")
            self.device.safe_state()
            exc.raw = raw
            raise exc from None

    def _start_cycle(self, params: m.CycleParams, idle_timeout_s: float = 15.0) -> None:
        """RUN_CYCLE; a device still finishing something (NAK busy) gets time to become idle once."""
        try:
            self.device.run_cycle(params)
        except NakError as exc:
            if exc.code != m.NakCode.BUSY:
                raise
            st = self.device.wait_idle(idle_timeout_s)
            if st.state != m.State.IDLE:
                raise
            self.device.run_cycle(params)

    def _refusal(self, exc: NakError) -> str:
        """A refusal as the operator reads it: for a latched fault, which one, what it means and what to do."""
        if exc.code != m.NakCode.FAULTED:
            return f"{exc}: {contract.NAK_TEXT.get(exc.code, '')}"
        try:
            st = self.device.status()
        except LinkError:
            return f"{exc} (the fault could not be read: the link failed)"
        return f"{exc}: device fault {explain_fault(st.fault).sentence}"

    # ------------------------------------------------------------------ operator

    def status(self) -> m.Status:
        return self.device.status()

    def safe_state(self) -> None:
        self.device.safe_state()

    def clear_fault(self) -> None:
        self.device.clear_fault()
        self.device.vent()

    def link_counters(self) -> dict[str, int]:
        return self.link.stats.snapshot()

    @property
    def alive(self) -> bool:
        return self.link.alive

    def close(self) -> None:
        """Stops the keepalive, leaves the rig safe, says BYE, closes the link and what served it."""
        try:
            self.device.stop_heartbeat()
            if self.link.alive:
                self.device.safe_state()
                with contextlib.suppress(LinkError):
                    self.device.bye()
        finally:
            self.link.close()
            self._close_backend()
