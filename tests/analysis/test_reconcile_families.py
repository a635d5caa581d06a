"""reconcile's families on shapes its classic laws do not have, two effects at once, summaries, thin data and
out-of-vocabulary physics (campaigns built from holding-force laws here, not by jamrig.sim)."""

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from campaigns import (
    SPS,
    linear_law,
    peaks,
    plan,
    previous_gripping,
    saturating_law,
    summary_frame,
    traces,
)

from jamrig.bench.reconcile_accuracy import independent_case
from jamrig_analysis.io import from_frames
from jamrig_analysis.reconcile import Report
from jamrig_analysis.reconcile import reconcile_data as _reconcile_data
from jamrig_analysis.reconcile.align import align, cycle_sigma, read_as_recording_samples, trace_features
from jamrig_analysis.reconcile.candidates import candidate
from jamrig_analysis.reconcile.diagnose import diagnose
from jamrig_analysis.reconcile.fit import fit_model
from jamrig_analysis.reconcile.locate import LOW_TAIL_Z, Signal, detection_level, locate, low_tail_z
from jamrig_analysis.reconcile.measure import build_context
from jamrig_analysis.reconcile.select import (
    _common_effect,
    censored_cycles,
    clipped_cycles,
    evidence_z,
    monotone_violation_chi2,
    structure_z,
)


def reconcile_data(sim, real, out) -> Report:
    """The report without its figures: these tests read the diagnosis (test_reconcile.py draws the figures)."""
    return _reconcile_data(sim, real, out, with_figures=False)

def _sim(law, rng, with_traces=False, seeds=5):
    d = peaks(plan(SPS, seeds, rng, "as_written"), law, rng, scatter_rel=0.08)
    return from_frames("sim", traces=traces(d, rng)) if with_traces else from_frames("sim", summary=summary_frame(d))


def _real(law, rng, modify=None, repeats=9, with_traces=False, **kw):
    d = peaks(plan(SPS, repeats, rng), law, rng, modify=modify)
    return from_frames("real", traces=traces(d, rng, **kw)) if with_traces else from_frames(
        "real", summary=summary_frame(d))


def _sp(c):
    return c["setpoint_kpa"].to_numpy()


def stretch_rational(c, g):
    return g / (1 + (np.maximum(_sp(c) - 30, 0) / 12) ** 2)


def suction_with_onset(c, g):
    p = _sp(c)
    return g + 1e-3 * p * 300 * np.clip((p - 25) / 20, 0, 1)


def threshold_with_residual_friction(c, g):
    p = _sp(c)
    return np.where(p < 30, np.where(p > 0.5, 0.12, 0), g)


def history_memory(c, g):
    p = _sp(c)
    return g * (1 + 0.012 * (previous_gripping(p) - p))


def mid_band(c, g):
    return g * (1 + 0.6 * np.exp(-(((_sp(c) - 35) / 8) ** 2)))


@pytest.mark.parametrize(
    ("modify", "family", "param", "truth", "tol"),
    [
        (stretch_rational, "membrane_stretch", "onset_kpa", 30.0, 8.0),
        (suction_with_onset, "seal_suction", "onset_kpa", 25.0, 10.0),
        (threshold_with_residual_friction, "jamming_threshold", "threshold_kpa", 25.0, 6.0),
    ],
)
def test_a_family_names_a_shape_its_classic_law_does_not_have(tmp_path, modify, family, param, truth, tol):
    rng = np.random.default_rng(5)
    sim = _sim(linear_law, rng)
    rep = reconcile_data(sim, _real(linear_law, rng, modify), tmp_path)
    assert rep.doc["verdict"] == family, rep.doc["effect"]["reasons"]
    assert [e["name"] for e in rep.doc["effects"]] == [family]
    assert abs(rep.doc["effect"]["parameters"][param]["value"] - truth) <= tol
    assert rep.doc["fit"]["after"]["rmse_n"] < rep.doc["fit"]["before"]["rmse_n"]


def test_residual_friction_below_a_threshold_is_reported(tmp_path):
    rng = np.random.default_rng(5)
    rep = reconcile_data(_sim(linear_law, rng), _real(linear_law, rng, threshold_with_residual_friction), tmp_path)
    assert abs(rep.doc["effect"]["parameters"]["residual_n"]["value"] - 0.12) < 0.05


def test_two_effects_at_once_are_both_named_strongest_first(tmp_path):
    rng = np.random.default_rng(5)
    rep = reconcile_data(
        _sim(linear_law, rng), _real(linear_law, rng, lambda c, g: history_memory(c, stretch_rational(c, g))),
        tmp_path)
    effects = rep.doc["effects"]
    assert [e["name"] for e in effects] == ["membrane_stretch", "packing_history"]
    assert effects[0]["share"] >= effects[1]["share"] > 0 and abs(sum(e["share"] for e in effects) - 1) < 1e-9
    assert rep.doc["effect"]["name"] == "membrane_stretch"  # the primary stays in `effect`
    gain = effects[1]["parameters"]["gain_per_kpa"]
    assert abs(gain["value"] - 0.012) < 4 * gain["stderr"] + 0.003
    assert "Second effect: `packing_history`" in (tmp_path / "report.md").read_text()


