"""Blind reconcile cases: format, determinism, strength scaling, and each effect's physical signature in the data."""

from __future__ import annotations

import ast
import itertools
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from jamrig.bench.blind_cases import OOV_KINDS, VOCABULARY, BlindCase, build_case, draw_case, draw_kind

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "host" / "jamrig" / "bench"
TRACE_COLUMNS = ["setpoint_kpa", "repeat", "t_s", "position_mm", "pressure_kpa", "force_n", "phase"]
SUMMARY_COLUMNS = ["setpoint_kpa", "repeat", "peak_force_n"]
STRONG = {"detail": "traces", "real_repeats": 9}


# ---- helpers -------------------------------------------------------------------------------------------------


def cycles(tr: pd.DataFrame) -> list[pd.DataFrame]:
    """The cycles of a long trace table, in run order (blocks of constant setpoint and repeat)."""
    sp, rep = tr["setpoint_kpa"].to_numpy(), tr["repeat"].to_numpy()
    cut = np.flatnonzero((np.diff(sp) != 0) | (np.diff(rep) != 0)) + 1
    edges = np.concatenate([[0], cut, [len(tr)]])
    return [tr.iloc[a:b] for a, b in itertools.pairwise(edges)]


def twin(case: BlindCase) -> BlindCase:
    """The same case without effects: same shape and rig draws, so the same holding-force scatter."""
    over = {k: v for k, v in case.shape.items() if k != "label"}
    over["setpoints_kpa"] = tuple(over["setpoints_kpa"])  # type: ignore[arg-type]
    return build_case(case.index, case.seed, "none", shape_overrides=over)


def strong(effect: str, pred: Callable[[BlindCase], bool] = lambda c: True, **shape: object) -> BlindCase:
    """The first seed's single-effect case at delta-chi2 3000 (traces, 9 repeats) that satisfies pred."""
    for seed in range(40):
        case = build_case(seed, 100 + seed, None, effect, target=3000.0, shape_overrides={**STRONG, **shape})
        if pred(case):
            return case
    raise AssertionError(f"no strong {effect} case satisfies the predicate")


def ratios(case: BlindCase, ref: BlindCase) -> pd.DataFrame:
    """Per real cycle: setpoint, run index, measured peak over the effect-free twin's peak."""
    a, b = case.real_summary, ref.real_summary
    assert (a["setpoint_kpa"].to_numpy() == b["setpoint_kpa"].to_numpy()).all()
    out = a[["setpoint_kpa"]].copy()
    out["run"] = np.arange(1, len(a) + 1)
    out["ratio"] = a["peak_force_n"].to_numpy() / b["peak_force_n"].to_numpy()
    out["diff"] = a["peak_force_n"].to_numpy() - b["peak_force_n"].to_numpy()
    return out[out["setpoint_kpa"] > 0]


def form_is(form: str) -> Callable[[BlindCase], bool]:
    return lambda c: c.effects[0].form == form


def phase(cyc: pd.DataFrame, k: int) -> pd.DataFrame:
    return cyc[cyc["phase"] == k]


def top_cycles(tr: pd.DataFrame) -> list[pd.DataFrame]:
    top = tr["setpoint_kpa"].max()
    return [c for c in cycles(tr) if c["setpoint_kpa"].iloc[0] == top]


# ---- format and determinism ----------------------------------------------------------------------------------


