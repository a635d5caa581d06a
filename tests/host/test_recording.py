"""Recording files: layout and units, export round trip, atomic updates that survive kill -9."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest

from jamrig.recording import CycleData, RecordingWriter, RunMeta, read_recording
from jamrig.recording.model import TRACE_COLUMNS
from jamrig.recording.writer import read_journal

WRITER_SCRIPT = r"""
import sys, numpy as np
from jamrig.recording import CycleData, RecordingWriter, RunMeta
from jamrig.recording.model import TRACE_COLUMNS
path = sys.argv[1]
w = RecordingWriter(path)
w.create(RunMeta(created="t", host_version="0", firmware_version="0.1.0", protocol_schema_hash="0x0",
                 device_kind="simulated", backend="sim", campaign_toml="name='k'", campaign_name="k",
                 order_seed=-1, calibration="{}", plan="[]"))
print("created", flush=True)
for i in range(1, 10000):
    n = 5000
    w.begin_journal(i, 10.0, i, "t")
    w.journal_samples([(k, k, k, k, k, 6, 0) for k in range(100)])
    w.add_cycle(CycleData(plan_index=i, setpoint_kpa=10.0, repeat=i, status="complete", started="t",
                          traces={**{c: np.zeros(n) for c in TRACE_COLUMNS}, "force_n": np.full(n, float(i))}))
    print("added", i, flush=True)