def test_out_of_vocabulary_shape_is_unexplained_and_described_with_a_labelled_correction(tmp_path):
    rng = np.random.default_rng(5)
    rep = reconcile_data(_sim(linear_law, rng), _real(linear_law, rng, mid_band), tmp_path)
    doc = rep.doc
    assert doc["verdict"] == "unexplained" and doc["effects"] == []
    d = doc["discrepancy"]
    assert d["sign"] == "excess" and d["pressure_kpa"][0] >= 20 and d["pressure_kpa"][1] <= 50
    assert "monotone" not in d["shape"] or "non" in d["shape"] or "bump" in d["shape"]
    assert doc["fit"]["after_kind"] == "discrepancy" and "non-parametric" in doc["fit"]["discrepancy"]["label"]
    assert doc["fit"]["after"]["rmse_n"] < 0.8 * doc["fit"]["before"]["rmse_n"]


def test_summaries_only_fit_a_trace_measured_effect_to_the_force(tmp_path):
    # a gauge offset on a curved simulated law, no traces on either side: the offset is fitted to the force; where
    # a jamming threshold fits almost as well the answer is `unexplained` with both named, never the wrong one

    def offset(c, g):
        p = _sp(c)
        return saturating_law(np.where(p > 0.5, np.maximum(p - 5.0, 0.0), 0.0))

    verdicts = []
    for seed in range(8):
        rng = np.random.default_rng(seed)
        rep = reconcile_data(_sim(saturating_law, rng), _real(saturating_law, rng, offset), tmp_path / str(seed))
        verdicts.append(rep.doc["verdict"])
        if rep.doc["verdict"] == "pressure_offset":
            e = rep.doc["effects"][0]
            assert e["form"] == "constant" and abs(e["parameters"]["offset_kpa"]["value"] - 5.0) < 1.5
        else:
            assert rep.doc["verdict"] == "unexplained"
            assert "pressure_offset" in {a["name"] for a in rep.doc["effect"]["alternatives"]}
    assert verdicts.count("pressure_offset") >= 5, verdicts
    traces_note = next(o for o in rep.doc["observables"] if o["observable"] == "traces")["note"]
    assert "frame_compliance" in traces_note  # what the summaries could not test is said


def test_thin_data_answers_insufficient_data_never_none(tmp_path):
    rng = np.random.default_rng(5)
    sim = _sim(linear_law, rng, seeds=3)
    quiet = reconcile_data(sim, _real(linear_law, rng, repeats=2), tmp_path / "quiet")
    assert quiet.doc["verdict"] == "insufficient_data"
    assert any("3 repeats" in n for n in quiet.doc["effect"]["needs"])
    loud = reconcile_data(sim, _real(linear_law, rng, lambda c, g: g + 8.3 * (_sp(c) == 40), repeats=2),
                          tmp_path / "loud")
    assert loud.doc["verdict"] == "insufficient_data"


def test_scatter_too_large_to_see_half_the_grip_answers_insufficient_data_not_none(tmp_path):
    # a DEM at ci scale against a DEM: three seeds each scattering by a quarter of the grip, half the grip missing
    # at one setpoint. No test detects it; "the simulation explains the recording" would be a claim the data cannot
    # back, and the answer says how many repeats would
    def half_lost_at_40(c, g):
        return g * np.where(_sp(c) == 40, 0.5, 1.0)

    unseen = 0
    for seed in range(4):
        rng = np.random.default_rng(seed)
        sim = from_frames("sim", summary=summary_frame(peaks(plan(SPS, 3, rng), linear_law, rng, scatter_rel=0.25)))
        real = from_frames("real", summary=summary_frame(peaks(plan(SPS, 3, rng), linear_law, rng, scatter_rel=0.25,
                                                               modify=half_lost_at_40)))
        rep = reconcile_data(sim, real, tmp_path / f"wide{seed}")
        if rep.doc["mismatch"]["detected"]:
            continue  # this draw's deficit was seen: a diagnosis, not a power question
        assert rep.doc["verdict"] == "insufficient_data", rep.doc["effect"]["reasons"]
        (need,) = rep.doc["effect"]["needs"]
        assert "more repeats and seeds" in need and "(has 3)" in need
        unseen += 1
    assert unseen >= 1  # the fixed draws include ones the test cannot see
    # the same campaign shape at a rig's scatter: nothing missing is "none", with the power to say so
    rng = np.random.default_rng(11)
    sim = from_frames("sim", summary=summary_frame(peaks(plan(SPS, 3, rng), linear_law, rng, scatter_rel=0.04)))
    real = from_frames("real", summary=summary_frame(peaks(plan(SPS, 3, rng), linear_law, rng, scatter_rel=0.04)))
    assert reconcile_data(sim, real, tmp_path / "narrow").doc["verdict"] == "none"


def test_saturation_named_from_peaks_piling_up_at_the_limit(tmp_path):
    rng = np.random.default_rng(8)
    sim = _sim(linear_law, rng, with_traces=True)
    rep = reconcile_data(sim, _real(linear_law, rng, with_traces=True, clip_n=15.0), tmp_path)
    assert rep.doc["verdict"] == "load_cell_saturation", rep.doc["effect"]["reasons"]
    assert abs(rep.doc["effect"]["parameters"]["limit_n"]["value"] - 15.0) < 0.05
    ties = next(s for s in rep.doc["mismatch"]["all_signals"] if s["feature"] == "saturated_peaks")
    assert ties["detected"]


