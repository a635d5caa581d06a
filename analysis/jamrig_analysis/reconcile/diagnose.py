"""Diagnose: fit the candidate families, choose the explanation (select.py), then build the corrected model.

The corrected model ("after"): the chosen effects with their fitted parameters, applied to the simulated curve
re-estimated jointly with the recording (the curve S is itself an estimate from a few seeds, covariance
C = L L^T; the model uses S + L z, z bounded to +-SIM_SHIFT_BOUND, and z minimises
sum(((model - y) / s_real)^2) + |z|^2, the joint least squares of both campaigns). Where the named effects
leave structure, or nothing is named, a Gaussian-process discrepancy over vacuum is added to the residuals and
the report labels it as non-parametric (discrepancy.py).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from jamrig_analysis.reconcile.align import VENTED_KPA, Aligned, SimCurve, cycle_sigma
from jamrig_analysis.reconcile.candidates import candidate
from jamrig_analysis.reconcile.context import ModelContext
from jamrig_analysis.reconcile.discrepancy import describe
from jamrig_analysis.reconcile.fit import ModelFit, predict
from jamrig_analysis.reconcile.gp import GPDiscrepancy, fit_gp, noise_covariance, smooth_discrepancy
from jamrig_analysis.reconcile.locate import Signal
from jamrig_analysis.reconcile.measure import build_context
from jamrig_analysis.reconcile.select import Choice, choose, score

SIM_SHIFT_BOUND = 3.0  # the sim curve may move at most this many of its own standard deviations per direction
RESIDUAL_GP_Z = 3.0  # a GP discrepancy of the named model's residuals this significant is added to the curve


@dataclass
class EffectResult:
    """One named effect: its family, the form that fitted, physical parameters (value, stderr) and its share."""

    name: str
    form: str
    parameters: dict[str, tuple[float, float]]
    share: float
    measured: bool
    notes: tuple[str, ...] = ()


@dataclass
class AfterFit:
    """The corrected peak-force model over the recording's cycles."""

    prediction: np.ndarray
    rmse_n: float
    chi2: float
    penalty: float
    df: float
    bic: float
    kind: str  # "joint" (effects), "joint+discrepancy", "discrepancy" (non-parametric only)
    sim_shift_z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sim_shift_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    discrepancy_df: float = 0.0


@dataclass
class Diagnosis:
    """The verdict and everything it was based on."""

    name: str
    effects: list[EffectResult]
    choice: Choice
    ctx: ModelContext
    sigma: np.ndarray
    none_fit: ModelFit
    reasons: list[str] = field(default_factory=list)
    alternatives: list[tuple[str, float]] = field(default_factory=list)
    after: AfterFit | None = None
    discrepancy: dict[str, Any] | None = None
    residual_discrepancy_z: float = 0.0
    before_chi2: float = float("nan")  # the simulation as is, weighted by the recording's own scatter

    @property
    def model(self) -> ModelFit | None:
        """The named model (None unless effects are named)."""
        return self.choice.model if self.effects else None


def sim_error_directions(curve: SimCurve) -> np.ndarray:
    """L with L L^T = the sim curve's covariance (its non-degenerate eigen-directions, one column each)."""
    cov = curve.cov_n if curve.cov_n is not None else np.diag(curve.sem_n**2)
    lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
    keep = lam > 1e-9 * max(float(lam.max()), 1e-300)
    return vec[:, keep] * np.sqrt(lam[keep])


def shifted_curve(curve: SimCurve, shift_n: np.ndarray) -> SimCurve:
    """The sim curve with its per-setpoint means moved by shift_n (the no-grip level follows the vented mean
    when it was taken from the simulation's vented cycles)."""
    no_grip = curve.no_grip_n
    vented = np.flatnonzero(curve.setpoints_kpa <= VENTED_KPA)
    if vented.size and np.isclose(no_grip, float(np.mean(curve.mean_n[vented])), rtol=0.0, atol=1e-12):
        no_grip = no_grip + float(np.mean(shift_n[vented]))
    return dataclasses.replace(curve, mean_n=curve.mean_n + shift_n, no_grip_n=no_grip)


def joint_fit(al: Aligned, ctx: ModelContext, model: ModelFit | None) -> AfterFit:
    """The corrected model (model's terms at its parameters; None: the simulation as is) with the sim curve
    re-estimated jointly from the simulation's seeds and the recording."""
    y = al.cycles["peak_force_n"].to_numpy(dtype=np.float64)
    sig = cycle_sigma(al, with_sim=False)
    lmat = sim_error_directions(al.curve)
    terms = model.terms if model is not None else ()
    theta = model.theta if model is not None else np.zeros(0)

    def pred(z: np.ndarray) -> np.ndarray:
        return predict(terms, theta, dataclasses.replace(ctx, curve=shifted_curve(al.curve, lmat @ z), _weights={}))

    bound = np.full(lmat.shape[1], SIM_SHIFT_BOUND)
    r = least_squares(lambda z: np.concatenate([(pred(z) - y) / sig, z]), np.zeros(bound.size),
                      bounds=(-bound, bound))
    p = pred(r.x)
    chi2 = float(np.sum(((p - y) / sig) ** 2))
    penalty = float(r.x @ r.x)
    df = model.df if model is not None else 0.0
    return AfterFit(prediction=p, rmse_n=_rmse(p, y), chi2=chi2, penalty=penalty, df=df,
                    bic=chi2 + penalty + df * float(np.log(y.size)), kind="joint", sim_shift_z=r.x,
                    sim_shift_n=lmat @ r.x)


