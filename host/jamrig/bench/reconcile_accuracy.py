"""Reconcile accuracy bench: blind cases from a generator, reconciled without the truth, scored.

Generators: `independent` (blind_cases.py, written from the physical descriptions only, several forms per effect,
two effects at once, out-of-vocabulary physics, varied campaign shapes) and `sim` (mirror_cases.py, the simulated
rig's own formulas). Scores: accuracy per effect, per form, per strength (delta chi-square) and per campaign
shape, the confusion matrix, false positives, false attributions, wrong names on out-of-vocabulary cases, and the
corrected model against the Kennedy-O'Hagan reference (the simulation plus a GP discrepancy over vacuum) in
leave-one-setpoint-out cross-validation and in extrapolation above EXTRAPOLATE_ABOVE_KPA when fitted below.
"""

from __future__ import annotations

import itertools
import json
import time
from collections import Counter, defaultdict
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from jamrig.bench.reconcile_case import Case

EXTRAPOLATE_ABOVE_KPA = 50.0
VENTED_KPA = 0.5
STRENGTH_BINS: tuple[float, ...] = (0.0, 30.0, 100.0, 300.0, 1000.0, float("inf"))
CLEAR_STRENGTH = 100.0
NON_NAMES = ("none", "insufficient_data", "unexplained")


@dataclass
class TrialResult:
    """One blind case and how reconcile judged it."""

    index: int
    kind: str
    truth: list[str]
    forms: list[str]
    strength: float
    shape: str
    detail: str
    verdict: str
    named: list[str]
    primary_correct: bool
    all_named: bool
    wrong_names: list[str]
    rmse_before_n: float
    rmse_after_n: float
    chi2_before: float
    chi2_after: float
    loso_rmse_n: float
    loso_gp_rmse_n: float
    extrap_rmse_n: float
    extrap_gp_rmse_n: float
    reconcile_s: float
    seconds: float
    params: dict[str, float] = field(default_factory=dict)
    strengths: list[float] = field(default_factory=list)
    added_strengths: list[float] = field(default_factory=list)
    caveats: list[str] = field(default_factory=list)
    error: str = ""


def _generator(name: str) -> Callable[[int, int], Case]:
    if name == "independent":
        return independent_case
    if name == "sim":
        from jamrig.bench.mirror_cases import draw_case

        return draw_case
    raise ValueError(f"unknown generator {name!r} (independent or sim)")


def independent_case(index: int, seed: int) -> Case:
    """A case from the independent generator, as CampaignData on both sides."""
    from jamrig.bench.blind_cases import draw_case
    from jamrig_analysis.io import from_frames

    b = draw_case(index, seed)

    def side(name: str, traces: Any, summary: Any) -> Any:
        return from_frames(name, traces=traces) if traces is not None else from_frames(name, summary=summary)

    params = {f"{e.name}.{k}": float(v) for e in b.effects for k, v in e.params.items()}
    return Case(
        index=index,
        kind=b.kind,
        truth=[e.name for e in b.effects],
        forms=[f"{e.name}:{e.form}" for e in b.effects],
        strength=float(b.strength),
        shape=str(b.shape.get("label", "")),
        detail=str(b.shape.get("detail", "")),
        sim=side("sim", b.sim_traces, b.sim_summary),
        real=side("real", b.real_traces, b.real_summary),
        params=params,
        strengths=[float(e.delta_chi2_force + e.delta_chi2_trace) for e in b.effects],
        added_strengths=[float(e.added_delta_chi2) for e in b.effects],
    )


