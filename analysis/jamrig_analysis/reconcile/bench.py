"""Blind reconcile benchmark: hidden effects from the simulated rig (jamrig.sim), scored by a confusion matrix."""

from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from jamrig_analysis.io import from_frames
from jamrig_analysis.reconcile.align import align
from jamrig_analysis.reconcile.candidates import CANDIDATE_NAMES
from jamrig_analysis.reconcile.diagnose import diagnose
from jamrig_analysis.reconcile.locate import locate
from jamrig_analysis.reconcile.report import build_doc

SETPOINTS_KPA: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0)
REAL_REPEATS = 9
SIM_REPEATS = 5
SIM_LIFT_SPEED_MM_S = 2.0
REAL_LIFT_SPEED_MM_S = 1.0
OUT_OF_LIST = "membrane_fatigue"
TRUTH_CLASSES: tuple[str, ...] = ("none", *CANDIDATE_NAMES, OUT_OF_LIST)
PREDICTED_CLASSES: tuple[str, ...] = ("none", *CANDIDATE_NAMES, "unexplained")
# main parameter per effect: (sim effect field, reconcile parameter name)
MAIN_PARAM: dict[str, tuple[str, str]] = {
    "membrane_stretch": ("onset_kpa", "onset_kpa"),
    "seal_suction": ("sealed_area_mm2", "sealed_area_mm2"),
    "pressure_leak": ("leak_rate_per_s", "leak_rate_per_s"),
    "pressure_offset": ("offset_kpa", "offset_kpa"),
    "frame_compliance": ("frame_stiffness_n_per_mm", "frame_stiffness_n_per_mm"),
    "jamming_threshold": ("threshold_kpa", "threshold_kpa"),
    "packing_history": ("gain_per_kpa", "gain_per_kpa"),
    "load_cell_drift": ("drift_n_per_s", "drift_n_per_s"),
    "rate_dependence": ("exponent", "exponent"),
}


@dataclass
class Trial:
    """One blind case and how reconcile judged it."""

    index: int
    truth: str
    truth_params: dict[str, float]
    grain_type: str
    scatter_rel: float
    predicted: str
    correct: bool
    param_name: str | None
    param_true: float | None
    param_fit: float | None
    rmse_before_n: float
    rmse_after_n: float
    repeat_scatter_n: float
    seconds: float


def _random_effect(name: str, rng: np.random.Generator) -> dict[str, float]:
    sign = float(rng.choice([-1.0, 1.0]))
    u = rng.uniform
    table: dict[str, dict[str, float]] = {
        "none": {},
        "membrane_stretch": {"onset_kpa": u(25.0, 55.0), "decay_kpa": u(5.0, 20.0)},
        "seal_suction": {"sealed_area_mm2": u(80.0, 300.0)},
        "pressure_leak": {"leak_rate_per_s": u(0.3, 1.5)},
        "pressure_offset": {"offset_kpa": sign * u(2.0, 6.0)},
        "frame_compliance": {"frame_stiffness_n_per_mm": u(2.0, 10.0)},
        "jamming_threshold": {"threshold_kpa": u(15.0, 40.0), "width_kpa": u(0.5, 3.0)},
        "packing_history": {"gain_per_kpa": sign * u(0.008, 0.015)},
        "load_cell_drift": {"drift_n_per_s": sign * u(0.003, 0.01)},
        "rate_dependence": {"reference_speed_mm_s": SIM_LIFT_SPEED_MM_S, "exponent": u(0.3, 0.6)},
        OUT_OF_LIST: {"decay_cycles": u(30.0, 90.0)},
    }
    return table[name]


def run_trial(index: int, seed: int) -> Trial:
    """Generate one blind sim/real pair with jamrig.sim and reconcile it without the truth."""
    from jamrig.sim import Effects, RigParams
    from jamrig.sim.effects import EFFECT_TYPES
    from jamrig.sim.synth import synthesize_campaign

    rng = np.random.default_rng([seed, index])
    truth = str(rng.choice(TRUTH_CLASSES))
    params = _random_effect(truth, rng)
    grain = str(rng.choice(["polished", "matte"]))
    rough = 0.060 if grain == "polished" else 0.458
    scatter = float(rng.uniform(0.15, 0.30))
    rig = RigParams(
        grain_type=grain,
        roughness_rms_um=float(rough * rng.uniform(0.8, 1.2)),
        scatter_rel=scatter,
        load_noise_n_at_10hz=float(rng.uniform(0.002, 0.01)),
        gauge_noise_kpa=float(rng.uniform(0.05, 0.15)),
    )
    effects = Effects(**{truth: EFFECT_TYPES[truth](**params)}) if truth != "none" else Effects()
    t0 = time.perf_counter()
    sim = synthesize_campaign(
        rig, SETPOINTS_KPA, SIM_REPEATS, Effects(), seed=int(rng.integers(1 << 31)), lift_speed_mm_s=SIM_LIFT_SPEED_MM_S
    )
    real = synthesize_campaign(
        rig,
        SETPOINTS_KPA,
        REAL_REPEATS,
        effects,
        seed=int(rng.integers(1 << 31)),
        lift_speed_mm_s=REAL_LIFT_SPEED_MM_S,
        order="random",
    )
    al = align(from_frames("sim", traces=sim.traces), from_frames("real", traces=real.traces))
    signals = locate(al)
    dg = diagnose(al, signals)
    doc = build_doc(al, signals, dg)
    seconds = time.perf_counter() - t0
    predicted = str(doc["effect"]["name"])
    expected = "unexplained" if truth == OUT_OF_LIST else truth
    pname = ptrue = pfit = None
    if truth in MAIN_PARAM:
        field_name, pname = MAIN_PARAM[truth]
        ptrue = float(params[field_name])
        got = doc["effect"]["parameters"].get(pname)
        pfit = float(got["value"]) if got is not None and predicted == truth else None
    return Trial(
        index=index,
        truth=truth,
        truth_params=params,
        grain_type=grain,
        scatter_rel=scatter,
        predicted=predicted,
        correct=predicted == expected,
        param_name=pname,
        param_true=ptrue,
        param_fit=pfit,
        rmse_before_n=float(doc["fit"]["before"]["rmse_n"]),
        rmse_after_n=float(doc["fit"]["after"]["rmse_n"]),
        repeat_scatter_n=float(doc["repeat_scatter_n"]),
        seconds=seconds,
    )


