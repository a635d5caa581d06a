"""Per-setpoint statistics and a linear fit of holding force against vacuum with uncertainties."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

SETPOINT_COLUMNS: tuple[str, ...] = ("setpoint_kpa", "count", "median_n", "mean_n", "std_n", "min_n", "max_n",
                                     "q1_n", "q3_n")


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
    covariance_n2_per_kpa: float = 0.0  # between slope and intercept
    weighted: bool = False  # each cycle weighted by 1 / (its setpoint's repeat scatter)^2

    def band_n(self, pressure_kpa: np.ndarray | float, z: float = 1.96) -> np.ndarray:
        """Half-width of the fitted line's confidence band (z standard errors) at the given vacuum."""
        x = np.asarray(pressure_kpa, dtype=np.float64)
        var = (x**2 * self.slope_stderr_n_per_kpa**2 + self.intercept_stderr_n**2
               + 2.0 * x * self.covariance_n2_per_kpa)
        return z * np.sqrt(np.maximum(var, 0.0))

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
    """Median, mean, sample std (ddof=1; 0 for one repeat), min, max, quartiles and count per setpoint."""
    g = cycles.groupby("setpoint_kpa", sort=True)["peak_force_n"]
    out = pd.DataFrame(
        {
            "count": g.count(),
            "median_n": g.median(),
            "mean_n": g.mean(),
            "std_n": g.std(ddof=1).fillna(0.0),
            "min_n": g.min(),
            "max_n": g.max(),
            "q1_n": g.quantile(0.25),
            "q3_n": g.quantile(0.75),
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
        covariance_n2_per_kpa=float(-np.mean(x) * res.stderr**2),
    )


def pooled_repeat_std_n(cycles: pd.DataFrame) -> float:
    """Pooled within-setpoint (repeat-to-repeat) standard deviation of the peak force."""
    g = cycles.groupby("setpoint_kpa")["peak_force_n"]
    dev = cycles["peak_force_n"] - g.transform("mean")
    dof = int(len(cycles) - g.ngroups)
    if dof <= 0:
        return float("nan")
    return float(np.sqrt(np.sum(dev.to_numpy() ** 2) / dof))


def weighted_linear_fit(pressure_kpa: np.ndarray, force_n: np.ndarray) -> LinearFit:
    """Weighted least-squares line: each cycle weighted by 1 / s^2, s its setpoint's repeat scatter (floored at a
    tenth of the pooled scatter, so a setpoint of identical repeats does not take the whole fit); standard errors
    scaled by the reduced chi-square. Falls back to the ordinary fit where no setpoint has repeats."""
    x = np.asarray(pressure_kpa, dtype=np.float64)
    y = np.asarray(force_n, dtype=np.float64)
    frame = pd.DataFrame({"setpoint_kpa": x, "peak_force_n": y})
    pooled = pooled_repeat_std_n(frame)
    if not np.isfinite(pooled) or pooled <= 0:
        return linear_fit(x, y)
    s_sp = frame.groupby("setpoint_kpa")["peak_force_n"].transform(lambda v: v.std(ddof=1) if len(v) > 1 else pooled)
    s = np.maximum(s_sp.fillna(pooled).to_numpy(), 0.1 * pooled)
    w = 1.0 / s**2
    a = np.column_stack([x, np.ones_like(x)])
    aw = a * w[:, None]
    cov_unscaled = np.linalg.inv(a.T @ aw)
    slope, intercept = cov_unscaled @ (aw.T @ y)
    resid = y - (intercept + slope * x)
    dof = max(x.size - 2, 1)
    chi2_red = float(np.sum(w * resid**2) / dof)
    cov = cov_unscaled * chi2_red
    y_mean = float(np.average(y, weights=w))
    ss_tot = float(np.sum(w * (y - y_mean) ** 2))
    r2 = 1.0 - float(np.sum(w * resid**2)) / ss_tot if ss_tot > 0 else 1.0
    t = slope / np.sqrt(cov[0, 0]) if cov[0, 0] > 0 else np.inf
    return LinearFit(
        slope_n_per_kpa=float(slope),
        slope_stderr_n_per_kpa=float(np.sqrt(cov[0, 0])),
        intercept_n=float(intercept),
        intercept_stderr_n=float(np.sqrt(cov[1, 1])),
        r_squared=r2,
        p_value=float(2.0 * sps.t.sf(abs(t), dof)),
        n_points=int(x.size),
        residual_std_n=float(np.sqrt(np.sum(resid**2) / dof)),
        covariance_n2_per_kpa=float(cov[0, 1]),
        weighted=True,
    )


def campaign_fits(cycles: pd.DataFrame) -> tuple[LinearFit | None, LinearFit | None]:
    """(ordinary, weighted) fits of peak force against vacuum, or (None, None) with fewer than 3 cycles at
    2 setpoints."""
    if len(cycles) < 3 or cycles["setpoint_kpa"].nunique() < 2:
        return None, None
    x, y = cycles["setpoint_kpa"].to_numpy(), cycles["peak_force_n"].to_numpy()
    return linear_fit(x, y), weighted_linear_fit(x, y)

