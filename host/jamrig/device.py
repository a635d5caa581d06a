"""Device: typed commands on top of a Link (handshake, config, motion, vacuum, cycle, heartbeat)."""

from __future__ import annotations

import contextlib
import threading
import time
from dataclasses import dataclass

from jamrig.link import HandshakeError, Link, LinkError
from jamrig.protocol import contract
from jamrig.protocol import messages as m


@dataclass(frozen=True)
class DeviceInfo:
    """What the handshake told us about the device."""

    protocol_version: int
    schema_hash: int
    firmware_version: str
    device_kind: str
    build_flags: int
    max_vacuum_kpa: float
    travel_mm: float
    max_sample_rate_hz: int
    samples_per_frame: int

    @classmethod
    def from_message(cls, info: m.Info) -> DeviceInfo:
        try:
            kind = m.DeviceKind(info.device_kind).name.lower()
        except ValueError:
            kind = f"unknown({info.device_kind})"
        return cls(
            protocol_version=info.protocol_version,
            schema_hash=info.schema_hash,
            firmware_version=f"{info.fw_major}.{info.fw_minor}.{info.fw_patch}",
            device_kind=kind,
            build_flags=info.build_flags,
            max_vacuum_kpa=contract.physical(info, "max_vacuum_pa"),
            travel_mm=contract.physical(info, "travel_um"),
            max_sample_rate_hz=info.max_sample_rate_hz,
            samples_per_frame=info.samples_per_frame,
        )


def check_handshake(info: m.Info) -> DeviceInfo:
    """Refuses a device built from another protocol version or schema, with both hashes named."""
    if info.protocol_version != m.PROTOCOL_VERSION or info.schema_hash != m.SCHEMA_HASH:
        raise HandshakeError(
            f"device speaks protocol {info.protocol_version} schema 0x{info.schema_hash:08X}, this host "
            f"speaks protocol {m.PROTOCOL_VERSION} schema 0x{m.SCHEMA_HASH:08X}: rebuild and flash the "
            "firmware from this checkout (make firmware; jamrig firmware flash) or use a matching host"
        )
    return DeviceInfo.from_message(info)


class Device:
    """The device's commands. Each call blocks until the device replied (ACK or data)."""

    def __init__(self, link: Link) -> None:
        self.link = link
        self.info: DeviceInfo | None = None
        self._hb_stop = threading.Event()
        self._hb_thread: threading.Thread | None = None
        self.heartbeat_error: BaseException | None = None

    def hello(self) -> DeviceInfo:
        reply = self.link.request(m.Hello(schema_hash=m.SCHEMA_HASH))
        if not isinstance(reply, m.Info):
            raise HandshakeError(f"HELLO answered with {reply.NAME}")
        self.info = check_handshake(reply)
        return self.info

    def get_config(self) -> m.DeviceConfig:
        reply = self.link.request(m.GetConfig())
        assert isinstance(reply, m.Config)
        return reply.config

    def set_config(self, config: m.DeviceConfig) -> None:
        bad = config.out_of_range()
        if bad:
            limits = ", ".join(f"{n}={getattr(config, n)} not in {m.DeviceConfig.LIMITS[n]}" for n in bad)
            raise ValueError(f"device config out of range: {limits}")
        self.link.request(m.SetConfig(config=config))

    def status(self) -> m.Status:
        reply = self.link.request(m.GetStatus())
        assert isinstance(reply, m.Status)
        return reply

    def home(self) -> None:
        self.link.request(m.Home())

    def tare(self) -> None:
        self.link.request(m.Tare())

    def move(self, target_mm: float, speed_mm_s: float) -> None:
        self.link.request(contract.from_physical(m.Move, target_um=target_mm, speed_um_s=speed_mm_s))

    def set_vacuum(self, target_kpa: float) -> None:
        self.link.request(contract.from_physical(m.SetVacuum, target_pa=target_kpa))

    def vent(self) -> None:
        self.link.request(m.Vent())

    def run_cycle(self, params: m.CycleParams) -> None:
        self.link.request(m.RunCycle(params=params))

    def abort(self) -> None:
        self.link.request(m.Abort())

    def clear_fault(self) -> None:
        self.link.request(m.ClearFault())

    def heartbeat(self) -> None:
        self.link.keepalive()

    def bye(self) -> None:
        """The clean goodbye: the rig safe, its watchdog disarmed, HELLO needed again."""
        self.link.request(m.Bye())

    def wait_idle(self, timeout_s: float, poll_s: float = 0.05) -> m.Status:
        """Polls STATUS until the device is idle or faulted."""
        deadline = time.monotonic() + timeout_s
        while True:
            st = self.status()
            if st.state in (m.State.IDLE, m.State.FAULTED):
                return st
            if time.monotonic() > deadline:
                raise LinkError(f"device still {m.State(st.state).name.lower()} after {timeout_s:.1f} s")
            time.sleep(poll_s)

    # ------------------------------------------------------------------ heartbeat

    def start_heartbeat(self, period_s: float | None = None) -> None:
        """Sends HEARTBEAT every period_s (default: the link timing's keepalive) from a thread of its own
        until stop_heartbeat(); no command, retransmission or file write on another thread waits on it."""
        self.stop_heartbeat()
        self._hb_stop.clear()
        period = self.link.timing.keepalive_s if period_s is None else period_s

        def loop() -> None:
            while not self._hb_stop.wait(period):
                try:
                    self.heartbeat()
                except LinkError as exc:
                    self.heartbeat_error = exc
                    return

        self._hb_thread = threading.Thread(target=loop, name="jamrig-heartbeat", daemon=True)
        self._hb_thread.start()

    def stop_heartbeat(self) -> None:
        self._hb_stop.set()
        if self._hb_thread is not None:
            self._hb_thread.join(timeout=2.0)
            self._hb_thread = None

    def safe_state(self) -> None:
        """Best effort: ABORT (motor stop, valve closed, vent open); never raises."""
        with contextlib.suppress(LinkError):
            self.abort()
