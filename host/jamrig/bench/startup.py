"""Start-up latency users feel: `jamrig --help` (a fresh process) and connecting a Session to the simulated rig."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from jamrig.bench.figure import Figure, at_most, median_time_s

SMOKE = Path(__file__).resolve().parents[3] / "examples" / "smoke.toml"


def _entry_point() -> list[str]:
    script = Path(sys.executable).with_name("jamrig")
    return [str(script)] if script.exists() else [sys.executable, "-m", "jamrig"]


def figures(repeats: int = 7) -> list[Figure]:
    from jamrig.campaign.session import Session

    cmd = [*_entry_point(), "--help"]
    help_s = median_time_s(lambda: subprocess.run(cmd, capture_output=True, check=True), repeats=repeats)
    status = [*_entry_point(), "status", "--backend", "sim"]
    status_s = median_time_s(lambda: subprocess.run(status, capture_output=True, check=True), repeats=3)

    def connect() -> None:
        with Session.connect("sim", SMOKE):
            pass

    connect_s = median_time_s(connect, repeats=3)
    return [
        Figure("jamrig --help, fresh process", help_s, "s (wall)", "target 0.3 s", 0.3, "<= 0.3 s",
               met=at_most(help_s, 0.3), note=f"median of {repeats} runs"),
        Figure("jamrig status --backend sim, fresh process (imports, simulated rig, handshake, close)", status_s,
               "s (wall)", "target 1 s", 1.0, "<= 1 s", met=at_most(status_s, 1.0), note="median of 3 runs"),
        Figure("Session.connect to the simulated rig and close, in a running process", connect_s, "s (wall)",
               "target 1 s", 1.0, "<= 1 s", met=at_most(connect_s, 1.0), note="median of 3, after one warm-up"),
    ]
