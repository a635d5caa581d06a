"""Fit a composite model (one or more terms) to the recording's peak forces: bounded least squares, effective
degrees of freedom, BIC and cross-validation.

Effective degrees of freedom: the trace of the hat matrix J_d (J_d' J_d + J_p' J_p)^-1 J_d' over the parameters
not held at a bound (J_d: Jacobian of the weighted data residuals, J_p: of the smoothness penalty rows). For a
parametric form it is the number of free parameters; a flexible curve counts the level sets the data resolve
(an isotonic fit's blocks), shrunk by its smoothness penalty.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from jamrig_analysis.reconcile.context import ModelContext, State
from jamrig_analysis.reconcile.gp import smooth_discrepancy
from jamrig_analysis.reconcile.terms import Term

MAX_STARTS = 12
# refit: fits this much worse than the best (chi-square, in the fit's scale) count as equally good
HELD_OUT_DCHI2 = 1.0
ANCHOR_WEIGHTS = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0)  # weights tried on the distance to the GP's prediction


def predict(terms: tuple[Term, ...], theta: np.ndarray, ctx: ModelContext) -> np.ndarray:
    """Peak force of every cycle under the composite model (terms applied stage by stage, see terms.py)."""
    st = State.start(ctx)
    parts = _split(terms, theta)
    order = sorted(range(len(terms)), key=lambda i: terms[i].stage_index)
    f0 = ctx.curve.no_grip_n
    for i in order:
        if terms[i].stage == "vacuum":
            terms[i].apply(parts[i], ctx, st)
    st.grip_n = ctx.curve.force_n(st.p_kpa) - f0
    for stage in ("factor", "add"):
        for i in order:
            if terms[i].stage == stage:
                terms[i].apply(parts[i], ctx, st)
    st.force_n = f0 + st.grip_n * st.factor + st.add_n
    for i in order:
        if terms[i].stage == "sensor":
            terms[i].apply(parts[i], ctx, st)
    return st.force_n


def _split(terms: tuple[Term, ...], theta: np.ndarray) -> list[np.ndarray]:
    out, k = [], 0
    for t in terms:
        out.append(theta[k : k + t.size])
        k += t.size
    return out


@dataclass
class ModelFit:
    """A composite model fitted to the peak forces."""

    terms: tuple[Term, ...]
    theta: np.ndarray
    cov: np.ndarray
    chi2: float
    df: float
    n: int
    prediction: np.ndarray
    rmse_n: float
    penalty_chi2: float = 0.0
    cv_rmse_n: float = float("nan")
    cv_score: float = float("nan")
    notes: list[str] = field(default_factory=list)

    @property
    def bic(self) -> float:
        """chi-square + effective degrees of freedom x ln(n)."""
        return self.chi2 + self.df * float(np.log(max(self.n, 2)))

    @property
    def families(self) -> tuple[str, ...]:
        """The effect families in the model."""
        return tuple(t.family for t in self.terms)

    @property
    def forms(self) -> tuple[str, ...]:
        """Each term's form."""
        return tuple(t.form for t in self.terms)

    @property
    def label(self) -> str:
        """family(form) + ... for the report."""
        return " + ".join(f"{t.family}({t.form})" for t in self.terms) or "simulation as is"

    def term_theta(self, i: int) -> np.ndarray:
        """The parameters of term i."""
        return _split(self.terms, self.theta)[i]

    def physical(self, ctx: ModelContext) -> list[dict[str, tuple[float, float]]]:
        """Per term: physical parameter -> (value, standard error by the delta method over theta's covariance)."""
        out = []
        parts = _split(self.terms, self.theta)
        k = 0
        for term, th in zip(self.terms, parts, strict=True):
            base = term.physical(th, ctx)
            cov = self.cov[k : k + term.size, k : k + term.size]
            errs = _delta_errors(term, th, cov, ctx, base)
            out.append({name: (float(v), errs.get(name, 0.0)) for name, v in base.items()})
            k += term.size
        return out


