"""Scripts get the CLI's guarantees: leaving the session ends the file with a reason and the plan that ran, each
cycle records what it was sent, and a script run again continues its file instead of failing."""

from __future__ import annotations

from pathlib import Path

import pytest

from jamrig.campaign.session import CycleOptions, Session
from jamrig.recording import read_recording

SMOKE = Path(__file__).resolve().parents[2] / "examples" / "smoke.toml"


def test_a_script_ends_its_file_and_records_what_ran(tmp_path: Path) -> None:
    out = tmp_path / "scripted.h5"
    with Session.connect("sim", SMOKE) as s:
        s.open_recording(out)
        s.run_cycle(40.0)
        s.run_cycle(20.0, 2, options=CycleOptions(settle_s=0.25, conditioning=False))
        assert read_recording(out, traces=False).ended == "running"
    rec = read_recording(out, traces=False)
    assert rec.ended == "complete"
    assert rec.plan == [{"index": 1, "setpoint_kpa": 40.0, "repeat": 1},
                        {"index": 2, "setpoint_kpa": 20.0, "repeat": 2}]
    second = rec.cycles[1]
    assert second.cycle_params["settle_ms"] == 250 and second.cycle_params["conditioning_pulses"] == 0
    events = [e["kind"] for e in rec.run_events]
    assert events[0] == "start" and events[-1] == "end"


def test_an_exception_in_the_script_is_the_reason_the_file_gives(tmp_path: Path) -> None:
    out = tmp_path / "broken.h5"
    with pytest.raises(RuntimeError, match="analysis went wrong"), Session.connect("sim", SMOKE) as s:
        s.open_recording(out)
        s.run_cycle(20.0)
        raise RuntimeError("analysis went wrong")
    rec = read_recording(out, traces=False)
    assert rec.ended == "interrupted: RuntimeError: analysis went wrong"
    assert len(rec.complete()) == 1


def test_running_a_script_again_continues_its_file(tmp_path: Path) -> None:
    out = tmp_path / "again.h5"
    for _ in range(2):
        with Session.connect("sim", SMOKE) as s:
            s.open_recording(out, resume=True)
            s.run_cycle(20.0)
            s.run_cycle(40.0)
    rec = read_recording(out, traces=False)
    assert rec.ended == "complete"
    assert [c.plan_index for c in rec.cycles] == [1, 2, 3, 4]
    assert [p["index"] for p in rec.plan] == [1, 2, 3, 4]
    assert len(rec.link_runs) == 2  # each run's own link counters
    with Session.connect("sim", SMOKE) as s, pytest.raises(FileExistsError, match="resume=True"):
        s.open_recording(out)
