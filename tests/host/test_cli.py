"""The command line: help, status against the simulated rig, and clear errors for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from jamrig.cli import main

ROOT = Path(__file__).resolve().parents[2]


def test_python_dash_m_and_help() -> None:
    r = subprocess.run([sys.executable, "-m", "jamrig", "--help"], capture_output=True, text=True, check=True)
    commands = ("run", "status", "ports", "export", "analyze", "reconcile", "demo", "bench", "firmware", "dem", "gui")
    for command in commands:
        assert command in r.stdout


def test_status_talks_to_the_simulated_rig(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["status", "--backend", "sim"]) == 0
    out = capsys.readouterr().out
    assert "device: simulated, firmware 0.1.0, protocol 1" in out
    assert "max vacuum 85 kPa" in out and "state: idle" in out


@pytest.mark.parametrize(
    ("args", "rc", "needle"),
    [
        (["run", "examples/smoke.toml", "--out", "{tmp}/x.h5", "--backend", "serial"], 1, "no Arduino found on USB"),
        (["run", "{tmp}/missing.toml", "--out", "{tmp}/x.h5"], 2, "cannot read"),
        (["run", "{tmp}/bad.toml", "--out", "{tmp}/x.h5"], 2, "setpoints_kpa[0] = 99: out of range"),
        (["run", "examples/smoke.toml"], 2, "give CAMPAIGN.toml and --out"),
        (["export", "{tmp}/missing.h5", "--csv", "{tmp}/a.csv"], 1, "no such file"),
        (["analyze", "{tmp}/bad.toml", "--out", "{tmp}/a"], 1, "a campaign file, not data"),
        (["run", "--resume", "{tmp}/bad.toml"], 1, "not an HDF5 file"),
    ],
)
def test_bad_input_gets_a_clear_error_and_nothing_moves(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                        args: list[str], rc: int, needle: str) -> None:
    (tmp_path / "bad.toml").write_text('name = "b"\n[pressures]\nsetpoints_kpa = [99]\n')
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    argv = [str(ROOT / a) if a.startswith("examples/") else a for a in argv]
    assert main(argv) == rc
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "x.h5").exists()


def test_run_refuses_to_overwrite_a_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.h5"
    out.write_bytes(b"precious")
    assert main(["run", str(ROOT / "examples/smoke.toml"), "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert out.read_bytes() == b"precious"


def test_reconcile_names_the_synthetic_collapse(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    paper = ROOT / "examples" / "synthetic-collapse"
    out = tmp_path / "collapse"
    assert main(["reconcile", "--sim", str(paper / "sim_summary.csv"), "--real", str(paper / "recording.csv"),
                 "--out", str(out)]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.strip()]
    assert len(lines) == 3
    doc = json.loads((out / "report.json").read_text())
    assert doc["mismatch"]["detected"] and doc["effect"]["name"] == "membrane_stretch"
    lo, hi = doc["mismatch"]["pressure_kpa"]
    assert 30.0 <= lo <= 60.0 < hi  # the collapse above about 40 kPa
    assert doc["fit"]["after"]["rmse_n"] < doc["fit"]["before"]["rmse_n"]
    assert (out / "report.md").exists() and list(out.glob("*.png"))


def test_reconcile_bench_command_writes_its_scores(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reconcile-bench", "--trials", "4", "--seed", "5", "--out", str(tmp_path)]) == 0
    assert "4 blind trials" in capsys.readouterr().out
    doc = json.loads((tmp_path / "bench.json").read_text())
    assert doc["summary"]["trials"] == 4 and (tmp_path / "confusion.png").exists()


def test_every_option_of_every_command_says_what_it_is() -> None:
    import argparse

    from jamrig.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    missing = [f"{name} {act.dest}" for name, sp in sub.choices.items() for act in sp._actions
               if not isinstance(act, argparse._HelpAction) and not act.help]
    assert missing == []


def test_a_mistyped_command_gets_a_suggestion_and_a_campaign_is_not_data(tmp_path) -> None:
    import subprocess
    import sys

    typo = subprocess.run([sys.executable, "-m", "jamrig", "analyse", "x.h5"], capture_output=True, text=True)
    assert typo.returncode == 2 and "did you mean `jamrig analyze`" in typo.stderr
    toml = subprocess.run([sys.executable, "-m", "jamrig", "analyze", "examples/smoke.toml", "--out", str(tmp_path)],
                          capture_output=True, text=True, cwd=Path(__file__).resolve().parents[2])
    assert toml.returncode == 1 and "a campaign file, not data" in toml.stderr and "jamrig run" in toml.stderr
    assert "Traceback" not in toml.stderr


def test_exported_values_are_written_at_the_instruments_resolution(tmp_path) -> None:
    import pandas as pd

    from jamrig_analysis.io import write_csv

    df = pd.DataFrame({"t_s": [0.1 + 0.2], "position_mm": [0.013999999999999999], "force_n": [1 / 3],
                       "pressure_kpa": [40.00049], "repeat": [1]})
    write_csv(df, tmp_path / "x.csv")
    assert (tmp_path / "x.csv").read_text().splitlines()[1] == "0.3,0.014,0.33333,40.0,1"
