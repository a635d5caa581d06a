"""`jamrig dem --write-deck DIR`: every job's deck written, in an order that runs, and nothing run; the decks
run by hand with LIGGGHTS as written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from dem_campaigns import dem_campaign

from jamrig.dem.jobs import DECK, HISTORY, RESTART, SCRIPT
from jamrig.dem.parse import parse_history
from jamrig.dem.run import run_liggghts

CAMPAIGN = dem_campaign("decks only", (10.0, 60.0), 2)


@pytest.fixture(scope="module")
def decks(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("decks")
    (tmp / "c.toml").write_text(CAMPAIGN)
    out = tmp / "decks"
    proc = subprocess.run([sys.executable, "-m", "jamrig", "dem", str(tmp / "c.toml"), "--write-deck", str(out),
                           "--seeds", "2", "--np", "2"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "4 pressure" in proc.stdout and "2 settle" in proc.stdout
    return out


def test_every_job_is_written_in_an_order_that_runs(decks: Path) -> None:
    settles = sorted(p.parent.name for p in decks.glob(f"seed*/{DECK}"))
    pressures = sorted(str(p.parent.relative_to(decks)) for p in decks.glob(f"seed*/p*/{DECK}"))
    assert settles == ["seed01", "seed02"]
    assert pressures == ["seed01/p0001", "seed01/p0002", "seed02/p0003", "seed02/p0004"]
    for p in pressures:
        assert f"../{RESTART}" in (decks / p / DECK).read_text()  # reads its seed's settled bed
    script = (decks / SCRIPT).read_text().splitlines()
    runs = [ln for ln in script if ln.startswith("( cd ")]
    assert [r.split()[2] for r in runs] == ["seed01", "seed01/p0001", "seed01/p0002", "seed02", "seed02/p0003",
                                             "seed02/p0004"]
    assert all("mpirun -np 2 liggghts -in in.liggghts" in r for r in runs)
    assert not list(decks.rglob("log.liggghts"))  # nothing was run


def test_the_written_decks_run_by_hand(decks: Path) -> None:
    settle = run_liggghts(decks / "seed01", DECK, 1)
    assert (decks / "seed01" / RESTART).exists() and settle.log.inserted > 0
    run_liggghts(decks / "seed01" / "p0001", DECK, 1)
    history = decks / "seed01" / "p0001" / HISTORY
    assert len(parse_history(history.read_text(), str(history))) > 0  # the pressure run read the settled bed


def test_a_folder_with_files_is_refused(decks: Path, tmp_path: Path) -> None:
    (tmp_path / "c.toml").write_text(CAMPAIGN)
    proc = subprocess.run([sys.executable, "-m", "jamrig", "dem", str(tmp_path / "c.toml"), "--write-deck",
                           str(decks)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "is not empty" in proc.stderr and "Traceback" not in proc.stderr