def check_traces(tr: pd.DataFrame, summary: pd.DataFrame) -> None:
    assert list(tr.columns) == TRACE_COLUMNS
    for col in ("setpoint_kpa", "t_s", "position_mm", "pressure_kpa", "force_n"):
        assert tr[col].dtype == np.float64, col
    assert tr["repeat"].dtype == np.int64 and tr["phase"].dtype == np.int64
    assert np.isfinite(tr[["t_s", "position_mm", "pressure_kpa", "force_n"]].to_numpy()).all()
    cyc = cycles(tr)
    keys = [(c["setpoint_kpa"].iloc[0], c["repeat"].iloc[0]) for c in cyc]
    assert len(keys) == len(set(keys)), "a cycle's samples are not contiguous"
    assert keys == list(zip(summary["setpoint_kpa"], summary["repeat"], strict=True)), "summary not in run order"
    peaks = []
    for c in cyc:
        t, ph = c["t_s"].to_numpy(), c["phase"].to_numpy()
        assert t[0] == 0.0 and np.all(np.diff(t) > 0)
        assert np.all(np.diff(ph) >= 0) and set(ph.tolist()) == {1, 2, 3, 4, 5, 6}
        assert c["position_mm"].min() >= 0.0 and c["pressure_kpa"].max() < 100.0
        peaks.append(phase(c, 6)["force_n"].max())
    np.testing.assert_array_equal(summary["peak_force_n"].to_numpy(), np.asarray(peaks))


def check_summary(summary: pd.DataFrame, setpoints: list[float], repeats: int) -> None:
    assert list(summary.columns) == SUMMARY_COLUMNS
    assert summary["setpoint_kpa"].dtype == np.float64 and summary["repeat"].dtype == np.int64
    assert len(summary) == len(setpoints) * repeats
    for sp in setpoints:
        reps = summary.loc[summary["setpoint_kpa"] == sp, "repeat"].to_numpy()
        np.testing.assert_array_equal(reps, np.arange(1, repeats + 1))  # k-th run of a setpoint is repeat k


@pytest.mark.parametrize("detail", ["traces", "real_summary", "sim_summary", "summary"])
@pytest.mark.parametrize(
    ("index", "kind", "effect"),
    [(0, "none", None), (1, "single", "pressure_leak"), (2, "pair", "load_cell_saturation"), (3, "oov", None)],
)
def test_format_and_run_order(detail: str, index: int, kind: str, effect: str | None) -> None:
    case = build_case(index, 21, kind, effect, shape_overrides={"detail": detail})
    needs_traces = {"rate_dependence", "frame_compliance"} & {e.name for e in case.effects}
    sh = case.shape
    assert sh["detail"] == ("traces" if needs_traces else detail) and isinstance(sh["label"], str)
    detail = str(sh["detail"])
    for key in (
        "setpoints_kpa",
        "real_repeats",
        "sim_seeds",
        "real_sample_rate_hz",
        "sim_sample_rate_hz",
        "real_lift_speed_mm_s",
        "sim_lift_speed_mm_s",
        "order",
        "sim_law",
        "grain",
        "scatter_rel",
    ):
        assert key in sh
    setpoints = list(sh["setpoints_kpa"])  # type: ignore[call-overload]
    check_summary(case.real_summary, setpoints, int(sh["real_repeats"]))  # type: ignore[call-overload]
    check_summary(case.sim_summary, setpoints, int(sh["sim_seeds"]))  # type: ignore[call-overload]
    assert (case.real_traces is not None) == (detail in ("traces", "sim_summary"))
    assert (case.sim_traces is not None) == (detail in ("traces", "real_summary"))
    if case.real_traces is not None:
        check_traces(case.real_traces, case.real_summary)
    if case.sim_traces is not None:
        check_traces(case.sim_traces, case.sim_summary)
        sim = case.sim_summary
        assert sim["setpoint_kpa"].is_monotonic_increasing  # the simulation runs as written
    truth = case.real_truth
    assert list(truth.columns) == [
        "setpoint_kpa",
        "repeat",
        "run_index",
        "true_vacuum_kpa",
        "force_without_n",
        "force_with_n",
        "sigma_n",
    ]
    np.testing.assert_array_equal(
        truth[["setpoint_kpa", "repeat"]].to_numpy(), case.real_summary[["setpoint_kpa", "repeat"]].to_numpy()
    )
    np.testing.assert_array_equal(truth["run_index"].to_numpy(), np.arange(1, len(truth) + 1))
    assert (truth["sigma_n"] > 0).all()