def test_cycles_that_read_the_limit_are_censored_when_a_saturation_is_tested():
    # a blind case (independent generator): the load cell clips at 2.36 N, so the three highest setpoints read the
    # limit exactly at every repeat (no scatter); the soft saturation fits within 0.04 N there, but against
    # readings with no scatter that small misfit looked like structure and the verdict was unexplained
    case, sig, dg = _blind(78, 680647)
    assert case.truth == ["load_cell_saturation"]
    al = align(case.sim, case.real)
    clipped = clipped_cycles(al, sig)
    sp = al.cycles["setpoint_kpa"].to_numpy()
    assert set(np.unique(sp[clipped])) == {40.0, 57.0, 83.0} and clipped[sp == 40.0].all()
    # named first; a monotone threshold fitted to the three setpoints below the limit comes second, just past the
    # per-effect penalty (the clipped setpoints no longer rule its direction out: they do not read the grip)
    assert dg.choice.verdict == "named" and dg.effects[0].name == "load_cell_saturation"
    best = dg.choice.model
    assert structure_z(al, best.prediction, best.df) > 5.0  # all cycles, the limit's included: "structure"
    assert dg.choice.structure_z < 3.0


def test_a_setpoint_whose_repeats_read_the_limit_is_censored_as_a_whole():
    # a blind case (independent generator): the load cell clips at 2.36 N and the frame is compliant; at 30 kPa
    # two of three repeats read the limit and the third, the low side of a wide scatter, 1.86 N. Against the
    # clipped repeats' load-cell noise that one reading looked like 7.5 sigma of structure (unexplained)
    case, sig, dg = _blind(38, 162681)
    assert case.truth == ["load_cell_saturation", "frame_compliance"]
    al = align(case.sim, case.real)
    sp = al.cycles["setpoint_kpa"].to_numpy()
    clipped, censored = clipped_cycles(al, sig), censored_cycles(al, sig)
    assert not clipped[sp == 30.0].all() and censored[sp == 30.0].all() and not censored[sp == 15.0].any()
    assert dg.choice.verdict == "named"
    assert sorted(e.name for e in dg.effects) == ["frame_compliance", "load_cell_saturation"]
    best = dg.choice.model
    assert structure_z(al, best.prediction, best.df, cycle_sigma(al, with_sim=False), ~clipped) > 5.0
    assert dg.choice.structure_z < 3.0


def test_a_second_effect_backed_only_by_signals_below_detection_is_not_named():
    # a blind case (independent generator): seal suction (and a rate dependence too weak to see), 3 repeats. The
    # force after the release reads 3.4 sigma, below its detection level: its credit (3.4 squared) paid the second
    # effect's penalty for a drift measured on the traces that changes nothing in the force
    case, sig, dg = _blind(173, 807389)
    assert case.truth == ["seal_suction", "rate_dependence"]
    post = next(s for s in sig if s.feature == "post_release_force_n")
    assert 3.0 <= post.significance < detection_level("post_release_force_n") and not post.detected
    top = dg.choice.ranked[0][1]
    assert set(top.families) == {"seal_suction", "load_cell_drift"}  # first by the score with the credit
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["seal_suction"]
    assert any("below their detection level" in c for c in dg.choice.caveats)


def test_the_structure_left_after_a_model_is_read_on_the_gripping_cycles():
    # a blind case (independent generator): a load cell clipping at 1.3 N from the second setpoint up, the
    # simulation as summaries. Left to test after the saturation: four unclipped repeats at 18 kPa and the vented
    # cycles, whose peaks (noise maxima) sit 10 mN above the simulation's: read with them, 5.5 sigma of structure
    case, sig, dg = _blind(5, 162681)
    assert case.truth == ["load_cell_saturation"]
    al = align(case.sim, case.real)
    best = dg.choice.model
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["load_cell_saturation"]
    measured = ~censored_cycles(al, sig)
    assert structure_z(al, best.prediction, best.df, cycle_sigma(al, with_sim=False), measured) > 5.0
    assert dg.choice.structure_z < 3.0


def test_readings_at_the_load_cells_limit_do_not_turn_the_grip_ratio_against_a_threshold():
    # a blind case (independent generator): a jamming threshold near 29 kPa and a load cell that clips at 1.0 N
    # from 33 kPa up. The clipped readings over the simulation's rising grip make a ratio that falls with vacuum,
    # which ruled the threshold out (chi-square 492 to the nearest rising curve) and the verdict was unexplained
    case, sig, dg = _blind(179, 162681)
    assert case.truth == ["jamming_threshold", "load_cell_saturation"]
    al = align(case.sim, case.real)
    censored = censored_cycles(al, sig)
    assert monotone_violation_chi2(al, increasing=True) > 100.0
    assert monotone_violation_chi2(al, increasing=True, censored=censored) < 25.0
    assert dg.choice.verdict == "named"
    assert sorted(e.name for e in dg.effects) == ["jamming_threshold", "load_cell_saturation"]