def _held_out(dg: Any, al: Any, train: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(reconcile's corrected model, the GP reference) on the cycles not in train, both fitted on train only.

    The reference is Kennedy-O'Hagan's: the simulation plus a GP discrepancy over vacuum (scikit-learn, constant x
    RBF + white noise). Reconcile's predictor uses the named physics as its mean: the effects refitted on train
    (fit.refit: what train leaves open is predicted as that GP predicts it), plus the same GP of their residuals
    (it stays ~0 where the physics leaves nothing); without named effects it is the simulation plus its labelled
    non-parametric discrepancy, i.e. the reference itself.
    """
    from jamrig_analysis.reconcile.fit import predict, refit
    from jamrig_analysis.reconcile.gp import smooth_discrepancy

    c = al.cycles
    y = c["peak_force_n"].to_numpy(dtype=np.float64)
    sp = c["setpoint_kpa"].to_numpy(dtype=np.float64)
    base = c["sim_force_n"].to_numpy(dtype=np.float64)
    test = ~train
    gp_ref = base[test] + smooth_discrepancy(sp[train], (y - base)[train])(sp[test])
    model = dg.model
    if model is None:
        return gp_ref, gp_ref
    th = refit(model, dg.ctx, y, dg.sigma, train)
    ours = predict(model.terms, th, dg.ctx.subset(test))
    resid = y[train] - predict(model.terms, th, dg.ctx.subset(train))
    return ours + smooth_discrepancy(sp[train], resid)(sp[test]), gp_ref


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2))) if a.size else float("nan")


def compare_with_gp(dg: Any, al: Any) -> tuple[float, float, float, float]:
    """(LOSO RMSE, LOSO GP RMSE, extrapolation RMSE, extrapolation GP RMSE) over the held-out cycles."""
    c = al.cycles
    y = c["peak_force_n"].to_numpy(dtype=np.float64)
    sp = c["setpoint_kpa"].to_numpy(dtype=np.float64)
    grip = np.unique(sp[sp > VENTED_KPA])
    ours, ref, ys = [], [], []
    if grip.size >= 3:
        for s in grip:
            train = sp != s
            a, b = _held_out(dg, al, train)
            ours.append(a)
            ref.append(b)
            ys.append(y[~train])
    loso = (_rmse(np.concatenate(ours), np.concatenate(ys)), _rmse(np.concatenate(ref), np.concatenate(ys))) if ys \
        else (float("nan"), float("nan"))
    train = sp <= EXTRAPOLATE_ABOVE_KPA
    below = np.unique(sp[train & (sp > VENTED_KPA)])
    if below.size >= 3 and (~train).any():
        a, b = _held_out(dg, al, train)
        ext = (_rmse(a, y[~train]), _rmse(b, y[~train]))
    else:
        ext = (float("nan"), float("nan"))
    return loso[0], loso[1], ext[0], ext[1]


def evaluate(case: Case, with_gp: bool = True) -> TrialResult:
    """Reconcile one case without its truth and score the verdict."""
    from jamrig_analysis.reconcile.align import align
    from jamrig_analysis.reconcile.diagnose import diagnose
    from jamrig_analysis.reconcile.locate import locate
    from jamrig_analysis.reconcile.report import build_doc

    t0 = time.perf_counter()
    al = align(case.sim, case.real)
    signals = locate(al)
    dg = diagnose(al, signals)
    doc = build_doc(al, signals, dg)
    t1 = time.perf_counter()
    named = [e["name"] for e in doc["effects"]]
    verdict = str(doc["verdict"])
    truth = case.truth
    vocab_truth = [t for t in truth if not t.startswith("oov:")]
    if case.kind == "none":
        primary = verdict in ("none", "insufficient_data")
    elif case.kind == "oov":
        primary = verdict == "unexplained"
    else:
        primary = bool(named) and named[0] in vocab_truth
    wrong = [n for n in named if n not in vocab_truth]
    loso = loso_gp = ext = ext_gp = float("nan")
    if with_gp and case.kind != "none":
        loso, loso_gp, ext, ext_gp = compare_with_gp(dg, al)
    return TrialResult(
        index=case.index, kind=case.kind, truth=truth, forms=case.forms, strength=case.strength, shape=case.shape,
        detail=case.detail, verdict=verdict, named=named, primary_correct=bool(primary),
        all_named=bool(vocab_truth) and set(vocab_truth) <= set(named), wrong_names=wrong,
        rmse_before_n=float(doc["fit"]["before"]["rmse_n"]), rmse_after_n=float(doc["fit"]["after"]["rmse_n"]),
        chi2_before=float(doc["fit"]["before"]["chi2"]), chi2_after=float(doc["fit"]["after"]["chi2"]),
        loso_rmse_n=loso, loso_gp_rmse_n=loso_gp, extrap_rmse_n=ext, extrap_gp_rmse_n=ext_gp,
        reconcile_s=t1 - t0, seconds=time.perf_counter() - t0, params=case.params, strengths=case.strengths,
        added_strengths=case.added_strengths, caveats=list(dg.choice.caveats),
    )


def run_trial(generator: str, index: int, seed: int) -> TrialResult:
    """Draw and evaluate one case (worker entry point); an exception is recorded, not raised."""
    t0 = time.perf_counter()
    try:
        case = _generator(generator)(index, seed)
    except Exception as exc:  # a generator failure is the bench's own bug: record it against the trial
        return _failed(index, "generator", exc, t0)
    try:
        return evaluate(case)
    except Exception as exc:  # a reconcile failure is a finding: it is counted, and the others still run
        r = _failed(index, case.kind, exc, t0)
        r.truth, r.forms, r.strength, r.shape, r.detail = case.truth, case.forms, case.strength, case.shape, case.detail
        r.strengths, r.added_strengths = case.strengths, case.added_strengths
        return r


def _failed(index: int, kind: str, exc: Exception, t0: float) -> TrialResult:
    nan = float("nan")
    return TrialResult(index, kind, [], [], nan, "", "", "error", [], False, False, [], nan, nan, nan, nan, nan, nan,
                       nan, nan, nan, nan, time.perf_counter() - t0, error=f"{type(exc).__name__}: {exc}")


def _clear_pair(t: TrialResult) -> bool:
    """Both effects of a pair at delta chi-square >= CLEAR_STRENGTH each."""
    return len(t.strengths) == 2 and min(t.strengths) >= CLEAR_STRENGTH


def _distinct_pair(t: TrialResult) -> bool:
    """Both effects of a pair each adding delta chi-square >= CLEAR_STRENGTH beside the other: an effect that
    the other already accounts for (a wear that brings every force below a saturation's limit) is not counted."""
    return len(t.added_strengths) == 2 and bool(np.all(np.asarray(t.added_strengths) >= CLEAR_STRENGTH))


def _rate(hits: list[bool]) -> float | None:
    return float(np.mean(hits)) if hits else None


def _bin(strength: float) -> str:
    if not np.isfinite(strength):
        return "unknown"
    for lo, hi in itertools.pairwise(STRENGTH_BINS):
        if lo <= strength < hi:
            return f"{lo:g}-{hi:g}"
    return "unknown"


def _gp_stats(ours: list[float], ref: list[float]) -> dict[str, Any]:
    pairs = [(a, b) for a, b in zip(ours, ref, strict=True) if np.isfinite(a) and np.isfinite(b) and b > 0]
    if not pairs:
        return {"trials": 0}
    ratio = np.array([a / b for a, b in pairs])
    return {
        "trials": len(pairs),
        "share_at_most_gp": float(np.mean(ratio <= 1.0 + 1e-9)),
        "max_ratio": float(ratio.max()),
        "median_ratio": float(np.median(ratio)),
        "share_above_1p1": float(np.mean(ratio > 1.1)),
        "median_rmse_n": float(np.median([a for a, _ in pairs])),
        "median_gp_rmse_n": float(np.median([b for _, b in pairs])),
    }


def summarize(trials: list[TrialResult]) -> dict[str, Any]:
    """Every figure of the bench from the trial results."""
    ok = [t for t in trials if t.verdict != "error"]
    by_kind: dict[str, list[TrialResult]] = defaultdict(list)
    for t in ok:
        by_kind[t.kind].append(t)
    single = by_kind["single"]
    pair = by_kind["pair"]
    with_effect = single + pair
    per_effect: dict[str, dict[str, int]] = {}
    for t in single:
        d = per_effect.setdefault(t.truth[0], {"trials": 0, "correct": 0, "clear_trials": 0, "clear_correct": 0})
        d["trials"] += 1
        d["correct"] += t.primary_correct
        if t.strength >= CLEAR_STRENGTH:
            d["clear_trials"] += 1
            d["clear_correct"] += t.primary_correct
    for kind in ("none", "oov"):
        ts = by_kind[kind]
        per_effect[kind] = {"trials": len(ts), "correct": sum(t.primary_correct for t in ts)}

    def group(key: Callable[[TrialResult], list[str]], ts: list[TrialResult]) -> dict[str, dict[str, float]]:
        acc: dict[str, list[bool]] = defaultdict(list)
        for t in ts:
            for k in key(t):
                acc[k].append(t.primary_correct)
        return {k: {"trials": len(v), "accuracy": float(np.mean(v))} for k, v in sorted(acc.items())}

    confusion: dict[str, Counter[str]] = defaultdict(Counter)
    for t in ok:
        row = "none" if t.kind == "none" else ("oov" if t.kind == "oov" else "+".join(sorted(t.truth)))
        confusion[row]["+".join(sorted(t.named)) or t.verdict] += 1
    effect_trials = with_effect + by_kind["oov"]
    clear_single = [t.primary_correct for t in single if t.strength >= CLEAR_STRENGTH]
    return {
        "trials": len(trials),
        "errors": [f"#{t.index}: {t.error}" for t in trials if t.verdict == "error"],
        "kinds": {k: len(v) for k, v in sorted(by_kind.items())},
        "accuracy": _rate([t.primary_correct for t in ok]),
        "single_accuracy": _rate([t.primary_correct for t in single]),
        "single_clear_accuracy": _rate(clear_single),
        "single_clear_trials": len(clear_single),
        "pair_both_named_rate": _rate([t.all_named for t in pair]),
        "pair_clear_both_named_rate": _rate([t.all_named for t in pair if _clear_pair(t)]),
        "pair_clear_trials": sum(_clear_pair(t) for t in pair),
        "pair_distinct_both_named_rate": _rate([t.all_named for t in pair if _distinct_pair(t)]),
        "pair_distinct_trials": sum(_distinct_pair(t) for t in pair),
        "pair_one_named_rate": _rate([bool(set(t.named) & set(t.truth)) for t in pair]),
        "false_positive_rate": _rate([bool(t.named) for t in by_kind["none"]]),
        "false_attribution_rate": _rate([bool(t.wrong_names) for t in with_effect]),
        "oov_wrong_name_rate": _rate([bool(t.named) for t in by_kind["oov"]]),
        "oov_unexplained_rate": _rate([t.verdict == "unexplained" for t in by_kind["oov"]]),
        "after_never_worse_rate": _rate([t.chi2_after <= t.chi2_before * (1 + 1e-9) for t in ok]),
        "after_rmse_not_worse_rate": _rate([t.rmse_after_n <= t.rmse_before_n * (1 + 1e-9) for t in ok]),
        "loso_vs_gp": _gp_stats([t.loso_rmse_n for t in effect_trials], [t.loso_gp_rmse_n for t in effect_trials]),
        "extrapolation_vs_gp": _gp_stats([t.extrap_rmse_n for t in effect_trials],
                                         [t.extrap_gp_rmse_n for t in effect_trials]),
        "per_effect": per_effect,
        "per_form": group(lambda t: t.forms, with_effect),
        "per_strength": group(lambda t: [_bin(t.strength)], with_effect),
        "per_shape": group(lambda t: [t.shape], ok),
        "per_detail": group(lambda t: [t.detail], ok),
        "confusion": {k: dict(v) for k, v in sorted(confusion.items())},
        "reconcile_s_median": float(np.median([t.reconcile_s for t in ok])) if ok else None,
        "seconds_per_trial_median": float(np.median([t.seconds for t in ok])) if ok else None,
    }


def _figure(summary: dict[str, Any], path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conf = summary["confusion"]
    rows = sorted(conf)
    cols = sorted({c for v in conf.values() for c in v})
    m = np.array([[conf[r].get(c, 0) for c in cols] for r in rows])
    fig, ax = plt.subplots(figsize=(max(8.0, 0.45 * len(cols) + 3), max(6.0, 0.35 * len(rows) + 2)), dpi=110)
    ax.imshow(m, cmap="Blues", aspect="auto")
    ax.set_xticks(range(len(cols)), cols, rotation=70, ha="right", fontsize=7)
    ax.set_yticks(range(len(rows)), rows, fontsize=7)
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if m[i, j]:
                ax.text(j, i, str(m[i, j]), ha="center", va="center", fontsize=7,
                        color="white" if m[i, j] > m.max() / 2 else "black")
    ax.set_xlabel("reconcile verdict (named effects)")
    ax.set_ylabel("hidden truth")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _one_blas_thread() -> None:
    """Worker start: one BLAS thread per process (several workers each spinning threads over the same cores slow
    every one of them, about 3x on 2 cores). The limit reaches only the BLAS libraries already loaded, and SciPy
    and scikit-learn load their own when first imported: so the variables are set for any loaded later, and those
    two are imported before the limit is applied."""
    import os

    for name in BLAS_THREAD_VARIABLES:
        os.environ[name] = "1"
    import scipy.linalg  # noqa: F401
    import sklearn.gaussian_process  # noqa: F401
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def reconcile_bench(trials: int, seed: int, out_dir: str | Path, workers: int = 2, generator: str = "independent",
                    progress: bool = True) -> dict[str, Any]:
    """Run `trials` blind cases in `workers` processes; write bench.json and confusion.png under out_dir."""
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    bar = tqdm(total=trials, unit="case", desc=f"reconcile-bench ({generator})", disable=not progress,
               dynamic_ncols=True)
    results: list[TrialResult] = []
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers, initializer=_one_blas_thread) as ex:
            for r in ex.map(run_trial, [generator] * trials, range(trials), [seed] * trials, chunksize=4):
                results.append(r)
                bar.update(1)
    else:
        for i in range(trials):
            results.append(run_trial(generator, i, seed))
            bar.update(1)
    bar.close()
    summary = summarize(results)
    summary["wall_s"] = time.perf_counter() - t0
    summary["seed"] = seed
    summary["generator"] = generator
    summary["workers"] = workers
    doc = {"summary": summary, "trials": [asdict(t) for t in results]}
    (out / "bench.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    acc = summary["accuracy"] or 0.0
    _figure(summary, out / "confusion.png",
            f"reconcile bench ({generator}): {trials} trials, seed {seed}, accuracy {acc:.1%}, "
            f"FP {summary['false_positive_rate'] or 0:.1%}")
    return doc
