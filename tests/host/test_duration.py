"""The rig time printed before a campaign starts, against the cycles the simulated rig actually ran."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from jamrig.campaign import load_campaign, make_plan, parse_campaign
from jamrig.campaign.duration import campaign_s, cycle_s, format_s
from jamrig.campaign.runner import run_campaign
from jamrig.recording import read_recording

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_the_estimate_matches_the_simulated_cycles(tmp_path: Path) -> None:
    text = (EXAMPLES / "smoke.toml").read_text().replace("setpoints_kpa = [20.0, 40.0]", "setpoints_kpa = [0.0, 60.0]")
    text = text.replace("settle_s = ", "settle_s = 0.5 #")
    campaign = parse_campaign(text)
    out = tmp_path / "d.h5"
    assert run_campaign(campaign, out, backend="sim", seed=2).ended == "complete"
    for c in read_recording(out).complete()[1:]:  # the first cycle homes from the rig's start position
        took_s = float(c.traces["t_s"][-1])
        assert took_s == pytest.approx(cycle_s(campaign, c.setpoint_kpa), rel=0.08), c.setpoint_kpa


def test_a_longer_settle_and_more_cycles_take_longer() -> None:
    c = load_campaign(EXAMPLES / "paper-2.5mm-matte.toml")
    plan, _ = make_plan(c)
    assert campaign_s(c, plan) == pytest.approx(sum(cycle_s(c, pc.setpoint_kpa) for pc in plan))
    assert cycle_s(c, 85.0) > cycle_s(c, 10.0) > cycle_s(c, 0.0) > 0
    slow = parse_campaign(c.source_text.replace("settle_s = ", "settle_s = 10.0 #"))
    assert cycle_s(slow, 40.0) > cycle_s(c, 40.0) + 5.0
    assert format_s(3725) == "1 h 02 min" and format_s(185) == "3 min 05 s" and format_s(42) == "42 s"


def test_run_says_how_long_before_anything_moves(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "jamrig", "run", str(EXAMPLES / "smoke.toml"), "--out",
                           str(tmp_path / "r.h5"), "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    first = proc.stdout.splitlines()[0]
    assert first.startswith("plan: 4 cycles, about 2 min") and "of rig time" in first
