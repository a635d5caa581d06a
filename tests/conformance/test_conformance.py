"""DEVICE.md conformance: the same scenarios on the simulated device, the firmware in simavr and a real board."""

from __future__ import annotations

import time
from itertools import pairwise

import pytest
from cobs import cobs
from conf_helpers import DIFFERENCES, INJECTING, Rig, default_config, short_cycle

from jamrig.link.probe import is_safe, raw_frame
from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.protocol.frame import encode_frame

F = m.FaultCode


def nak(reply: m.Message) -> int:
    assert isinstance(reply, m.Nak), reply
    return reply.error


def assert_safe(st: m.Status) -> None:
    assert is_safe(st.flags), f"not the safe state: flags {m.Flag(st.flags)!r}"


def assert_vented_and_still(st: m.Status) -> None:
    """After a completed cycle: vented and still (the motor driver may hold the carriage)."""
    assert is_safe(st.flags & ~m.Flag.MOTOR_ENABLED), f"not vented and still: flags {m.Flag(st.flags)!r}"


def wait_fault(rig: Rig, code: int, timeout_s: float = 20.0, since: int = 0) -> m.Fault:
    ev = rig.probe.wait_event(lambda e: isinstance(e, m.Fault), timeout_s, since)
    assert isinstance(ev, m.Fault)
    assert ev.code == code, f"expected fault {F(code).name}, got {F(ev.code).name} ({ev})"
    return ev


def cycle_events(rig: Rig, since: int, cycle_id: int) -> list[m.Message]:
    return [fr.message for fr in rig.probe.got.events[since:]
            if isinstance(fr.message, (m.PhaseEvent, m.CycleResult)) and fr.message.cycle_id == cycle_id]


# ----------------------------------------------------------------------------------------------
def test_handshake(connect) -> None:
    rig = connect()
    info = rig.probe.info()
    assert (info.protocol_version, info.schema_hash) == (m.PROTOCOL_VERSION, m.SCHEMA_HASH)
    assert (info.fw_major, info.fw_minor, info.fw_patch) == (0, 1, 0)
    assert (info.max_vacuum_pa, info.travel_um, info.max_sample_rate_hz, info.samples_per_frame) == (
        85000, 100000, 520, 6)  # 520 Hz: 93 % of a 115200-baud line in full SAMPLES frames
    # Difference "device_kind": each reports what it is.
    assert info.device_kind == (m.DeviceKind.FIRMWARE if rig.firmware else m.DeviceKind.SIMULATED)
    # Difference "build_flags_estop": the simulated device has the e-stop input, the default firmware build not.
    assert info.build_flags == (DIFFERENCES["build_flags_estop"].firmware if rig.firmware
                                else DIFFERENCES["build_flags_estop"].sim)
    st = rig.probe.status()
    assert st.state == m.State.IDLE and st.fault == F.NONE and st.phase == m.Phase.IDLE
    assert_safe(st)  # power-up is the safe state
    rig.probe.pump(0.3)
    assert rig.probe.status().uptime_ms > st.uptime_ms


def test_configuration(connect) -> None:
    rig = connect()
    p = rig.probe
    if rig.device is not None:  # a fresh device: DEVICE.md's defaults
        assert p.config() == default_config()
    new = p.configure(sample_rate_hz=250, hx711_rate_hz=10, pressure_tolerance_pa=800, travel_um=80000)
    assert p.config() == new
    base = {k: getattr(new, k) for k in m.DeviceConfig.LIMITS}
    for bad in (dict(hx711_rate_hz=40), dict(sample_rate_hz=521), dict(steps_per_mm=0), dict(travel_um=999),
                dict(pressure_timeout_ms=50)):
        assert nak(p.request(m.SetConfig(config=m.DeviceConfig(**{**base, **bad})))) == m.NakCode.BAD_VALUE, bad
    assert p.config() == new  # refused configurations change nothing
    assert p.info().travel_um == 80000
    p.ack(m.SetConfig(config=default_config()))


