"""The HIL conformance cases that lean on timing (a full cycle, aborts in every phase, the heartbeat watchdog,
retransmitted commands) pass while every core is busy with something else: the emulator then runs slower than
real time, and the host's timeouts must follow the device, not the wall clock's expectations."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TIMING_CASES = "hil and (full_cycle or abort_from_every_phase or heartbeat_loss or duplicate_commands)"


def test_timing_cases_hold_with_every_core_busy() -> None:
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 2)]
    try:
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/conformance",
                               "-k", TIMING_CASES], cwd=REPO, capture_output=True, text=True, timeout=900)
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "4 passed" in proc.stdout, proc.stdout[-2000:]
