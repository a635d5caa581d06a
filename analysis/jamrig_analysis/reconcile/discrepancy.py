"""What is left when no family explains the mismatch: a description in physical terms (vacuum range, sign,
additive or multiplicative, monotone or not, dependence on run order, trace features); the non-parametric
correction that keeps the corrected curve improving is gp.py's discrepancy."""

from __future__ import annotations

from typing import Any

import numpy as np

from jamrig_analysis.reconcile.align import VENTED_KPA, Aligned
from jamrig_analysis.reconcile.locate import LOW_TAIL_Z, Signal, low_tail_z


def describe(al: Aligned, signals: list[Signal], residual_n: np.ndarray, fits: dict[str, float],
             unexplained_traces: list[Signal]) -> dict[str, Any]:
    """The discrepancy in physical terms: where in vacuum, sign, additive or multiplicative, monotone or not,
    dependence on run order or the previous cycle, cycles that hold far less than their repeats, and the trace
    features no family accounts for."""
    c = al.cycles
    summary = signals[0]
    table = summary.per_setpoint
    sp = table["setpoint_kpa"].to_numpy()
    z = table["z"].to_numpy()
    mean_res = table["mean_residual_n"].to_numpy()
    grip = sp > VENTED_KPA
    rng = summary.pressure_kpa
    hit = np.abs(z) >= 3.0
    sign = "none"
    if hit.any():
        pos, neg = bool((z[hit] > 0).any()), bool((z[hit] < 0).any())
        sign = "both" if pos and neg else ("excess" if pos else "deficit")
    gain_bic, add_bic, none_bic = fits.get("uniform_gain"), fits.get("additive_force"), fits.get("none")
    kind = "unclear"
    if gain_bic is not None and add_bic is not None and none_bic is not None:
        if min(gain_bic, add_bic) < none_bic - 10.0:
            kind = "multiplicative (a uniform gain of the grip)" if gain_bic < add_bic - 2.0 else (
                "additive (one force added at every gripping setpoint)" if add_bic < gain_bic - 2.0
                else "a uniform gain or an added force (indistinguishable here)")
        else:
            kind = "neither a uniform gain nor an added force: shaped in vacuum"
    shape = "monotone"
    g = mean_res[grip]
    if g.size >= 3:
        d = np.sign(np.diff(g))
        d = d[d != 0]
        flips = int(np.sum(d[1:] != d[:-1])) if d.size > 1 else 0
        shape = "monotone in vacuum" if flips == 0 else ("one bump in vacuum" if flips == 1 else "non-monotone")
    order = next((s for s in signals if s.feature == "peak_force_run_order"), None)
    history = next((s for s in signals if s.feature == "peak_force_history"), None)
    parity = next((s for s in signals if s.feature == "peak_force_alternation"), None)
    slip_z = low_tail_z(c, c["peak_force_n"].to_numpy(), c["sim_force_n"].to_numpy())
    words = []
    if rng:
        words.append(f"{sign} of the holding force at {rng[0]:g}-{rng[1]:g} kPa")
    else:
        words.append(f"{sign} of the holding force spread over the setpoints")
    words.append(kind)
    words.append(shape)
    if order is not None and order.detected:
        words.append(f"changes with run order ({order.significance:.1f} sigma)")
    if history is not None and history.detected:
        words.append(f"depends on the previous cycle's vacuum ({history.significance:.1f} sigma)")
    if parity is not None and parity.detected:
        words.append(f"alternates between every other cycle in run order ({parity.significance:.1f} sigma)")
    if slip_z >= LOW_TAIL_Z:
        words.append(f"some cycles hold far less than their repeats at the same vacuum ({slip_z:.1f} sigma): they "
                     "slip and let go early")
    for s in unexplained_traces:
        words.append(f"trace feature {s.feature} (phase {s.phase}) differs, {s.significance:.1f} sigma")
    return {
        "text": "; ".join(words),
        "pressure_kpa": rng,
        "sign": sign,
        "kind": kind,
        "shape": shape,
        "run_order_sigma": float(order.significance) if order is not None else None,
        "history_sigma": float(history.significance) if history is not None else None,
        "alternation_sigma": float(parity.significance) if parity is not None else None,
        "low_tail_sigma": slip_z,
        "trace_features": [s.feature for s in unexplained_traces],
        "per_setpoint": [
            {"setpoint_kpa": float(a), "mean_residual_n": float(b), "z": float(cz)}
            for a, b, cz in zip(sp, mean_res, z, strict=True)
        ],
        "cycles": len(c),
        "max_abs_residual_n": float(np.max(np.abs(residual_n))) if residual_n.size else 0.0,
    }
