"""SimDevice over a real pty: handshake, config, NAK precedence, duplicates, cycle, abort, faults, telemetry."""

from __future__ import annotations

import time
from itertools import pairwise

import pytest
from cobs import cobs
from sim_client import Client, cycle_params

from jamrig.protocol import messages as m
from jamrig.protocol.frame import crc16, encode_frame
from jamrig.sim import RigParams, SimDevice

SAFE = m.Flag.VENT_OPEN
UNSAFE = m.Flag.PUMP_ON | m.Flag.VALVE_OPEN | m.Flag.MOVING


def raw_frame(msg_id: int, seq: int, payload: bytes) -> bytes:
    body = bytes((m.PROTOCOL_VERSION, msg_id, seq)) + payload
    return cobs.encode(body + crc16(body).to_bytes(2, "little")) + b"\x00"


def nak(reply: m.Message) -> int:
    assert isinstance(reply, m.Nak), reply
    return reply.error


def assert_safe(st: m.Status) -> None:
    assert st.flags & SAFE and not st.flags & UNSAFE, f"flags {m.Flag(st.flags)!r}"


def test_handshake_info(connect) -> None:
    _, c = connect()
    info = c.request(m.Hello(schema_hash=m.SCHEMA_HASH))
    assert isinstance(info, m.Info)
    assert (info.protocol_version, info.schema_hash) == (m.PROTOCOL_VERSION, m.SCHEMA_HASH)
    assert (info.fw_major, info.fw_minor, info.fw_patch) == (0, 1, 0)
    assert info.device_kind == m.DeviceKind.SIMULATED
    assert (info.max_vacuum_pa, info.travel_um, info.max_sample_rate_hz, info.samples_per_frame) == (
        85000, 100000, 520, 6)
    st = c.status()
    assert st.state == m.State.IDLE and st.fault == m.FaultCode.NONE
    assert_safe(st)  # power-up is the safe state


def test_config_set_get_and_bad_values(connect) -> None:
    _, c = connect()
    cfg = c.request(m.GetConfig())
    assert isinstance(cfg, m.Config) and cfg.config.steps_per_mm == 400 and cfg.config.sample_rate_hz == 100
    new = c.configure(sample_rate_hz=250, hx711_rate_hz=10, pressure_tolerance_pa=800)
    got = c.request(m.GetConfig())
    assert isinstance(got, m.Config) and got.config == new
    base = {k: getattr(new, k) for k in m.DeviceConfig.LIMITS}
    for bad in (dict(hx711_rate_hz=40), dict(sample_rate_hz=521), dict(steps_per_mm=0), dict(travel_um=999)):
        assert nak(c.request(m.SetConfig(config=m.DeviceConfig(**{**base, **bad})))) == m.NakCode.BAD_VALUE
    info = c.request(m.Hello(schema_hash=m.SCHEMA_HASH))
    assert isinstance(info, m.Info) and info.travel_um == new.travel_um


def test_nak_precedence(connect) -> None:
    dev, c = connect(max_speed_factor=2.0, idle_speed_factor=2.0)
    # unknown_command beats bad_length: a device-to-host id with a wrong payload
    c.send_raw(raw_frame(m.Ack.ID, 50, b"\x01\x02\x03"))
    assert nak(c.reply_to(50)) == m.NakCode.UNKNOWN_COMMAND
    # bad_length beats faulted/busy/bad_value
    c.send_raw(raw_frame(m.Home.ID, 51, b"\x00"))
    assert nak(c.reply_to(51)) == m.NakCode.BAD_LENGTH
    # bad_value beats not_homed; not_homed last
    assert nak(c.request(m.Move(target_um=1000, speed_um_s=0))) == m.NakCode.BAD_VALUE
    assert nak(c.request(m.Move(target_um=1000, speed_um_s=5000))) == m.NakCode.NOT_HOMED
    # busy beats bad_value
    assert isinstance(c.request(m.Home()), m.Ack)
    assert c.status().state == m.State.BUSY
    assert nak(c.request(m.Move(target_um=10**9, speed_um_s=0))) == m.NakCode.BUSY
    assert nak(c.request(m.RunCycle(params=cycle_params()))) == m.NakCode.BUSY
    # faulted beats busy and bad_value
    dev.inject(estop=True)
    c.wait_event(lambda e: isinstance(e, m.Fault) and e.code == m.FaultCode.ESTOP, 5.0)
    assert nak(c.request(m.Move(target_um=10**9, speed_um_s=0))) == m.NakCode.FAULTED
    assert nak(c.request(m.SetVacuum(target_pa=10**6))) == m.NakCode.FAULTED
    for ok in (m.GetConfig(), m.Vent(), m.Abort()):
        assert not isinstance(c.request(ok), m.Nak)
    assert c.status().state == m.State.FAULTED  # ABORT does not clear a fault
    dev.inject(estop=False)
    assert isinstance(c.request(m.ClearFault()), m.Ack)
    assert c.status().state == m.State.IDLE
    assert nak(c.request(m.SetVacuum(target_pa=85001))) == m.NakCode.BAD_VALUE
    assert nak(c.request(m.RunCycle(params=cycle_params(approach_travel_um=100001)))) == m.NakCode.BAD_VALUE