def test_a_flat_top_whose_repeats_read_above_it_is_not_a_saturated_load_cell():
    # summaries only: the recording's mean grip flattens above 30 kPa in both; where the load cell clips, no
    # repeat reads above the limit; where the grip itself stops rising, they keep its 12 % scatter around it
    rng = np.random.default_rng(21)
    sim = _sim(linear_law, rng)
    top = 9.0
    flat = peaks(plan(SPS, 9, rng), linear_law, rng, modify=lambda c, g: np.minimum(g, top))
    clipped = peaks(plan(SPS, 9, rng), linear_law, rng)
    clipped = clipped.assign(peak_force_n=np.minimum(clipped["peak_force_n"], top))

    def saturation(df):
        al = align(sim, from_frames("real", summary=summary_frame(df)))
        return diagnose(al, locate(al)).choice.families["load_cell_saturation"].excluded

    why = saturation(flat)
    assert why is not None and "never reads above its limit" in why, why
    assert saturation(clipped) is None


def test_a_loss_read_from_summaries_is_not_named_a_saturation_when_repeats_read_above_its_limit():
    # a blind case (independent generator): a constant leak, summaries on both sides; the mean grip stops rising
    # above 30 kPa, so a load-cell clip at 7.9 N fitted the means best, while the repeats there scatter by 2 to 4 N
    # around it, up to 14 N
    case, _, dg = _blind(111, 680647)
    assert case.truth == ["pressure_leak"]
    why = dg.choice.families["load_cell_saturation"].excluded
    assert why is not None and "never reads above its limit" in why, why
    assert "load_cell_saturation" not in [e.name for e in dg.effects]


def test_vacuum_overshoot_named_from_the_phase5_trace(tmp_path):
    rng = np.random.default_rng(8)
    sim = _sim(linear_law, rng, with_traces=True)
    d = peaks(plan(SPS, 9, rng), linear_law, rng)
    over = 0.25 * d["setpoint_kpa"].to_numpy()
    d = d.assign(peak_force_n=d["peak_force_n"] * (1 + 0.02 * over))
    rep = reconcile_data(sim, from_frames("real", traces=traces(d, rng, overshoot_kpa=over)), tmp_path)
    assert rep.doc["verdict"] == "vacuum_overshoot", rep.doc["effect"]["reasons"]
    assert abs(rep.doc["effect"]["parameters"]["gain_per_kpa"]["value"] - 0.02) < 0.008


def test_offset_hidden_at_vent_is_still_found_as_an_offset(tmp_path):
    # the gauge reads 0 when vented (zeroed there) but 5 kPa high under vacuum: no vented signature; on a linear
    # law a threshold can fit nearly as well, and then the answer names both as possible, never the wrong one

    def offset(c, g):
        return linear_law(np.where(_sp(c) > 0.5, np.maximum(_sp(c) - 5, 0), 0))

    verdicts = []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        sim = _sim(linear_law, rng, with_traces=True)
        rep = reconcile_data(sim, _real(linear_law, rng, offset, with_traces=True), tmp_path / str(seed))
        verdicts.append(rep.doc["verdict"])
        if rep.doc["verdict"] == "pressure_offset":
            assert abs(rep.doc["effect"]["parameters"]["offset_kpa"]["value"] - 5.0) < 1.0
        else:
            assert rep.doc["verdict"] == "unexplained" and "pressure_offset" in rep.doc["effect"]["reasons"][-1]
    assert verdicts.count("pressure_offset") >= 4, verdicts


def test_a_faster_real_lift_decides_rate_dependence_over_an_equal_force_fit(tmp_path):
    rng = np.random.default_rng(8)
    sim = _sim(linear_law, rng, with_traces=True)
    d = peaks(plan(SPS, 9, rng), linear_law, rng)
    real = from_frames("real", traces=traces(d.assign(peak_force_n=d["peak_force_n"] * 3**0.2), rng,
                                              lift_speed_mm_s=3.0))
    rep = reconcile_data(sim, real, tmp_path)
    assert rep.doc["verdict"] == "rate_dependence", rep.doc["effect"]["reasons"]
    speed = next(o for o in rep.doc["observables"] if o["observable"] == "lift_speed_mm_s")
    assert speed["used"] and abs(speed["ratio"] - 3.0) < 0.1
    # the same speeds without a force change: nothing to explain
    quiet = reconcile_data(sim, from_frames("real", traces=traces(d, rng, lift_speed_mm_s=3.0)), tmp_path / "q")
    assert quiet.doc["verdict"] == "none"


def test_alternating_cycles_are_not_given_a_name(tmp_path):
    # two bags used in turn: every second cycle holds 40 % less; no effect of the list makes that
    rng = np.random.default_rng(9)

    def two_bags(c, g):
        return g * np.where(c["run_index"].to_numpy() % 2 == 0, 0.6, 1.0)

    rep = reconcile_data(_sim(linear_law, rng), _real(linear_law, rng, two_bags), tmp_path)
    assert rep.doc["effects"] == [] and rep.doc["verdict"] == "unexplained", rep.doc["effect"]["reasons"]
    serial = next(s for s in rep.doc["mismatch"]["all_signals"] if s["feature"] == "peak_force_serial")
    assert serial["detected"]


