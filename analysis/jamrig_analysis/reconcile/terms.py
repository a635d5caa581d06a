"""A term: one functional form of an effect, its bounded parameters and where it acts in the composite model.

A composite model of the recording's peak force runs its terms stage by stage (fit.predict):

0. ``vacuum``: the true vacuum at the grip from the setpoint (gauge offset, a leak's loss at the peak);
1. ``factor``: factors of the simulated grip S(p) - F0 at that vacuum (friction loss, jamming, history, wear);
2. ``add``: forces added to the pull (seal suction, load-cell drift, residual friction);
3. ``sensor``: what the load cell makes of the pull (saturation).

F = sensor(F0 + (S(p) - F0) * factor + add), with F0 the no-grip level (the peak of an unheld lift).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from jamrig_analysis.reconcile.context import ModelContext, State
from jamrig_analysis.reconcile.shapes import MonotoneCurve

STAGES: tuple[str, ...] = ("vacuum", "factor", "add", "sensor")

Apply = Callable[[np.ndarray, ModelContext, State], None]
Physical = Callable[[np.ndarray, ModelContext], dict[str, float]]


def _no_penalty(theta: np.ndarray) -> np.ndarray:
    return np.zeros(0)


def _no_physical(theta: np.ndarray, ctx: ModelContext) -> dict[str, float]:
    return {}


@dataclass(frozen=True)
class Term:
    """One form of one effect family, ready to fit: parameter names, box bounds, starts and its stage action.

    measured: the term's inputs are read off the traces (no parameter fitted to the force). penalty: rows added
    to the weighted residuals (a flexible curve's smoothness). physical: the family's physical parameters
    derived from theta (onset, magnitude, rate, ...), reported with delta-method errors.
    """

    family: str
    form: str
    stage: str
    names: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray
    starts: tuple[np.ndarray, ...]
    apply: Apply
    penalty: Callable[[np.ndarray], np.ndarray] = _no_penalty
    physical: Physical = _no_physical
    measured: bool = False
    flexible: bool = False
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def size(self) -> int:
        """Number of parameters."""
        return len(self.names)

    @property
    def stage_index(self) -> int:
        """Position of the stage in the composite model."""
        return STAGES.index(self.stage)


def parametric(
    family: str,
    form: str,
    stage: str,
    params: tuple[tuple[str, float, float, tuple[float, ...]], ...],
    apply: Apply,
    physical: Physical | None = None,
) -> Term:
    """A term with named physical parameters: (name, lo, hi, starts per parameter); starts are combined."""
    names = tuple(p[0] for p in params)
    lo = np.array([p[1] for p in params], dtype=np.float64)
    hi = np.array([p[2] for p in params], dtype=np.float64)
    grids = np.meshgrid(*[np.array(p[3], dtype=np.float64) for p in params], indexing="ij")
    starts = tuple(np.clip(np.array([g.flat[i] for g in grids]), lo, hi) for i in range(grids[0].size))

    def own(theta: np.ndarray, ctx: ModelContext) -> dict[str, float]:
        return dict(zip(names, (float(v) for v in theta), strict=True))

    return Term(family, form, stage, names, lo, hi, starts, apply, physical=physical or own)


def measured(family: str, form: str, stage: str, apply: Apply, physical: Physical, note: str) -> Term:
    """A term with no fitted parameter: its inputs are measured on the traces."""
    z = np.zeros(0)
    return Term(family, form, stage, (), z, z, (z,), apply, physical=physical, measured=True, notes=(note,))


def flexible(
    family: str,
    form: str,
    stage: str,
    curve: MonotoneCurve,
    lam: float,
    apply: Callable[[np.ndarray, ModelContext, State, MonotoneCurve], None],
    physical: Callable[[np.ndarray, ModelContext, MonotoneCurve], dict[str, float]],
    extra: tuple[tuple[str, float, float, float], ...] = (),
) -> Term:
    """A shape-constrained flexible term: the curve's knot parameters (u in [0, 1]) plus extra scalars
    (name, lo, hi, start) after them."""
    k = curve.n_params
    names = tuple(f"u{i + 1}" for i in range(k)) + tuple(e[0] for e in extra)
    lo = np.concatenate([np.zeros(k), [e[1] for e in extra]])
    hi = np.concatenate([np.ones(k), [e[2] for e in extra]])
    tail = np.array([e[3] for e in extra], dtype=np.float64)
    starts = tuple(np.concatenate([np.full(k, s), tail]) for s in (0.02, 0.15))

    def act(theta: np.ndarray, ctx: ModelContext, st: State) -> None:
        apply(theta, ctx, st, curve)

    def pen(theta: np.ndarray) -> np.ndarray:
        return curve.penalty(theta[:k], lam)

    def phys(theta: np.ndarray, ctx: ModelContext) -> dict[str, float]:
        return physical(theta, ctx, curve)

    return Term(
        family, form, stage, names, lo, hi, starts, act, penalty=pen, physical=phys, flexible=True,
        notes=(f"monotone piecewise-linear curve on {curve.knots.size} knots, smoothness weight {lam:g}",),
    )
