"""A real ci-scale LIGGGHTS campaign: holding force rises with vacuum beyond the seed scatter; it is a recording."""

from __future__ import annotations

import json
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from dem_campaigns import dem_campaign

from jamrig.campaign.config import load_campaign
from jamrig.cli import main
from jamrig.dem import run_dem
from jamrig.dem.beds import bed_cache
from jamrig.dem.deck import build_model, mesh_texts, settle_deck
from jamrig.dem.jobs import DECK, HISTORY, RESTART
from jamrig.dem.run import run_liggghts
from jamrig.dem.scale import get_scale
from jamrig.recording import read_recording
from jamrig_analysis.io import load
from jamrig_analysis.reconcile import reconcile

CAMPAIGN = dem_campaign("dem ci two setpoints", (10.0, 60.0), 3)
SEEDS = 3


@pytest.fixture(scope="module")
def dem_recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, float]:
    tmp = tmp_path_factory.mktemp("dem")
    campaign = tmp / "campaign.toml"
    campaign.write_text(CAMPAIGN)
    t0 = time.monotonic()
    out = run_dem(campaign, tmp / "dem.h5", scale="ci", np=1, seeds=SEEDS, progress=False)
    return out, time.monotonic() - t0


def test_holding_force_rises_with_vacuum_beyond_seed_scatter(dem_recording: tuple[Path, float]) -> None:
    path, wall_s = dem_recording
    rec = read_recording(path)
    assert rec.ended == "complete" and rec.attrs["backend"] == "dem" and rec.attrs["device_kind"] == "simulated"
    done = rec.complete()
    assert len(done) == 2 * SEEDS == len(rec.plan)
    peaks = {sp: np.array([c.peak_force_n for c in done if c.setpoint_kpa == sp]) for sp in (10.0, 60.0)}
    assert sorted(c.repeat for c in done if c.setpoint_kpa == 10.0) == [1, 2, 3]
    lo, hi = peaks[10.0], peaks[60.0]
    scatter = lo.std(ddof=1) + hi.std(ddof=1)
    print(f"\nci-scale DEM, {2 * SEEDS} cycles in {wall_s:.1f} s: 10 kPa {np.round(lo, 2)} N, "
          f"60 kPa {np.round(hi, 2)} N, mean difference {hi.mean() - lo.mean():.2f} N, scatter {scatter:.2f} N")
    assert np.all(lo > 0.0)
    assert hi.mean() - lo.mean() > scatter
    assert hi.min() > lo.max()


def test_dem_recording_passes_the_rig_recording_checks(dem_recording: tuple[Path, float], tmp_path: Path) -> None:
    path, _ = dem_recording
    rec = read_recording(path)
    data = load(path)  # the analysis loader's format checks (phases 1-6, phase-6 samples, finite traces)
    assert data.kind == "hdf5" and data.meta["backend"] == "dem" and len(data.cycles) == 2 * SEEDS
    by_key = {(c.setpoint_kpa, c.repeat): c.peak_force_n for c in rec.complete()}
    for row in data.cycles.itertuples():
        assert row.peak_force_n == pytest.approx(by_key[(row.setpoint_kpa, row.repeat)])
    assert rec.summary_frame().shape == (2 * SEEDS, 3) and set(rec.trace_frame()["phase"]) == {1, 2, 4, 5, 6}
    with h5py.File(path, "r") as f:  # provenance: decks, logs and histories of every LIGGGHTS run
        assert "insert/pack" in f["dem/settle/01/deck"][()].decode()
        assert "Loop time of" in f["dem/settle/01/log"][()].decode()
        g = f["cycles/0001"]
        assert "addforce" in g["dem_deck"][()].decode() and "Loop time of" in g["dem_log"][()].decode()
        assert g["dem_history"][()].decode().startswith("# step phase")
        assert f["dem"].attrs["particle_steps_per_s"] > 0 and "honours the container" in f["dem/notes"][()].decode()
        assert f["cycles/0001/t_s"].attrs["unit"] == "s"
    report = reconcile(path, path, tmp_path / "reconcile")  # `jamrig reconcile --sim dem.h5 --real ...`
    assert report is not None and any((tmp_path / "reconcile").iterdir())


def test_reconcile_dem_against_a_rig_recording(dem_recording: tuple[Path, float], tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """`jamrig reconcile --sim dem.h5 --real rig.h5` on the DEM output and a rig run of the same campaign."""
    path, _ = dem_recording
    campaign = tmp_path / "c.toml"
    campaign.write_text(CAMPAIGN + "[vacuum]\nsettle_s = 1.0\n")
    rig = tmp_path / "rig.h5"
    assert main(["run", str(campaign), "--backend", "sim", "--out", str(rig), "--quiet"]) == 0
    out = tmp_path / "rc"
    assert main(["reconcile", "--sim", str(path), "--real", str(rig), "--out", str(out)]) == 0
    verdict = [line for line in capsys.readouterr().out.splitlines() if line.strip()][-3:]
    assert len(verdict) == 3
    doc = json.loads((out / "report.json").read_text())
    assert {"mismatch", "effect", "fit"} <= set(doc)
    assert doc["fit"]["before"]["rmse_n"] >= 0 and (out / "report.md").exists()


def test_dem_traces_are_named_by_the_dems_own_phases(dem_recording: tuple[Path, float]) -> None:
    from jamrig.palette import phase_labels
    from jamrig_analysis.figures import trace_fig

    data = load(dem_recording[0])
    labels = phase_labels(data.meta["backend"])
    assert labels[1] == "1 insert" and labels[2] == "2 settle" and phase_labels("sim")[1] == "1 home"
    sp, rep = float(data.cycles["setpoint_kpa"].iloc[0]), int(data.cycles["repeat"].iloc[0])
    fig = trace_fig(data.cycle_trace(sp, rep), 0.0, 0.0, "dem cycle", labels)
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "1 insert" in texts and "2 settle" in texts and "5 pressure" in texts
    assert not any(t in texts for t in ("1 home", "2 tare", "5 jam"))


def test_a_bed_from_the_cache_is_the_bed_a_fresh_settle_makes(dem_recording: tuple[Path, float],
                                                               tmp_path: Path) -> None:
    # the fixture's run kept seed 1's settled bed in the session's cache; settling that seed again by hand
    # writes the very same restart file, and a campaign on seed 1 takes its bed from the cache and grips as the
    # fixture's first cycle did
    campaign = tmp_path / "one.toml"
    campaign.write_text(dem_campaign("one setpoint", (10.0,), 1))
    model = build_model(load_campaign(campaign), get_scale("ci"), 1)
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    (fresh / DECK).write_text(settle_deck(model, 0))
    for name, text in mesh_texts(model).items():
        (fresh / name).write_text(text)
    run_liggghts(fresh, DECK, 1, HISTORY)
    cache = bed_cache()
    assert cache is not None
    entry = cache.root / cache.key(settle_deck(model, 0), mesh_texts(model), 1)
    assert (entry / RESTART).read_bytes() == (fresh / RESTART).read_bytes()
    reused = run_dem(campaign, tmp_path / "reused.h5", seeds=1, progress=False)
    with h5py.File(reused, "r") as r, h5py.File(dem_recording[0], "r") as fixture:
        assert r["dem"].attrs["settles_reused"] == 1 and r["dem/settle/01"].attrs["reused_bed"] == entry.name
        assert r["dem/settle/01/history"][()].decode() == (fresh / HISTORY).read_text()
        assert np.array_equal(r["cycles/0001/force_n"][()], fixture["cycles/0001/force_n"][()])
