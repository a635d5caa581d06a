"""kill -9 of `jamrig run` at random moments: after each, h5py alone reads a consistent file; resuming until the
campaign is done runs every planned cycle exactly once to completion."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "examples" / "smoke.toml"


def jamrig(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "jamrig", *args], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def h5py_check(path: Path) -> dict[int, int]:
    """Opens with h5py only; every cycle's columns have one length; returns complete cycles per plan index."""
    done: dict[int, int] = {}
    with h5py.File(path, "r") as f:
        assert f.attrs["schema"] == "jamrig-recording/1"
        json.loads(f.attrs["plan"])
        for name in f["cycles"]:
            g = f["cycles"][name]
            lengths = {len(g[c]) for c in ("t_s", "position_mm", "pressure_kpa", "force_n", "phase",
                                           "sample_counter")}
            assert len(lengths) == 1, (name, lengths)
            if g.attrs["status"] == "complete":
                counters = g["sample_counter"][()]
                assert np.all(np.diff(counters.astype(np.int64)) > 0), name
                done[int(g.attrs["plan_index"])] = done.get(int(g.attrs["plan_index"]), 0) + 1
    return done


def test_kill_at_random_moments_then_resume(tmp_path: Path) -> None:
    rng = random.Random(7)
    # 40 cycles: at the simulated rig's speed on a fast machine (~0.4 s a cycle) the run outlasts the first kills
    campaign = tmp_path / "long-smoke.toml"
    campaign.write_text(SMOKE.read_text().replace("repeats = 2", "repeats = 20"))
    planned = 40
    out = tmp_path / "k.h5"
    kills = 0
    first = True
    for _ in range(10):
        proc = jamrig("run", str(campaign), "--backend", "sim", "--out", str(out)) if first else \
            jamrig("run", "--resume", str(out))
        deadline = time.monotonic() + 60.0  # a loaded machine may take seconds to start Python and open the file
        while first and not out.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(rng.uniform(0.3, 3.0))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        proc.wait(timeout=60)
        if out.exists():
            first = False
            done = h5py_check(out)
            assert all(n == 1 for n in done.values()), done
            if len(done) == planned:
                break
    assert kills >= 3  # the probe did kill runs midway
    if len(h5py_check(out)) < planned:
        proc = jamrig("run", "--resume", str(out))
        assert proc.wait(timeout=300) == 0, proc.stderr.read() if proc.stderr else ""
    done = h5py_check(out)
    assert sorted(done) == list(range(1, planned + 1)) and all(n == 1 for n in done.values()), done
    with h5py.File(out, "r") as f:
        assert f.attrs["ended"] == "complete"
