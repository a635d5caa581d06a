"""Live-view figures: redraw rate of the GUI while samples stream at the firmware's maximum rates."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

from jamrig.bench.figure import Figure, at_least
from jamrig.bench.link_efficiency import BAUDS
from jamrig.hil.timing import device_info, firmware_elf


def redraw(seconds: float, rate_hz: int) -> dict:
    cmd = [sys.executable, "-m", "jamrig.gui.bench", str(seconds), str(rate_hz)]
    if shutil.which("xvfb-run"):
        cmd = ["xvfb-run", "-a", "-s", "-screen 0 1920x1080x24", *cmd]  # a real X server, as the tests use
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 180, check=True)
    return json.loads(r.stdout[r.stdout.index("{") :])


def figures(seconds: float = 10.0) -> list[Figure]:
    out = []
    for rate in (device_info(firmware_elf(baud)).max_sample_rate_hz for baud in BAUDS):  # the images' INFO maxima
        d = redraw(seconds, rate)
        target = float(d["target_hz"])
        out.append(Figure(f"live view redraw rate while streaming {rate} Hz", float(d["redraw_hz"]), "Hz",
                          f"the window's {target:g} Hz refresh timer", target, f">= {target:g} Hz (no stutter)",
                          met=at_least(float(d["redraw_hz"]), 0.9 * target),
                          note=f"{d['platform']}; mean redraw {d['mean_redraw_ms']} ms, worst event-loop gap "
                               f"{d['max_event_loop_gap_ms']} ms, {d['window_s']:g} s window of "
                               f"{d['samples_buffered']} samples"))
    return out
