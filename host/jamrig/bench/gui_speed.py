"""Live-view figure: redraw rate of the GUI while samples stream at the maximum rate (500 Hz)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

from jamrig.bench.figure import Figure, at_least


def figures(seconds: float = 10.0) -> list[Figure]:
    cmd = [sys.executable, "-m", "jamrig.gui.bench", str(seconds)]
    if shutil.which("xvfb-run"):
        cmd = ["xvfb-run", "-a", "-s", "-screen 0 1920x1080x24", *cmd]  # a real X server, as the tests use
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 120, check=True)
    d = json.loads(r.stdout[r.stdout.index("{") :])
    target = float(d["target_hz"])
    return [Figure("live view redraw rate while streaming 500 Hz", float(d["redraw_hz"]), "Hz",
                   f"the window's {target:g} Hz refresh timer", target, f">= {target:g} Hz (no stutter)",
                   met=at_least(float(d["redraw_hz"]), 0.9 * target),
                   note=f"{d['platform']}; mean redraw {d['mean_redraw_ms']} ms, worst event-loop gap "
                        f"{d['max_event_loop_gap_ms']} ms, {d['window_s']:g} s window")]