def test_duplicate_command_is_executed_once(connect) -> None:
    _, c = connect()
    before = c.status().commands_executed
    wire = encode_frame(m.Tare(), 77)
    c.send_raw(wire)
    first = c.reply_to(77)
    n = len(c.got.replies)
    c.send_raw(wire)  # retransmission: same seq, id and CRC
    second = c.reply_to(77, since=n)
    assert isinstance(first, m.Ack) and second == first  # not NAK busy: not executed again
    st = c.status()
    assert st.commands_executed == before + 2  # TARE once + this GET_STATUS
    # a new command with the same seq but another id is new
    n = len(c.got.replies)
    c.send_raw(encode_frame(m.GetConfig(), 77))
    assert isinstance(c.reply_to(77, since=n), m.Config)


def test_malformed_frames_get_no_reply_and_are_counted(connect) -> None:
    _, c = connect()
    good = bytearray(encode_frame(m.GetStatus(), 9))
    good[2] ^= 0xFF  # CRC error
    c.send_raw(bytes(good))
    c.send_raw(b"\x05\x01\x02\x00")  # COBS code past the end
    c.send_raw(raw_frame(0x77, 10, b""))  # not in the schema
    st = c.status()
    assert st.frames_bad == 3
    assert all(fr.seq not in (9, 10) for fr in c.got.replies)


def run_cycle(dev: SimDevice, c: Client, timeout_s: float = 30.0,
              **params: int) -> tuple[list[m.Message], m.CycleResult]:
    since = len(c.got.events)
    assert isinstance(c.request(m.RunCycle(params=cycle_params(**params))), m.Ack)
    res = c.wait_event(lambda e: isinstance(e, m.CycleResult), timeout_s, since)
    assert isinstance(res, m.CycleResult)
    return [fr.message for fr in c.got.events[since:]], res


def test_full_cycle_phases_in_order_and_result(connect) -> None:
    dev, c = connect(rig=RigParams(grain_type="matte", roughness_rms_um=0.458), seed=2)
    c.request(m.Hello(schema_hash=m.SCHEMA_HASH))
    seq_before = len(c.got.events)
    events, res = run_cycle(dev, c, target_vacuum_pa=40000, cycle_id=7)
    phases = [(e.phase, e.entered) for e in events if isinstance(e, m.PhaseEvent)]
    assert phases == [(p, s) for p in range(1, 7) for s in (1, 0)]
    assert all(e.cycle_id == 7 for e in events if isinstance(e, m.PhaseEvent))
    assert res.status == m.CycleStatus.COMPLETE and res.fault == m.FaultCode.NONE and res.cycle_id == 7
    seqs = [fr.seq for fr in c.got.events[seq_before:]]
    assert all((b - a) % 256 == 1 for a, b in pairwise(seqs))  # event sequence numbers
    t = [e.t_us for e in events if isinstance(e, m.PhaseEvent)]
    assert t == sorted(t)
    truth = dev.truth[-1]
    peak_n = res.peak_counts / 20000
    assert truth.grip is not None and truth.grip.released
    assert peak_n == pytest.approx(truth.peak_force_n, abs=0.1)
    assert peak_n == pytest.approx(truth.peak_force_sampled_n, abs=5 * RigParams().load_noise_n(80))
    assert 5.0 < peak_n < 40.0
    # telemetry phase field follows the phases
    phases_seen = [s.phase for b in c.got.samples for s in b.samples]
    assert {1, 2, 3, 4, 5, 6} <= set(phases_seen)
    st = c.status()
    assert st.state == m.State.IDLE and st.flags & m.Flag.HOMED and st.flags & m.Flag.TARED
    assert_safe(st)