def test_every_other_cycle_differing_in_random_order_is_described_not_named(tmp_path):
    # a second bag 25 % stronger used in turn, setpoints in random order: consecutive cycles are at other setpoints,
    # so it is the cycle's parity in run order (not its neighbour's deviation) that shows it
    rng = np.random.default_rng(21)

    def two_bags(c, g):
        return g * np.where(c["run_index"].to_numpy() % 2 == 0, 1.25, 1.0)

    rep = reconcile_data(_sim(linear_law, rng), _real(linear_law, rng, two_bags), tmp_path)
    signals = {s["feature"]: s for s in rep.doc["mismatch"]["all_signals"]}
    assert signals["peak_force_alternation"]["detected"]
    assert rep.doc["effects"] == [] and rep.doc["verdict"] == "unexplained", rep.doc["effect"]["reasons"]
    assert "every other cycle" in rep.doc["discrepancy"]["text"]
    # the same campaign with one bag: no alternation is seen
    quiet = reconcile_data(_sim(linear_law, rng), _real(linear_law, rng), tmp_path / "q")
    quiet_signals = {s["feature"]: s for s in quiet.doc["mismatch"]["all_signals"]}
    assert not quiet_signals["peak_force_alternation"]["detected"]


@pytest.mark.parametrize("seed", [23, 32, 40])
def test_a_constant_bias_seen_at_the_vented_setpoint_is_named(tmp_path, seed):
    # the load cell reads 0.12 N high on every cycle (a zero that drifted before the tare, summaries only): the
    # vented cycles measure it best, so they always train when gripping setpoints are held out (in draws 32 and
    # 40 the gripping scatter alone pulls the bias the wrong way)
    rng = np.random.default_rng(seed)
    rep = reconcile_data(_sim(linear_law, rng), _real(linear_law, rng, lambda c, g: g + 0.12), tmp_path)
    assert rep.doc["verdict"] == "load_cell_drift", rep.doc["effect"]["reasons"]


def test_effective_degrees_of_freedom_count_what_the_data_resolve():
    rng = np.random.default_rng(5)
    sim = _sim(linear_law, rng)

    def forms(real):
        al = align(sim, real)
        ctx = build_context(al, locate(al))
        y = al.cycles["peak_force_n"].to_numpy()
        sigma = 0.3 + 0.1 * y
        return ctx, {t.form: fit_model((t,), ctx, y, sigma) for t in candidate("membrane_stretch").build(ctx)}

    _, flat = forms(_real(linear_law, rng))
    assert flat["monotone"].df < 1.0  # no loss in the data: the curve stays at 1, its parameters at the bound
    ctx, shaped = forms(_real(linear_law, rng, stretch_rational))
    assert abs(shaped["exponential"].df - 2.0) < 0.05  # two interior parameters
    assert 2.0 <= shaped["monotone"].df <= ctx.vacuum_knots.size - 1  # the level sets the data resolve
    assert shaped["monotone"].chi2 < shaped["exponential"].chi2  # a flexible member fits at least as close


def _blind(index: int, seed: int) -> tuple:
    """A case of the independent generator, its located signals and its diagnosis."""
    case = independent_case(index, seed)
    al = align(case.sim, case.real)
    sig = locate(al)
    return case, sig, diagnose(al, sig)


def test_the_effect_every_equally_good_pair_shares_is_named_and_the_second_left_open():
    # a blind case (independent generator): a 0.22 kPa gauge offset, plus a soft load-cell saturation far too weak
    # to identify (delta chi2 ~13); offset + stretch and offset + rate dependence fit equally well
    case, _, dg = _blind(193, 7)
    assert case.truth == ["pressure_offset", "load_cell_saturation"]
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["pressure_offset"]
    (caveat,) = [c for c in dg.choice.caveats if "second effect" in c]
    assert "cannot tell membrane_stretch from rate_dependence" in caveat
    assert dg.after is not None and dg.after.kind == "joint+discrepancy"  # the remainder, labelled


def test_an_ambiguity_about_more_than_the_second_effect_names_nothing():
    def m(*families: str, bic: float = 0.0) -> SimpleNamespace:
        return SimpleNamespace(families=families, terms=families, bic=bic)

    best, single = m("pressure_offset", "membrane_stretch"), m("pressure_offset", bic=40.0)
    ranked = [(-10.0, best), (-9.0, m("pressure_offset", "rate_dependence")), (40.0, single), (45.0, m("wear"))]
    assert _common_effect(best, [ranked[1][1]], ranked, 60.0, {}) == (40.0, single)
    assert _common_effect(best, [ranked[1][1]], ranked, 45.0, {}) is None  # the shared effect alone gains < 10
    # a score that gains only through a prior or sub-detection credit does not make the shared effect either
    assert _common_effect(best, [ranked[1][1]], [(30.0, m("pressure_offset", bic=52.0))], 60.0, {}) is None
    assert _common_effect(best, [m("seal_suction", "membrane_stretch"), m("pressure_offset", "wear")], ranked,
                          60.0, {}) is None  # no effect common to every rival
    assert _common_effect(best, [m("wear")], ranked, 60.0, {}) is None  # a single rival: not a second-effect doubt


