"""The firmware in simavr: pin-level wiring to the plant, the smoke campaign via --backend hil, safety timings."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from jamrig.hil import HilDevice, ensure_built
from jamrig.hil.bridge import HOST_SILENT_S, SILENT_SPEED
from jamrig.hil.build import Built
from jamrig.hil.safety import abort_to_vent, heartbeat_to_safe, over_vacuum_to_vent
from jamrig.link.probe import Probe
from jamrig.protocol import messages as m
from jamrig.recording import read_recording
from jamrig.sim import RigParams

SMOKE = Path(__file__).resolve().parent / "smoke-hil.toml"
NOISE_N = RigParams().load_noise_n(80.0)  # HX711 noise (1 sigma) at 80 Hz
COUNTS_PER_N = 20000


@pytest.fixture(scope="module")
def built() -> Built:
    return ensure_built()


def _open(built: Built, max_speed: float | None) -> Iterator[tuple[HilDevice, Probe]]:
    dev = HilDevice(RigParams(contact_depth_mm=3.0, start_position_mm=2.0), seed=3, built=built, max_speed=max_speed)
    probe = Probe(dev.start())
    probe.info()  # HELLO with this schema's hash: the firmware refuses motion and vacuum before it
    yield dev, probe
    probe.close()
    dev.stop()


@pytest.fixture
def hil(built: Built) -> Iterator[tuple[HilDevice, Probe]]:
    """As fast as the host's keepalive allows."""
    yield from _open(built, None)


@pytest.fixture
def hil_real_time(built: Built) -> Iterator[tuple[HilDevice, Probe]]:
    """Held to real time: a 500 ms watchdog is then fed by the wall-clock heartbeats as on a board."""
    yield from _open(built, 1.0)


def test_pins_steps_hx711_adc(hil: tuple[HilDevice, Probe]) -> None:
    dev, p = hil
    p.pump(0.2)  # a few conversions
    st = p.status()
    # HX711 bit by bit: the raw conversion is the cube's 0.6 N (RigParams.load_zero_n) in counts.
    assert abs(st.load_counts - 0.6 * COUNTS_PER_N) < 5 * NOISE_N * COUNTS_PER_N, st
    assert abs(st.vacuum_pa) < 400, st  # ADC: the sensor's 4.6 V at ambient
    p.ack(m.Home())
    p.wait_status(lambda s: s.state == m.State.IDLE, 10.0)
    home = dev.stats()["position_steps"]
    assert -4 <= home <= 0  # the switch closes at 0; a step or two before the firmware sees it
    p.ack(m.Move(target_um=3000, speed_um_s=10000))
    st = p.wait_status(lambda s: s.state == m.State.IDLE, 10.0)
    assert st.position_steps == 1200 and dev.stats()["position_steps"] == home + 1200  # STEP/DIR counted
    p.ack(m.Move(target_um=1000, speed_um_s=10000))
    p.wait_status(lambda s: s.state == m.State.IDLE, 10.0)
    assert dev.stats()["position_steps"] == home + 400
    p.ack(m.Tare())
    st = p.wait_status(lambda s: s.state == m.State.IDLE and bool(s.flags & m.Flag.TARED), 10.0)
    assert abs(st.load_counts) < 5 * NOISE_N * COUNTS_PER_N
    p.ack(m.SetVacuum(target_pa=30000))  # pump and valve pins drive the plant's vacuum
    st = p.wait_status(lambda s: s.vacuum_pa > 29000, 10.0)
    plant_pa = dev.stats()["vacuum_kpa"] * 1000
    assert abs(st.vacuum_pa - plant_pa) < 1500, (st.vacuum_pa, plant_pa)
    assert not st.flags & m.Flag.VENT_OPEN and dev.stats()["outputs"] & 4 == 0  # vent pin energised (closed)
    p.ack(m.Vent())
    p.wait_status(lambda s: s.vacuum_pa < 1000, 10.0)


def test_smoke_campaign_hil_peaks_match_plant(tmp_path: Path, built: Built) -> None:
    from jamrig.campaign.runner import run_campaign

    held: dict[str, object] = {}
    out = tmp_path / "smoke-hil.h5"
    result = run_campaign(SMOKE, out, backend="hil", seed=2, on_session=lambda s: held.setdefault("s", s))
    assert result.ended == "complete"
    rec = read_recording(out)
    assert rec.attrs["device_kind"] == "firmware" and rec.attrs["backend"] == "hil"
    cycles = rec.complete()
    assert [c.setpoint_kpa for c in cycles] == [20.0, 20.0, 40.0, 40.0]
    dev = held["s"].rig.sim  # type: ignore[attr-defined]
    grips = dev.grips
    assert len(grips) == 4 and all(g["released"] for g in grips)
    for c, g in zip(cycles, grips, strict=True):
        # The firmware's CYCLE_RESULT peak is the plant's true force at the HX711's conversions within
        # the load cell's noise; the recording's peak (analysis.peaks on the 100 Hz telemetry) and the
        # holding force at release also allow for what the force rises between two conversions.
        rise = 4.0 * 1.0 / 80.0  # grip stiffness N/mm x lift mm/s / HX711 Hz
        truth = g["peak_force_sampled_n"]
        assert abs(c.firmware_peak_force_n - truth) < 5 * NOISE_N, (c.firmware_peak_force_n, g)
        assert abs(c.peak_force_n - truth) < 5 * NOISE_N + rise, (c.peak_force_n, g)
        assert abs(c.peak_force_n - g["hold_terms"]["force_n"]) < 5 * NOISE_N + rise, (c.peak_force_n, g)
    # the emulator ran the whole campaign in emulated time (its speed is a bench figure, not a test's)
    assert dev.stats()["emulated_s"] >= sum(float(c.traces["t_s"][-1]) for c in cycles)


def test_safety_timings_emulated(hil_real_time: tuple[HilDevice, Probe]) -> None:
    dev, p = hil_real_time
    t = abort_to_vent(dev, p)
    assert 0 < t.ms <= 5.0, t
    t = heartbeat_to_safe(dev, p, timeout_ms=500)
    assert 500 <= t.ms <= 505, t
    t = over_vacuum_to_vent(dev, p, trip_pa=20000)
    assert 0 < t.ms <= 5.0, t


def test_a_silent_host_slows_the_emulation_and_still_loses_the_watchdog(hil: tuple[HilDevice, Probe]) -> None:
    """A host that stops talking (stalled by a loaded machine, or on purpose) gets wall time: the bridge paces
    the emulation at SILENT_SPEED until the host speaks again, while the firmware's watchdog still runs out in
    emulated time and faults."""
    dev, p = hil
    p.pump(0.3)
    assert dev.stats()["pace_speed"] == dev.max_speed  # heartbeating
    p.heartbeat_s = None
    since = len(p.got.events)
    p.pump(2 * HOST_SILENT_S)  # the silence is noticed
    assert dev.stats()["pace_speed"] == SILENT_SPEED
    ev = p.wait_event(lambda e: isinstance(e, m.Fault), 30.0, since)
    assert isinstance(ev, m.Fault) and ev.code == m.FaultCode.HEARTBEAT_LOST, ev
    st = p.status()
    assert st.state == m.State.FAULTED and st.fault == m.FaultCode.HEARTBEAT_LOST, st
    p.pump(0.05)
    assert dev.stats()["pace_speed"] == dev.max_speed  # the host spoke: full pace again
