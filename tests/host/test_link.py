"""Link layer: retransmission timer, fault injection, and reliability against the simulated device."""

from __future__ import annotations

import dataclasses
import time

import pytest
import serial

from jamrig.device import Device, check_handshake
from jamrig.link import HandshakeError, Link, LinkTimeout, LinkTiming, NakError
from jamrig.link.faults import FaultSpec, FaultyPort, register
from jamrig.link.link import RetransmitTimer
from jamrig.protocol import messages as m
from jamrig.protocol.frame import encode_frame
from jamrig.sim import RigParams, SimDevice


@pytest.fixture
def sim() -> SimDevice:
    dev = SimDevice(RigParams(), seed=3)
    dev.start()
    yield dev
    dev.stop()


def test_retransmit_timer_adapts_and_backs_off() -> None:
    t = RetransmitTimer(initial_s=0.2, min_s=0.01, max_s=1.0)
    for _ in range(20):
        t.sample(0.004)
    assert 0.01 <= t.rto_s < 0.03
    settled = t.rto_s
    t.backoff()
    t.backoff()
    assert t.rto_s == pytest.approx(4 * settled)
    for _ in range(10):
        t.backoff()
    assert t.rto_s == 1.0


def test_fault_spec_from_query_and_unknown_option() -> None:
    spec = FaultSpec.from_query("ber=1e-3&drop=0.01&seed=7&directions=to_host")
    assert (spec.ber, spec.drop, spec.seed, spec.directions) == (1e-3, 0.01, 7, "to_host")
    with pytest.raises(ValueError, match="unknown option 'bogus'"):
        FaultSpec.from_query("bogus=1")


def test_faulty_port_injects_at_the_requested_rate() -> None:
    loop = serial.serial_for_url("loop://", timeout=0.01)
    port = FaultyPort(loop, FaultSpec(ber=0.01, seed=5, directions="to_device"))
    data = bytes(range(1, 256)) * 400
    received = b""
    for i in range(0, len(data), 1000):  # loop:// holds only 4 KiB
        port.write(data[i : i + 1000])
        want, deadline = len(received) + len(data[i : i + 1000]), time.monotonic() + 10.0
        while len(received) < want and time.monotonic() < deadline:  # a loaded machine hands it over in pieces
            received += loop.read(want - len(received))
    assert 0.007 * len(data) < port.counts.flipped < 0.013 * len(data)
    assert len(received) == len(data)
    assert sum(a != b for a, b in zip(received, data, strict=True)) == port.counts.flipped


def test_faulty_url_handler_wraps_any_url() -> None:
    register()
    port = serial.serial_for_url("faulty://loop%3A%2F%2F?drop=1.0", timeout=0.01)
    port.write(b"abc")
    assert port.read(10) == b""
    port.close()


def test_handshake_refuses_another_schema() -> None:
    info = m.Info(protocol_version=m.PROTOCOL_VERSION, schema_hash=m.SCHEMA_HASH ^ 1, fw_major=0, fw_minor=1,
                  fw_patch=0, device_kind=1, max_vacuum_pa=85000, travel_um=100000, max_sample_rate_hz=500,
                  samples_per_frame=6)
    with pytest.raises(HandshakeError, match=f"this host speaks protocol {m.PROTOCOL_VERSION} schema"):
        check_handshake(info)
    with pytest.raises(HandshakeError, match="device speaks protocol 2"):
        check_handshake(dataclasses.replace(info, protocol_version=2, schema_hash=m.SCHEMA_HASH))
    ok = check_handshake(dataclasses.replace(info, schema_hash=m.SCHEMA_HASH))
    assert (ok.max_vacuum_kpa, ok.device_kind, ok.firmware_version) == (85.0, "simulated", "0.1.0")


def test_commands_and_naks_over_a_pty(sim: SimDevice) -> None:
    with Link(sim.start()) as link:
        info = link.request(m.Hello(schema_hash=m.SCHEMA_HASH))
        assert isinstance(info, m.Info) and info.schema_hash == m.SCHEMA_HASH
        with pytest.raises(NakError, match="not_homed"):
            link.request(m.Move(target_um=1000, speed_um_s=1000))
        assert link.stats.naks == 1
        assert isinstance(link.request(m.GetStatus()), m.Status)