def _confusion(trials: list[Trial]) -> np.ndarray:
    m = np.zeros((len(TRUTH_CLASSES), len(PREDICTED_CLASSES)), dtype=int)
    for t in trials:
        m[TRUTH_CLASSES.index(t.truth), PREDICTED_CLASSES.index(t.predicted)] += 1
    return m


def _figure(m: np.ndarray, path: Path, title: str) -> Path:
    fig, ax = plt.subplots(figsize=(8.5, 7), dpi=110)
    ax.imshow(m, cmap="Blues")
    ax.set_xticks(range(len(PREDICTED_CLASSES)), PREDICTED_CLASSES, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(TRUTH_CLASSES)), TRUTH_CLASSES, fontsize=8)
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if m[i, j]:
                ax.text(
                    j,
                    i,
                    str(m[i, j]),
                    ha="center",
                    va="center",
                    color="white" if m[i, j] > m.max() / 2 else "black",
                    fontsize=8,
                )
    ax.set_xlabel("reconcile verdict")
    ax.set_ylabel("hidden truth")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def summarize(trials: list[Trial]) -> dict[str, Any]:
    """Accuracy, false positives, unexplained rate on out-of-list, parameter error, fit improvement."""
    n = len(trials)
    none_t = [t for t in trials if t.truth == "none"]
    ool = [t for t in trials if t.truth == OUT_OF_LIST]
    per_effect = {
        c: {"trials": sum(t.truth == c for t in trials), "correct": sum(t.truth == c and t.correct for t in trials)}
        for c in TRUTH_CLASSES
    }
    rel_err = [
        abs(t.param_fit - t.param_true) / max(abs(t.param_true), 1e-12)
        for t in trials
        if t.param_fit is not None and t.param_true is not None
    ]
    named = [t for t in trials if t.predicted not in ("none", "unexplained")]
    ratio = [t.rmse_after_n / t.repeat_scatter_n for t in named if t.repeat_scatter_n > 0]
    return {
        "trials": n,
        "accuracy": sum(t.correct for t in trials) / n if n else float("nan"),
        "false_positive_rate": (sum(t.predicted != "none" for t in none_t) / len(none_t)) if none_t else None,
        "out_of_list_unexplained_rate": (sum(t.predicted == "unexplained" for t in ool) / len(ool)) if ool else None,
        "per_effect": per_effect,
        "parameter_relative_error_median": float(np.median(rel_err)) if rel_err else None,
        "named_rmse_after_over_scatter_max": float(np.max(ratio)) if ratio else None,
        "named_rmse_after_over_scatter_median": float(np.median(ratio)) if ratio else None,
        "named_within_1p2_scatter_rate": float(np.mean(np.array(ratio) <= 1.2)) if ratio else None,
        "fit_rmse_improvement_median": float(
            np.median([t.rmse_before_n / t.rmse_after_n for t in named if t.rmse_after_n > 0])
        )
        if named
        else None,
        "seconds_per_trial_median": float(np.median([t.seconds for t in trials])) if trials else None,
    }


def reconcile_bench(trials: int, seed: int, out_dir: str | Path, workers: int = 2) -> dict[str, Any]:
    """Run `trials` blind cases (in `workers` processes), write bench.json and confusion.png."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            results = list(ex.map(run_trial, range(trials), [seed] * trials))
    else:
        results = [run_trial(i, seed) for i in range(trials)]
    wall = time.perf_counter() - t0
    summary = summarize(results)
    summary["wall_s"] = wall
    summary["seed"] = seed
    m = _confusion(results)
    doc = {
        "summary": summary,
        "design": {
            "setpoints_kpa": list(SETPOINTS_KPA),
            "real_repeats": REAL_REPEATS,
            "sim_repeats": SIM_REPEATS,
            "sim_lift_speed_mm_s": SIM_LIFT_SPEED_MM_S,
            "real_lift_speed_mm_s": REAL_LIFT_SPEED_MM_S,
            "real_order": "random",
            "truth_classes": list(TRUTH_CLASSES),
        },
        "confusion": {
            "rows_truth": list(TRUTH_CLASSES),
            "cols_predicted": list(PREDICTED_CLASSES),
            "matrix": m.tolist(),
        },
        "trials": [asdict(t) for t in results],
    }
    (out / "bench.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    _figure(
        m,
        out / "confusion.png",
        f"reconcile bench: {trials} trials, seed {seed}, accuracy {summary['accuracy']:.1%}, "
        f"FP {summary['false_positive_rate'] or 0:.1%}",
    )
    return doc
