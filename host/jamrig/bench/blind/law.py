"""The underlying holding-force law over vacuum shared by the simulation and the real rig, and its grip stiffness."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ForceLaw:
    """Noise-free holding force in N of the jammed bag at a true vacuum in kPa (0 when vented)."""

    form: str  # "linear" | "saturating" | "convex"
    force40_n: float  # holding force at 40 kPa
    shape_param: float  # saturating: vacuum scale in kPa; convex: exponent; linear: unused (1)
    pullout40_mm: float  # displacement from zero force to release at 40 kPa

    def __call__(self, vacuum_kpa: np.ndarray | float) -> np.ndarray:
        p = np.maximum(np.asarray(vacuum_kpa, dtype=float), 0.0)
        if self.form == "linear":
            return self.force40_n * p / 40.0
        if self.form == "saturating":
            scale = self.shape_param
            return self.force40_n * (-np.expm1(-p / scale)) / (-np.expm1(-40.0 / scale))
        return self.force40_n * (p / 40.0) ** self.shape_param

    def stiffness_n_mm(self, vacuum_kpa: np.ndarray | float) -> np.ndarray:
        """Grip stiffness of the jammed bag (N/mm, a few N/mm): grows like the square root of the holding force."""
        k40 = float(np.clip(self.force40_n / self.pullout40_mm, 1.0, 8.0))
        ratio = np.asarray(self(vacuum_kpa), dtype=float) / self.force40_n
        return k40 * np.maximum(np.sqrt(ratio), 0.3)


def draw_law(rng: np.random.Generator, form: str, grain: str) -> ForceLaw:
    """A holding-force law of the given form for polished (a few N at 40 kPa) or matte (10-20 N) beads."""
    f40 = rng.uniform(1.5, 4.5) if grain == "polished" else rng.uniform(9.0, 20.0)
    if form == "saturating":
        shape = rng.uniform(30.0, 90.0)
    elif form == "convex":
        shape = rng.uniform(1.15, 1.45)
    else:
        shape = 1.0
    pullout = float(rng.uniform(1.5, 3.5))
    return ForceLaw(form=form, force40_n=float(f40), shape_param=float(shape), pullout40_mm=pullout)