"""


def meta(**kw: object) -> RunMeta:
    base = dict(created="2026-12-13T12:00:00+00:00", host_version="0.1.0", firmware_version="0.1.0",
                protocol_schema_hash="0x19EDB382", device_kind="simulated", backend="sim",
                campaign_toml='name = "t"\n', campaign_name="t", order_seed=-1, calibration="{}",
                plan=json.dumps([{"index": 1, "setpoint_kpa": 20.0, "repeat": 1}]))
    base.update(kw)
    return RunMeta(**base)  # type: ignore[arg-type]


def cycle(i: int, n: int = 50, status: str = "complete") -> CycleData:
    t = np.arange(n) * 0.01
    return CycleData(plan_index=i, setpoint_kpa=20.0, repeat=i, status=status, started="2026-12-13T12:00:01",
                     peak_force_n=1.5 * i,
                     traces={"t_s": t, "position_mm": t * 2, "pressure_kpa": np.full(n, 20.0),
                             "force_n": np.sin(t), "phase": np.minimum(6, 1 + np.arange(n) // 9),
                             "load_counts": np.arange(n), "position_steps": np.arange(n) * 8,
                             "vacuum_pa": np.full(n, 20000), "sample_counter": np.arange(n), "flags": np.zeros(n)})


def test_layout_units_and_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "r.h5"
    w = RecordingWriter(path)
    w.create(meta(), {"frames_ok": 0})
    w.add_cycle(cycle(1), {"frames_ok": 10, "crc_errors": 1})
    w.add_cycle(cycle(2, status="aborted"))
    w.finish("complete", {"frames_ok": 20})
    with h5py.File(path) as f:
        assert f.attrs["schema"] == "jamrig-recording/1"
        assert f.attrs["ended"] == "complete"
        assert sorted(f["cycles"]) == ["0001", "0002"]
        g = f["cycles/0001"]
        for col, (_, unit) in TRACE_COLUMNS.items():
            assert g[col].attrs["unit"] == unit
        assert g.attrs["repeat"] == 1 and g.attrs["setpoint_kpa"] == 20.0
        assert f["link"].attrs["frames_ok"] == 20 and f["link"].attrs["crc_errors"] == 1
    rec = read_recording(path)
    assert [c.status for c in rec.cycles] == ["complete", "aborted"]
    np.testing.assert_allclose(rec.cycles[0].traces["force_n"], cycle(1).traces["force_n"])
    assert len(rec.complete()) == 1


def test_create_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "r.h5"
    RecordingWriter(path).create(meta())
    with pytest.raises(FileExistsError, match="--resume"):
        RecordingWriter(path).create(meta())


def test_export_csv_round_trip(tmp_path: Path) -> None:
    from jamrig.cli import main

    path = tmp_path / "r.h5"
    w = RecordingWriter(path)
    w.create(meta())
    for i in (1, 2, 3):
        w.add_cycle(cycle(i))
    w.add_cycle(cycle(4, status="faulted"))
    # the cycles are too short for analysis (5 lift samples): the default export refuses, --all writes them
    assert main(["export", str(path), "--summary", str(tmp_path / "none.csv")]) == 1
    assert main(["export", str(path), "--all", "--csv", str(tmp_path / "t.csv"), "--summary",
                 str(tmp_path / "s.csv")]) == 0
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0] == "setpoint_kpa,repeat,t_s,position_mm,pressure_kpa,force_n,phase"
    df = pd.read_csv(tmp_path / "t.csv")
    assert len(df) == 3 * 50  # the faulted cycle is not exported
    for i in (1, 2, 3):
        part = df[df["repeat"] == i]
        # written to 5 decimals: one load-cell count at 20,000 counts/N
        np.testing.assert_allclose(part["force_n"], cycle(i).traces["force_n"], rtol=0, atol=0.5e-5)
        np.testing.assert_array_equal(part["phase"], cycle(i).traces["phase"])
    assert (tmp_path / "s.csv").read_text().splitlines()[0] == "setpoint_kpa,repeat,peak_force_n"
    s = pd.read_csv(tmp_path / "s.csv")
    np.testing.assert_allclose(s["peak_force_n"], [1.5, 3.0, 4.5])


def test_journal_keeps_the_cycle_in_progress(tmp_path: Path) -> None:
    w = RecordingWriter(tmp_path / "r.h5")
    w.create(meta())
    w.begin_journal(7, 40.0, 3, "t0")
    w.journal_samples([(i, 1000 * i, 8 * i, 40000, 5 * i, 6, 1) for i in range(10)])
    head, rows = read_journal(w.journal_path)  # type: ignore[misc]
    assert head["plan_index"] == 7 and head["repeat"] == 3
    assert len(rows) == 10 and rows["load_counts"][4] == 20
    with open(w.journal_path, "ab") as fh:  # a row cut short by a kill is dropped, not misread
        fh.write(b"\x01\x02\x03")
    assert len(read_journal(w.journal_path)[1]) == 10  # type: ignore[index]
    w.add_cycle(cycle(7))
    assert not w.journal_path.exists()


@pytest.mark.parametrize("delay_s", [0.3, 0.55, 0.8, 1.1, 1.4])
def test_kill_9_leaves_a_valid_file_with_every_completed_cycle(tmp_path: Path, delay_s: float) -> None:
    path = tmp_path / "k.h5"
    proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "created"
    time.sleep(delay_s)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    reported = [int(line.split()[1]) for line in proc.stdout.read().splitlines() if line.startswith("added")]
    assert reported, "the writer was killed before it finished a cycle: the test proved nothing"
    rec = read_recording(path)
    assert len(rec.cycles) >= (max(reported) if reported else 0)
    assert len(rec.cycles) <= (max(reported) if reported else 0) + 1  # at most the one being renamed
    for c in rec.cycles:
        assert c.n_samples == 5000 and float(c.traces["force_n"][0]) == c.repeat


def test_a_damaged_run_events_line_does_not_make_the_recording_unreadable(tmp_path: Path) -> None:
    path = tmp_path / "r.h5"
    w = RecordingWriter(path)
    w.create(meta())
    w.add_cycle(cycle(1), run_events=[{"kind": "start"}])
    with h5py.File(path, "r+") as f:
        text = f["run_events"][()].decode()
        del f["run_events"]
        f.create_dataset("run_events", data=text + "\nnot json{\n[1, 2]\n", dtype=h5py.string_dtype())
    rec = read_recording(path)
    kinds = [e["kind"] for e in rec.run_events]
    assert kinds.count("unreadable") == 2 and "start" in kinds
    assert len(rec.cycles) == 1


def test_link_counters_add_up_over_the_runs_of_a_file(tmp_path: Path) -> None:
    path = tmp_path / "r.h5"
    w = RecordingWriter(path)
    w.create(meta(), {"frames_ok": 10, "crc_errors": 2407})
    w.finish("interrupted: x", {"frames_ok": 12, "crc_errors": 2407})
    again = RecordingWriter(path)
    again.continue_run()
    again.add_cycle(cycle(1), {"frames_ok": 5, "crc_errors": 0})
    rec = read_recording(path)
    assert rec.link["crc_errors"] == 2407 and rec.link["frames_ok"] == 17
    assert rec.link_runs == [{"frames_ok": 12, "crc_errors": 2407}, {"frames_ok": 5, "crc_errors": 0}]