def test_nak_precedence(connect) -> None:
    rig = connect(speed=1.0)
    p = rig.probe
    p.ack(m.SetConfig(config=default_config(pressure_timeout_ms=200)))
    s = p.next_seq()
    p.send_raw(raw_frame(m.Ack.ID, s, b"\x01\x02\x03"))  # unknown_command beats bad_length
    assert nak(p.reply_to(s)) == m.NakCode.UNKNOWN_COMMAND
    s = p.next_seq()
    p.send_raw(raw_frame(m.Home.ID, s, b"\x00"))  # bad_length beats the rest
    assert nak(p.reply_to(s)) == m.NakCode.BAD_LENGTH
    assert nak(p.request(m.Move(target_um=1000, speed_um_s=0))) == m.NakCode.BAD_VALUE  # bad_value beats not_homed
    assert nak(p.request(m.Move(target_um=1000, speed_um_s=5000))) == m.NakCode.NOT_HOMED
    assert nak(p.request(m.SetVacuum(target_pa=85001))) == m.NakCode.BAD_VALUE
    p.ack(m.Home())  # 2 mm at 5 mm/s: busy for 0.4 s
    assert p.status().state == m.State.BUSY
    assert nak(p.request(m.Move(target_um=10**9, speed_um_s=0))) == m.NakCode.BUSY  # busy beats bad_value
    assert nak(p.request(m.RunCycle(params=short_cycle()))) == m.NakCode.BUSY
    assert nak(p.request(m.SetConfig(config=default_config()))) == m.NakCode.BUSY
    p.wait_status(lambda st: st.state == m.State.IDLE, 10.0)
    since = len(p.got.events)
    p.ack(m.SetVacuum(target_pa=80000))  # cannot be reached in 200 ms: pressure_timeout
    wait_fault(rig, F.PRESSURE_TIMEOUT, since=since)
    assert nak(p.request(m.Move(target_um=10**9, speed_um_s=0))) == m.NakCode.FAULTED  # faulted beats bad_value
    assert nak(p.request(m.Home())) == m.NakCode.FAULTED
    assert nak(p.request(m.SetVacuum(target_pa=1000))) == m.NakCode.FAULTED
    p.ack(m.Vent())
    assert isinstance(p.request(m.GetConfig()), m.Config)
    p.ack(m.ClearFault())
    st = p.status()
    assert st.state == m.State.IDLE and st.fault == F.NONE
    assert st.flags & m.Flag.HOMED  # a pressure fault keeps the position


def test_full_cycle_six_phases(connect) -> None:
    rig = connect()
    p = rig.probe
    p.ack(m.SetConfig(config=default_config(home_speed_um_s=20000)))
    since = len(p.got.events)
    p.ack(m.RunCycle(params=short_cycle(cycle_id=7)))
    res = p.wait_event(lambda e: isinstance(e, m.CycleResult), 60.0, since)
    evs = cycle_events(rig, since, 7)
    phases = [(e.phase, e.entered) for e in evs if isinstance(e, m.PhaseEvent)]
    assert phases == [(ph, en) for ph in range(1, 7) for en in (1, 0)]
    assert isinstance(evs[-1], m.CycleResult) and evs[-1] == res
    assert res.status == m.CycleStatus.COMPLETE and res.fault == F.NONE
    times = [e.t_us for e in evs]
    assert times == sorted(times)
    seqs = [fr.seq for fr in p.got.events[since:]]
    assert all((b - a) % 256 == 1 for a, b in pairwise(seqs)), seqs  # no event lost, one number each
    st = p.status()
    assert st.state == m.State.IDLE and st.phase == m.Phase.IDLE and st.fault == F.NONE
    assert st.flags & m.Flag.HOMED and st.flags & m.Flag.TARED
    assert_vented_and_still(st)
    peak_n = res.peak_counts / contract.DEFAULT_CONFIG.load_counts_per_n
    assert peak_n > 0.5, res  # the jammed bag held the cube while lifting
    if rig.backend == "sim":
        truth = rig.device.truth[-1].peak_force_sampled_n
    elif rig.backend == "hil":
        truth = rig.device.grips[-1]["peak_force_sampled_n"]
    else:
        return
    noise_n = RIG_NOISE_N
    assert abs(peak_n - truth) < 5 * noise_n, (peak_n, truth)


RIG_NOISE_N = 0.004 * (80 / 10) ** 0.5  # HX711 noise at 80 Hz (RigParams.load_noise_n)


