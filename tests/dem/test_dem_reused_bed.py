"""packing_history inside the DEM: each seed's cycles run one after another on the same bed (each pressure run
starts from the previous cycle's restart file, vented with the cube back in), so the bed's memory of an earlier
vacuum is the grains' own. Decks, the job order, and real ci-scale LIGGGHTS runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from dem_campaigns import dem_campaign

from jamrig.campaign.config import load_campaign
from jamrig.dem.deck import build_model
from jamrig.dem.effects import parse_effect
from jamrig.dem.jobs import RECYCLED, RESTART, job_deck, plan_jobs
from jamrig.dem.scale import get_scale
from jamrig.recording import read_recording

HISTORY = (parse_effect("packing_history"),)


def _model(tmp_path: Path, setpoints: tuple[float, ...], seeds: int, effects: tuple = HISTORY):
    (tmp_path / "c.toml").write_text(dem_campaign("reused bed", setpoints, seeds))
    return build_model(load_campaign(tmp_path / "c.toml"), get_scale("ci"), seeds, effects=effects)


def test_a_reused_bed_chains_the_cycles_of_each_seed(tmp_path: Path) -> None:
    model = _model(tmp_path, (20.0, 60.0, 40.0), 2)
    jobs = plan_jobs(model)
    cycles = [j for j in jobs if j.kind == "pressure"]
    assert [(j.folder, j.restart_from, j.stage) for j in cycles] == [
        ("seed01/p0001", "seed01", 1), ("seed01/p0002", "seed01/p0001", 2), ("seed01/p0003", "seed01/p0002", 3),
        ("seed02/p0004", "seed02", 1), ("seed02/p0005", "seed02/p0004", 2), ("seed02/p0006", "seed02/p0005", 3)]
    assert [j.writes_restart for j in cycles] == [True, True, False] * 2  # the last cycle of a bed writes none
    first, second, last = (job_deck(model, j).splitlines() for j in cycles[:3])
    assert f"read_restart ../{RESTART}" in first and f"read_restart ../p0001/{RECYCLED}" in second
    # the second cycle starts where the first one's recycle run ended: its ramp counts from there
    start = model.steps.settle_run + model.steps.pressure_run + model.recycle_run
    assert model.cycle_start_step(1) == start
    assert any(line.startswith(f"variable ramp equal (step-{start})/") for line in second)
    assert any(line.startswith(f"variable ramp equal (step-{model.steps.settle_run})/") for line in first)
    # after its pull-out a reused cycle stops printing, vents, puts the cube back and writes the next one's bed
    tail = first[first.index(f"run {model.steps.cube_out}") + 1:]
    assert tail[:2] == ["unfix history", "unfix cube_out"] and tail[-1] == f"write_restart {RECYCLED}"
    assert "unfix plate" in tail and "variable P equal v_Pvent0*(1-v_vent)*(v_vent<1)" in tail  # vented gradually
    assert sum(int(line.split()[1]) for line in tail if line.startswith("run ")) == model.recycle_run
    vented = _model(tmp_path, (0.0, 40.0), 1)
    vented_tail = job_deck(vented, plan_jobs(vented)[1]).splitlines()
    vented_tail = vented_tail[vented_tail.index("unfix history"):]
    assert sum(int(line.split()[1]) for line in vented_tail if line.startswith("run ")) == vented.recycle_run
    assert "write_restart" not in "\n".join(last)
    plain = _model(tmp_path, (20.0, 60.0, 40.0), 2, effects=())
    assert {j.restart_from for j in plan_jobs(plain) if j.kind == "pressure"} == {"seed01", "seed02"}
    assert model.particle_steps - plain.particle_steps == model.bed.n_beads * 2 * 2 * model.recycle_run


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One seed at 60 then 20 kPa: fresh beds and one reused bed, run side by side."""
    tmp = tmp_path_factory.mktemp("reused")
    (tmp / "c.toml").write_text(dem_campaign("reused bed", (60.0, 20.0), 1))
    args = {"fresh": [], "reused": ["--effect", "packing_history"]}
    procs = {name: subprocess.Popen([sys.executable, "-m", "jamrig", "dem", str(tmp / "c.toml"), "--out",
                                     str(tmp / f"{name}.h5"), "--seeds", "1", "--quiet", *extra],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for name, extra in args.items()}
    for proc in procs.values():
        out, _ = proc.communicate(timeout=900)
        assert proc.returncode == 0, out
    return {name: tmp / f"{name}.h5" for name in args}


def test_in_liggghts_the_second_cycle_grips_a_bed_that_has_been_jammed_before(runs: dict[str, Path]) -> None:
    fresh, reused = (read_recording(runs[n]) for n in ("fresh", "reused"))
    assert fresh.ended == reused.ended == "complete"
    f = {c.setpoint_kpa: c for c in fresh.complete()}
    r = {c.setpoint_kpa: c for c in reused.complete()}
    assert r[60.0].peak_force_n == f[60.0].peak_force_n  # the first cycle on a bed is a fresh one
    # the 20 kPa cycle on the bed a 60 kPa cycle left (and the cube re-inserted into) is another packing
    assert r[20.0].peak_force_n != f[20.0].peak_force_n and np.isfinite(r[20.0].peak_force_n)
    for c in (r[20.0], f[20.0]):  # its recorded cycle has a fresh cycle's timeline and phases
        assert set(np.unique(c.traces["phase"])) == {1, 2, 4, 5, 6}
    assert r[20.0].traces["t_s"][-1] == pytest.approx(f[20.0].traces["t_s"][-1])
    with h5py.File(runs["reused"], "r") as h:
        assert '"packing_history"' in h["dem"].attrs["effects"]
