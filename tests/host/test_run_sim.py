"""Whole campaigns on the simulated rig: peaks vs the plant's truth, Ctrl-C, kill -9 + resume, faults."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from jamrig.campaign import load_campaign, parse_campaign
from jamrig.campaign.control import RunControl
from jamrig.campaign.runner import run_campaign
from jamrig.campaign.session import Session
from jamrig.link.faults import FaultSpec
from jamrig.protocol import messages as m
from jamrig.recording import read_recording
from jamrig.rigs.base import CycleInterrupted

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "examples" / "smoke.toml"
JAMRIG = [sys.executable, "-m", "jamrig"]


def quick(setpoints: str = "[20.0, 40.0]", repeats: int = 2, extra: str = "") -> str:
    text = SMOKE.read_text()
    text = text.replace("setpoints_kpa = [20.0, 40.0]", f"setpoints_kpa = {setpoints}")
    text = text.replace("repeats = 2", f"repeats = {repeats}")
    return text.replace("settle_s = 2.0", "settle_s = 1.0") + extra


def wait_for_cycles(path: Path, n: int, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists():
            try:
                if len(read_recording(path, traces=False).cycles) >= n:
                    return
            except Exception:  # the file is being replaced right now; look again
                pass
        time.sleep(0.05)
    raise AssertionError(f"{path} did not reach {n} cycles in {timeout_s} s")


def wait_for_journal(path: Path, min_bytes: int = 2000, timeout_s: float = 30.0) -> None:
    """Until the cycle in progress has samples in its journal."""
    journal = path.with_name(path.name + ".journal")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if journal.exists() and journal.stat().st_size > min_bytes:
            return
        time.sleep(0.01)
    raise AssertionError(f"no cycle in progress in {path} after {timeout_s} s")


def test_smoke_campaign_peaks_match_the_plant_truth(tmp_path: Path) -> None:
    out = tmp_path / "smoke.h5"
    result = run_campaign(load_campaign(SMOKE), out, backend="sim", seed=4)
    assert result.ended == "complete"
    rec = read_recording(out)
    assert rec.ended == "complete" and len(rec.complete()) == 4
    assert [(c.setpoint_kpa, c.repeat) for c in rec.cycles] == [(20, 1), (20, 2), (40, 1), (40, 2)]
    truth = result.sim_truth
    assert truth is not None and len(truth) == 4
    for c, t in zip(rec.cycles, truth, strict=True):
        phases = c.traces["phase"]
        assert list(np.unique(phases)) == [1, 2, 3, 4, 5, 6]
        assert np.all(np.diff(phases.astype(int)) >= 0)  # phases in order
        assert c.samples_lost == 0
        # the extracted holding force matches the plant's true peak within the load cell's noise
        assert c.peak_force_n == pytest.approx(t.peak_force_sampled_n, abs=0.05 + 0.02 * t.peak_force_sampled_n)
        assert np.all(np.diff(c.traces["sample_counter"].astype(np.int64)) == 1)
        lift = phases == 6
        assert np.nanmax(c.traces["pressure_kpa"][lift]) == pytest.approx(c.setpoint_kpa, abs=2.0)
    assert rec.link["samples_lost"] == 0
    assert rec.attrs["device_kind"] == "simulated" and rec.attrs["backend"] == "sim"
    assert "campaign_toml" in rec.attrs and rec.attrs["protocol_schema_hash"].startswith("0x")


def test_run_over_a_faulty_link_completes_with_all_samples_accounted(tmp_path: Path) -> None:
    out = tmp_path / "faulty.h5"
    c = parse_campaign(quick("[30.0]", 2))
    result = run_campaign(c, out, backend="sim", link_faults=FaultSpec(ber=2e-4, seed=3), seed=2)
    assert result.ended == "complete"
    rec = read_recording(out)
    assert len(rec.complete()) == 2
    assert rec.link["retransmits"] + rec.link["crc_errors"] > 0
    for cyc in rec.cycles:
        span = int(cyc.traces["sample_counter"][-1]) - int(cyc.traces["sample_counter"][0]) + 1
        assert cyc.n_samples + cyc.samples_lost == span
        assert np.isfinite(cyc.peak_force_n) and cyc.peak_force_n > 0


def test_device_fault_interrupts_the_run_and_resume_finishes_it(tmp_path: Path) -> None:
    out = tmp_path / "fault.h5"
    c = parse_campaign(quick("[20.0, 40.0]", 2))

    def break_pump(s: Session) -> None:
        s.rig.sim.inject(pump_failure=True)

    result = run_campaign(c, out, backend="sim", on_session=break_pump)
    assert result.ended.startswith("interrupted") and "pressure_timeout" in result.ended
    # the operator reads what the fault means, its values and what to do, not just its name
    assert "target vacuum not reached in time (vacuum in Pa: " in result.ended, result.ended
    assert "what to do: the target was not reached: look for a leak" in result.ended
    rec = read_recording(out)
    assert rec.cycles[-1].status == "faulted" and rec.cycles[-1].fault == "pressure_timeout"
    assert not rec.complete()
    resumed = run_campaign(None, out, backend="sim", resume=True)
    assert resumed.ended == "complete"
    rec = read_recording(out)
    assert sorted(c.plan_index for c in rec.complete()) == [1, 2, 3, 4]
    assert any(e["kind"] == "resume" for e in rec.run_events)


def test_stop_request_finishes_the_cycle_then_stops(tmp_path: Path) -> None:
    out = tmp_path / "stop.h5"
    control = RunControl()
    seen: list[int] = []

    def on_progress(p: object) -> None:
        if p.done >= 1 and not seen:  # type: ignore[attr-defined]
            seen.append(1)
            control.interrupt()

    result = run_campaign(parse_campaign(quick()), out, backend="sim", control=control, on_progress=on_progress)
    assert result.ended == "stopped"
    rec = read_recording(out)
    assert rec.ended == "stopped" and [c.status for c in rec.cycles] == ["complete"]


def _spawn_run(out: Path, campaign: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([*JAMRIG, "run", str(campaign), "--backend", "sim", "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def test_ctrl_c_once_stops_after_the_cycle_twice_aborts(tmp_path: Path) -> None:
    camp = tmp_path / "c.toml"
    camp.write_text(quick("[20.0, 40.0]", 3))
    out1 = tmp_path / "once.h5"
    p = _spawn_run(out1, camp)
    wait_for_cycles(out1, 1)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 0, stderr
    assert "finishing this cycle" in stderr
    rec = read_recording(out1)
    assert rec.ended == "stopped" and all(c.status == "complete" for c in rec.cycles)
    assert 1 <= len(rec.cycles) < 6
    assert f"resume with: jamrig run --resume {out1}" in stdout

    out2 = tmp_path / "twice.h5"
    p = _spawn_run(out2, camp)
    wait_for_cycles(out2, 1)
    wait_for_journal(out2)  # inside the next cycle
    p.send_signal(signal.SIGINT)
    time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, stderr = p.communicate(timeout=60)
    assert "aborting now" in stderr
    rec = read_recording(out2)
    assert rec.ended == "aborted"
    assert rec.cycles[-1].status == "aborted"
    assert all(c.status == "complete" for c in rec.cycles[:-1])


def test_kill_9_of_the_host_then_resume_repeats_the_interrupted_cycle(tmp_path: Path) -> None:
    camp = tmp_path / "c.toml"
    camp.write_text(quick("[20.0, 40.0]", 2))
    out = tmp_path / "killed.h5"
    p = _spawn_run(out, camp)
    wait_for_cycles(out, 1)
    wait_for_journal(out)  # part-way through cycle 2: its samples are in the journal
    p.send_signal(signal.SIGKILL)
    p.wait()
    rec = read_recording(out)  # opens: the file was never half-written
    assert rec.ended == "running" and len(rec.complete()) >= 1
    done_before = len(rec.complete())
    r = subprocess.run([*JAMRIG, "run", "--resume", str(out), "--quiet"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rec = read_recording(out)
    assert rec.ended == "complete"
    assert sorted(c.plan_index for c in rec.complete()) == [1, 2, 3, 4]
    # the cycle in progress at the kill was kept as interrupted, and repeated, never merged
    interrupted = [c for c in rec.cycles if c.status == "interrupted"]
    assert len(interrupted) == 1 and interrupted[0].plan_index == done_before + 1
    assert interrupted[0].n_samples > 0
    assert len(rec.cycles) == 5


def test_scripted_bisect_example_finds_the_collapse(tmp_path: Path) -> None:
    out = tmp_path / "bisect.h5"
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "bisect_collapse.py"), "--out", str(out),
                        "--tol", "6"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    line = next(s for s in r.stdout.splitlines() if s.startswith("holding force collapses at"))
    collapse_kpa = float(line.split()[4])
    assert 40.0 < collapse_kpa < 70.0  # membrane stretch with onset 45 kPa
    rec = read_recording(out)
    assert len(rec.complete()) == len(rec.cycles) >= 6
    assert rec.ended == "complete" and len(rec.plan) == len(rec.cycles)  # the script's file ends like the CLI's


def test_campaign_checked_against_the_device_limits_before_anything_moves(tmp_path: Path) -> None:
    from jamrig.campaign import CampaignError

    c = parse_campaign(quick("[20.0]", 1).replace("sample_rate_hz = 100", "sample_rate_hz = 900"))
    out = tmp_path / "limits.h5"
    with pytest.raises(CampaignError, match=r"sample_rate_hz = 900: above the device's maximum"):
        run_campaign(c, out, backend="sim")
    assert not out.exists()


def test_each_cycle_records_what_it_ran_with(tmp_path: Path) -> None:
    """The RUN_CYCLE parameters actually sent (a per-cycle override included) and the device each cycle ran on."""
    from jamrig.campaign.session import CycleOptions
    from jamrig.protocol import contract
    from jamrig.protocol import messages as m

    camp = parse_campaign(quick(setpoints="[20.0]", repeats=1))
    out = tmp_path / "scripted.h5"
    with Session.connect("sim", camp, seed=3) as s:
        s.open_recording(out)
        s.run_cycle(20.0)
        s.run_cycle(30.0, options=CycleOptions(settle_s=0.25, conditioning=False))
    rec = read_recording(out, traces=False)
    first, second = rec.cycles
    assert contract.physical(m.CycleParams(**first.cycle_params), "settle_ms") == camp.vacuum.settle_s
    assert second.cycle_params["settle_ms"] == 250 and second.cycle_params["conditioning_pulses"] == 0
    assert second.cycle_params["target_vacuum_pa"] == 30000
    for c in rec.cycles:
        assert c.ran_on == {"backend": "sim", "device_kind": "simulated", "firmware_version": "0.1.0",
                            "schema_hash": f"0x{m.SCHEMA_HASH:08X}"}


def _interrupted_recording(tmp_path: Path, name: str = "run.h5") -> Path:
    """A recording stopped after its first cycle (Ctrl-C semantics), on the simulated rig."""
    out = tmp_path / name
    control = RunControl()

    def on_progress(p: object) -> None:
        if getattr(p, "done", 0) >= 1:
            control.request_stop()

    result = run_campaign(parse_campaign(quick()), out, backend="sim", control=control, on_progress=on_progress)
    assert result.ended == "stopped"
    return out


def _pretend_recorded_on(path: Path, backend: str, port: str) -> None:
    import h5py

    with h5py.File(path, "r+") as f:
        f.attrs["backend"] = backend
        f.attrs["port"] = port


def test_resume_reconnects_to_the_recorded_backend_and_refuses_another(tmp_path: Path) -> None:
    from jamrig.campaign.runner import ResumeError
    from jamrig.link import LinkError

    out = _interrupted_recording(tmp_path)
    _pretend_recorded_on(out, "serial", str(tmp_path / "no-such-port"))
    before = read_recording(out, traces=False)
    # no backend named: the recorded serial port is what it tries, never the simulated rig
    with pytest.raises(LinkError, match="no-such-port does not exist") as err:
        run_campaign(None, out, resume=True)
    assert "jamrig ports" in str(err.value)
    # another backend named: refused, and the file is as it was
    with pytest.raises(ResumeError, match="--switch-backend"):
        run_campaign(None, out, backend="sim", resume=True)
    after = read_recording(out, traces=False)
    assert len(after.cycles) == len(before.cycles) and after.ended == before.ended
    # named and acknowledged: it continues, and each new cycle says what it ran on
    done = run_campaign(None, out, backend="sim", resume=True, switch_backend=True)
    assert done.ended == "complete"
    rec = read_recording(out, traces=False)
    assert {c.ran_on["backend"] for c in rec.cycles} == {"sim"}


def test_resume_sums_the_link_counters_and_keeps_each_run(tmp_path: Path) -> None:
    out = _interrupted_recording(tmp_path)
    first = read_recording(out, traces=False)
    assert len(first.link_runs) == 1 and first.link["frames_ok"] > 0
    run_campaign(None, out, resume=True)
    rec = read_recording(out, traces=False)
    assert len(rec.link_runs) == 2
    for key in ("frames_ok", "crc_errors", "retransmits"):
        assert rec.link[key] == sum(r[key] for r in rec.link_runs)
    assert rec.link_runs[0] == first.link_runs[0] and rec.link["frames_ok"] > first.link["frames_ok"]


def test_resuming_a_complete_recording_does_not_contact_the_rig(tmp_path: Path) -> None:
    out = tmp_path / "done.h5"
    assert run_campaign(parse_campaign(quick("[20.0]", 1)), out, backend="sim").ended == "complete"
    _pretend_recorded_on(out, "serial", str(tmp_path / "no-such-port"))  # a connection attempt would fail
    again = run_campaign(None, out, resume=True)
    assert again.ended == "complete" and again.cycles == []


def test_a_command_refused_for_a_latched_fault_names_the_fault_and_the_fix() -> None:
    camp = parse_campaign(quick("[20.0]", 1))
    with Session.connect("sim", camp) as s:
        s.rig.sim.inject(estop=True)
        deadline = time.monotonic() + 5.0
        while s.rig.status().state != m.State.FAULTED:
            assert time.monotonic() < deadline, "the e-stop did not fault the simulated device"
            time.sleep(0.02)
        with pytest.raises(CycleInterrupted) as info:
            s.run_cycle(20.0)
    reason = info.value.reason
    assert reason.startswith("device refused RUN_CYCLE: faulted: device fault estop: emergency stop input active")
    assert "what to do: the emergency stop is pressed: release it once the rig is safe" in reason
