"""A Gaussian-process discrepancy over vacuum with a known noise covariance: fit, prediction, likelihood-ratio test.

The discrepancy is Kennedy-O'Hagan's: residual = recording - model ~ f(p) + e, f ~ GP(0, c exp(-(p-p')^2 / 2 l^2))
and e ~ N(0, K0) with K0 the noise the residuals already have: the recording's pooled repeat scatter per cycle
(diagonal) plus, for residuals against the simulation, the simulated curve's own covariance (shared by every
cycle at a setpoint, so a few seeds' error is not taken for a discrepancy). c and l maximise the marginal
likelihood; the likelihood ratio against c = 0 is a test of a smooth discrepancy (chi-square, 2 dof), and the
fitted GP's size in a BIC is the trace of its smoother matrix. scikit-learn's GaussianProcessRegressor has no
full known-noise covariance, so the test's few lines are written here (numpy, scipy); the correction added to a
curve is scikit-learn's own GP (smooth_discrepancy).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg
from scipy import stats as sps
from scipy.optimize import minimize

from jamrig_analysis.reconcile.align import Aligned

Z_CAP = 40.0

LENGTH_KPA = (3.0, 300.0)
AMPLITUDE_RANGE = (1e-6, 1e3)  # of the residuals' variance


def _rbf(a: np.ndarray, b: np.ndarray, length: float) -> np.ndarray:
    return np.exp(-0.5 * ((a[:, None] - b[None, :]) / length) ** 2)


def _log_ml(r: np.ndarray, k: np.ndarray) -> float:
    try:
        cf = linalg.cho_factor(k, lower=True)
    except linalg.LinAlgError:
        return -np.inf
    alpha = linalg.cho_solve(cf, r)
    return float(-0.5 * r @ alpha - np.sum(np.log(np.diag(cf[0]))) - 0.5 * r.size * np.log(2 * np.pi))


@dataclass
class GPDiscrepancy:
    """A fitted discrepancy: its prediction at the training points, effective df, likelihood-ratio significance."""

    x: np.ndarray
    weights: np.ndarray  # K^-1 r
    amplitude: float
    length_kpa: float
    prediction: np.ndarray
    df: float
    z: float

    def __call__(self, pressure_kpa: np.ndarray) -> np.ndarray:
        """Discrepancy at other vacuums (held-out setpoints, extrapolation): it reverts to 0 far from the data."""
        q = np.asarray(pressure_kpa, dtype=np.float64)
        return self.amplitude * _rbf(q, self.x, self.length_kpa) @ self.weights


def fit_gp(pressure_kpa: np.ndarray, residual_n: np.ndarray, noise_cov: np.ndarray) -> GPDiscrepancy:
    """Maximum-marginal-likelihood GP discrepancy of the residuals over vacuum, given their noise covariance."""
    x = np.asarray(pressure_kpa, dtype=np.float64)
    r = np.asarray(residual_n, dtype=np.float64)
    var = max(float(np.var(r)), float(np.mean(np.diag(noise_cov))) * 1e-3, 1e-12)
    null = _log_ml(r, noise_cov)

    def nll(th: np.ndarray) -> float:
        c, length = var * np.exp(th[0]), np.exp(th[1])
        val = _log_ml(r, noise_cov + c * _rbf(x, x, length))
        return -val if np.isfinite(val) else 1e300

    lo = [np.log(AMPLITUDE_RANGE[0]), np.log(LENGTH_KPA[0])]
    hi = [np.log(AMPLITUDE_RANGE[1]), np.log(LENGTH_KPA[1])]
    best = None
    for start in ((np.log(0.5), np.log(15.0)), (np.log(0.05), np.log(60.0))):
        res = minimize(nll, np.array(start), method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True)))
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None
    c, length = var * float(np.exp(best.x[0])), float(np.exp(best.x[1]))
    kf = c * _rbf(x, x, length)
    k = kf + noise_cov
    cf = linalg.cho_factor(k, lower=True)
    weights = linalg.cho_solve(cf, r)
    lr = max(2.0 * (-float(best.fun) - null), 0.0)
    smoother = kf @ linalg.cho_solve(cf, np.eye(x.size))
    return GPDiscrepancy(x, weights, c, length, kf @ weights, float(np.trace(smoother)),
                         float(np.clip(sps.norm.isf(max(float(sps.chi2.sf(lr, 2)), 1e-300)), 0.0, Z_CAP)))


def noise_covariance(al: Aligned, sigma_real: np.ndarray, with_sim: bool) -> np.ndarray:
    """Noise of the residuals: the recording's pooled scatter per cycle (rescaled by the within-setpoint
    chi-square, so a scatter model off by a factor cancels) and, against the simulation, its curve's covariance."""
    c = al.cycles
    y = c["peak_force_n"].to_numpy(dtype=np.float64)
    sp = c["setpoint_kpa"].to_numpy(dtype=np.float64)
    keys, inv = np.unique(sp, return_inverse=True)
    cnt = np.bincount(inv).astype(np.float64)
    ybar = np.bincount(inv, weights=y) / cnt
    dof = y.size - keys.size
    scale = float(np.sum(((y - ybar[inv]) / sigma_real) ** 2)) / dof if dof > 0 else 1.0
    cov = np.diag(max(scale, 1e-6) * sigma_real**2)
    if with_sim:
        w = al.curve.interpolation_weights(sp)
        sim = al.curve.cov_n if al.curve.cov_n is not None else np.diag(al.curve.sem_n**2)
        cov = cov + w @ sim @ w.T
    return cov





@dataclass
class SmoothDiscrepancy:
    """The Kennedy-O'Hagan correction as published: scikit-learn's GP (constant x RBF + white noise, maximum
    marginal likelihood) of the residuals over vacuum. The predictor reconcile adds to a curve it cannot explain
    with physics (and the reference its physics is measured against)."""

    model: Any
    prediction: np.ndarray
    df: float

    def __call__(self, pressure_kpa: np.ndarray) -> np.ndarray:
        """Discrepancy at other vacuums; it reverts to 0 far from the data."""
        return self.model.predict(np.asarray(pressure_kpa, dtype=np.float64)[:, None])


def smooth_discrepancy(pressure_kpa: np.ndarray, residual_n: np.ndarray) -> SmoothDiscrepancy:
    """Fit the scikit-learn GP discrepancy (constant x RBF(3-300 kPa) + white noise) to the residuals."""
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    x = np.asarray(pressure_kpa, dtype=np.float64)[:, None]
    r = np.asarray(residual_n, dtype=np.float64)
    var = max(float(np.var(r)), 1e-8)
    kernel = ConstantKernel(var, (1e-6 * var, 1e3 * var)) * RBF(20.0, LENGTH_KPA) + WhiteKernel(
        0.5 * var, (1e-6 * var, 1e3 * var))
    gp = GaussianProcessRegressor(kernel=kernel, n_restarts_optimizer=1, random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp.fit(x, r)
    k = gp.kernel_
    signal = k.k1(x)
    smoother = signal @ np.linalg.solve(signal + float(k.k2.noise_level) * np.eye(x.shape[0]), np.eye(x.shape[0]))
    return SmoothDiscrepancy(gp, gp.predict(x), float(np.trace(smoother)))