def test_abort_from_every_phase(connect) -> None:
    rig = connect(speed=1.0)
    p = rig.probe
    p.ack(m.SetConfig(config=default_config(hx711_rate_hz=10)))  # TARE takes 0.8 s: long enough to hit
    for phase in range(1, 7):
        since = len(p.got.events)
        params = short_cycle(cycle_id=100 + phase, down_speed_um_s=2000, settle_ms=1000, lift_speed_um_s=1000)
        p.ack(m.RunCycle(params=params))
        p.wait_event(lambda e, ph=phase: isinstance(e, m.PhaseEvent) and e.phase == ph and e.entered == 1, 60.0,
                     since)
        p.ack(m.Abort())
        res = p.wait_event(lambda e: isinstance(e, m.CycleResult), 10.0, since)
        assert res.status == m.CycleStatus.ABORTED and res.fault == F.ABORTED, (phase, res)
        evs = cycle_events(rig, since, 100 + phase)
        assert isinstance(evs[-2], m.PhaseEvent) and (evs[-2].phase, evs[-2].entered) == (phase, 0), (phase, evs)
        st = p.status()
        assert st.state == m.State.IDLE and st.fault == F.NONE and st.phase == m.Phase.IDLE, (phase, st)
        assert_safe(st)
        p.pump(0.05)
        assert_safe(p.status())  # and it stays there


def test_heartbeat_loss(connect) -> None:
    rig = connect(speed=1.0, heartbeat_s=0.1)
    p = rig.probe
    p.ack(m.SetConfig(config=default_config(heartbeat_timeout_ms=500)))
    p.ack(m.SetVacuum(target_pa=20000))
    p.pump(0.3)
    assert not is_safe(p.status().flags)
    since = len(p.got.events)
    p.heartbeat_s = None
    t0 = time.monotonic()
    ev = p.wait_event(lambda e: isinstance(e, m.Fault), 10.0, since)
    assert isinstance(ev, m.Fault) and ev.code == F.HEARTBEAT_LOST, ev
    assert time.monotonic() - t0 > 0.1
    st = p.status()
    assert st.state == m.State.FAULTED and st.fault == F.HEARTBEAT_LOST
    assert_safe(st)
    p.ack(m.ClearFault())
    assert p.status().state == m.State.IDLE


def test_heartbeat_not_armed_before_hello_nor_after_bye(connect) -> None:
    rig = connect(speed=1.0, heartbeat_s=None, hello=False)
    p = rig.probe
    p.pump(2.5)  # longer than the default 2 s watchdog
    st = p.status()
    assert st.state == m.State.IDLE and st.fault == F.NONE
    p.info()
    p.heartbeat_s = 0.1
    p.ack(m.SetConfig(config=default_config(heartbeat_timeout_ms=500)))
    p.ack(m.Bye())
    p.heartbeat_s = None
    p.pump(2.0)  # four 500 ms watchdogs on the wall clock: more than one even where the emulator slows a silent host
    st = p.status()
    assert st.state == m.State.IDLE and st.fault == F.NONE, st


def test_the_watchdog_cannot_be_switched_off(connect) -> None:
    p = connect().probe
    base = {k: getattr(default_config(), k) for k in m.DeviceConfig.LIMITS}
    for ms in (0, 499):
        bad = m.DeviceConfig(**{**base, "heartbeat_timeout_ms": ms})
        assert nak(p.request(m.SetConfig(config=bad))) == m.NakCode.BAD_VALUE, ms


GATED = [m.SetConfig(config=default_config()), m.Home(), m.Tare(), m.Move(target_um=1000, speed_um_s=1000),
         m.SetVacuum(target_pa=20000), m.RunCycle(params=short_cycle())]


def test_motion_vacuum_and_configuration_need_a_hello_with_this_schemas_hash(connect) -> None:
    """The gate, on both implementations: before a HELLO, after one from another schema (same-size commands
    included), after an empty one; reads and the safe-state commands always answer."""
    rig = connect(speed=1.0, hello=False)
    p = rig.probe

    def all_refused(when: str) -> None:
        for cmd in GATED:
            assert nak(p.request(cmd)) == m.NakCode.NO_HELLO, (when, cmd.NAME)
        st = p.status()
        assert st.state == m.State.IDLE, (when, st)
        assert_safe(st)

    all_refused("before HELLO")
    for ok in (m.Vent(), m.Abort(), m.ClearFault()):
        p.ack(ok)
    assert isinstance(p.request(m.GetConfig()), m.Config)
    info = p.request(m.Hello(schema_hash=m.SCHEMA_HASH ^ 0x5A5A5A5A))
    assert isinstance(info, m.Info) and info.schema_hash == m.SCHEMA_HASH  # the other host learns our hash
    all_refused("after a HELLO from another schema")
    s = p.next_seq()
    p.send_raw(raw_frame(m.Hello.ID, s, b""))  # an older host's HELLO, without a hash
    assert isinstance(p.reply_to(s), m.Info)
    all_refused("after a HELLO without a hash")
    assert isinstance(p.request(m.Hello(schema_hash=m.SCHEMA_HASH)), m.Info)
    p.ack(m.SetConfig(config=default_config()))
    p.ack(m.Home())
    p.wait_status(lambda st: st.state == m.State.IDLE, 20.0)
    assert p.status().flags & m.Flag.HOMED
    p.ack(m.Bye())
    all_refused("after BYE")


