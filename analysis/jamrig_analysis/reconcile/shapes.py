"""Shape-constrained flexible functions: monotone piecewise-linear curves on knots, with a smoothness penalty.

A flexible member of an effect family is a curve h(x) (a friction factor over vacuum, a sealed area over vacuum,
a wear factor over cumulative grips) that is known only by its shape: monotone, bounded, anchored where the
physics fixes it. It is stored by its values at knots and interpolated linearly between them (continued with
the end segments beyond the knots, then clipped to the bounds). Monotonicity and bounds are box bounds on the
parameters, so scipy's bounded least squares fits it:

- ``falling``: h_0 = anchor, h_k = anchor * prod_{j<=k} (1 - u_j), u_j in [0, 1] (non-increasing, >= 0);
- ``rising``:  h_K = anchor, h_k = anchor * prod_{j>=k} (1 - u_j) (non-decreasing towards the anchor at the top);
- ``growing``: h_0 = 0, h_k = top * sum_{j<=k} u_j with u_j in [0, 1] (non-decreasing from 0, unbounded above by
  ``top`` per knot step).

The penalty rows sqrt(lam) * second differences of h (per unit knot spacing, scaled to the curve's range) make
the fit prefer straight segments where the data do not ask for a bend: a knot without data (a held-out
setpoint, vacuum above the fitted range) is then filled in by the neighbouring segments. The fit's size is
counted as its effective degrees of freedom (fit.py), not as the number of knots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Kind = str  # "falling" | "rising" | "growing"


@dataclass(frozen=True)
class Knots:
    """Knot positions of a flexible curve (strictly increasing)."""

    x: np.ndarray

    def __post_init__(self) -> None:
        if self.x.ndim != 1 or self.x.size < 2 or np.any(np.diff(self.x) <= 0):
            raise ValueError(f"knots must be >= 2 strictly increasing values, got {self.x!r}")

    @property
    def size(self) -> int:
        """Number of knots."""
        return int(self.x.size)

    def weights(self, xq: np.ndarray) -> np.ndarray:
        """Matrix W (len(xq) x knots) with h(xq) = W @ h_knots; the end segments continue beyond the knots."""
        x = self.x
        q = np.asarray(xq, dtype=np.float64)
        j = np.clip(np.searchsorted(x, q, side="right") - 1, 0, x.size - 2)
        frac = (q - x[j]) / (x[j + 1] - x[j])
        w = np.zeros((q.size, x.size))
        rows = np.arange(q.size)
        w[rows, j] = 1.0 - frac
        w[rows, j + 1] += frac
        return w

    def second_difference(self) -> np.ndarray:
        """Matrix D ((knots-2) x knots): second differences of h per unit spacing (zero for a straight line)."""
        x = self.x
        k = x.size
        d = np.zeros((max(k - 2, 0), k))
        for i in range(k - 2):
            h0, h1 = x[i + 1] - x[i], x[i + 2] - x[i + 1]
            mean = 0.5 * (h0 + h1)
            d[i, i] = 1.0 / (h0 * mean)
            d[i, i + 1] = -(1.0 / h0 + 1.0 / h1) / mean
            d[i, i + 2] = 1.0 / (h1 * mean)
        return d * float(np.ptp(x)) ** 2 / max(k - 1, 1) ** 2


def knot_values(kind: Kind, u: np.ndarray, anchor: float = 1.0) -> np.ndarray:
    """Curve values at the knots from the box-bounded parameters u (see the module docstring)."""
    u = np.asarray(u, dtype=np.float64)
    if kind == "falling":
        return anchor * np.concatenate([[1.0], np.cumprod(1.0 - u)])
    if kind == "rising":
        return anchor * np.concatenate([np.cumprod((1.0 - u)[::-1])[::-1], [1.0]])
    if kind == "growing":
        return anchor * np.concatenate([[0.0], np.cumsum(u)])
    raise ValueError(f"unknown shape kind {kind!r}")


@dataclass(frozen=True)
class MonotoneCurve:
    """A monotone curve on knots: its kind, anchor and the evaluation / penalty helpers."""

    knots: Knots
    kind: Kind
    anchor: float = 1.0
    lo: float = 0.0
    hi: float = 1.0

    @property
    def n_params(self) -> int:
        """One parameter per knot interval."""
        return self.knots.size - 1

    def values(self, u: np.ndarray) -> np.ndarray:
        """h at the knots."""
        return knot_values(self.kind, u, self.anchor)

    def __call__(self, u: np.ndarray, xq: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """h(xq), clipped to [lo, hi]; pass precomputed `weights` (Knots.weights(xq)) on hot paths."""
        w = self.knots.weights(xq) if weights is None else weights
        return np.clip(w @ self.values(u), self.lo, self.hi)

    def penalty(self, u: np.ndarray, lam: float) -> np.ndarray:
        """sqrt(lam) * second differences of h, scaled to the curve's range (rows appended to the residuals)."""
        scale = max(abs(self.hi - self.lo), 1e-12)
        return np.sqrt(lam) * (self.knots.second_difference() @ self.values(u)) / scale


def vacuum_knots(setpoints_kpa: np.ndarray, lo_kpa: float = 0.0, top_kpa: float | None = None) -> Knots:
    """Knots over vacuum: the anchor at lo_kpa, every gripping setpoint, and one above the highest (top_kpa)."""
    sp = np.unique(np.asarray(setpoints_kpa, dtype=np.float64))
    sp = sp[sp > lo_kpa + 1e-9]
    hi = float(sp.max()) if sp.size else lo_kpa + 10.0
    top = max(hi * 1.2, hi + 10.0) if top_kpa is None else float(top_kpa)
    x = np.concatenate([[lo_kpa], sp, [top] if top > hi + 1e-9 else []])
    return Knots(np.unique(x))


def order_knots(count: np.ndarray, n_knots: int = 6) -> Knots:
    """Knots over a cumulative count (grips so far): evenly spaced from 0 to its maximum."""
    top = max(float(np.max(count)) if np.size(count) else 1.0, 1.0)
    return Knots(np.linspace(0.0, top, max(min(n_knots, int(top) + 1), 2)))