@pytest.mark.parametrize("phase", [1, 2, 3, 4, 5, 6])
def test_abort_from_each_phase_reaches_the_safe_state(connect, phase: int) -> None:
    _, c = connect(max_speed_factor=20.0)
    c.configure(hx711_rate_hz=10, heartbeat_timeout_ms=60000)
    since = len(c.got.events)
    assert isinstance(c.request(m.RunCycle(params=cycle_params(conditioning_pulses=1, cycle_id=3))), m.Ack)
    c.wait_event(lambda e: isinstance(e, m.PhaseEvent) and e.phase == phase and e.entered == 1, 20.0, since)
    assert isinstance(c.request(m.Abort()), m.Ack)
    res = c.wait_event(lambda e: isinstance(e, m.CycleResult), 5.0, since)
    assert res.status == m.CycleStatus.ABORTED and res.fault == m.FaultCode.ABORTED
    left = [e.message for e in c.got.events[since:] if isinstance(e.message, m.PhaseEvent) and e.message.entered == 0]
    assert left[-1].phase == phase
    st = c.status()
    assert st.state == m.State.IDLE and st.phase == 0 and st.fault == m.FaultCode.NONE
    assert_safe(st)


def _expect_fault(c: Client, code: int, since: int, timeout_s: float = 10.0) -> m.Fault:
    f = c.wait_event(lambda e: isinstance(e, m.Fault), timeout_s, since)
    assert isinstance(f, m.Fault) and f.code == code, f
    st = c.status()
    assert st.state == m.State.FAULTED and st.fault == code
    assert_safe(st)
    return f


def test_pump_failure_gives_pressure_timeout_and_ends_the_cycle(connect) -> None:
    dev, c = connect()
    c.configure(pressure_timeout_ms=1000, heartbeat_timeout_ms=60000)
    dev.inject(pump_failure=True)
    since = len(c.got.events)
    c.request(m.RunCycle(params=cycle_params(cycle_id=4)))
    f = _expect_fault(c, m.FaultCode.PRESSURE_TIMEOUT, since)
    assert f.phase == m.Phase.CONDITION and f.value_b == 40000
    res = c.wait_event(lambda e: isinstance(e, m.CycleResult), 5.0, since)
    assert res.status == m.CycleStatus.FAULTED and res.fault == m.FaultCode.PRESSURE_TIMEOUT


def test_over_vacuum_trips(connect) -> None:
    dev, c = connect()
    dev.inject(over_vacuum=True)
    since = len(c.got.events)
    c.request(m.SetVacuum(target_pa=50000))
    f = _expect_fault(c, m.FaultCode.OVER_VACUUM, since)
    assert f.value_a > 90000 and f.value_b == 90000


def test_stuck_limit_switch_trips_on_the_way_down_and_clear_unhomes(connect) -> None:
    dev, c = connect()
    dev.inject(limit_switch=True)
    c.request(m.Home())
    deadline = time.monotonic() + 5
    while not c.status().flags & m.Flag.HOMED:
        assert time.monotonic() < deadline
    since = len(c.got.events)
    assert isinstance(c.request(m.Move(target_um=5000, speed_um_s=5000)), m.Ack)
    f = _expect_fault(c, m.FaultCode.LIMIT_SWITCH, since)
    assert f.value_a > 400  # beyond the 1 mm the switch may legitimately stay closed
    dev.inject(limit_switch=False)
    c.request(m.ClearFault())
    st = c.status()
    assert st.state == m.State.IDLE and not st.flags & m.Flag.HOMED


def test_dead_load_cell_times_out(connect) -> None:
    dev, c = connect()
    since = len(c.got.events)
    dev.inject(load_cell_dead=True)
    f = _expect_fault(c, m.FaultCode.LOAD_CELL_TIMEOUT, since)
    assert f.value_a >= 500


def test_estop(connect) -> None:
    dev, c = connect()
    c.request(m.SetVacuum(target_pa=30000))
    since = len(c.got.events)
    dev.inject(estop=True)
    _expect_fault(c, m.FaultCode.ESTOP, since)


def test_heartbeat_loss_on_the_wall_clock(connect) -> None:
    dev, c = connect(heartbeat_s=None)
    c.configure(heartbeat_timeout_ms=500)
    since = len(c.got.events)
    c.request(m.Hello(schema_hash=m.SCHEMA_HASH))
    t0 = time.monotonic()
    f = _expect_fault(c, m.FaultCode.HEARTBEAT_LOST, since, timeout_s=5.0)
    wall = time.monotonic() - t0
    assert f.value_a >= 500
    assert wall > 0.45  # the accelerated simulation does not shorten it: the watchdog runs on the wall clock
    # with heartbeats the link stays up for longer than the timeout
    dev.inject()
    c.request(m.ClearFault())
    c.heartbeat_s = 0.1
    t1 = time.monotonic()
    n = len(c.got.events)
    while time.monotonic() - t1 < 0.8:
        c.poll(0.02)
    assert not any(isinstance(e.message, m.Fault) for e in c.got.events[n:])