def _delta_errors(term: Term, th: np.ndarray, cov: np.ndarray, ctx: ModelContext, base: dict[str, float]) -> dict:
    if term.size == 0 or not base:
        return {}
    names = list(base)
    grads = np.zeros((len(names), term.size))
    for j in range(term.size):
        step = 1e-4 * max(abs(th[j]), (term.hi[j] - term.lo[j]) * 1e-2, 1e-6)
        up = np.clip(th.copy(), term.lo, term.hi)
        up[j] = min(th[j] + step, term.hi[j])
        dn = th.copy()
        dn[j] = max(th[j] - step, term.lo[j])
        if up[j] == dn[j]:
            continue
        fu, fd = term.physical(up, ctx), term.physical(dn, ctx)
        grads[:, j] = [(fu[nm] - fd[nm]) / (up[j] - dn[j]) for nm in names]
    var = np.einsum("ij,jk,ik->i", grads, cov, grads)
    return {nm: float(np.sqrt(max(v, 0.0))) for nm, v in zip(names, var, strict=True)}


def _bounds(terms: tuple[Term, ...]) -> tuple[np.ndarray, np.ndarray]:
    lo = np.concatenate([t.lo for t in terms]) if terms else np.zeros(0)
    hi = np.concatenate([t.hi for t in terms]) if terms else np.zeros(0)
    return lo, hi


def _penalty(terms: tuple[Term, ...], theta: np.ndarray) -> np.ndarray:
    parts = _split(terms, theta)
    rows = [t.penalty(th) for t, th in zip(terms, parts, strict=True)]
    return np.concatenate(rows) if rows else np.zeros(0)


def _starts(terms: tuple[Term, ...], given: list[np.ndarray] | None) -> list[np.ndarray]:
    if given is not None:
        return given
    combos = itertools.islice(itertools.product(*[t.starts for t in terms]), MAX_STARTS)
    return [np.concatenate(c) if c else np.zeros(0) for c in combos]


def effective_df(jac: np.ndarray, n: int, free: np.ndarray) -> float:
    """trace of the hat matrix over the free parameters (data rows: the first n rows of jac)."""
    if not free.any():
        return 0.0
    j = jac[:, free]
    jd = j[:n]
    a = j.T @ j
    try:
        inv = np.linalg.pinv(a, rcond=1e-10)
    except np.linalg.LinAlgError:
        return float(free.sum())
    return float(np.clip(np.trace(jd @ inv @ jd.T), 0.0, free.sum()))


def fit_model(
    terms: tuple[Term, ...],
    ctx: ModelContext,
    y: np.ndarray,
    sigma: np.ndarray,
    starts: list[np.ndarray] | None = None,
) -> ModelFit:
    """Bounded weighted least squares of the composite model; chi-square, effective df and parameter covariance."""
    lo, hi = _bounds(terms)
    n = y.size

    def resid(th: np.ndarray) -> np.ndarray:
        return np.concatenate([(predict(terms, th, ctx) - y) / sigma, _penalty(terms, th)])

    if lo.size == 0:
        pred = predict(terms, np.zeros(0), ctx)
        chi2 = float(np.sum(((pred - y) / sigma) ** 2))
        return ModelFit(terms, np.zeros(0), np.zeros((0, 0)), chi2, 0.0, n, pred, _rmse(pred, y))
    best = None
    for x0 in _starts(terms, starts):
        x0 = np.clip(x0, lo, hi)
        try:
            r = least_squares(resid, x0, bounds=(lo, hi), method="trf", x_scale="jac", ftol=1e-6, xtol=1e-6, gtol=1e-6,
                              max_nfev=100 * (lo.size + 1))
        except ValueError:
            continue
        if best is None or r.cost < best.cost:
            best = r
    if best is None:
        raise RuntimeError(f"{' + '.join(t.family for t in terms)}: no start converged")
    th = best.x
    pred = predict(terms, th, ctx)
    chi2 = float(np.sum(((pred - y) / sigma) ** 2))
    pen = float(np.sum(_penalty(terms, th) ** 2))
    span = hi - lo
    free = (th > lo + 1e-7 * span) & (th < hi - 1e-7 * span)
    df = effective_df(best.jac, n, free)
    cov = np.zeros((lo.size, lo.size))
    if free.any():
        j = best.jac[:, free]
        s2 = max(chi2 / max(n - df, 1.0), 1.0)
        cov[np.ix_(free, free)] = np.linalg.pinv(j.T @ j, rcond=1e-10) * s2
    return ModelFit(terms, th, cov, chi2, df, n, pred, _rmse(pred, y), penalty_chi2=pen)


