"""Link layer: retransmission timer, fault injection, and reliability against the simulated device."""

from __future__ import annotations

import dataclasses
import time

import pytest
import serial

from jamrig.device import check_handshake
from jamrig.link import HandshakeError, Link, NakError
from jamrig.link.faults import FaultSpec, FaultyPort, register
from jamrig.link.link import RetransmitTimer
from jamrig.protocol import messages as m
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
        received += loop.read(1000)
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
        info = link.request(m.Hello())
        assert isinstance(info, m.Info) and info.schema_hash == m.SCHEMA_HASH
        with pytest.raises(NakError, match="not_homed"):
            link.request(m.Move(target_um=1000, speed_um_s=1000))
        assert link.stats.naks == 1
        assert isinstance(link.request(m.GetStatus()), m.Status)


def test_ten_thousand_commands_execute_exactly_once_at_ber_1e3(sim: SimDevice) -> None:
    port = FaultyPort(serial.serial_for_url(sim.start(), timeout=0.02), FaultSpec(ber=1e-3, seed=11))
    with Link(port, retries=20) as link:
        link.request(m.Hello())
        before = link.request(m.GetStatus())
        assert isinstance(before, m.Status)
        n = 10_000
        for _ in range(n):
            link.request(m.Heartbeat())
        after = link.request(m.GetStatus())
        assert isinstance(after, m.Status)
    # every HEARTBEAT executed once; the first GET_STATUS executed once more
    assert after.commands_executed - before.commands_executed == n + 1
    assert link.stats.retransmits > 0  # the faults were real
    assert port.counts.flipped > 0


def test_every_telemetry_gap_is_counted_at_ber_1e3(sim: SimDevice) -> None:
    port = FaultyPort(serial.serial_for_url(sim.start(), timeout=0.02), FaultSpec(ber=1e-3, seed=12,
                                                                                    directions="to_host"))
    with Link(port, retries=20) as link:
        link.request(m.Hello())
        cfg = link.request(m.GetConfig())
        assert isinstance(cfg, m.Config)
        link.request(m.SetConfig(config=dataclasses.replace(cfg.config, sample_rate_hz=500)))
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            link.request(m.Heartbeat())
            time.sleep(0.02)
        link.request(m.SetConfig(config=dataclasses.replace(cfg.config, sample_rate_hz=0)))
        time.sleep(0.2)
        st = link.stats.snapshot()
    assert st["samples"] > 1000
    assert st["samples_lost"] > 0  # frames hit by flips are lost ...
    assert st["samples"] + st["samples_lost"] == link.sample_span  # ... and every one is counted
    assert st["crc_errors"] + st["framing_errors"] > 0


