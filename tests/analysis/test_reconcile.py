"""reconcile on jamrig.sim campaigns (the classic laws): each candidate named, none, report keys."""

import json

import numpy as np
import pandas as pd
import pytest

from jamrig.sim import Effects, RigParams
from jamrig.sim import effects as E
from jamrig.sim.synth import synthesize_campaign
from jamrig_analysis.io import from_frames
from jamrig_analysis.reconcile import reconcile, reconcile_data, verdict_lines

SPS = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0]
RIG = RigParams(scatter_rel=0.2)

CASES = {
    "membrane_stretch": Effects(membrane_stretch=E.MembraneStretch(onset_kpa=40.0, decay_kpa=8.0)),
    "seal_suction": Effects(seal_suction=E.SealSuction(sealed_area_mm2=150.0)),
    "pressure_leak": Effects(pressure_leak=E.PressureLeak(leak_rate_per_s=1.0)),
    "pressure_offset": Effects(pressure_offset=E.PressureOffset(offset_kpa=4.0)),
    "frame_compliance": Effects(frame_compliance=E.FrameCompliance(frame_stiffness_n_per_mm=5.0)),
    "jamming_threshold": Effects(jamming_threshold=E.JammingThreshold(threshold_kpa=30.0, width_kpa=1.0)),
    "packing_history": Effects(packing_history=E.PackingHistory(gain_per_kpa=0.012)),
    "load_cell_drift": Effects(load_cell_drift=E.LoadCellDrift(drift_n_per_s=0.008)),
    "rate_dependence": Effects(rate_dependence=E.RateDependence(reference_speed_mm_s=2.0, exponent=0.5)),
    "none": Effects(),
    "wear": Effects(membrane_fatigue=E.MembraneFatigue(decay_cycles=40.0)),
}


@pytest.fixture(scope="module")
def sim():
    camp = synthesize_campaign(RIG, SPS, 5, Effects(), seed=11, lift_speed_mm_s=2.0)
    return from_frames("sim", traces=camp.traces)


def _real(effects, seed=12):
    camp = synthesize_campaign(RIG, SPS, 9, effects, seed=seed, lift_speed_mm_s=1.0, order="random")
    return camp, from_frames("real", traces=camp.traces)


@pytest.mark.parametrize("expected", list(CASES))
def test_identifies_hidden_effect(sim, tmp_path, expected):
    _, real = _real(CASES[expected])
    rep = reconcile_data(sim, real, tmp_path)
    assert rep.effect_name == expected, rep.doc["effect"]["reasons"]
    if expected != "none":
        assert rep.doc["mismatch"]["detected"]
        if rep.doc["candidates"][expected]["observable"] == "peak_force_n":
            # the fit weights each cycle by its setpoint's scatter: it must improve the BIC, and leave an
            # RMSE within 1.2x the recording's repeat scatter (the bench criterion)
            assert rep.doc["fit"]["after"]["bic"] < rep.doc["fit"]["before"]["bic"]
            assert rep.doc["fit"]["after"]["rmse_n"] <= 1.2 * rep.doc["repeat_scatter_n"]
    if expected == "none":
        assert not rep.doc["mismatch"]["detected"]


def test_membrane_stretch_onset_and_parameters(sim, tmp_path):
    _, real = _real(CASES["membrane_stretch"])
    rep = reconcile_data(sim, real, tmp_path)
    par = rep.doc["effect"]["parameters"]
    assert abs(par["onset_kpa"]["value"] - 40.0) < 3 * par["onset_kpa"]["stderr"] + 3.0
    lo, hi = rep.doc["mismatch"]["pressure_kpa"]
    assert lo >= 40.0 and hi == 70.0
    assert rep.doc["fit"]["after"]["rmse_n"] < rep.doc["fit"]["before"]["rmse_n"]