def test_random_order_shuffles_and_renumbers_repeats() -> None:
    case = build_case(3, 4, "none", shape_overrides={"order": "random", "detail": "traces", "real_repeats": 5})
    sp = case.real_summary["setpoint_kpa"].to_numpy()
    assert not np.all(np.diff(sp) >= 0)
    check_traces(case.real_traces, case.real_summary)  # type: ignore[arg-type]


def test_deterministic() -> None:
    a, b = draw_case(5, 11), draw_case(5, 11)
    assert a.kind == b.kind and a.effects == b.effects and a.shape == b.shape
    for x, y in [(a.real_summary, b.real_summary), (a.sim_summary, b.sim_summary), (a.real_truth, b.real_truth)]:
        pd.testing.assert_frame_equal(x, y)
    for x, y in [(a.real_traces, b.real_traces), (a.sim_traces, b.sim_traces)]:
        assert (x is None) == (y is None)
        if x is not None:
            pd.testing.assert_frame_equal(x, y)
    c = draw_case(6, 11)
    assert not c.real_summary.equals(a.real_summary)


def test_summary_only_reads_the_same_peaks_as_traces() -> None:
    for index in range(3):
        s = build_case(index, 8, "none", shape_overrides={"detail": "summary"})
        t = build_case(index, 8, "none", shape_overrides={"detail": "traces"})
        pd.testing.assert_frame_equal(s.real_summary, t.real_summary)
        pd.testing.assert_frame_equal(s.sim_summary, t.sim_summary)


# ---- kinds and strength ---------------------------------------------------------------------------------------


def test_kind_shares() -> None:
    kinds = Counter(draw_kind(i, 2024) for i in range(300))
    for kind, share in {"none": 0.20, "single": 0.45, "pair": 0.20, "oov": 0.15}.items():
        assert abs(kinds[kind] / 300 - share) < 0.07, kinds
    for i in range(4):
        assert draw_case(i, 2024).kind == draw_kind(i, 2024)


def test_forced_kinds_and_effects() -> None:
    none = draw_case(0, 1, kind="none")
    assert none.effects == [] and none.strength == 0.0
    assert (none.real_truth["force_with_n"] == none.real_truth["force_without_n"]).all()
    pair = draw_case(1, 1, kind="pair", effect="seal_suction")
    names = [e.name for e in pair.effects]
    assert len(names) == 2 and names[0] == "seal_suction" and names[1] in VOCABULARY and names[1] != names[0]
    oov = draw_case(2, 1, kind="oov")
    assert len(oov.effects) == 1 and oov.effects[0].name in OOV_KINDS
    assert draw_case(3, 1, effect="oov:two_bags").kind == "oov"
    assert draw_case(4, 1, effect="wear").kind == "single"
    with pytest.raises(ValueError):
        draw_case(0, 1, kind="none", effect="wear")
    with pytest.raises(ValueError):
        draw_case(0, 1, kind="single", effect="oov:mid_band")


def test_rate_dependence_only_where_it_can_be_seen() -> None:
    for i in range(6):
        case = draw_case(i, 5, effect="rate_dependence")
        sh = case.shape
        ratio = float(sh["real_lift_speed_mm_s"]) / float(sh["sim_lift_speed_mm_s"])  # type: ignore[arg-type]
        assert abs(np.log(ratio)) >= np.log(1.3) - 1e-9 and case.sim_traces is not None


@pytest.mark.parametrize("detail", ["real_summary", "sim_summary", "summary"])
def test_frame_compliance_is_drawn_with_traces_on_both_sides(detail: str) -> None:
    case = build_case(2, 5, "single", "frame_compliance", shape_overrides={"detail": detail})
    assert case.shape["detail"] == "traces" and case.sim_traces is not None and case.real_traces is not None
    assert case.effects[0].delta_chi2_trace > 0.0 and not case.effects[0].clipped


