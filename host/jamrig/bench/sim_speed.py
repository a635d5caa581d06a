"""Simulated rig speed: simulated seconds per wall second for the smoke campaign, through the whole host."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from jamrig.bench.figure import Figure, at_least
from jamrig.campaign import load_campaign
from jamrig.campaign.runner import run_campaign
from jamrig.recording import read_recording

SMOKE = Path(__file__).resolve().parents[3] / "examples" / "smoke.toml"


def figures(repeats: int = 3) -> list[Figure]:
    campaign = load_campaign(SMOKE)
    factors = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            out = Path(tmp) / f"s{i}.h5"
            t0 = time.perf_counter()
            run_campaign(campaign, out, backend="sim", seed=i)
            wall = time.perf_counter() - t0
            rec = read_recording(out)
            virtual = sum(float(c.traces["t_s"][-1] - c.traces["t_s"][0]) for c in rec.complete())
            factors.append(virtual / wall)
    f = statistics.median(factors)
    return [Figure("simulated rig speed, smoke campaign end to end", f, "sim s / wall s", "target 50", 50.0,
                   ">= 50", met=at_least(f, 50.0),
                   note=f"median of {repeats} runs of {campaign.n_cycles} cycles incl. connect, recording, analysis")]