def test_report_files_keys_and_verdict(sim, tmp_path):
    camp, _ = _real(CASES["pressure_leak"])
    simp, realp = tmp_path / "sim.csv", tmp_path / "real.csv"
    sim.cycles[["setpoint_kpa", "repeat", "peak_force_n"]].to_csv(simp, index=False)
    camp.traces.to_csv(realp, index=False)
    rep = reconcile(simp, realp, tmp_path / "out")
    doc = json.loads((tmp_path / "out" / "report.json").read_text())
    assert set(doc["mismatch"]) >= {"detected", "signal", "pressure_kpa", "phase", "repeats", "significance"}
    assert set(doc["effect"]) >= {"name", "explanation", "parameters", "alternatives"}
    assert set(doc["fit"]["before"]) >= {"rmse_n", "bic"} and set(doc["fit"]["after"]) >= {"rmse_n", "bic"}
    assert doc["effect"]["name"] == "pressure_leak"
    assert doc["mismatch"]["signal"] == "pressure_kpa" and doc["mismatch"]["phase"] == 6
    for name in ("report.md", "comparison.png", "residuals.png", "traces.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    lines = verdict_lines(rep)
    assert len(lines) == 3 and "pressure_leak" in lines[1]


def test_mismatched_setpoints_interpolated_and_out_of_range_excluded(tmp_path):
    sim_sum = pd.DataFrame(
        [(sp, r, 0.1 * sp + 0.01 * r) for sp in (0.0, 20.0, 40.0, 60.0) for r in range(1, 6)],
        columns=["setpoint_kpa", "repeat", "peak_force_n"],
    )
    rng = np.random.default_rng(1)
    real_sum = pd.DataFrame(
        [(sp, r, 0.1 * sp + 0.03 + rng.normal(0, 0.2)) for sp in (10.0, 30.0, 50.0, 80.0) for r in range(1, 10)],
        columns=["setpoint_kpa", "repeat", "peak_force_n"],
    )
    rep = reconcile_data(from_frames("s", summary=sim_sum), from_frames("r", summary=real_sum), tmp_path)
    assert rep.doc["inputs"]["excluded_setpoints_kpa"] == [80.0]
    assert any("interpolated" in m for m in rep.doc["inputs"]["messages"])
    assert rep.effect_name == "none"


def test_negative_pressure_offset_measured_from_the_vented_reading(sim, tmp_path):
    # a gauge reading low makes the regulator pull more vacuum than the setpoint; the 0 kPa cycles vent
    _, real = _real(Effects(pressure_offset=E.PressureOffset(offset_kpa=-4.5)))
    rep = reconcile_data(sim, real, tmp_path)
    assert rep.effect_name == "pressure_offset", rep.doc["effect"]["reasons"]
    par = rep.doc["effect"]["parameters"]["offset_kpa"]
    assert abs(par["value"] + 4.5) < 0.2 and par["stderr"] < 0.1
    assert rep.doc["fit"]["after"]["bic"] < rep.doc["fit"]["before"]["bic"]


def test_load_cell_drift_rate_measured_from_the_pre_contact_slope(sim, tmp_path):
    _, real = _real(CASES["load_cell_drift"])
    rep = reconcile_data(sim, real, tmp_path)
    assert rep.effect_name == "load_cell_drift"
    assert abs(rep.doc["effect"]["parameters"]["drift_n_per_s"]["value"] - 0.008) < 0.0015


def test_pressure_leak_named_from_the_trace_when_the_force_is_within_scatter(tmp_path):
    # matte grains scatter ~30 % and a 0.5/s leak only costs vacuum above the pump's equilibrium (~63 kPa)
    rig = RigParams(grain_type="matte", roughness_rms_um=0.458, scatter_rel=0.3)
    sim_c = synthesize_campaign(rig, SPS, 5, Effects(), seed=21, lift_speed_mm_s=2.0)
    real_c = synthesize_campaign(
        rig,
        SPS,
        9,
        Effects(pressure_leak=E.PressureLeak(leak_rate_per_s=0.5)),
        seed=22,
        lift_speed_mm_s=1.0,
        order="random",
    )
    rep = reconcile_data(from_frames("sim", traces=sim_c.traces), from_frames("real", traces=real_c.traces), tmp_path)
    assert rep.effect_name == "pressure_leak", rep.doc["effect"]["reasons"]
    assert rep.doc["mismatch"]["signal"] == "pressure_kpa"


def test_packing_history_located_by_the_previous_cycle(sim, tmp_path):
    _, real = _real(CASES["packing_history"])
    rep = reconcile_data(sim, real, tmp_path)
    assert rep.effect_name == "packing_history"
    hist = next(s for s in rep.doc["mismatch"]["all_signals"] if s["feature"] == "peak_force_history")
    assert hist["detected"]
    assert abs(rep.doc["effect"]["parameters"]["gain_per_kpa"]["value"] - 0.012) < 0.004
