"""Analysis figures: peak extraction rate, reconcile wall time on a paper-sized campaign, reconcile-bench."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from jamrig.bench.figure import Figure, at_least, at_most, median_time_s

SETPOINTS_KPA = (0.0, 10.0, 20.0, 30.0, 40.0, 55.0, 70.0, 85.0)


def peak_figure() -> Figure:
    from jamrig_analysis.peaks import extract_peak

    n = 10_000_000
    rng = np.random.default_rng(1)
    t = np.arange(n) * 1e-3
    phase = np.where(np.arange(n) < n // 2, 5, 6).astype(np.uint8)
    force = np.where(phase == 6, np.minimum(t - t[n // 2], 20.0), 0.0) + rng.normal(0, 0.01, n)
    pos = 50 - np.where(phase == 6, t - t[n // 2], 0.0)
    s = median_time_s(lambda: extract_peak(t, pos, force, phase), repeats=5)
    rate = n / s
    return Figure("peak extraction rate", rate, "sample/s", "target 1e7", 1e7, ">= 1e7", met=at_least(rate, 1e7),
                  note="one 10 M-sample cycle")


def reconcile_figure() -> Figure:
    from jamrig.sim import Effects, MembraneStretch, RigParams
    from jamrig.sim.synth import synthesize_campaign
    from jamrig_analysis.reconcile import reconcile

    rig = RigParams(grain_type="matte", roughness_rms_um=0.458)
    sim = synthesize_campaign(rig, SETPOINTS_KPA, 9, seed=1)
    real = synthesize_campaign(rig, SETPOINTS_KPA, 9, Effects(membrane_stretch=MembraneStretch()), seed=2)
    with tempfile.TemporaryDirectory() as tmp:
        sim_csv, real_csv = Path(tmp) / "sim.csv", Path(tmp) / "real.csv"
        sim.traces.to_csv(sim_csv, index=False)
        real.traces.to_csv(real_csv, index=False)
        s = median_time_s(lambda: reconcile(sim_csv, real_csv, Path(tmp) / "out"), repeats=3)
    return Figure("jamrig reconcile wall time, 8 setpoints x 9 repeats with traces", s, "s", "target 5 s", 5.0,
                  "<= 5 s", met=at_most(s, 5.0), note="trace CSVs on both sides, figures included")


def bench_figures(trials: int = 200) -> list[Figure]:
    from jamrig_analysis.reconcile.bench import reconcile_bench

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        doc = reconcile_bench(trials, 7, Path(tmp), workers=2)
        wall = time.perf_counter() - t0
    s = doc["summary"]
    acc, fp = float(s["accuracy"]), float(s["false_positive_rate"] or 0.0)
    within = s.get("named_within_1p2_scatter_rate")
    return [
        Figure(f"reconcile-bench wall time, {trials} trials", wall, "s", "target 300 s", 300.0, "<= 300 s",
               met=at_most(wall, 300.0), note="2 worker processes"),
        Figure("reconcile-bench identification accuracy", acc, "1", "target 0.90", 0.90, ">= 0.90",
               met=at_least(acc, 0.90), note=f"{trials} blind trials, seed 7"),
        Figure("reconcile-bench false-positive rate", fp, "1", "target 0.05", 0.05, "<= 0.05", met=at_most(fp, 0.05),
               note="effect-free trials named an effect"),
        Figure("reconcile-bench named fits within 1.2 x repeat scatter", float(within or 0.0), "1", "target 1.0",
               1.0, "= 1.0", met=within == 1.0, note="fraction of trials where an effect was named"),
    ]


def figures() -> list[Figure]:
    return [peak_figure(), reconcile_figure(), *bench_figures()]
