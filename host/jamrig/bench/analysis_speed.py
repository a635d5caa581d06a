"""Analysis figures: peak extraction rate, reconcile wall time on a paper-sized campaign, reconcile accuracy bench."""

from __future__ import annotations

import os
import secrets
import tempfile
import time
from pathlib import Path

import numpy as np

from jamrig.bench.figure import Figure, at_least, at_most, median_time_s
from jamrig.protocol import messages as m

SETPOINTS_KPA = (0.0, 10.0, 20.0, 30.0, 40.0, 55.0, 70.0, 85.0)
MIRROR_TRIALS = 40  # the simulated rig's generator takes ~3 s a case
# The blind generator's seed: a fresh one every run, so that the figures are measured on cases no rule of
# reconcile was examined on (rules examined on the failures of one fixed seed fit that seed; EXAMINED_SEEDS were).
# Set it to reproduce a run: the seed is in each figure's note.
BLIND_SEED_ENV = "JAMRIG_BLIND_SEED"
EXAMINED_SEEDS = (7, 11, 839011, 904941, 680647, 183560, 56185, 374102, 916610, 807389, 122126, 162681, 845041)


def blind_seed() -> tuple[int, str]:
    """(seed, where it came from): JAMRIG_BLIND_SEED if set, else a fresh seed that is not one of EXAMINED_SEEDS."""
    env = os.environ.get(BLIND_SEED_ENV)
    if env:
        try:
            return int(env), f"from {BLIND_SEED_ENV}"
        except ValueError:
            raise SystemExit(f"{BLIND_SEED_ENV}={env!r}: expected an integer seed") from None
    while (seed := 1000 + secrets.randbelow(10**6)) in EXAMINED_SEEDS:
        pass
    return seed, "fresh this run"


def peak_figure() -> Figure:
    from jamrig_analysis.peaks import extract_peak

    n = 10_000_000
    rng = np.random.default_rng(1)
    t = np.arange(n) * 1e-3
    phase = np.where(np.arange(n) < n // 2, m.Phase.JAM, m.Phase.LIFT).astype(np.uint8)
    force = np.where(phase == m.Phase.LIFT, np.minimum(t - t[n // 2], 20.0), 0.0) + rng.normal(0, 0.01, n)
    pos = 50 - np.where(phase == m.Phase.LIFT, t - t[n // 2], 0.0)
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
    from jamrig.bench.reconcile_accuracy import reconcile_bench

    out: list[Figure] = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        seed, origin = blind_seed()
        doc = reconcile_bench(trials, seed, Path(tmp), workers=2, generator="independent", progress=False)
        wall = time.perf_counter() - t0
        mirror = reconcile_bench(MIRROR_TRIALS, 7, Path(tmp) / "sim", workers=2, generator="sim", progress=False)
    s = doc["summary"]
    note = f"independent generator, {trials} blind trials, seed {seed} ({origin})"

    def val(v: float | None) -> float:
        return float("nan") if v is None else float(v)

    clear, both = val(s["single_clear_accuracy"]), val(s["pair_both_named_rate"])
    both_clear, both_distinct = val(s["pair_clear_both_named_rate"]), val(s["pair_distinct_both_named_rate"])
    fp, oov, never = val(s["false_positive_rate"]), val(s["oov_wrong_name_rate"]), val(s["after_never_worse_rate"])
    out += [
        Figure(f"reconcile-bench wall time, {trials} independent trials", wall, "s", "target 300 s", 300.0,
               "<= 300 s", met=at_most(wall, 300.0), note="2 worker processes, GP comparisons included"),
        Figure("reconcile-bench single effects named at delta chi2 >= 100", clear, "1", "target 0.90", 0.90,
               ">= 0.90", met=at_least(clear, 0.90), note=f"{s['single_clear_trials']} trials; {note}"),
        Figure("reconcile-bench both effects named (two at once)", both, "1", "target 0.60", 0.60, ">= 0.60",
               met=at_least(both, 0.60), note="every two-effect trial, weak ones included; " + note),
        Figure("reconcile-bench both effects named, both at delta chi2 >= 100", both_clear, "1", "target 0.60",
               0.60, ">= 0.60", met=at_least(both_clear, 0.60), note=f"{s['pair_clear_trials']} trials; {note}"),
        Figure("reconcile-bench both effects named, each adding delta chi2 >= 100 beside the other", both_distinct,
               "1", "target 0.60", 0.60, ">= 0.60", met=at_least(both_distinct, 0.60),
               note=f"{s['pair_distinct_trials']} of {s['kinds'].get('pair', 0)} two-effect trials (an effect the "
                    f"other already accounts for adds little: the data cannot show it); {note}"),
        Figure("reconcile-bench false-positive rate", fp, "1", "target 0.02", 0.02, "<= 0.02", met=at_most(fp, 0.02),
               note="no-effect trials that named an effect; " + note),
        Figure("reconcile-bench wrong names on out-of-vocabulary physics", oov, "1", "target 0.05", 0.05, "<= 0.05",
               met=at_most(oov, 0.05), note=note),
        Figure("reconcile-bench after-fit never worse than before", never, "1", "target 1.0", 1.0, "= 1.0",
               met=never == 1.0, note="share of trials with RMSE after <= before"),
    ]
    for key, label in (("loso_vs_gp", "leave-one-setpoint-out"), ("extrapolation_vs_gp", "extrapolation above 50 kPa")):
        g = s[key]
        share, worst = val(g.get("share_at_most_gp")), val(g.get("max_ratio"))
        out += [
            Figure(f"reconcile-bench {label}: corrected model at most the GP discrepancy's error", share, "1",
                   "target 0.80", 0.80, ">= 0.80", met=at_least(share, 0.80),
                   note=f"{g.get('trials', 0)} trials with an effect; median ratio {val(g.get('median_ratio')):.3g}"),
            Figure(f"reconcile-bench {label}: worst ratio to the GP discrepancy's error", worst, "1", "target 1.1",
                   1.1, "<= 1.1", met=at_most(worst, 1.1), note="Kennedy-O'Hagan: simulation + GP(RBF + white)"),
        ]
    m = mirror["summary"]
    acc = val(m["accuracy"])
    out.append(Figure("reconcile-bench accuracy on the simulated rig's own formulas (mirror)", acc, "1",
                      "target 0.90", 0.90, ">= 0.90", met=at_least(acc, 0.90),
                      note=f"{MIRROR_TRIALS} trials, generator sim: how well reconcile recovers its classic laws"))
    return out


def figures() -> list[Figure]:
    return [peak_figure(), reconcile_figure(), *bench_figures()]