def test_delta_chi2_matches_truth_and_target() -> None:
    near, clipped, total = 0, 0, 0
    for i in range(40):
        case = draw_case(i, 77, kind="single" if i % 4 else "oov")
        e = case.effects[0]
        t = case.real_truth
        recomputed = float(np.sum(((t["force_with_n"] - t["force_without_n"]) / t["sigma_n"]) ** 2))
        assert e.delta_chi2_force == pytest.approx(recomputed, rel=1e-9, abs=1e-9)
        assert case.strength == pytest.approx(e.delta_chi2_force + e.delta_chi2_trace)
        assert 10.0 <= e.target_delta_chi2 <= 3000.0
        assert np.all(np.isfinite(list(e.params.values())) | np.isinf(list(e.params.values())))
        total += 1
        if e.clipped:
            clipped += 1
            assert case.strength < e.target_delta_chi2 * 1.01
            continue
        got = case.strength / e.target_delta_chi2
        tol = 0.1 if e.form == "sharp" else 0.01  # a sharp threshold moves the signal in steps
        assert got == pytest.approx(1.0, abs=tol), (e.name, e.form)
        near += 1
    assert near >= 10 and clipped < 0.7 * total


def test_a_pair_measures_what_each_effect_adds_beside_the_other() -> None:
    # a leak (the vacuum in the lift) and a drifting load cell (its baseline) hardly touch each other's signal
    apart = draw_case(10, 122126)
    assert [e.name for e in apart.effects] == ["pressure_leak", "load_cell_drift"]
    for e in apart.effects:
        assert e.added_delta_chi2 == pytest.approx(e.delta_chi2_force + e.delta_chi2_trace, rel=0.1)
    # a wear that takes 80 % of the grip away leaves the saturating load cell nothing to clip, and the clipped
    # readings hide most of the wear: each is clear alone and next to invisible beside the other
    masked = draw_case(106, 122126)
    assert [e.name for e in masked.effects] == ["wear", "load_cell_saturation"]
    for e in masked.effects:
        assert e.delta_chi2_force + e.delta_chi2_trace >= 100.0 and e.added_delta_chi2 < 10.0
    assert np.isnan(draw_case(3, 11, kind="single").effects[0].added_delta_chi2)


def test_none_cases_agree_with_the_simulation_within_scatter() -> None:
    pvals = []
    for i in range(25):
        case = draw_case(i, 31, kind="none")
        real, sim = case.real_summary, case.sim_summary
        for sp in np.unique(real["setpoint_kpa"]):
            if sp <= 0:
                continue
            a = real.loc[real["setpoint_kpa"] == sp, "peak_force_n"].to_numpy()
            b = sim.loc[sim["setpoint_kpa"] == sp, "peak_force_n"].to_numpy()
            if len(a) >= 2:
                pvals.append(stats.ttest_ind(a, b, equal_var=False).pvalue)
                assert 0.5 < a.mean() / b.mean() < 2.0
    assert np.mean(np.asarray(pvals) < 0.01) < 0.08


def test_vented_cycles_read_only_noise() -> None:
    case = build_case(0, 9, "none", shape_overrides={"family": "regular", "setpoints_kpa": (0.0, 20.0, 40.0)})
    vented = case.real_summary.loc[case.real_summary["setpoint_kpa"] == 0, "peak_force_n"]
    assert (vented.abs() < 0.08).all() and (vented > 0).all()


# ---- effect signatures at high strength ----------------------------------------------------------------------


def test_leak_pulls_the_lift_pressure_below_the_hold() -> None:
    case = strong("pressure_leak")
    ref = twin(case)

    def drops(tr: pd.DataFrame) -> float:
        out = []
        for c in top_cycles(tr):
            p5 = phase(c, 5)["pressure_kpa"].to_numpy()
            six = phase(c, 6)
            i = int(np.argmax(six["force_n"].to_numpy()))
            near_peak = six["pressure_kpa"].to_numpy()[max(0, i - 10) : i + 1]
            out.append(p5[int(0.6 * len(p5)) :].mean() - near_peak.mean())
        return float(np.median(out))

    assert drops(case.real_traces) > 0.5  # type: ignore[arg-type]
    assert abs(drops(ref.real_traces)) < 0.25  # type: ignore[arg-type]
    truth = case.real_truth
    top = truth["setpoint_kpa"] == truth["setpoint_kpa"].max()
    assert (truth.loc[top, "true_vacuum_kpa"] < truth.loc[top, "setpoint_kpa"]).all()