def _trace(feature: str, z: float, direction: float) -> Signal:
    return Signal(feature, "x", z, None, 6, None, "", pd.DataFrame(), direction)


def test_a_trace_signal_below_detection_still_counts_for_the_family_that_predicts_it():
    leak, compliance = candidate("pressure_leak"), candidate("frame_compliance")
    drop = [_trace("pressure_drop_kpa", 3.2, 1.0)]
    assert evidence_z(leak, drop) == 0.0  # below the detection level: not evidence that it is there ...
    assert evidence_z(leak, drop, credit=True) == 3.2  # ... but likelihood for it among models of a mismatch
    assert evidence_z(leak, [_trace("pressure_drop_kpa", 3.7, 1.0)]) == 3.7  # read against zero: 3.5 sigma detects
    assert evidence_z(leak, [_trace("pressure_drop_kpa", 2.5, 1.0)], credit=True) == 0.0
    # a stiffness moves with any change of the grip: it counts only when detected
    assert evidence_z(compliance, [_trace("chord_stiffness_n_per_mm", 3.8, -1.0)], credit=True) == 0.0
    assert evidence_z(compliance, [_trace("chord_stiffness_n_per_mm", 6.0, -1.0)], credit=True) == 6.0


def test_a_pull_driven_leak_below_the_trace_detection_level_is_not_taken_for_membrane_stretch():
    # a blind case (independent generator): the bag leaks in proportion to the pull; its phase-6 vacuum drop is
    # detected (9.8 sigma over the setpoints, 4.3 at 70 kPa alone), and stretch fits the force alone about as well
    case, _, dg = _blind(115, 11)
    assert case.truth == ["pressure_leak"] and case.forms == ["pressure_leak:tension"]
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["pressure_leak"]


def _spread(rng: np.random.Generator, sps: list[float], repeats: int,
            slip: float = 0.0) -> tuple[pd.DataFrame, np.ndarray, np.ndarray]:
    sp = np.repeat(np.asarray(sps), repeats)
    model = 2.0 + 0.3 * sp
    y = model * np.exp(0.2 * rng.standard_normal(sp.size))  # multiplicative scatter
    if slip:
        hit = rng.random(sp.size) < slip
        y[hit] *= rng.uniform(0.1, 0.4, size=int(hit.sum()))  # those cycles let go early
    return pd.DataFrame({"setpoint_kpa": sp}), y, model


def test_cycles_that_slip_make_a_low_tail_that_scatter_alone_does_not():
    rng = np.random.default_rng(3)
    quiet = [low_tail_z(c, y, m) for c, y, m in (_spread(rng, [20.0, 40.0, 60.0, 80.0], 9) for _ in range(20))]
    assert max(quiet) < 3.0 and np.median(quiet) < 1.0
    six = [15.0, 30.0, 45.0, 60.0, 75.0, 90.0]
    slipping = [low_tail_z(c, y, m) for c, y, m in (_spread(rng, six, 9, 0.25) for _ in range(10))]
    assert np.median(slipping) >= LOW_TAIL_Z and min(slipping) > max(quiet)
    c, y, m = _spread(rng, [20.0, 40.0], 3, 0.3)
    assert low_tail_z(c, y, m) == 0.0  # three repeats carry no median split: not tested


@pytest.mark.parametrize(("index", "seed"), [(112, 839011), (31, 916610)])
def test_slipping_cycles_are_not_given_to_the_effect_that_matches_their_mean(index, seed):
    # blind cases (independent generator): a quarter to a third of the cycles slip, at every vacuum, and the lift
    # speeds differ, so rate dependence alone matches the mean loss. In 112/839011 the slips keep 10-40 % of their
    # grip; in 31/916610 (5 repeats, random order) the low tail it leaves reads 3.1 sigma, where no-slip draws
    # stay below 3 (test_cycles_that_slip_make_a_low_tail_that_scatter_alone_does_not)
    case, _, dg = _blind(index, seed)
    assert case.truth == ["oov:intermittent_slip"]
    assert dg.choice.verdict == "unexplained" and not dg.effects
    assert any("hold far less than their repeats" in r for r in dg.choice.reasons), dg.choice.reasons


def test_wear_competes_with_a_vacuum_shape_when_the_setpoints_ran_in_order():
    # blind cases (independent generator): the bag wears with use and the setpoints ran in ascending blocks, so the
    # within-setpoint run-order test sees only a block's stretch of the decline and the loss grows with vacuum
    strong, _, dg = _blind(124, 11)
    assert strong.truth == ["wear"] and "random" not in strong.shape
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["wear"]
    weak, _, dg = _blind(176, 11)  # a milder decline: wear and membrane stretch fit alike
    assert weak.truth == ["wear"]
    assert dg.choice.verdict == "insufficient_data"
    assert any("random order" in n for n in dg.choice.needs), dg.choice.needs


