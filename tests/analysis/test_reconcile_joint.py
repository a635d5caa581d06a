"""Leak rate from the pump-down and lift decay; the corrected model refitted with the sim curve's own error."""

import numpy as np
import pytest

from jamrig.sim import Effects, RigParams
from jamrig.sim import effects as E
from jamrig.sim.synth import synthesize_campaign
from jamrig_analysis.io import from_frames
from jamrig_analysis.reconcile import reconcile_data
from jamrig_analysis.reconcile.align import align
from jamrig_analysis.reconcile.diagnose import (
    SIM_SHIFT_BOUND,
    diagnose,
    joint_fit,
    shifted_curve,
    sim_error_directions,
)
from jamrig_analysis.reconcile.leak import leak_rate_from_sums
from jamrig_analysis.reconcile.locate import locate
from jamrig_analysis.reconcile.measure import apparent_leak_rate

SPS = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0]
RIG = RigParams(scatter_rel=0.2)


def _aligned(effects: Effects, seed: int = 31, rig: RigParams = RIG):
    sim_c = synthesize_campaign(rig, SPS, 5, Effects(), seed=seed, lift_speed_mm_s=2.0)
    real_c = synthesize_campaign(rig, SPS, 9, effects, seed=seed + 1, lift_speed_mm_s=1.0, order="random")
    return real_c, align(from_frames("sim", traces=sim_c.traces), from_frames("real", traces=real_c.traces))


@pytest.mark.parametrize("leak", [0.4, 1.2])
def test_leak_rate_is_the_lift_decay_rate_minus_the_pump_down_rate(leak):
    _, al = _aligned(Effects(pressure_leak=E.PressureLeak(leak_rate_per_s=leak)))
    value, se = leak_rate_from_sums(al.cycles)
    assert abs(value - leak) < 0.03 * leak and 0 < se < 0.05
    # the apparent loss rate ln(p_start/p_peak)/t is a lower bound: the pump makes part of the leak up
    apparent, _ = apparent_leak_rate(al)
    assert apparent < 0.5 * leak


def test_no_leak_no_losing_lifts_no_rate():
    _, al = _aligned(Effects())
    value, se = leak_rate_from_sums(al.cycles)
    assert np.isnan(value) and np.isnan(se)
    # the pump-down is fitted wherever it lasts long enough (a 10 kPa rise is a few samples at 50 Hz)
    assert al.cycles.loc[al.cycles["setpoint_kpa"] >= 30, "p5_stt"].notna().all()


def test_vacuum_loss_from_the_regulated_hold_matches_the_true_vacuum_at_the_release():
    real_c, al = _aligned(Effects(pressure_leak=E.PressureLeak(leak_rate_per_s=1.0)))
    truth = real_c.truth.groupby("setpoint_kpa")["true_vacuum_kpa"].mean()
    c = al.cycles.assign(left=al.cycles["setpoint_kpa"] - al.cycles["vacuum_loss_kpa"])
    left = c.groupby("setpoint_kpa")["left"].mean()
    assert np.allclose(left.to_numpy(), truth.reindex(left.index).to_numpy(), atol=0.6)
    # the lift-start median (3 samples into a decay) under-reads the loss at high vacuum
    hi = c["setpoint_kpa"] == 70.0
    assert (c.loc[hi, "vacuum_loss_kpa"] - c.loc[hi, "pressure_drop_kpa"]).mean() > 1.0


def test_sim_error_directions_reproduce_the_curve_covariance():
    _, al = _aligned(Effects())
    lmat = sim_error_directions(al.curve)
    assert al.curve.cov_n is not None
    assert np.allclose(lmat @ lmat.T, al.curve.cov_n, atol=1e-9 * float(np.max(al.curve.cov_n)))
    assert al.curve.smoothing == "line" and lmat.shape[1] == 3  # the line's two + the vented mean
    moved = shifted_curve(al.curve, np.full(al.curve.mean_n.size, 0.5))
    assert np.allclose(moved.mean_n, al.curve.mean_n + 0.5)


def test_joint_fit_absorbs_the_sim_curve_error_within_its_bound():
    _, al = _aligned(Effects(pressure_offset=E.PressureOffset(offset_kpa=4.0)), seed=41)
    dg = diagnose(al, locate(al))
    assert dg.name == "pressure_offset" and dg.after is not None and dg.model is not None
    a = dg.after
    assert np.all(np.abs(a.sim_shift_z) <= SIM_SHIFT_BOUND + 1e-9)
    assert np.isclose(a.penalty, float(a.sim_shift_z @ a.sim_shift_z))
    assert a.rmse_n <= dg.model.rmse_n * 1.01  # the joint estimate of the sim law fits at least as well
    assert dg.effects[0].form == "vented_reading" and dg.model.theta.size == 0  # measured: the traces fix it
    # refitting is deterministic, and with no candidate the simulation alone is re-estimated
    again = joint_fit(al, dg.ctx, dg.model)
    assert np.allclose(again.prediction, a.prediction)
    plain = joint_fit(al, dg.ctx, None)
    assert plain.df == 0.0 and plain.rmse_n > a.rmse_n


def test_report_carries_the_sim_curve_shift_and_after_keys(tmp_path):
    sim_c = synthesize_campaign(RIG, SPS, 5, Effects(), seed=51, lift_speed_mm_s=2.0)
    real_c = synthesize_campaign(
        RIG, SPS, 9, Effects(seal_suction=E.SealSuction(sealed_area_mm2=150.0)), seed=52, order="random"
    )
    rep = reconcile_data(from_frames("sim", traces=sim_c.traces), from_frames("real", traces=real_c.traces), tmp_path)
    f = rep.doc["fit"]
    assert set(f["after"]) >= {"rmse_n", "bic"}
    shift = f["sim_curve_shift"]
    assert len(shift["z"]) >= 1 and shift["penalty_chi2"] >= 0
    assert f["after"]["rmse_n"] <= 1.2 * rep.doc["repeat_scatter_n"]
    assert "jointly with the simulation curve" in (tmp_path / "report.md").read_text()


def test_none_verdict_has_no_joint_fit(tmp_path):
    sim_c = synthesize_campaign(RIG, SPS, 5, Effects(), seed=61, lift_speed_mm_s=2.0)
    real_c = synthesize_campaign(RIG, SPS, 9, Effects(), seed=62, lift_speed_mm_s=2.0, order="random")
    rep = reconcile_data(from_frames("sim", traces=sim_c.traces), from_frames("real", traces=real_c.traces), tmp_path)
    assert rep.effect_name == "none"
    assert "sim_curve_shift" not in rep.doc["fit"]
    assert rep.doc["fit"]["after"] == rep.doc["fit"]["before"] and rep.doc["fit"]["after_kind"] == "none"