def vented_mean(tr: pd.DataFrame) -> float:
    return float(tr.loc[tr["phase"] <= 2, "pressure_kpa"].mean())


def test_offset_constant_form_reads_off_zero_when_vented() -> None:
    case = strong("pressure_offset", form_is("constant"))
    offset = case.effects[0].params["offset_kpa"]
    got = vented_mean(case.real_traces)  # type: ignore[arg-type]
    assert abs(got - offset) < 0.3 * abs(offset) and abs(got) > 0.02
    assert abs(vented_mean(twin(case).real_traces)) < 0.01  # type: ignore[arg-type]


def test_offset_gain_form_is_zero_vented_and_moves_the_true_vacuum() -> None:
    case = strong("pressure_offset", form_is("gain"))
    gain = case.effects[0].params["gain"]
    assert abs(vented_mean(case.real_traces)) < 0.01  # type: ignore[arg-type]
    truth = case.real_truth[case.real_truth["setpoint_kpa"] > 0]
    expected = np.minimum(truth["setpoint_kpa"] / (1 + gain), 95.0)
    np.testing.assert_allclose(truth["true_vacuum_kpa"], expected, rtol=0.05)
    r = ratios(case, twin(case))
    top = r[r["setpoint_kpa"] == r["setpoint_kpa"].max()]["ratio"].median()
    assert (top < 0.95) if gain > 0 else (top > 1.05)


def test_saturation_hard_clip_flat_tops() -> None:
    case = strong("load_cell_saturation", form_is("hard"))
    limit = case.effects[0].params["limit_n"]
    peaks = case.real_summary["peak_force_n"].to_numpy()
    assert peaks.max() <= limit + 1e-12 and np.sum(peaks == limit) >= 3
    flat = 0
    for c in top_cycles(case.real_traces):  # type: ignore[arg-type]
        f = phase(c, 6)["force_n"].to_numpy()
        flat += int(np.sum(f == limit) >= 3)
    assert flat >= 5


def test_saturation_soft_compresses_below_the_limit() -> None:
    case = strong("load_cell_saturation", form_is("soft"))
    limit = case.effects[0].params["limit_n"]
    r = ratios(case, twin(case))
    assert case.real_summary["peak_force_n"].max() < limit * 1.05
    top = r[r["setpoint_kpa"] == r["setpoint_kpa"].max()]["ratio"].median()
    low = r[r["setpoint_kpa"] == r["setpoint_kpa"].min()]["ratio"].median()
    assert top < 0.9 and top < low


def lift_slopes(tr: pd.DataFrame) -> float:
    """Median slope (N/mm) of force over motor lift between 20 and 80 % of each top-setpoint cycle's peak."""
    out = []
    for c in top_cycles(tr):
        six = phase(c, 6)
        f, pos = six["force_n"].to_numpy(), six["position_mm"].to_numpy()
        i = int(np.argmax(f))
        sel = (f[:i] > 0.2 * f[i]) & (f[:i] < 0.8 * f[i])
        if sel.sum() >= 4:
            out.append(np.polyfit(-pos[:i][sel], f[:i][sel], 1)[0])
    return float(np.median(out))


def test_compliance_lowers_the_lift_stiffness_not_the_peak() -> None:
    case = strong("frame_compliance")
    ref = twin(case)
    assert lift_slopes(case.real_traces) < 0.85 * lift_slopes(ref.real_traces)  # type: ignore[arg-type]
    np.testing.assert_allclose(case.real_truth["force_with_n"], case.real_truth["force_without_n"], atol=1e-9)
    r = ratios(case, ref)
    assert abs(r["ratio"].median() - 1.0) < 0.05