def test_a_prior_alone_does_not_make_an_effect():
    # a blind case (independent generator) with no effect: the peak force is off at 3.6 sigma by chance and the
    # real lift is slower; rate dependence gains 7 BIC on the force, the rate prior the rest
    case, _, dg = _blind(67, 11)
    assert case.truth == []
    assert dg.choice.verdict != "named" and not dg.effects
    assert any("improves the BIC by only" in r for r in dg.choice.reasons), dg.choice.reasons


def test_a_faster_lift_read_at_a_slower_rate_is_not_an_effect():
    # a blind case (independent generator) with no effect: the real lift is 3x faster and sampled at 20 Hz
    # against the simulation's 100 Hz, so its highest samples fall further below the grips' true peaks (2.4 %
    # against 0.1 %): read as measured, the recording held 3.5 sigma less, named rate dependence
    case = independent_case(83, 904941)
    assert case.truth == []
    al = align(case.sim, case.real)
    (note,) = [msg for msg in al.messages if "fall short of a grip's true peak" in msg]
    assert "the recording's by 2." in note
    sig = locate(al)
    dg = diagnose(al, sig)
    assert dg.choice.verdict == "none" and not dg.effects, dg.choice.reasons
    raw = read_as_recording_samples(case.sim, trace_features(case.sim), trace_features(case.real))[0]
    assert raw is not case.sim and (raw.cycles["peak_force_n"] <= case.sim.cycles["peak_force_n"] + 1e-12).all()


def test_a_gauge_offset_of_tens_of_pascals_is_read_off_the_vented_traces():
    # a blind case (independent generator): the gauge reads 0.045 kPa low at every cycle, vented included; the
    # vented reading's own scatter, not a floor at the grip's, decides
    case, sig, dg = _blind(11, 11)
    assert case.truth == ["pressure_offset"] and abs(case.params["pressure_offset.offset_kpa"]) < 0.05
    vented = next(s for s in sig if s.feature == "vented_pressure_kpa")
    assert vented.detected and vented.direction < 0
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["pressure_offset"]


def _aligned_ratio(ratios: dict[float, list[float]]) -> SimpleNamespace:
    rows = [(sp, 10.0 + sp, r * (10.0 + sp)) for sp, rs in ratios.items() for r in rs]
    cycles = pd.DataFrame(rows, columns=["setpoint_kpa", "sim_force_n", "peak_force_n"])
    return SimpleNamespace(cycles=cycles, curve=SimpleNamespace(no_grip_n=0.0))


def test_a_dip_in_a_band_of_vacuum_contradicts_both_monotone_shapes():
    rng = np.random.default_rng(5)

    def noisy(level: float) -> list[float]:
        return list(level + 0.05 * rng.standard_normal(6))

    rising = _aligned_ratio({10.0: noisy(0.1), 30.0: noisy(0.6), 50.0: noisy(1.0), 70.0: noisy(1.0)})
    assert monotone_violation_chi2(rising, increasing=True) < 5.0  # a threshold's shape
    assert monotone_violation_chi2(rising, increasing=False) > 25.0  # not a stretch's
    dip = _aligned_ratio({10.0: noisy(1.0), 30.0: noisy(0.2), 50.0: noisy(1.0), 70.0: noisy(1.0)})
    assert monotone_violation_chi2(dip, increasing=True) > 25.0
    assert monotone_violation_chi2(dip, increasing=False) > 25.0


def test_grip_lost_in_one_band_of_vacuum_is_not_taken_for_a_jamming_threshold():
    # a blind case (independent generator): 80 % of the grip lost in a band around 29 kPa, full grip below and
    # above it; a threshold fitted at 30 kPa explained 96 % of the mismatch
    case, _, dg = _blind(152, 839011)
    assert case.truth == ["oov:mid_band"]
    assert dg.choice.verdict == "unexplained" and not dg.effects
    assert "falls with vacuum" in (dg.choice.families["jamming_threshold"].excluded or "")


def test_a_small_overshoot_in_phase_5_is_read_at_the_level_of_a_zero_referenced_feature():
    # a blind case (independent generator): the pump overshoots the hold by 0.4 kPa and the grains jam denser; the
    # phase-5 overshoot is at 5.8 sigma, the peak force does not differ
    case, sig, dg = _blind(28, 11)
    assert case.truth == ["vacuum_overshoot"]
    over = next(s for s in sig if s.feature == "overshoot_kpa")
    assert over.detected
    # between the two levels, the overshoot counts; a feature any change of the grip moves keeps the higher one
    z = 0.5 * (detection_level("overshoot_kpa") + detection_level("grip_stiffness_n_per_mm"))
    assert Signal("overshoot_kpa", "pressure_kpa", z, None, 5, None, "", pd.DataFrame()).detected
    assert not Signal("grip_stiffness_n_per_mm", "force_n", z, None, 6, None, "", pd.DataFrame()).detected
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["vacuum_overshoot"]