def test_over_vacuum_trip(connect) -> None:
    rig = connect()
    p = rig.probe
    p.ack(m.SetConfig(config=default_config(max_vacuum_pa=20000)))
    since = len(p.got.events)
    p.ack(m.SetVacuum(target_pa=30000))  # accepted (below INFO's 85 kPa), trips at the configured 20 kPa
    ev = wait_fault(rig, F.OVER_VACUUM, since=since)
    assert ev.value_a > 20000 and ev.value_b == 20000, ev
    st = p.status()
    assert st.state == m.State.FAULTED and st.fault == F.OVER_VACUUM
    assert_safe(st)


@pytest.mark.backends(*INJECTING)
def test_limit_switch(connect) -> None:
    rig = connect()
    p = rig.probe
    rig.inject(limit_switch=True)
    p.ack(m.Home())  # the switch reads closed: homed at once
    st = p.wait_status(lambda s: s.state == m.State.IDLE, 10.0)
    assert st.flags & m.Flag.HOMED and st.flags & m.Flag.LIMIT_TOP
    since = len(p.got.events)
    p.ack(m.Move(target_um=5000, speed_um_s=5000))
    ev = wait_fault(rig, F.LIMIT_SWITCH, since=since)
    assert ev.value_a > 400, ev  # beyond the switch's 1 mm release travel
    st = p.status()
    assert st.state == m.State.FAULTED and not st.flags & m.Flag.MOVING
    assert_safe(st)
    rig.inject(limit_switch=False)
    p.ack(m.ClearFault())
    assert not p.status().flags & m.Flag.HOMED  # a limit_switch fault forgets the position


def test_pressure_timeout(connect) -> None:
    rig = connect()
    p = rig.probe
    p.ack(m.SetConfig(config=default_config(pressure_timeout_ms=300)))
    since = len(p.got.events)
    p.ack(m.SetVacuum(target_pa=80000))
    ev = wait_fault(rig, F.PRESSURE_TIMEOUT, since=since)
    assert ev.value_b == 80000 and 0 < ev.value_a < 79000, ev
    assert_safe(p.status())


@pytest.mark.backends(*INJECTING)
def test_pressure_timeout_in_cycle_pump_failure(connect) -> None:
    rig = connect()
    p = rig.probe
    p.ack(m.SetConfig(config=default_config(pressure_timeout_ms=300, home_speed_um_s=20000)))
    rig.inject(pump_failure=True)
    since = len(p.got.events)
    p.ack(m.RunCycle(params=short_cycle(cycle_id=9)))
    res = p.wait_event(lambda e: isinstance(e, m.CycleResult), 30.0, since)
    assert res.status == m.CycleStatus.FAULTED and res.fault == F.PRESSURE_TIMEOUT, res
    fault = next(fr.message for fr in p.got.events[since:] if isinstance(fr.message, m.Fault))
    assert fault.code == F.PRESSURE_TIMEOUT and fault.phase == m.Phase.CONDITION, fault
    evs = cycle_events(rig, since, 9)
    assert (evs[-2].phase, evs[-2].entered) == (m.Phase.CONDITION, 0)
    assert_safe(p.status())


@pytest.mark.backends(*INJECTING)
def test_load_cell_dead(connect) -> None:
    rig = connect()
    since = len(rig.probe.got.events)
    rig.inject(load_cell_dead=True)
    ev = wait_fault(rig, F.LOAD_CELL_TIMEOUT, since=since)
    assert ev.value_a >= 500, ev
    assert_safe(rig.probe.status())


@pytest.mark.backends(*INJECTING)
def test_estop(connect) -> None:
    rig = connect()
    p = rig.probe
    fitted = bool(p.info().build_flags & 0b010)
    since = len(p.got.events)
    rig.inject(estop=True)
    if fitted:
        wait_fault(rig, F.ESTOP, since=since)
        assert_safe(p.status())
        assert nak(p.request(m.Home())) == m.NakCode.FAULTED
    else:
        # Difference "build_flags_estop": the default firmware build does not read the e-stop pin.
        assert rig.firmware, DIFFERENCES["build_flags_estop"].text
        p.pump(0.5)
        assert p.status().state == m.State.IDLE


