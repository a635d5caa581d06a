"""Commands that take more than a moment say what they are doing: analyze and reconcile report their steps in
order, and the terminal bar shows them."""

from __future__ import annotations

from pathlib import Path

import pytest

from jamrig.progress import StepProgress
from jamrig_analysis.reconcile import RECONCILE_STEPS, reconcile
from jamrig_analysis.summary import ANALYZE_STEPS, analyze

PAIR = Path(__file__).resolve().parents[2] / "examples" / "synthetic-collapse"


def test_analyze_and_reconcile_report_every_step_in_order(tmp_path: Path) -> None:
    seen: list[str] = []
    analyze(PAIR / "recording.csv", tmp_path / "a", on_step=seen.append)
    assert seen == list(ANALYZE_STEPS)
    seen.clear()
    reconcile(PAIR / "sim_summary.csv", PAIR / "recording.csv", tmp_path / "r", on_step=seen.append)
    assert seen == list(RECONCILE_STEPS)


def test_the_bar_names_the_step_it_is_in(capsys: pytest.CaptureFixture[str]) -> None:
    bar = StepProgress("reconcile", 2, enabled=True)
    bar("reading the simulation")
    bar("fitting the candidate effects")
    bar.close()
    err = capsys.readouterr().err
    assert "reconcile: reading the simulation (0/2 done)" in err
    assert "reconcile: fitting the candidate effects (1/2 done)" in err