def test_a_stall_of_the_device_thread_is_not_the_hosts_silence(connect) -> None:
    """A process that stops for longer than the watchdog (a loaded machine, one call holding the interpreter)
    stops the host's keepalive and the simulated device together: the device does not fault for it."""
    dev, c = connect(heartbeat_s=0.1)
    c.configure(heartbeat_timeout_ms=500)
    c.poll(0.2)
    n = len(c.got.events)
    c.heartbeat_s = None
    with dev.lock:  # the device's loop waits here, as it would for an interpreter held elsewhere
        time.sleep(1.5)
    c.heartbeat_s = 0.1
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.6:
        c.poll(0.02)
    assert not any(isinstance(e.message, m.Fault) for e in c.got.events[n:]), c.got.events[n:]
    assert c.status().state == m.State.IDLE


def _collect(c: Client, n_samples: int, timeout_s: float = 20.0) -> list[m.Samples]:
    start = len(c.got.samples)
    end = time.monotonic() + timeout_s
    while sum(len(b.samples) for b in c.got.samples[start:]) < n_samples:
        assert time.monotonic() < end
        c.poll(0.02)
    return c.got.samples[start + 1:]


def test_telemetry_without_gaps_at_500_hz_at_1_mbaud(connect) -> None:
    _, c = connect(baud=1_000_000)
    c.configure(sample_rate_hz=500, heartbeat_timeout_ms=60000)
    batches = _collect(c, 3000)
    counters = [b.first_counter + i for b in batches for i in range(len(b.samples))]
    assert counters == list(range(counters[0], counters[0] + len(counters)))
    assert all(1 <= len(b.samples) <= 6 for b in batches) and batches[-1].dropped_total == 0
    t = [s.t_us for b in batches for s in b.samples]
    assert all(b - a == 2000 for a, b in pairwise(t))


def test_500_hz_fits_115200_but_not_57600_where_drops_are_counted(connect) -> None:
    _, c = connect(baud=115200)
    c.configure(sample_rate_hz=500, heartbeat_timeout_ms=60000)
    batches = _collect(c, 1500)
    assert batches[-1].dropped_total == 0
    _, c = connect(baud=57600)
    c.configure(sample_rate_hz=500, heartbeat_timeout_ms=60000)
    _collect(c, 1500)
    c.configure(sample_rate_hz=10, heartbeat_timeout_ms=60000)  # slow down: the line catches up
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:
        c.poll(0.02)
    batches = c.got.samples[1:]
    assert batches[-1].dropped_total == batches[-2].dropped_total  # no new drops at 10 Hz
    assert batches[-1].dropped_total > 100
    # gaps in the counters: never more than dropped so far, and all of them once drained
    gaps = 0
    for a, b in pairwise(batches):
        gaps += b.first_counter - (a.first_counter + len(a.samples))
        assert 0 <= gaps <= b.dropped_total
    assert gaps == batches[-1].dropped_total - batches[0].dropped_total
    assert c.status().samples_dropped == batches[-1].dropped_total


def test_smoke_campaign_speed_and_peaks_match_the_truth(connect) -> None:
    dev, c = connect(rig=RigParams(), seed=11)
    c.request(m.Hello(schema_hash=m.SCHEMA_HASH))
    t0, v0 = time.monotonic(), dev.virtual_s
    results = []
    for i, sp in enumerate((20000, 40000, 20000, 40000)):
        _, res = run_cycle(dev, c, timeout_s=60.0, target_vacuum_pa=sp, cycle_id=i + 1)
        results.append(res)
    wall, virt = time.monotonic() - t0, dev.virtual_s - v0
    print(f"\nsmoke campaign (2 setpoints x 2 repeats): {virt:.0f} s virtual in {wall:.2f} s wall = "
          f"{virt / wall:.0f}x real time")
    for res, tr in zip(results, dev.truth, strict=True):
        assert res.peak_counts / 20000 == pytest.approx(tr.peak_force_sampled_n, abs=5 * RigParams().load_noise_n(80))