def test_duplicate_commands(connect) -> None:
    rig = connect(speed=1.0, heartbeat_s=None)  # no frame of the probe's own between a command and its retry
    p = rig.probe
    n0 = p.status().commands_executed
    s = p.next_seq()
    wire = encode_frame(m.Vent(), s)
    for _ in range(3):  # one execution, three identical replies
        p.send_raw(wire)
    p.pump(0.2)
    acks = p.replies_to(s)
    assert len(acks) == 3 and all(fr.message == m.Ack(command_id=m.Vent.ID) for fr in acks)
    assert p.status().commands_executed == n0 + 2  # the VENT once, GET_STATUS once
    # Two new VENTs with different sequence numbers both execute; HEARTBEATs are neither answered nor counted.
    p.ack(m.Vent())
    p.ack(m.Vent())
    since = len(p.got.replies)
    for _ in range(3):
        p.send(m.Heartbeat(), 0)
    p.pump(0.2)
    assert p.got.replies[since:] == []
    n1 = p.status().commands_executed
    assert n1 == n0 + 5
    # A retransmitted GET_STATUS gets the stored reply byte for byte, not a fresh status.
    s = p.next_seq()
    wire = encode_frame(m.GetStatus(), s)
    p.send_raw(wire)
    first = p.reply_to(s)
    p.pump(0.3)
    p.send_raw(wire)
    p.pump(0.2)
    again = p.replies_to(s)
    assert len(again) == 2 and encode_frame(again[0].message, s) == encode_frame(again[1].message, s)
    assert isinstance(first, m.Status) and first.commands_executed == n1 + 1
    # A HEARTBEAT between a command and its retransmission does not make it run twice.
    n2 = p.status().commands_executed
    s = p.next_seq()
    wire = encode_frame(m.Vent(), s)
    p.send_raw(wire)
    p.reply_to(s)
    p.send(m.Heartbeat(), 0)
    p.pump(0.05)
    since = len(p.got.replies)
    p.send_raw(wire)
    assert p.reply_to(s, since=since) == m.Ack(command_id=m.Vent.ID)
    assert p.status().commands_executed == n2 + 2  # the VENT once and this GET_STATUS
    # A NAKed command is not stored: its retransmission is judged again (DEVICE.md: "executed").
    p.ack(m.Home())
    s = p.next_seq()
    wire = encode_frame(m.Home(), s)
    p.send_raw(wire)
    assert nak(p.reply_to(s)) == m.NakCode.BUSY
    p.wait_status(lambda st: st.state == m.State.IDLE, 10.0)
    since = len(p.got.replies)
    p.send_raw(wire)
    assert p.reply_to(s, since=since) == m.Ack(command_id=m.Home.ID)


def test_malformed_frames(connect) -> None:
    rig = connect()
    p = rig.probe
    st0 = p.status()
    good = encode_frame(m.Heartbeat(), 200)
    body = bytearray(cobs.decode(good[:-1]))
    body[-1] ^= 0xFF
    bad = [
        cobs.encode(bytes(body)) + b"\x00",  # bad_crc
        b"\x05\x01\x02\x00",  # bad_cobs: the code points past the end
        cobs.encode(b"\x01\x0b") + b"\x00",  # truncated
        bytes([0x41]) * 200 + b"\x00",  # oversized
        raw_frame(m.Heartbeat.ID, 201, b"", version=2),  # wrong_version
        raw_frame(0x7E, 202, b""),  # unknown_message
        raw_frame(m.Home.ID, 203, bytes(range(1, 39))),  # well formed, longer than any command: oversized there
    ]
    assert len(bad[-1]) > m.MAX_COMMAND_WIRE >= len(raw_frame(m.Home.ID, 204, bytes(range(1, 38))))
    replies0 = len(p.got.replies)
    for w in bad:
        p.send_raw(b"\x00\x00" + w)  # leading delimiters (empty frames) are ignored, not counted
    p.pump(0.3)
    assert len(p.got.replies) == replies0, p.got.replies[replies0:]  # no reply to a frame that fails to decode
    st = p.status()
    assert st.frames_bad == st0.frames_bad + len(bad)
    assert st.commands_executed == st0.commands_executed + 1
    assert st.state == m.State.IDLE and st.fault == F.NONE