def test_threshold_no_grip_below_law_above() -> None:
    def has_both_sides(c: BlindCase) -> bool:
        p = c.effects[0].params
        th, w = p["threshold_kpa"], p.get("width_kpa", 0.0)
        sps = np.asarray(c.shape["setpoints_kpa"])
        return bool(np.any((sps > 0) & (sps < th - 4 * w)) and np.any(sps > th + 4 * w))

    case = strong("jamming_threshold", has_both_sides)
    p = case.effects[0].params
    th, w, residual = p["threshold_kpa"], p.get("width_kpa", 0.0), p["residual_n"]
    ref = twin(case)
    r = ratios(case, ref)
    below = r[r["setpoint_kpa"] < th - 4 * w]
    real_below = case.real_summary.loc[below.index, "peak_force_n"]
    twin_below = ref.real_summary.loc[below.index, "peak_force_n"]
    assert (real_below <= 0.05 * twin_below + 1.5 * residual + 0.06).all()
    above = r[r["setpoint_kpa"] > th + 4 * w]
    assert abs(above["ratio"].median() - 1.0) < 0.05


def test_overshoot_peaks_above_the_phase5_hold() -> None:
    case = strong("vacuum_overshoot")

    def overshoot(tr: pd.DataFrame) -> float:
        out = []
        for c in top_cycles(tr):
            p5 = phase(c, 5)["pressure_kpa"].to_numpy()
            out.append(p5.max() - p5[int(0.7 * len(p5)) :].mean())
        return float(np.median(out))

    assert overshoot(case.real_traces) > overshoot(twin(case).real_traces) + 0.5  # type: ignore[arg-type]


def test_wear_falls_with_run_index() -> None:
    case = strong("wear")
    r = ratios(case, twin(case))
    assert stats.spearmanr(r["run"], r["ratio"]).statistic < -0.7
    assert r["ratio"].iloc[-5:].mean() < r["ratio"].iloc[:5].mean() - 0.1


def test_stretch_collapses_grip_at_high_vacuum_only() -> None:
    case = strong("membrane_stretch")
    r = ratios(case, twin(case))
    by_sp = r.groupby("setpoint_kpa")["ratio"].median()
    onset = case.effects[0].params["onset_kpa"]
    assert by_sp.iloc[-1] < by_sp.iloc[0] - 0.2
    low = by_sp[by_sp.index <= onset]
    assert low.empty or abs(low.iloc[0] - 1.0) < 0.05


def test_suction_adds_pull_growing_with_vacuum() -> None:
    case = strong("seal_suction")
    r = ratios(case, twin(case))
    by_sp = r.groupby("setpoint_kpa")["diff"].median()
    assert by_sp.iloc[-1] > 0.2 and by_sp.iloc[-1] > by_sp.iloc[0]


def test_history_follows_the_previous_vacuum() -> None:
    case = strong("packing_history", order="random")
    r = ratios(case, twin(case))
    sp = case.real_summary["setpoint_kpa"].to_numpy()
    prev = np.full(sp.size, np.nan)
    last = np.nan
    for i, p in enumerate(sp):
        prev[i] = last
        last = p if p > 0 else last
    delta = (prev - sp)[r.index]
    ok = np.isfinite(delta)
    rho = stats.spearmanr(delta[ok], r["ratio"].to_numpy()[ok]).statistic
    gain = next(v for k, v in case.effects[0].params.items() if k.startswith("gain"))
    assert np.sign(rho) == np.sign(gain) and abs(rho) > 0.5


