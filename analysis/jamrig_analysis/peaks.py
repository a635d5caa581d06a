"""Robust, vectorised holding-force (peak pull force) extraction for one six-phase cycle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from jamrig.protocol.messages import Phase

LIFT_PHASE = Phase.LIFT
PRE_CONTACT_PHASES = (Phase.TARE, Phase.CONDITION)
MAD_TO_SIGMA = 1.482602218505602
SUPPORT_K_SIGMA = 4.0
NOISE_MAX_SAMPLES = 65536


@dataclass(frozen=True)
class PeakResult:
    """Holding force of one cycle and where it occurred."""

    peak_force_n: float
    peak_index: int
    peak_t_s: float
    peak_position_mm: float
    release_displacement_mm: float
    noise_n: float


def _robust_sigma_from_diffs(x: NDArray[np.float64]) -> float:
    """Noise sigma from first differences (insensitive to slow drift and offsets), via the MAD.

    Differences are taken between load-cell conversions: a sample repeating the previous one is the ADC's held
    reading (sampled faster than it converts), and counting those zeros would read the noise as none."""
    if x.size < 3:
        return 0.0
    x = x[np.concatenate(([True], np.diff(x) != 0))]
    if x.size < 3:
        return 0.0
    d = np.diff(x)
    return float(MAD_TO_SIGMA * np.median(np.abs(d - np.median(d))) / np.sqrt(2.0))


def estimate_noise_n(force_n: ArrayLike, phase: ArrayLike) -> float:
    """Load-cell noise sigma in N from the tared pre-contact samples (phases 2-3), else from phase 6."""
    f = np.asarray(force_n, dtype=np.float64)
    ph = np.asarray(phase)
    pre = f[(ph == PRE_CONTACT_PHASES[0]) | (ph == PRE_CONTACT_PHASES[1])][:NOISE_MAX_SAMPLES]
    if pre.size >= 8:
        return _robust_sigma_from_diffs(pre)
    return _robust_sigma_from_diffs(f[ph == LIFT_PHASE][:NOISE_MAX_SAMPLES])


def supported_force_n(force_n: NDArray[np.float64], noise_n: float) -> NDArray[np.float64]:
    """Clip every sample to what its neighbours support, so isolated one-sample spikes cannot win.

    A sample may exceed the best of its neighbours and of their linear extrapolations by at most
    ``SUPPORT_K_SIGMA * noise_n``; a steady rise or a sudden release keeps its true maximum.
    """
    f = force_n
    n = f.size
    if n < 3:
        return f.copy()
    pad = np.concatenate(([f[0], f[0]], f, [f[-1], f[-1]]))
    left1, left2 = pad[1 : n + 1], pad[0:n]
    right1, right2 = pad[3 : n + 3], pad[4 : n + 4]
    support = np.maximum(left1, right1)
    extrapolated = np.multiply(left1, 2.0)
    np.subtract(extrapolated, left2, out=extrapolated)
    np.maximum(support, extrapolated, out=support)
    np.multiply(right1, 2.0, out=extrapolated)
    np.subtract(extrapolated, right2, out=extrapolated)
    np.maximum(support, extrapolated, out=support)
    np.add(support, SUPPORT_K_SIGMA * noise_n, out=support)
    return np.minimum(f, support, out=support)


def extract_peak(
    t_s: ArrayLike,
    position_mm: ArrayLike,
    force_n: ArrayLike,
    phase: ArrayLike,
    noise_n: float | None = None,
) -> PeakResult:
    """Largest spike-rejected pulling force during the lift (phase 6) and the lift at which it let go."""
    t = np.asarray(t_s, dtype=np.float64)
    x = np.asarray(position_mm, dtype=np.float64)
    f = np.asarray(force_n, dtype=np.float64)
    ph = np.asarray(phase)
    if not (t.shape == x.shape == f.shape == ph.shape) or t.ndim != 1:
        raise ValueError(
            f"extract_peak: t_s, position_mm, force_n and phase must be 1-D of equal length, got shapes "
            f"{t.shape}, {x.shape}, {f.shape}, {ph.shape}"
        )
    lift = np.flatnonzero(ph == LIFT_PHASE)
    if lift.size == 0:
        raise ValueError("extract_peak: the cycle has no phase-6 (lift) samples")
    sigma = estimate_noise_n(f, ph) if noise_n is None else float(noise_n)
    if not np.isfinite(sigma) or sigma < 0.0:
        raise ValueError(f"extract_peak: noise_n must be finite and >= 0, got {noise_n}")
    f_lift = f[lift]
    if not np.all(np.isfinite(f_lift)):
        raise ValueError("extract_peak: force_n has non-finite values during the lift")
    robust = supported_force_n(f_lift, sigma)
    k = int(np.argmax(robust))
    idx = int(lift[k])
    start_mm = float(x[lift[0]])
    return PeakResult(
        peak_force_n=float(robust[k]),
        peak_index=idx,
        peak_t_s=float(t[idx]),
        peak_position_mm=float(x[idx]),
        release_displacement_mm=start_mm - float(x[idx]),
        noise_n=sigma,
    )