def test_telemetry_max_rate_no_gaps(connect) -> None:
    rig = connect(speed=1.0)
    p = rig.probe
    info = p.info()
    rate = info.max_sample_rate_hz
    p.ack(m.SetConfig(config=default_config(sample_rate_hz=rate, home_speed_um_s=20000)))
    p.pump(0.2)
    first = len(p.got.samples)
    p.ack(m.Home())
    p.wait_status(lambda st: st.state == m.State.IDLE, 10.0)
    p.ack(m.Move(target_um=3000, speed_um_s=10000))  # step interrupts and telemetry together
    p.wait_status(lambda st: st.state == m.State.IDLE, 10.0)
    p.pump(0.5)
    frames = p.got.samples[first:]
    assert len(frames) > 20
    for a, b in pairwise(frames):
        assert b.first_counter == (a.first_counter + len(a.samples)) & 0xFFFFFFFF, (a.first_counter, b.first_counter)
    assert frames[-1].dropped_total == frames[0].dropped_total
    assert all(len(f.samples) == info.samples_per_frame for f in frames[1:-1]), [len(f.samples) for f in frames]
    samples = [s for f in frames for s in f.samples]
    dts = [(b.t_us - a.t_us) & 0xFFFFFFFF for a, b in pairwise(samples)]
    period = 1_000_000 // rate
    assert all(abs(dt - period) <= 1500 for dt in dts), sorted(set(dts))
    moved = [s.position_steps for s in samples]
    assert max(moved) >= 1190 and any(s.flags & m.Flag.MOVING for s in samples)
    assert p.status().samples_dropped == 0


def test_move_after_travel_shrunk(connect) -> None:
    """DEVICE.md: travel_limit when the position is outside [-1 mm, travel] during a move, here a
    travel shrunk below the carriage; both backends fault and go to the safe state."""
    rig = connect()
    p = rig.probe
    p.ack(m.Home())
    p.wait_status(lambda st: st.state == m.State.IDLE, 10.0)
    p.ack(m.Move(target_um=5000, speed_um_s=10000))
    p.wait_status(lambda st: st.state == m.State.IDLE, 10.0)
    p.ack(m.SetConfig(config=default_config(travel_um=3000)))  # the carriage now stands beyond the travel
    since = len(p.got.events)
    p.ack(m.Move(target_um=2000, speed_um_s=10000))  # a target inside the new travel
    p.pump(0.5)
    st = p.wait_status(lambda s: s.state != m.State.BUSY, 10.0)
    faults = [fr.message for fr in p.got.events[since:] if isinstance(fr.message, m.Fault)]
    assert st.state == m.State.FAULTED and st.fault == F.TRAVEL_LIMIT, st
    assert faults and faults[0].value_a == 2000 and faults[0].value_b == 1200, faults
    assert_safe(st)


def test_samples_carry_the_phase_running_when_they_were_taken(connect) -> None:
    """Two cycles back to back: every sample's phase is the one its PHASE_EVENTs bracket at its time (within one
    control pass of a transition); between the cycles the samples are idle, never the last cycle's lift."""
    rig = connect()
    p = rig.probe
    p.ack(m.SetConfig(config=default_config(home_speed_um_s=20000, sample_rate_hz=200)))
    first_ev, first_s = len(p.got.events), len(p.got.samples)
    for cid in (1, 2):
        since = len(p.got.events)
        p.ack(m.RunCycle(params=short_cycle(cycle_id=cid, lift_travel_um=1500)))
        p.wait_event(lambda e: isinstance(e, m.CycleResult), 60.0, since)
    p.pump(0.1)
    marks = sorted((fr.message.t_us, fr.message.phase if fr.message.entered else int(m.Phase.IDLE))
                   for fr in p.got.events[first_ev:] if isinstance(fr.message, m.PhaseEvent))
    samples = [s for f in p.got.samples[first_s:] for s in f.samples]
    t_first, t_last = marks[0][0], marks[-1][0]
    inside = [s for s in samples if t_first <= s.t_us <= t_last]
    assert len(inside) > 100
    tolerance_us = 2000  # one control pass: an event is stamped at a pass's start, the snapshot at its end
    wrong = []
    for s in inside:
        at = [ph for t, ph in marks if t <= s.t_us]
        expected = at[-1]
        near = any(abs(s.t_us - t) <= tolerance_us for t, _ in marks)
        if s.phase != expected and not near:
            wrong.append((s.t_us, s.phase, expected))
    assert not wrong, wrong[:5]
    between = [s for s in inside if s.t_us > marks[11][0] + tolerance_us and s.t_us < marks[12][0] - tolerance_us]
    assert all(s.phase == m.Phase.IDLE for s in between)