@pytest.mark.parametrize(("index", "seed"), [(129, 122126), (1, 807389)])
def test_a_packing_memory_in_random_order_is_named_from_its_tilt_with_a_within_setpoint_signal_below_detection(
        index, seed):
    # blind cases (independent generator): a cycle after a higher vacuum holds less (a saturating law, then a
    # decaying memory), setpoints in random order. Each setpoint's earlier vacuum averages to the campaign's, so
    # the memory tilts the per-setpoint means like a jamming threshold; the within-setpoint test reads 2.6 and
    # 3.2 sigma, below its 3.5 detection, and is what tells the memory from the threshold
    case, sig, dg = _blind(index, seed)
    assert case.truth == ["packing_history"] and "random" in case.shape
    (history,) = [s for s in sig if s.feature == "peak_force_history"]
    assert 2.5 <= history.significance < detection_level("peak_force_history")
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["packing_history"], dg.choice.reasons


def test_an_overshoot_read_against_zero_at_3_5_sigma_is_detected_and_named():
    # a blind case (independent generator): the pump overshoots by 0.3 kPa while jamming, the grip hardly changes
    # (peak force within scatter), and the recording's phase-5 overshoot reads 3.75 sigma against the simulation's
    case, sig, dg = _blind(122, 807389)
    assert case.truth == ["vacuum_overshoot"]
    (over,) = [s for s in sig if s.feature == "overshoot_kpa"]
    assert 3.5 <= over.significance < 4.0 and over.detected
    assert not next(s for s in sig if s.feature == "peak_force_n").detected
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["vacuum_overshoot"], dg.choice.reasons


def test_a_softer_grip_at_4_sigma_names_frame_compliance():
    # a blind case (independent generator): a progressive frame compliance, 3 repeats; the grip stiffness and the
    # chord stiffness read 4.1 and 4.2 sigma below the simulation's, the holding force is unchanged
    case, sig, dg = _blind(76, 122126)
    assert case.truth == ["frame_compliance"]
    stiff = {s.feature: s for s in sig if s.feature in ("grip_stiffness_n_per_mm", "chord_stiffness_n_per_mm")}
    assert all(4.0 <= s.significance < 5.0 and s.detected for s in stiff.values()), stiff
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["frame_compliance"], dg.choice.reasons


def test_a_drift_read_in_the_traces_is_named_although_the_vented_peaks_do_not_follow_it():
    # a blind case (independent generator): the load cell drifts -0.86 mN/s after each tare, 9 repeats; the
    # pre-contact slope and the force after the release read 13 and 18 sigma, the holding force hardly changes.
    # The vented peaks sit 3 mN above the simulation's, not 15 mN below it: a vented peak is the load cell's noise
    # maximum around the residual friction, which differs between the sides whatever the physics, so the vented
    # cycles always train in the cross-validation instead of deciding it
    case, sig, dg = _blind(137, 162681)
    assert case.truth == ["load_cell_drift"]
    detected = {s.feature for s in sig if s.detected}
    assert {"pre_force_slope_n_per_s", "post_release_force_n"} <= detected and "peak_force_n" not in detected
    c = align(case.sim, case.real).cycles
    vent = c[c["setpoint_kpa"] == 0.0]
    assert (vent["peak_force_n"] - vent["sim_force_n"]).mean() > 0.0  # the drift does not show there
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["load_cell_drift"], dg.choice.reasons


def test_a_flat_topped_lift_reads_no_force_after_the_release():
    # a blind case (independent generator): a load cell that saturates softly at 8.4 N, traces on both sides, no
    # drift. The clipped lifts hold their peak level for a while after the peak sample; the median of the lift
    # from the peak on read that plateau as a load-cell offset after the release (4.5 sigma, named as a drift
    # beside the saturation). From the first sample below half the peak on, it reads the load cell's zero
    case, sig, dg = _blind(16, 680647)
    assert case.truth == ["load_cell_saturation"]
    post = next(s for s in sig if s.feature == "post_release_force_n")
    assert not post.detected and post.significance < 3.0
    assert next(s for s in sig if s.feature == "peak_plateau_fraction").detected
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["load_cell_saturation"]


def test_a_drift_seen_in_two_phases_below_the_level_of_either_is_detected_by_their_combination():
    # a blind case (independent generator): a warming load cell drifts after each tare, 2 repeats; the slope
    # before contact and the force after the release read 3.3 and 3.5 sigma, neither detected alone, 4.8 together
    case, sig, dg = _blind(54, 122126)
    assert case.truth == ["load_cell_drift"]
    drift = {s.feature: s for s in sig if s.feature in ("pre_force_slope_n_per_s", "post_release_force_n")}
    assert len(drift) == 2 and not any(s.detected for s in drift.values())
    assert not any(s.detected for s in sig)
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["load_cell_drift"], dg.choice.reasons
    assert any("thin data" in c for c in dg.choice.caveats)  # 2 repeats: named, with what would make it sure



def test_a_form_that_leaves_structure_gives_way_to_one_of_its_family_that_does_not():
    # a blind case (independent generator): a jamming threshold whose grip ramps in over a band of vacuum, the
    # setpoints in order, 5 repeats; the logistic law has the lower BIC but misses the ramp by 11.9 sigma in the
    # lack-of-fit test, the monotone threshold leaves nothing
    case, _, dg = _blind(101, 845041)
    assert case.truth == ["jamming_threshold"]
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["jamming_threshold"], dg.choice.reasons
    assert dg.choice.model.forms == ("monotone",)
    assert any("leaves structure" in c and "which leaves none" in c for c in dg.choice.caveats)