def test_ten_thousand_commands_execute_exactly_once_at_ber_1e3(sim: SimDevice) -> None:
    port = FaultyPort(serial.serial_for_url(sim.start(), timeout=0.02), FaultSpec(ber=1e-3, seed=11))
    with Link(port, retries=20) as link:
        link.request(m.Hello(schema_hash=m.SCHEMA_HASH))
        before = link.request(m.GetStatus())
        assert isinstance(before, m.Status)
        n = 10_000
        for _ in range(n):
            link.request(m.Vent())
        after = link.request(m.GetStatus())
        assert isinstance(after, m.Status)
    # every VENT executed once; the first GET_STATUS executed once more
    assert after.commands_executed - before.commands_executed == n + 1
    assert link.stats.retransmits > 0  # the faults were real
    assert port.counts.flipped > 0


def test_every_telemetry_gap_is_counted_at_ber_1e3(sim: SimDevice) -> None:
    port = FaultyPort(serial.serial_for_url(sim.start(), timeout=0.02), FaultSpec(ber=1e-3, seed=12,
                                                                                    directions="to_host"))
    with Link(port, retries=20) as link:
        link.request(m.Hello(schema_hash=m.SCHEMA_HASH))
        cfg = link.request(m.GetConfig())
        assert isinstance(cfg, m.Config)
        link.request(m.SetConfig(config=dataclasses.replace(cfg.config, sample_rate_hz=500)))
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            link.keepalive()
            time.sleep(0.02)
        link.request(m.SetConfig(config=dataclasses.replace(cfg.config, sample_rate_hz=0)))
        time.sleep(0.2)
        st = link.stats.snapshot()
    assert st["samples"] > 1000
    assert st["samples_lost"] > 0  # frames hit by flips are lost ...
    assert st["samples"] + st["samples_lost"] == link.sample_span  # ... and every one is counted
    assert st["crc_errors"] + st["framing_errors"] > 0




def test_timings_follow_from_the_watchdog_and_are_checked() -> None:
    for watchdog_s in (0.5, 2.0, 60.0):
        t = LinkTiming.for_watchdog(watchdog_s)
        t.check()
        assert t.keepalive_s == pytest.approx(0.1)  # the shortest watchdog the schema allows, / 5
        assert t.rto_max_s == pytest.approx(min(2.0, watchdog_s / 4))
        assert t.budget_s == watchdog_s
    with pytest.raises(ValueError, match=r"heartbeat timeout 0\.2 s: the device allows at least 0\.5 s"):
        LinkTiming.for_watchdog(0.2)
    bad = LinkTiming(watchdog_s=0.5, keepalive_s=0.3, rto_max_s=0.5, budget_s=0.1)
    with pytest.raises(ValueError) as info:
        bad.check()
    assert "fewer than 5 tries" in str(info.value) and "fewer than 4 tries" in str(info.value)
    assert "give up after 0.1 s, before the watchdog's 0.5 s" in str(info.value)


class SilentPort:
    """A port whose device never answers: records what the host writes, and when."""

    def __init__(self) -> None:
        self.writes: list[tuple[float, bytes]] = []
        self.in_waiting = 0

    def read(self, size: int = 1) -> bytes:
        time.sleep(0.005)
        return b""

    def write(self, data: bytes) -> int:
        self.writes.append((time.monotonic(), bytes(data)))
        return len(data)

    def close(self) -> None:
        pass


def test_heartbeats_keep_flowing_while_a_command_retries() -> None:
    """The keepalive has its own path: a command retrying on a dead link does not hold it back, and the
    command is retried for the whole watchdog budget before it gives up."""
    port = SilentPort()
    link = Link(port)
    link.set_timing(LinkTiming.for_watchdog(0.5))
    dev = Device(link)
    dev.start_heartbeat()
    try:
        t0 = time.monotonic()
        with pytest.raises(LinkTimeout, match="GET_STATUS: no reply after"):
            link.request(m.GetStatus())
        t1 = time.monotonic()
    finally:
        dev.stop_heartbeat()
        link.close()
    assert t1 - t0 >= 0.5
    beat = encode_frame(m.Heartbeat(), 0)
    status_frames = [t for t, w in port.writes if w != beat]
    beats_during = [t for t, w in port.writes if w == beat and t0 <= t <= t1]
    assert len(status_frames) >= 9  # retries + 1 tries, and more while inside the budget
    assert len(beats_during) >= 2, port.writes
    assert link.stats.heartbeats == sum(w == beat for _, w in port.writes)
    with pytest.raises(ValueError, match="HEARTBEAT is not answered: use keepalive"):
        link.request(m.Heartbeat())
