"""The loop at ci scale with real LIGGGHTS runs: a "recording" made by the DEM with a jamming threshold the plain
DEM lacks (no confining pressure below 40 kPa); reconcile names the threshold and fits it; `--resimulate` runs the
DEM again with that threshold inside and the simulation itself now matches the recording."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
from dem_campaigns import dem_campaign

from jamrig.dem.resimulate import RESIMULATED, RESULT, provenance_of

CAMPAIGN = dem_campaign("dem loop", (20.0, 60.0), 3)
THRESHOLD_KPA = 40.0


def _jamrig(*args: str) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([sys.executable, "-m", "jamrig", *args], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


@pytest.fixture(scope="module")
def loop(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, str]:
    tmp = tmp_path_factory.mktemp("loop")
    (tmp / "c.toml").write_text(CAMPAIGN)
    _jamrig("dem", str(tmp / "c.toml"), "--out", str(tmp / "sim.h5"), "--seeds", "2", "--quiet")
    _jamrig("dem", str(tmp / "c.toml"), "--out", str(tmp / "real.h5"), "--seeds", "3", "--quiet",
            "--effect", f"jamming_threshold:threshold_kpa={THRESHOLD_KPA:g}")
    proc = _jamrig("reconcile", "--sim", str(tmp / "sim.h5"), "--real", str(tmp / "real.h5"), "--out",
                   str(tmp / "rc"), "--resimulate")
    return tmp, json.loads((tmp / "rc" / RESULT).read_text()), proc.stdout


def test_the_concealed_threshold_is_named_and_put_back_into_the_dem(loop: tuple[Path, dict, str]) -> None:
    tmp, doc, stdout = loop
    first = json.loads((tmp / "rc" / "report.json").read_text())
    assert first["verdict"] == "jamming_threshold", first["effect"]["reasons"]
    (effect,) = doc["effects"]
    assert effect["name"] == "jamming_threshold"
    # 20 kPa held nothing, 60 kPa held as simulated: the data place the threshold between the two
    assert 20.0 < effect["parameters"]["threshold_kpa"] < 60.0
    prov = provenance_of(tmp / "rc" / RESIMULATED)
    assert prov.effects[0].name == "jamming_threshold" and prov.seeds == 2 and prov.scale == "ci"  # the sim's own
    with h5py.File(tmp / "real.h5", "r") as f:
        assert json.loads(f["dem"].attrs["effects"])[0]["parameters"] == {"threshold_kpa": THRESHOLD_KPA}
        assert f["dem"].attrs["settles_reused"] >= 2  # the effect changes the pressure runs only: the sim's beds
    assert "DEM with the physics inside" in stdout


def test_the_dem_with_the_physics_inside_matches_better_than_the_plain_dem(loop: tuple[Path, dict, str]) -> None:
    _, doc, _ = loop
    m = doc["models"]
    assert m["dem_with_physics"]["rmse_n"] < 0.5 * m["plain_dem"]["rmse_n"]
    assert m["dem_with_physics"]["bic"] < m["plain_dem"]["bic"]
    assert m["dem_plus_correction"]["rmse_n"] < m["plain_dem"]["rmse_n"]
    assert doc["verdict_after"] in ("none", "insufficient_data")  # nothing left to explain


def test_resimulate_refuses_a_simulation_that_is_not_a_dem_recording(loop: tuple[Path, dict, str],
                                                                     tmp_path: Path) -> None:
    tmp, _, _ = loop
    summary = tmp_path / "sim.csv"
    with h5py.File(tmp / "sim.h5", "r") as f:
        assert f.attrs["backend"] == "dem"
    summary.write_text("setpoint_kpa,repeat,peak_force_n\n20,1,3.0\n20,2,3.2\n20,3,2.9\n60,1,9.0\n60,2,9.4\n"
                       "60,3,8.8\n")
    proc = subprocess.run([sys.executable, "-m", "jamrig", "reconcile", "--sim", str(summary), "--real",
                           str(tmp / "real.h5"), "--out", str(tmp_path / "rc"), "--resimulate"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "--resimulate" in proc.stderr