def discrepancy_of(al: Aligned, base_pred: np.ndarray, against_sim: bool) -> GPDiscrepancy:
    """GP discrepancy of the recording's residuals from base_pred over vacuum (gp.py); against the simulation as
    is, its curve's own covariance is part of the noise."""
    y = al.cycles["peak_force_n"].to_numpy(dtype=np.float64)
    sp = al.cycles["setpoint_kpa"].to_numpy(dtype=np.float64)
    cov = noise_covariance(al, cycle_sigma(al, with_sim=False), with_sim=against_sim)
    return fit_gp(sp, y - base_pred, cov)


def with_discrepancy(al: Aligned, base: AfterFit | None, base_pred: np.ndarray, kind: str) -> AfterFit:
    """Add the GP discrepancy over vacuum of the residuals from base_pred (gp.smooth_discrepancy; labelled
    non-parametric in the report)."""
    y = al.cycles["peak_force_n"].to_numpy(dtype=np.float64)
    sp = al.cycles["setpoint_kpa"].to_numpy(dtype=np.float64)
    sig = cycle_sigma(al, with_sim=False)
    gp = smooth_discrepancy(sp, y - base_pred)
    p = base_pred + gp.prediction
    chi2 = float(np.sum(((p - y) / sig) ** 2))
    df = (base.df if base is not None else 0.0) + gp.df
    pen = base.penalty if base is not None else 0.0
    shift_z = base.sim_shift_z if base is not None else np.zeros(0)
    shift_n = base.sim_shift_n if base is not None else np.zeros(0)
    return AfterFit(prediction=p, rmse_n=_rmse(p, y), chi2=chi2, penalty=pen, df=df,
                    bic=chi2 + pen + df * float(np.log(y.size)), kind=kind, sim_shift_z=shift_z,
                    sim_shift_n=shift_n, discrepancy_df=gp.df)


def _rmse(p: np.ndarray, y: np.ndarray) -> float:
    return float(np.sqrt(np.mean((p - y) ** 2)))


def _shares(choice: Choice, ctx: ModelContext) -> list[float]:
    """Each effect's share of the model's improvement: the score lost when that effect alone is removed."""
    m = choice.model
    assert m is not None
    if len(m.terms) == 1:
        return [1.0]
    total = score(m, choice.families, ctx)
    loss = []
    for name in m.families:
        rest = [f for f in m.families if f != name]
        alone = choice.families[rest[0]].best
        loss.append(max(score(alone, choice.families, ctx) - total, 0.0) if alone is not None else 0.0)
    tot = sum(loss)
    return [v / tot if tot > 0 else 1.0 / len(loss) for v in loss]


def _effects(choice: Choice, ctx: ModelContext) -> list[EffectResult]:
    m = choice.model
    if choice.verdict != "named" or m is None:
        return []
    phys = m.physical(ctx)
    out = [
        EffectResult(t.family, t.form, ph, share, t.measured, t.notes)
        for t, ph, share in zip(m.terms, phys, _shares(choice, ctx), strict=True)
    ]
    return sorted(out, key=lambda e: -e.share)


def _alternatives(choice: Choice) -> list[tuple[str, float]]:
    if not choice.ranked:
        return []
    ref = choice.ranked[0][0]
    chosen = set(choice.model.families) if choice.model is not None and choice.verdict == "named" else set()
    out = []
    for s, m in choice.ranked:
        if set(m.families) == chosen:
            continue
        out.append((" + ".join(m.families), s - ref))
        if len(out) >= 4:
            break
    return out


def diagnose(al: Aligned, signals: list[Signal]) -> Diagnosis:
    """Choose none / insufficient_data / named effects / unexplained, then build the corrected model."""
    ctx = build_context(al, signals)
    y = al.cycles["peak_force_n"].to_numpy(dtype=np.float64)
    sigma = cycle_sigma(al)
    choice = choose(al, signals, ctx, y, sigma, cycle_sigma(al, with_sim=False))
    effects = _effects(choice, ctx)
    name = effects[0].name if effects else choice.verdict
    dg = Diagnosis(name, effects, choice, ctx, sigma, choice.none_fit, list(choice.reasons),
                   _alternatives(choice))
    if effects and choice.model is not None:
        dg.after = joint_fit(al, ctx, choice.model)
        gp = discrepancy_of(al, dg.after.prediction, against_sim=False)
        if gp.z >= RESIDUAL_GP_Z and not choice.leaves_structure:
            choice.caveats.append(f"a smooth discrepancy over vacuum remains after the named effects "
                                  f"({gp.z:.1f} sigma, likelihood ratio of a GP): added to the corrected curve")
        if choice.leaves_structure or gp.z >= RESIDUAL_GP_Z:
            dg.after = with_discrepancy(al, dg.after, dg.after.prediction, "joint+discrepancy")
        dg.residual_discrepancy_z = gp.z
    detected = any(s.detected for s in signals)
    if choice.verdict == "unexplained" or (choice.verdict == "insufficient_data" and detected):
        base = choice.none_fit.prediction
        dg.after = with_discrepancy(al, None, base, "discrepancy")
        fits = {k: ff.best.bic for k, ff in choice.families.items() if ff.best is not None}
        fits["none"] = choice.none_fit.bic
        explained = {f for ff in choice.families.values() if ff.excluded is None for f in ff.family.evidence}
        traces = [s for s in signals if s.detected and not s.force_level and s.feature not in explained]
        dg.discrepancy = describe(al, signals, y - base, fits, traces)
    sig = cycle_sigma(al, with_sim=False)
    dg.before_chi2 = float(np.sum(((choice.none_fit.prediction - y) / sig) ** 2))
    if dg.after is not None and dg.after.chi2 + dg.after.penalty > dg.before_chi2 * (1 + 1e-9):
        dg.after = None  # never report a correction that fits worse than the simulation as is
    return dg


def family_of(name: str) -> str:
    """The explanation of a family (report helper)."""
    return candidate(name).explanation
