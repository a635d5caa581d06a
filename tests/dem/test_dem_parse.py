"""Parser and recording mapping on LIGGGHTS output captured from a real ci-scale run (tests/dem/data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from jamrig.campaign.config import load_campaign
from jamrig.dem.deck import HISTORY_COLUMNS, PHASE_CUBE_OUT, build_model
from jamrig.dem.parse import LiggghtsOutputError, parse_history, parse_log
from jamrig.dem.record import CycleRun, cycle_traces, make_cycle
from jamrig.dem.scale import CI
from jamrig_analysis.peaks import extract_peak

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def captured():
    campaign = load_campaign(DATA / "campaign.toml")
    model = build_model(campaign, CI, seeds=2)
    settle = parse_history((DATA / "settle_history.txt").read_text())
    pressure = parse_history((DATA / "p10kpa_history.txt").read_text())
    return campaign, model, settle, pressure


def test_history_columns_and_phases(captured) -> None:
    _, model, settle, pressure = captured
    assert tuple(settle.columns) == HISTORY_COLUMNS
    s = model.steps
    assert len(settle) == s.settle_run // model.print_every_steps
    assert settle["step"][0] == model.print_every_steps and settle["step"][-1] == s.settle_run - 65  # every 100
    assert set(np.unique(settle["phase"])) == {1, 2, 4}
    assert set(np.unique(pressure["phase"])) == {5, 6}
    assert pressure["step"][0] > s.settle_run and pressure["step"][-1] <= s.settle_run + s.pressure_run
    assert np.all(settle["atoms"] == 1000) and np.all(pressure["atoms"] == 1000)
    # the membrane pressure ramps to the setpoint, the servo plate then carries it over the cross-section
    p = pressure["pressure_pa"]
    assert p[0] < 2000.0 and np.all(np.diff(p) >= -1e-9) and p[-1] == pytest.approx(10_000.0)
    late5 = (pressure["phase"] == 5) & (p == 10_000.0)
    plate_kpa = pressure["plate_fz_n"][late5][-10:] / model.container_edge_m**2 / 1000.0
    assert np.median(plate_kpa) == pytest.approx(10.0, rel=0.15)
    # the grains press the cube down before the lift and pull it up during it
    assert pressure["cube_fz_n"][pressure["phase"] == 5][-10:].mean() < 0.0
    assert pressure["cube_fz_n"][pressure["phase"] == 6].max() > 1.0


def test_history_errors_name_the_line() -> None:
    text = (DATA / "p10kpa_history.txt").read_text()
    cut = text[: text.rindex("\n", 0, len(text) - 1) + 30]  # last line cut mid-write: dropped
    assert len(parse_history(cut)) == len(parse_history(text)) - 1
    lines = text.splitlines(keepends=True)
    bad = [*lines[:5], "28500 5 0.1 nan 0.3\n", *lines[6:]]
    with pytest.raises(LiggghtsOutputError, match=r"h\.txt: line 6: expected 9 finite numbers"):
        parse_history("".join(bad), "h.txt")
    with pytest.raises(LiggghtsOutputError, match="line 1 has columns"):
        parse_history("# step force\n1 2\n")
    swapped = [*lines[:3], lines[4], lines[3], *lines[5:]]
    with pytest.raises(LiggghtsOutputError, match="steps must rise"):
        parse_history("".join(swapped))


def test_log_summary(captured) -> None:
    _, model, _, _ = captured
    settle = parse_log((DATA / "settle_log.liggghts").read_text())
    assert settle.version.startswith("LIGGGHTS-PUBLIC 3.8.0")
    assert settle.inserted == 1000
    assert [seg.steps for seg in settle.segments] == [model.steps.insert, model.steps.settle, model.steps.cube_in,
                                                      model.steps.hold]
    assert all(seg.atoms == 1000 and seg.procs == 1 for seg in settle.segments[1:])
    # LIGGGHTS' own check/timestep/gran agrees with ours
    assert settle.rayleigh_fraction == pytest.approx(model.timestep_check.rayleigh_fraction, rel=1e-3)
    assert 0.0 < settle.hertz_fraction < 0.15
    assert settle.errors == [] and settle.particle_steps_per_s > 1e5
    screen = parse_log((DATA / "settle_screen.txt").read_text())
    assert screen.steps == settle.steps and screen.inserted == 1000
    pressure = parse_log((DATA / "p10kpa_log.liggghts").read_text())
    assert [seg.steps for seg in pressure.segments] == [model.steps.pressure, model.steps.cube_out]
    err = parse_log("LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, x)\nERROR: Illegal fix command (./src/fix.cpp:1)\n")
    assert err.errors == ["ERROR: Illegal fix command (./src/fix.cpp:1)"]


def test_cycle_mapping_to_the_rig_columns(captured) -> None:
    campaign, model, settle, pressure = captured
    tr = cycle_traces(model, campaign.rig.contact_depth_mm, settle, pressure)
    n = len(tr["t_s"])
    assert n == len(settle) + len(pressure) and all(len(v) == n for v in tr.values())
    assert np.all(np.diff(tr["t_s"]) > 0) and tr["t_s"][-1] == pytest.approx(pressure["step"][-1] * 5e-6)
    ph = tr["phase"]
    assert list(dict.fromkeys(ph.tolist())) == [1, 2, 4, 5, 6]
    depth = campaign.rig.contact_depth_mm
    pos = tr["position_mm"]
    assert np.all(pos[ph <= 2] == depth)  # cube flush with the bed bottom: bag touching the cube
    assert pos[ph == 5] == pytest.approx(depth + 10.0)  # pressed 10 mm (half the cube) into the bed
    lift = pos[ph == 6]
    assert np.all(np.diff(lift) < 0) and lift[-1] == pytest.approx(depth - 2.0, abs=0.1)  # lifted 12 mm
    assert np.all(tr["pressure_kpa"][ph < 5] == 0.0) and tr["pressure_kpa"][-1] == pytest.approx(10.0)
    assert np.array_equal(tr["force_n"][-len(pressure):], pressure["cube_fz_n"])
    assert np.all(tr["load_counts"] == 0) and np.array_equal(tr["sample_counter"], np.arange(n))


def test_make_cycle_peak_is_the_analysis_peak(captured) -> None:
    campaign, model, settle, pressure = captured
    run = CycleRun(plan_index=2, setpoint_kpa=10.0, seed_index=0, insertion_seed=10007, settle=settle,
                   pressure=pressure, deck="deck", log_text="log", history_text="hist", started="t", wall_s=1.0)
    cycle = make_cycle(model, campaign, run)
    tr = cycle.traces
    pk = extract_peak(tr["t_s"], tr["position_mm"], tr["force_n"], tr["phase"])
    assert cycle.peak_force_n == pk.peak_force_n and cycle.repeat == 1 and cycle.status == "complete"
    assert cycle.peak_force_n == pytest.approx(2.286, abs=0.01)  # what the captured run recorded
    assert cycle.firmware_peak_force_n >= cycle.peak_force_n  # raw maximum, before spike rejection
    assert 0.0 < cycle.release_displacement_mm < 12.0
    kinds = [e["kind"] for e in cycle.events]
    assert kinds.count("PHASE_EVENT") == 5 and kinds[-1] == "CYCLE_RESULT"
    assert [e["phase"] for e in cycle.events if e["kind"] == "PHASE_EVENT"] == [1, 2, 4, 5, PHASE_CUBE_OUT]