def _rmse(pred: np.ndarray, y: np.ndarray) -> float:
    return float(np.sqrt(np.mean((pred - y) ** 2)))


def refit(fit: ModelFit, ctx: ModelContext, y: np.ndarray, sigma: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Parameters refitted on the masked cycles only, started from the full fit.

    The masked cycles may leave open the prediction at vacuums they do not have (a transition seen at one
    setpoint, a gain seen only through a threshold's transition, an onset whose plateau is not reached): of the
    fits within HELD_OUT_DCHI2 (in the fit's own chi-square scale) of the best, the one whose prediction of the
    gripping cycles there is closest to that of the GP discrepancy fitted on the same cycles (gp.py) is taken,
    the weight on that distance raised step by step while the fit stays within the limit. The physics keeps
    what the data determine; where they do not, it predicts as the smooth discrepancy does, not as an
    unconstrained parameter happens to fall.
    """
    if fit.theta.size == 0 or mask.sum() <= 1:
        return fit.theta
    terms = fit.terms
    train = ctx.subset(mask)
    sub = fit_model(terms, train, y[mask], sigma[mask], starts=[fit.theta])
    p = ctx.pressure_kpa
    held = ~mask & ctx.gripping & ~np.isin(p, p[mask])  # at vacuums no training cycle has
    if not held.any() or not (mask & ctx.gripping).any():
        return sub.theta
    ahead = ctx.subset(held)
    target = _gp_prediction(ctx, y, mask, held)
    y_tr, s_tr, s_ahead = y[mask], sigma[mask], sigma[held]
    limit = sub.chi2 + HELD_OUT_DCHI2 * max(sub.chi2 / max(y_tr.size - sub.df, 1.0), 1.0)
    lo, hi = _bounds(terms)
    best = sub.theta
    for weight in ANCHOR_WEIGHTS:
        w = np.sqrt(weight / held.sum())

        def resid(th: np.ndarray, w: float = w) -> np.ndarray:
            return np.concatenate([(predict(terms, th, train) - y_tr) / s_tr, _penalty(terms, th),
                                   w * (predict(terms, th, ahead) - target) / s_ahead])

        r = least_squares(resid, best, bounds=(lo, hi), method="trf", x_scale="jac", ftol=1e-6, xtol=1e-6,
                          gtol=1e-6, max_nfev=100 * (lo.size + 1))
        if float(np.sum(((predict(terms, r.x, train) - y_tr) / s_tr) ** 2)) > limit:
            break
        best = r.x
    return best


def _gp_prediction(ctx: ModelContext, y: np.ndarray, mask: np.ndarray, held: np.ndarray) -> np.ndarray:
    """The simulation plus the GP discrepancy fitted on the masked cycles, at the held cycles (cached on the
    context: every model's cross-validation holds out the same cycles)."""
    key = (mask.tobytes(), y.tobytes())
    hit = ctx._held_out_gp.get(key)
    if hit is None:
        sim = predict((), np.zeros(0), ctx)
        gp = smooth_discrepancy(ctx.pressure_kpa[mask], (y - sim)[mask])
        hit = sim[held] + gp(ctx.pressure_kpa[held])
        ctx._held_out_gp[key] = hit
    return hit


def cross_validate(
    fit: ModelFit, ctx: ModelContext, y: np.ndarray, sigma: np.ndarray, groups: list[np.ndarray]
) -> None:
    """Leave-one-group-out prediction error for each grouping (setpoints, repeats), averaged: cv_rmse_n, cv_score
    (in units of each cycle's sigma). Cycles whose group is NaN are never held out (they always train)."""
    rmses, scores = [], []
    for g in groups:
        g = np.asarray(g, dtype=np.float64)
        tested = np.isfinite(g)
        err = np.zeros_like(y)
        for val in np.unique(g[tested]):
            test = g == val
            th = refit(fit, ctx, y, sigma, ~test)
            err[test] = predict(fit.terms, th, ctx.subset(test)) - y[test]
        rmses.append(float(np.sqrt(np.mean(err[tested] ** 2))))
        scores.append(float(np.sqrt(np.mean((err[tested] / sigma[tested]) ** 2))))
    fit.cv_rmse_n = float(np.mean(rmses))
    fit.cv_score = float(np.mean(scores))