def test_drift_slopes_the_baseline_and_biases_after_release() -> None:
    case = strong("load_cell_drift", form_is("constant"))
    rate = case.effects[0].params["drift_n_per_s"]
    slopes, tails = [], []
    for c in cycles(case.real_traces):  # type: ignore[arg-type]
        pre = c[(c["phase"] >= 2) & (c["phase"] <= 3)]
        slopes.append(np.polyfit(pre["t_s"], pre["force_n"], 1)[0])
        tails.append(phase(c, 6)["force_n"].to_numpy()[-5:].mean())
    assert np.median(slopes) == pytest.approx(rate, rel=0.2)
    assert np.sign(np.median(tails)) == np.sign(rate)
    ref_tails = [phase(c, 6)["force_n"].to_numpy()[-5:].mean() for c in cycles(twin(case).real_traces)]  # type: ignore[arg-type]
    assert abs(np.median(tails)) > 5 * abs(np.median(ref_tails)) + 1e-4


def test_rate_dependence_scales_the_grip_by_the_speed_ratio() -> None:
    case = strong("rate_dependence")
    factor = case.effects[0].params["force_factor"]
    r = ratios(case, twin(case))
    assert abs(factor - 1.0) > 0.1
    assert r["ratio"].median() == pytest.approx(factor, rel=0.05)


# ---- out-of-vocabulary signatures ------------------------------------------------------------------------------


def test_oov_mid_band_is_normal_on_both_sides() -> None:
    case = strong("oov:mid_band")
    p = case.effects[0].params
    by_sp = ratios(case, twin(case)).groupby("setpoint_kpa")["ratio"].median()
    dist = np.abs(by_sp.index.to_numpy() - p["center_kpa"])
    centre = by_sp.iloc[int(np.argmin(dist))]
    assert np.sign(centre - 1.0) == np.sign(p["amplitude"]) and abs(centre - 1.0) > 0.2 * abs(p["amplitude"])
    far = by_sp[dist > 4 * p["width_kpa"]]
    assert (far.index < p["center_kpa"]).any() and (far.index > p["center_kpa"]).any()
    assert np.all(np.abs(far - 1.0) < 0.05)


def test_oov_slip_hits_a_random_subset() -> None:
    case = strong("oov:intermittent_slip")
    r = ratios(case, twin(case))
    slipped = r[r["ratio"] < 0.9]
    assert 1 <= len(slipped) <= 0.5 * len(r)
    assert np.mean(np.abs(r["ratio"] - 1.0) < 0.05) > 0.5
    if len(slipped) >= 2:
        assert slipped["setpoint_kpa"].nunique() >= 2


def test_oov_thermal_cycling_is_not_monotone_in_run_order() -> None:
    case = strong("oov:thermal_cycling")
    r = ratios(case, twin(case))
    s = np.sign(r["ratio"].to_numpy() - 1.0)
    s = s[s != 0]
    assert np.sum(s[1:] != s[:-1]) >= 2
    assert abs(stats.spearmanr(r["run"], r["ratio"]).statistic) < 0.9


def test_oov_two_bags_alternate() -> None:
    case = strong("oov:two_bags")
    ratio = case.effects[0].params["second_bag_ratio"]
    r = ratios(case, twin(case))
    second = r["run"] % 2 == 0
    assert r.loc[second, "ratio"].median() == pytest.approx(ratio, rel=0.05)
    assert r.loc[~second, "ratio"].median() == pytest.approx(1.0, abs=0.05)


# ---- independence ----------------------------------------------------------------------------------------------


def test_imports_only_numpy_pandas_scipy_and_stdlib() -> None:
    files = [BENCH / "blind_cases.py", *sorted((BENCH / "blind").glob("*.py"))]
    assert len(files) >= 5
    allowed = {"numpy", "pandas", "scipy"} | set(sys.stdlib_module_names)
    for path in files:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level > 0:  # relative: only inside the generator's own package
                    mod = node.module or ""
                    own = mod.split(".")[0] == "blind" if path.parent.name == "bench" else True
                    assert node.level == 1 and own, f"{path.name}: relative import of {mod!r} outside the package"
                    continue
                names = [node.module or ""]
            else:
                continue
            for name in names:
                assert name.split(".")[0] in allowed, f"{path.name} imports {name}"
