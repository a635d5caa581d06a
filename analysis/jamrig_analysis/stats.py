"""Per-setpoint statistics and a linear fit of holding force against vacuum with uncertainties."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

SETPOINT_COLUMNS: tuple[str, ...] = ("setpoint_kpa", "count", "median_n", "mean_n", "std_n", "min_n", "max_n")


@dataclass(frozen=True)
class LinearFit:
    """Least-squares line force = intercept + slope * vacuum, fitted to every cycle."""

    slope_n_per_kpa: float
    slope_stderr_n_per_kpa: float
    intercept_n: float
    intercept_stderr_n: float
    r_squared: float
    p_value: float
    n_points: int
    residual_std_n: float

    def predict_n(self, pressure_kpa: np.ndarray | float) -> np.ndarray:
        """Fitted force at the given vacuum."""
        return self.intercept_n + self.slope_n_per_kpa * np.asarray(pressure_kpa, dtype=np.float64)

    def equation(self) -> str:
        """Human-readable equation with one-sigma uncertainties."""
        sign = "+" if self.intercept_n >= 0 else "-"
        return (
            f"F = ({self.slope_n_per_kpa:.4g} ± {self.slope_stderr_n_per_kpa:.2g}) N/kPa · p "
            f"{sign} ({abs(self.intercept_n):.4g} ± {self.intercept_stderr_n:.2g}) N"
        )

    def to_dict(self) -> dict[str, float | int | str]:
        """JSON-ready dict including the equation."""
        d: dict[str, float | int | str] = dict(asdict(self))
        d["equation"] = self.equation()
        return d


def setpoint_table(cycles: pd.DataFrame) -> pd.DataFrame:
    """Median, mean, sample std (ddof=1; 0 for one repeat), min, max and count per setpoint."""
    g = cycles.groupby("setpoint_kpa", sort=True)["peak_force_n"]
    out = pd.DataFrame(
        {
            "count": g.count(),
            "median_n": g.median(),
            "mean_n": g.mean(),
            "std_n": g.std(ddof=1).fillna(0.0),
            "min_n": g.min(),
            "max_n": g.max(),
        }
    ).reset_index()
    return out[list(SETPOINT_COLUMNS)]


def linear_fit(pressure_kpa: np.ndarray, force_n: np.ndarray) -> LinearFit:
    """Ordinary least-squares line with standard errors of slope and intercept (scipy.stats.linregress)."""
    x = np.asarray(pressure_kpa, dtype=np.float64)
    y = np.asarray(force_n, dtype=np.float64)
    if x.size < 3 or np.unique(x).size < 2:
        raise ValueError(f"linear fit needs >= 3 points at >= 2 distinct setpoints, got {x.size} points")
    res = sps.linregress(x, y)
    resid = y - (res.intercept + res.slope * x)
    return LinearFit(
        slope_n_per_kpa=float(res.slope),
        slope_stderr_n_per_kpa=float(res.stderr),
        intercept_n=float(res.intercept),
        intercept_stderr_n=float(res.intercept_stderr),
        r_squared=float(res.rvalue**2),
        p_value=float(res.pvalue),
        n_points=int(x.size),
        residual_std_n=float(np.sqrt(np.sum(resid**2) / max(x.size - 2, 1))),
    )


def pooled_repeat_std_n(cycles: pd.DataFrame) -> float:
    """Pooled within-setpoint (repeat-to-repeat) standard deviation of the peak force."""
    g = cycles.groupby("setpoint_kpa")["peak_force_n"]
    dev = cycles["peak_force_n"] - g.transform("mean")
    dof = int(len(cycles) - g.ngroups)
    if dof <= 0:
        return float("nan")
    return float(np.sqrt(np.sum(dev.to_numpy() ** 2) / dof))
