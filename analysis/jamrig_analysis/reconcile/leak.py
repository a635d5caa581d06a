"""Bag leak rate from the vacuum traces: the phase-6 decay rate against the phase-5 pump-down.

The plant's vacuum is first order in each valve state (host/jamrig/sim/EFFECTS.md): dp/dt = drive - rate * p.
While the pump pulls the bag down in phase 5, rate = r5 = 1/pump_tau + 1/bag_leak_tau and drive is the pump's
(pump_ultimate / pump_tau). During the lift the pump stays connected (the regulator opens the valve as soon as
the vacuum falls below the setpoint) and a lift leak adds its rate: r6 = r5 + leak with the same drive. Where the
leak outruns the pump (setpoint above drive / r6) the vacuum decays toward drive / r6, and

    leak = r6 - r5,

with drive and r5 from the pump-down and r6 from the decay up to the peak. The apparent loss rate
ln(p_start / p_peak) / t_peak is only a lower bound: the pump makes part of the leak up.

Both fits are linear in the integral form p(t) = c + drive * t - r * int_0^t p dt (one intercept per cycle),
which smooths the gauge noise instead of differencing it. Readings are referred to the cycle's vented (ambient)
reading, so a gauge offset does not leak into the drive.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from jamrig.protocol.messages import Phase

# per-cycle regression sums (demeaned within the cycle): phase 5 [t, I] normal equations, phase 6 given drive
SUM_COLUMNS: tuple[str, ...] = ("p5_stt", "p5_sti", "p5_sii", "p5_sty", "p5_siy", "p6_sti", "p6_sii", "p6_siy")
MIN_SAMPLES = 6
PUMP_LOW_KPA = 1.0  # rising pump-down samples start above this vacuum ...
PUMP_MARGIN_KPA = 1.5  # ... and end this far below the regulated hold (the regulator caps the rise there)
HOLD_WINDOW_S = 0.5  # the regulated hold: median of the last 0.5 s of phase 5
LEAK_VISIBLE_KPA = 0.5


def _demeaned_sums(t: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float, float]:
    """Sums of the within-segment regression of p on [t, -int p dt] (per-segment intercept removed)."""
    integ = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t))])
    td, idd, yd = t - t.mean(), integ - integ.mean(), p - p.mean()
    return (
        float(td @ td),
        float(td @ idd),
        float(idd @ idd),
        float(td @ yd),
        float(idd @ yd),
    )


def hold_pressure_kpa(t: np.ndarray, p: np.ndarray, phase: np.ndarray) -> float:
    """Regulated vacuum at the end of phase 5 (what the lift starts from)."""
    m5 = phase == Phase.JAM
    if not m5.any():
        return float("nan")
    t5, p5 = t[m5], p[m5]
    return float(np.median(p5[t5 >= t5[-1] - HOLD_WINDOW_S]))


def cycle_sums(t: np.ndarray, p: np.ndarray, phase: np.ndarray, k_peak: int, ambient_kpa: float) -> dict[str, float]:
    """Regression sums of one cycle: the phase-5 pump-down rise and the phase-6 decay up to the peak sample."""
    out = dict.fromkeys(SUM_COLUMNS, np.nan)
    q = p - (ambient_kpa if np.isfinite(ambient_kpa) else 0.0)
    hold = hold_pressure_kpa(t, q, phase)
    if not np.isfinite(hold):
        return out
    idx5 = np.flatnonzero(phase == Phase.JAM)
    rising = idx5[(q[idx5] > PUMP_LOW_KPA) & (q[idx5] < hold - max(PUMP_MARGIN_KPA, 0.03 * hold))]
    if rising.size >= MIN_SAMPLES:
        # the first contiguous run (the pump-down; later samples are the hold's noise)
        brk = np.flatnonzero(np.diff(rising) > 1)
        run = rising[: brk[0] + 1] if brk.size else rising
        if run.size >= MIN_SAMPLES:
            stt, sti, sii, sty, siy = _demeaned_sums(t[run], q[run])
            out.update(p5_stt=stt, p5_sti=sti, p5_sii=sii, p5_sty=sty, p5_siy=siy)
    lift = np.flatnonzero(phase == Phase.LIFT)
    seg = lift[lift <= k_peak]
    if seg.size >= MIN_SAMPLES and hold - float(np.median(q[max(k_peak - 2, 0) : k_peak + 1])) > LEAK_VISIBLE_KPA:
        _, sti, sii, _, siy = _demeaned_sums(t[seg], q[seg])
        out.update(p6_sti=sti, p6_sii=sii, p6_siy=siy)
    return out


def _pump(sums: pd.DataFrame) -> tuple[float, float]:
    """Pooled (drive, r5) from the phase-5 normal equations: p = c + drive*t - r5*I."""
    s = sums[["p5_stt", "p5_sti", "p5_sii", "p5_sty", "p5_siy"]].dropna().sum()
    a = np.array([[s["p5_stt"], -s["p5_sti"]], [-s["p5_sti"], s["p5_sii"]]])
    b = np.array([s["p5_sty"], -s["p5_siy"]])
    if abs(np.linalg.det(a)) <= 1e-12 * max(float(np.abs(a).max()) ** 2, 1e-300):
        return float("nan"), float("nan")
    drive, r5 = np.linalg.solve(a, b)
    return float(drive), float(r5)


def _leak(pump: pd.DataFrame, lift: pd.DataFrame) -> tuple[float, float, float]:
    """(leak, r6, r5): the decay rate of the losing lifts given the pump's drive, minus the pump-down rate."""
    drive, r5 = _pump(pump)
    sii = float(lift["p6_sii"].sum())
    if not (np.isfinite(drive) and np.isfinite(r5)) or sii <= 0:
        return float("nan"), float("nan"), r5
    r6 = (drive * float(lift["p6_sti"].sum()) - float(lift["p6_siy"].sum())) / sii
    return r6 - r5, r6, r5


def leak_rate_from_sums(cycles: pd.DataFrame) -> tuple[float, float]:
    """Lift leak rate (1/s) with a jackknife standard error over cycles; nan when the traces cannot tell.

    Needs at least 3 cycles with a pump-down and 3 losing lifts (the vacuum at the peak below the hold).
    """
    if any(c not in cycles for c in SUM_COLUMNS):
        return float("nan"), float("nan")
    pump = cycles[list(SUM_COLUMNS[:5])].dropna()
    lift = cycles[list(SUM_COLUMNS[5:])].dropna()
    if len(pump) < 3 or len(lift) < 3:
        return float("nan"), float("nan")
    leak, _, _ = _leak(pump, lift)
    if not np.isfinite(leak):
        return float("nan"), float("nan")
    var = 0.0
    # each group left out in turn (lifts, then pump-downs): the two jackknife variances add
    for jack in (
        [_leak(pump, lift.drop(index=i))[0] for i in lift.index],
        [_leak(pump.drop(index=i), lift)[0] for i in pump.index],
    ):
        j = np.array([v for v in jack if np.isfinite(v)])
        if j.size > 1:
            var += (j.size - 1) / j.size * float(np.sum((j - j.mean()) ** 2))
    return float(leak), float(np.sqrt(var))
