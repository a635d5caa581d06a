"""Held-out prediction from a refit on other cycles: what the training cycles determine is kept, what they leave
open is predicted like the GP discrepancy fitted on the same cycles."""

import numpy as np
import pytest
from campaigns import SPS, linear_law, peaks, plan, summary_frame

from jamrig.bench.reconcile_accuracy import independent_case
from jamrig_analysis.io import from_frames
from jamrig_analysis.reconcile.align import align
from jamrig_analysis.reconcile.diagnose import diagnose
from jamrig_analysis.reconcile.fit import HELD_OUT_DCHI2, fit_model, predict, refit
from jamrig_analysis.reconcile.gp import smooth_discrepancy
from jamrig_analysis.reconcile.locate import locate


@pytest.fixture(scope="module")
def threshold_with_overshoot():
    # the independent generator's trial 51: a jamming threshold at 50 kPa and a vacuum overshoot while jamming;
    # below 50 kPa the overshoot's gain shows only through the threshold's transition, one setpoint wide
    case = independent_case(51, 7)
    al = align(case.sim, case.real)
    dg = diagnose(al, locate(al))
    assert dg.model is not None and {"jamming_threshold", "vacuum_overshoot"} <= set(dg.model.families)
    y = al.cycles["peak_force_n"].to_numpy(dtype=np.float64)
    return dg, y


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def _fitted_up_to(dg, y: np.ndarray, top_kpa: float):
    """Trained on the cycles up to top_kpa: (held-out errors of the plain refit, of refit, of the GP discrepancy),
    the plain refit and refit's parameters."""
    ctx, m = dg.ctx, dg.model
    sp = ctx.pressure_kpa
    train = sp <= top_kpa
    ahead = ctx.subset(~train)
    sim = predict((), np.zeros(0), ctx)
    gp = sim[~train] + smooth_discrepancy(sp[train], (y - sim)[train])(sp[~train])
    free = fit_model(m.terms, ctx.subset(train), y[train], dg.sigma[train], starts=[m.theta])
    held = refit(m, ctx, y, dg.sigma, train)
    errors = [_rmse(predict(m.terms, th, ahead), y[~train]) for th in (free.theta, held)]
    return (*errors, _rmse(gp, y[~train])), free, held


def test_an_extrapolation_the_training_cycles_leave_open_follows_the_gp_not_a_parameter_at_its_bound(
        threshold_with_overshoot) -> None:
    dg, y = threshold_with_overshoot
    (plain, ours, gp), free, held = _fitted_up_to(dg, y, 50.0)
    # the best fit of the training cycles alone runs the gain to its bound and overshoots the grip above 50 kPa
    assert plain > 1.5 * gp
    # the refit fits the training cycles as well within the tolerance and extrapolates no worse than the GP
    train = dg.ctx.pressure_kpa <= 50.0
    fitted = predict(dg.model.terms, held, dg.ctx.subset(train))
    chi2 = float(np.sum(((fitted - y[train]) / dg.sigma[train]) ** 2))
    scale = max(free.chi2 / max(train.sum() - free.df, 1.0), 1.0)
    assert chi2 <= free.chi2 + HELD_OUT_DCHI2 * scale + 1e-6
    assert ours <= 1.1 * gp


def test_a_prediction_the_training_cycles_determine_is_kept() -> None:
    # a seal whose sealed area grows from 15 to 35 kPa up to 300 mm², on a grip that rises linearly: fitted up to
    # 40 kPa, the seal's law carries on above; a GP discrepancy bends back towards the simulation
    def seal(c, g):
        p = c["setpoint_kpa"].to_numpy()
        return g + 1e-3 * p * 300 * np.clip((p - 15) / 20, 0, 1)

    rng = np.random.default_rng(11)
    sim_cycles = peaks(plan(SPS, 5, rng, "as_written"), linear_law, rng, scatter_rel=0.08)
    real_cycles = peaks(plan(SPS, 9, rng), linear_law, rng, modify=seal)
    al = align(from_frames("sim", summary=summary_frame(sim_cycles)),
               from_frames("real", summary=summary_frame(real_cycles)))
    dg = diagnose(al, locate(al))
    assert dg.model is not None and dg.model.families == ("seal_suction",)
    (plain, ours, gp), _, _ = _fitted_up_to(dg, al.cycles["peak_force_n"].to_numpy(dtype=np.float64), 40.0)
    assert plain < 0.5 * gp
    assert ours <= 1.1 * plain
