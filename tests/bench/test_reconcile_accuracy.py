"""The reconcile accuracy bench: scoring rules, the GP reference, and a small run of both generators."""

import json
from pathlib import Path

import numpy as np
import pytest

from jamrig.bench.blind_cases import build_case
from jamrig.bench.reconcile_accuracy import (
    TrialResult,
    evaluate,
    independent_case,
    reconcile_bench,
    summarize,
)
from jamrig.bench.reconcile_case import Case
from jamrig_analysis.io import from_frames


def _trial(kind: str, truth: list[str], named: list[str], verdict: str, strength: float = 500.0,
           strengths: list[float] | None = None, loso: tuple[float, float] = (1.0, 1.0),
           added: list[float] | None = None) -> TrialResult:
    nan = float("nan")
    vocab = [t for t in truth if not t.startswith("oov:")]
    primary = (verdict in ("none", "insufficient_data")) if kind == "none" else (
        verdict == "unexplained" if kind == "oov" else bool(named) and named[0] in vocab)
    return TrialResult(
        index=0, kind=kind, truth=truth, forms=[f"{t}:x" for t in truth], strength=strength, shape="s", detail="d",
        verdict=verdict, named=named, primary_correct=primary, all_named=bool(vocab) and set(vocab) <= set(named),
        wrong_names=[n for n in named if n not in vocab], rmse_before_n=2.0, rmse_after_n=1.0, chi2_before=100.0,
        chi2_after=50.0, loso_rmse_n=loso[0], loso_gp_rmse_n=loso[1], extrap_rmse_n=nan, extrap_gp_rmse_n=nan,
        reconcile_s=0.1, seconds=0.2, strengths=strengths if strengths is not None else [strength] * len(truth),
        added_strengths=added if added is not None else [nan] * len(truth),
    )


def test_summary_rates_follow_their_definitions():
    trials = [
        _trial("none", [], [], "none"),
        _trial("none", [], ["wear"], "wear"),  # a false positive
        _trial("single", ["seal_suction"], ["seal_suction"], "seal_suction", loso=(0.8, 1.0)),
        _trial("single", ["wear"], ["membrane_stretch"], "membrane_stretch", loso=(1.2, 1.0)),  # a wrong name
        _trial("single", ["wear"], [], "none", strength=20.0),
        _trial("pair", ["pressure_leak", "frame_compliance"], ["pressure_leak", "frame_compliance"], "pressure_leak",
               strengths=[300.0, 200.0], added=[280.0, 190.0]),
        _trial("pair", ["pressure_leak", "wear"], ["pressure_leak"], "pressure_leak", strengths=[300.0, 20.0],
               added=[300.0, 20.0]),
        # both clear alone, but the saturation adds next to nothing beside the wear: not a distinct pair
        _trial("pair", ["wear", "load_cell_saturation"], ["wear"], "wear", strengths=[200.0, 200.0],
               added=[150.0, 2.0]),
        _trial("oov", ["oov:two_bags"], [], "unexplained"),
        _trial("oov", ["oov:mid_band"], ["seal_suction"], "seal_suction"),
    ]
    s = summarize(trials)
    assert s["false_positive_rate"] == 0.5
    assert s["single_clear_accuracy"] == 0.5 and s["single_clear_trials"] == 2
    assert s["pair_both_named_rate"] == pytest.approx(1 / 3)
    assert s["pair_clear_both_named_rate"] == 0.5 and s["pair_clear_trials"] == 2
    assert s["pair_distinct_both_named_rate"] == 1.0 and s["pair_distinct_trials"] == 1
    assert s["oov_wrong_name_rate"] == 0.5 and s["oov_unexplained_rate"] == 0.5
    assert s["false_attribution_rate"] == pytest.approx(1 / 6)
    g = s["loso_vs_gp"]
    assert g["trials"] == 10 - 2 and g["max_ratio"] == pytest.approx(1.2)
    assert g["share_above_1p1"] == pytest.approx(1 / 8)
    assert s["confusion"]["wear"] == {"membrane_stretch": 1, "none": 1}
    assert s["per_effect"]["none"] == {"trials": 2, "correct": 1}


def test_a_clear_case_is_scored_against_its_hidden_truth():
    b = build_case(3, 11, kind="single", effect="membrane_stretch", target=2000.0,
                   shape_overrides={"detail": "summary", "real_repeats": 9})
    case = Case(
        index=3, kind=b.kind, truth=[e.name for e in b.effects], forms=[e.form for e in b.effects],
        strength=b.strength, shape=str(b.shape["label"]), detail="summary",
        sim=from_frames("sim", summary=b.sim_summary), real=from_frames("real", summary=b.real_summary),
        strengths=[b.strength],
    )
    r = evaluate(case)
    assert r.truth == ["membrane_stretch"] and r.verdict == "membrane_stretch" and r.primary_correct
    assert r.chi2_after < r.chi2_before
    # held out: the named physics predicts the missing setpoints at least about as well as a GP over vacuum
    assert np.isfinite(r.loso_rmse_n) and r.loso_rmse_n <= 1.1 * r.loso_gp_rmse_n


def test_independent_case_carries_the_campaigns_and_the_truth():
    case = independent_case(5, 7)
    assert case.kind in ("none", "single", "pair", "oov")
    assert len(case.truth) == len(case.strengths) == len(case.forms)
    assert case.real.cycles["peak_force_n"].notna().all()


@pytest.mark.parametrize("generator", ["independent", "sim"])
def test_a_small_bench_writes_its_scores(tmp_path: Path, generator: str):
    doc = reconcile_bench(2, 5, tmp_path, workers=1, generator=generator, progress=False)
    saved = json.loads((tmp_path / "bench.json").read_text())
    assert saved["summary"]["trials"] == 2 and len(saved["trials"]) == 2
    assert saved["summary"]["errors"] == [] and doc["summary"]["generator"] == generator
    assert (tmp_path / "confusion.png").stat().st_size > 0


def test_make_bench_draws_a_fresh_blind_seed_unless_one_is_given(monkeypatch: pytest.MonkeyPatch):
    from jamrig.bench.analysis_speed import BLIND_SEED_ENV, EXAMINED_SEEDS, blind_seed

    monkeypatch.delenv(BLIND_SEED_ENV, raising=False)
    seeds = {blind_seed()[0] for _ in range(20)}
    assert len(seeds) > 1 and not seeds & set(EXAMINED_SEEDS)
    monkeypatch.setenv(BLIND_SEED_ENV, "42")
    assert blind_seed() == (42, f"from {BLIND_SEED_ENV}")
    monkeypatch.setenv(BLIND_SEED_ENV, "forty-two")
    with pytest.raises(SystemExit, match="expected an integer seed"):
        blind_seed()


def test_bench_workers_run_every_blas_library_on_one_thread():
    """A worker's BLAS libraries, SciPy's and scikit-learn's included (loaded after the worker starts), each run one
    thread, whatever the caller's environment: two workers each spinning a thread per core made the bench 3x
    slower on 2 cores."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                            "MKL_NUM_THREADS")}
    code = ("import json, numpy\n"
            "from jamrig.bench.reconcile_accuracy import _one_blas_thread\n"
            "_one_blas_thread()\n"
            "import scipy.linalg, sklearn.gaussian_process\n"
            "from threadpoolctl import threadpool_info\n"
            "print(json.dumps([(i['internal_api'], i['num_threads']) for i in threadpool_info()]))\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    libraries = json.loads(out.stdout)
    assert libraries, "no BLAS library found"
    assert all(n == 1 for _, n in libraries), libraries
