"""Cycle verdicts (lost samples, gaps in the lift, missing phases) honoured by analyze, export and reconcile; and
input files with rows out of order, values in the wrong unit or duplicated cycles refused with the row and the fix."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from campaigns import linear_law, peaks, plan, traces

from jamrig.cli import main as jamrig
from jamrig.recording import CycleData, RecordingWriter, RunMeta, read_recording
from jamrig.recording.model import TRACE_COLUMNS
from jamrig_analysis.io import InputError, load
from jamrig_analysis.quality import judge_cycle
from jamrig_analysis.reconcile import reconcile
from jamrig_analysis.summary import analyze

RATE_HZ = 50.0


def campaign(seed: int = 1, repeats: int = 3) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    cyc = peaks(plan((0.0, 20.0, 40.0, 60.0), repeats, rng, order="as_written"), linear_law, rng)
    return traces(cyc, rng, rate_hz=RATE_HZ)


def one_cycle(tr: pd.DataFrame, sp: float = 40.0, rep: int = 2) -> pd.DataFrame:
    return tr[(tr.setpoint_kpa == sp) & (tr.repeat == rep)].reset_index(drop=True)


# ---------------------------------------------------------------------------------------------
# the verdict on one cycle

def test_a_whole_cycle_is_good() -> None:
    c = one_cycle(campaign())
    q = judge_cycle(c.t_s.to_numpy(), c.phase.to_numpy(), samples_lost=0, recorded=True)
    assert q.verdict == "good" and q.reasons == ()


@pytest.mark.parametrize(("lost_fraction", "verdict"), [(0.005, "good"), (0.05, "flagged"), (0.6, "excluded")])
def test_lost_samples_flag_then_exclude(lost_fraction: float, verdict: str) -> None:
    c = one_cycle(campaign())
    n = len(c)
    lost = round(lost_fraction * n / (1 - lost_fraction))
    q = judge_cycle(c.t_s.to_numpy(), c.phase.to_numpy(), samples_lost=lost, recorded=True)
    assert q.verdict == verdict, q
    if verdict != "good":
        assert "of its samples lost" in q.text
        assert abs(q.samples_lost_fraction - lost_fraction) < 0.01


def test_a_gap_inside_the_lift_flags_or_excludes() -> None:
    c = one_cycle(campaign())
    lift = np.flatnonzero(c.phase.to_numpy() == 6)
    short = c.drop(index=lift[10:16])  # 6 samples (0.12 s at 50 Hz): flagged
    q = judge_cycle(short.t_s.to_numpy(), short.phase.to_numpy(), recorded=True)
    assert q.verdict == "flagged" and "gap inside the lift" in q.text
    long = c.drop(index=lift[5:30])  # half a second: the peak may be in it
    q = judge_cycle(long.t_s.to_numpy(), long.phase.to_numpy(), recorded=True)
    assert q.verdict == "excluded" and "gap without samples inside the lift" in q.text


def test_a_whole_cycle_missing_its_jam_phase_is_excluded_but_a_lift_only_trace_is_not() -> None:
    c = one_cycle(campaign())
    no_jam = c[c.phase != 5]
    q = judge_cycle(no_jam.t_s.to_numpy(), no_jam.phase.to_numpy(), recorded=True)
    assert q.verdict == "excluded" and "5 jam" in q.text
    lift_only = c[c.phase == 6]
    assert judge_cycle(lift_only.t_s.to_numpy(), lift_only.phase.to_numpy(), recorded=False).verdict == "good"


def test_one_row_is_not_a_cycle() -> None:
    q = judge_cycle(np.array([0.0]), np.array([6]))
    assert q.verdict == "excluded" and "1 lift sample(s)" in q.text


# ---------------------------------------------------------------------------------------------
# a recording with a damaged cycle: analyze, export and reconcile all leave it out and say so

def write_recording(path: Path, tr: pd.DataFrame, lost: dict[tuple[float, int], int] | None = None,
                    duplicate: tuple[float, int] | None = None) -> None:
    w = RecordingWriter(path)
    w.create(RunMeta(created="t", host_version="0", firmware_version="0.1.0", protocol_schema_hash="0x0",
                     device_kind="simulated", backend="sim", campaign_toml="", campaign_name="q", order_seed=-1,
                     calibration="{}", plan="[]"))
    groups = list(tr.groupby(["setpoint_kpa", "repeat"], sort=False))
    if duplicate is not None:
        groups.append(next(g for g in groups if g[0] == duplicate))
    for i, ((sp, rep), g) in enumerate(groups, start=1):
        cols = {c: g[c].to_numpy() for c in ("t_s", "position_mm", "pressure_kpa", "force_n", "phase")}
        cols |= {c: np.zeros(len(g)) for c in TRACE_COLUMNS if c not in cols}  # the raw device columns
        w.add_cycle(CycleData(plan_index=i, setpoint_kpa=float(sp), repeat=int(rep), status="complete", started="t",
                              peak_force_n=float(g.force_n[g.phase == 6].max()),
                              samples_lost=(lost or {}).get((float(sp), int(rep)), 0), traces=cols))


def test_a_cycle_that_lost_most_of_its_samples_is_left_out_and_named(tmp_path: Path, capsys) -> None:
    tr = campaign()
    damaged = one_cycle(tr)
    keep = damaged.index[::3]  # two thirds of the samples lost, the lift's peak region included
    tr = pd.concat([tr[~((tr.setpoint_kpa == 40.0) & (tr.repeat == 2))], damaged.loc[keep]], ignore_index=True)
    path = tmp_path / "lossy.h5"
    write_recording(path, tr, lost={(40.0, 2): 2 * len(keep)})
    data = load(path)
    assert len(data.cycles) == 11 and ((data.cycles.setpoint_kpa == 40.0) & (data.cycles.repeat == 2)).sum() == 0
    (row,) = data.excluded.itertuples(index=False)
    assert (row.setpoint_kpa, row.repeat) == (40.0, 2) and "67 % of its samples lost" in row.reasons

    result = analyze(path, tmp_path / "an")
    fit = json.loads((tmp_path / "an" / "fit.json").read_text())
    assert fit["n_cycles"] == 11 and fit["excluded_cycles"][0]["repeat"] == 2
    assert jamrig(["analyze", str(path), "--out", str(tmp_path / "an2")]) == 0
    out = capsys.readouterr().out
    assert "recording cycle 40 kPa repeat 2 (/cycles/0012) excluded: 67 % of its samples lost" in out
    assert len(result.cycles) == 11

    assert jamrig(["export", str(path), "--summary", str(tmp_path / "s.csv"), "--csv", str(tmp_path / "t.csv")]) == 0
    assert "excluded" in capsys.readouterr().err
    summary = pd.read_csv(tmp_path / "s.csv")
    assert len(summary) == 11  # export keeps exactly the cycles analyze uses
    assert pd.read_csv(tmp_path / "t.csv").groupby(["setpoint_kpa", "repeat"]).ngroups == 11

    sim_csv = tmp_path / "sim.csv"
    campaign(seed=9).to_csv(sim_csv, index=False)
    rep = reconcile(sim_csv, path, tmp_path / "rc")
    notes = rep.doc["inputs"]["messages"]
    assert any("recording cycle 40 kPa repeat 2" in n and "excluded" in n for n in notes), notes
    assert "excluded: 67 % of its samples lost" in (tmp_path / "rc" / "report.md").read_text()


def test_a_duplicated_cycle_is_left_out_by_analyze_and_export_alike(tmp_path: Path) -> None:
    path = tmp_path / "dup.h5"
    write_recording(path, campaign(repeats=1), duplicate=(40.0, 1))
    assert len(read_recording(path).cycles) == 5
    data = load(path)
    assert len(data.cycles) == 4
    assert "a second copy of /cycles/0003" in data.excluded.iloc[0]["reasons"]
    assert jamrig(["export", str(path), "--summary", str(tmp_path / "s.csv")]) == 0
    assert len(pd.read_csv(tmp_path / "s.csv")) == 4


# ---------------------------------------------------------------------------------------------
# hand-made inputs refused with the row and the fix

def test_rows_out_of_time_order_are_refused_with_the_row_and_the_fix(tmp_path: Path) -> None:
    tr = campaign()
    shuffled = tr.sample(frac=1.0, random_state=3)
    p = tmp_path / "shuffled.csv"
    shuffled.to_csv(p, index=False)
    with pytest.raises(InputError, match=r"data row \d+ \(line \d+\): t_s goes back") as info:
        load(p)
    assert "sort the rows by setpoint_kpa, repeat, t_s" in str(info.value)


def test_a_cycle_appended_twice_to_a_trace_csv_is_refused(tmp_path: Path) -> None:
    tr = campaign()
    p = tmp_path / "twice.csv"
    pd.concat([tr, one_cycle(tr)], ignore_index=True).to_csv(p, index=False)
    with pytest.raises(InputError, match="a duplicated cycle"):
        load(p)


@pytest.mark.parametrize(
    ("column", "scale", "needle"),
    [
        ("setpoint_kpa", 1000.0, "is it in Pa? divide by 1000"),
        ("pressure_kpa", 1000.0, "is the column in Pa? divide by 1000"),
        ("force_n", 1000.0, "is it in mN? divide by 1000"),
        ("pressure_kpa", -1.0, "flip the sign"),
        ("setpoint_kpa", -1.0, "drop the sign"),
    ],
)
def test_values_in_the_wrong_unit_are_refused(tmp_path: Path, column: str, scale: float, needle: str) -> None:
    tr = campaign()
    tr[column] = tr[column] * scale
    p = tmp_path / f"{column}.csv"
    tr.to_csv(p, index=False)
    with pytest.raises(InputError, match=rf"column '{column}', data row \d+ \(line \d+\)") as info:
        load(p)
    assert needle in str(info.value)


def test_a_gauge_that_reads_several_kpa_below_zero_at_vent_is_read_not_refused(tmp_path: Path) -> None:
    tr = campaign()
    tr["pressure_kpa"] = tr["pressure_kpa"] - 7.0  # a gauge offset: it reads -7 kPa with the bag vented
    p = tmp_path / "offset.csv"
    tr.to_csv(p, index=False)
    data = load(p)
    assert len(data.cycles) == tr.groupby(["setpoint_kpa", "repeat"]).ngroups


def test_a_summary_in_mN_is_refused(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    s = peaks(plan((0.0, 40.0), 3, rng), linear_law, rng)[["setpoint_kpa", "repeat", "peak_force_n"]]
    s["peak_force_n"] *= 1000
    p = tmp_path / "mn.csv"
    s.to_csv(p, index=False)
    with pytest.raises(InputError, match="is it in mN"):
        load(p)


def test_a_one_row_trace_is_not_reconciled(tmp_path: Path) -> None:
    sim = tmp_path / "sim.csv"
    campaign().to_csv(sim, index=False)
    real = tmp_path / "one.csv"
    campaign().iloc[[-1]].to_csv(real, index=False)
    with pytest.raises(InputError, match=r"no usable cycle: every cycle is excluded .*1 lift sample"):
        reconcile(sim, real, tmp_path / "rc")
