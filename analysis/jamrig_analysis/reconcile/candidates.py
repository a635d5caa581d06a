"""Candidate physical effects as families: a physical meaning, its signature, its parameters and several forms.

Each family keeps one physical meaning and its physical parameters (onset, magnitude, rate, ...) but is fitted
with several forms (terms.py): its classic parametric law, other parametric laws of the same physics, and a
shape-constrained flexible curve (shapes.py) that only assumes the signature (sign, monotone, where in vacuum).
Selection (select.py) counts each form's size honestly (effective degrees of freedom). The table below is the
one place where the effects are described; CANDIDATES.md explains the signatures and the choice.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from jamrig_analysis.reconcile.align import VENTED_KPA
from jamrig_analysis.reconcile.context import ModelContext, State
from jamrig_analysis.reconcile.shapes import MonotoneCurve, order_knots
from jamrig_analysis.reconcile.terms import Term, flexible, measured, parametric

N_PER_KPA_MM2 = 1.0e-3  # 1 kPa on 1 mm^2 pulls 1e-3 N
SMOOTH_LAM = 3.0  # smoothness weight of the flexible curves (chi-square units per unit curvature)
AREA_MAX_MM2 = 3000.0
STRETCH_ONSET_LOSS = 0.05  # the onset of a falling factor: where 5 % of the grip is lost
GRID = np.linspace(0.0, 100.0, 1001)
RESIDUAL_MAX_N = 0.5  # residual friction of an unjammed bag: a fraction of a newton


@dataclass(frozen=True)
class Param:
    """A physical parameter an effect reports."""

    name: str
    unit: str
    meaning: str


Build = Callable[[ModelContext], list[Term]]


@dataclass(frozen=True)
class Family:
    """A named physical effect and the forms it is fitted with.

    evidence: trace features that show it directly (locate.TRACE_FEATURES); when evidence_required, the family
    is excluded where the recording's traces could show that evidence and do not. needs: what the data must
    carry for any form to be fitted (real_traces, sim_traces, speed_ratio).
    """

    name: str
    explanation: str
    signature: str
    params: tuple[Param, ...]
    build: Build
    evidence: tuple[str, ...] = ()
    evidence_required: bool = False
    needs: tuple[str, ...] = ()
    observable: str = "peak_force_n"
    mechanical: bool = True
    vocabulary: bool = True
    evidence_sign: float = 0.0  # +1 / -1: the evidence must differ in this direction (recording minus reference)
    requires_signal: tuple[str, ...] = ()  # cycle-level signals (locate.CYCLE_FEATURES), one of which must be detected
    measured_when_seen: bool = False  # its trace evidence detected: only the forms measured on the traces are fitted

    def unusable_reason(self, ctx: ModelContext) -> str | None:
        """Why no form of this family can be fitted to these data (None: usable)."""
        if "real_traces" in self.needs and not ctx.has_real_traces:
            return "needs the recording's traces (summary only)"
        if "sim_traces" in self.needs and not ctx.has_sim_traces:
            return "needs the simulation's traces (summary only)"
        if "speed_ratio" in self.needs:
            if not np.isfinite(ctx.lift_speed_ratio):
                return "needs both lift speeds (traces on both sides)"
            if abs(np.log(ctx.lift_speed_ratio)) < 0.05:
                return "the lift speeds are the same"
        for key in self.needs:
            if key.startswith("measured:") and not np.isfinite(ctx.measured.get(key[9:], np.array([np.nan]))).any():
                return f"needs {key[9:]} from the recording's traces"
        return None


# ---- helpers --------------------------------------------------------------------------------------------------


def _gripping_p(ctx: ModelContext, st: State) -> np.ndarray:
    return np.where(ctx.gripping, st.p_kpa, 0.0)


def _top_kpa(ctx: ModelContext) -> float:
    g = ctx.pressure_kpa[ctx.gripping]
    return float(g.max()) if g.size else 0.0


def _falling_summary(h: Callable[[np.ndarray], np.ndarray], ctx: ModelContext) -> dict[str, float]:
    """Onset (5 % of the grip lost) and the loss at the highest gripping setpoint of a falling factor."""
    top = _top_kpa(ctx)
    grid = GRID[max(top, 1.0) >= GRID]
    v = h(grid)
    below = np.flatnonzero(v < 1.0 - STRETCH_ONSET_LOSS)
    onset = float(grid[below[0]]) if below.size else top
    return {"onset_kpa": onset, "loss_at_top": float(1.0 - h(np.array([top]))[0])}


def _rising_summary(h: Callable[[np.ndarray], np.ndarray], ctx: ModelContext) -> dict[str, float]:
    """Threshold (half the grip) and width (10 % to 90 %) of a rising factor."""
    top = _top_kpa(ctx)
    grid = GRID[max(top, 1.0) * 1.2 >= GRID]
    v = h(grid)

    def cross(level: float) -> float:
        i = np.flatnonzero(v >= level)
        return float(grid[i[0]]) if i.size else float(grid[-1])

    return {"threshold_kpa": cross(0.5), "width_kpa": max(cross(0.9) - cross(0.1), 0.0)}


def _vacuum_curve(ctx: ModelContext, kind: str, anchor: float = 1.0, lo: float = 0.0, hi: float = 1.0) -> MonotoneCurve:
    return MonotoneCurve(ctx.vacuum_knots, kind, anchor=anchor, lo=lo, hi=hi)


# ---- membrane_stretch -----------------------------------------------------------------------------------------


def _stretch_exp_h(th: np.ndarray, p: np.ndarray) -> np.ndarray:
    onset, decay = th
    return np.exp(-np.maximum(p - onset, 0.0) / decay)


def _stretch_logistic_h(th: np.ndarray, p: np.ndarray) -> np.ndarray:
    mid, width = th
    return expit((mid - p) / width) / expit(mid / width)


def _factor_term(family: str, form: str, h: Callable[[np.ndarray, np.ndarray], np.ndarray], params, summary) -> Term:
    def apply(th: np.ndarray, ctx: ModelContext, st: State) -> None:
        st.factor = st.factor * h(th, st.p_kpa)

    def physical(th: np.ndarray, ctx: ModelContext) -> dict[str, float]:
        own = {name: float(v) for (name, *_), v in zip(params, th, strict=True)}
        return {**own, **summary(lambda p: h(th, p), ctx)}

    return parametric(family, form, "factor", params, apply, physical)


def _stretch_terms(ctx: ModelContext) -> list[Term]:
    exp = _factor_term(
        "membrane_stretch", "exponential", _stretch_exp_h,
        (("onset_kpa", 0.0, 85.0, (5.0, 25.0, 45.0, 65.0)), ("decay_kpa", 1.0, 500.0, (5.0, 30.0, 150.0))),
        _falling_summary,
    )
    logi = _factor_term(
        "membrane_stretch", "logistic", _stretch_logistic_h,
        (("mid_kpa", 0.0, 150.0, (20.0, 45.0, 70.0)), ("width_kpa", 1.0, 60.0, (3.0, 15.0))),
        _falling_summary,
    )
    curve = _vacuum_curve(ctx, "falling")

    def apply(th: np.ndarray, c: ModelContext, st: State, cv: MonotoneCurve) -> None:
        st.factor = st.factor * cv(th, st.p_kpa)

    def physical(th: np.ndarray, c: ModelContext, cv: MonotoneCurve) -> dict[str, float]:
        return _falling_summary(lambda p: cv(th, p), c)

    flex = flexible("membrane_stretch", "monotone", "factor", curve, SMOOTH_LAM, apply, physical)
    return [exp, logi, flex]


# ---- seal_suction ---------------------------------------------------------------------------------------------


def _suction_terms(ctx: ModelContext) -> list[Term]:
    top = max(_top_kpa(ctx), 1.0)

    def linear(th: np.ndarray, c: ModelContext, st: State) -> None:
        st.add_n = st.add_n + N_PER_KPA_MM2 * th[0] * _gripping_p(c, st)

    def onset_area(th: np.ndarray, p: np.ndarray) -> np.ndarray:
        area, onset, width = th
        return area * np.clip((p - onset) / width, 0.0, 1.0)

    def onset(th: np.ndarray, c: ModelContext, st: State) -> None:
        p = _gripping_p(c, st)
        st.add_n = st.add_n + N_PER_KPA_MM2 * p * onset_area(th, p)

    def onset_phys(th: np.ndarray, c: ModelContext) -> dict[str, float]:
        _, on, width = th
        return {"sealed_area_mm2": float(onset_area(th, np.array([top]))[0]), "onset_kpa": float(on),
                "width_kpa": float(width)}

    lin = parametric("seal_suction", "linear", "add", (("sealed_area_mm2", 0.0, AREA_MAX_MM2, (50.0, 400.0)),), linear,
                     lambda th, c: {"sealed_area_mm2": float(th[0]), "onset_kpa": 0.0})
    ons = parametric(
        "seal_suction", "onset", "add",
        (("sealed_area_mm2", 0.0, AREA_MAX_MM2, (100.0, 800.0)), ("onset_kpa", 0.0, 85.0, (0.3 * top, 0.6 * top)),
         ("width_kpa", 0.5, 85.0, (5.0, 30.0))),
        onset, onset_phys,
    )
    k = ctx.vacuum_knots.size - 1
    curve = _vacuum_curve(ctx, "growing", anchor=AREA_MAX_MM2 / max(k, 1), lo=0.0, hi=AREA_MAX_MM2)

    def apply(th: np.ndarray, c: ModelContext, st: State, cv: MonotoneCurve) -> None:
        p = _gripping_p(c, st)
        st.add_n = st.add_n + N_PER_KPA_MM2 * p * cv(th, p)

    def physical(th: np.ndarray, c: ModelContext, cv: MonotoneCurve) -> dict[str, float]:
        grid = GRID[top >= GRID]
        a = cv(th, grid)
        a_top = float(cv(th, np.array([top]))[0])
        i = np.flatnonzero(a >= 0.1 * a_top) if a_top > 0 else np.array([], dtype=int)
        return {"sealed_area_mm2": a_top, "onset_kpa": float(grid[i[0]]) if i.size else top}

    flex = flexible("seal_suction", "monotone", "add", curve, SMOOTH_LAM, apply, physical)
    return [lin, ons, flex]


# ---- pressure_leak --------------------------------------------------------------------------------------------


def _leak_terms(ctx: ModelContext) -> list[Term]:
    terms: list[Term] = []
    loss = ctx.measured.get("vacuum_loss_kpa")
    if loss is not None and np.isfinite(loss).any():

        def apply(th: np.ndarray, c: ModelContext, st: State) -> None:
            lost = np.clip(np.nan_to_num(c.measured["vacuum_loss_kpa"]), 0.0, None)
            st.p_kpa = np.where(c.gripping, np.maximum(st.p_kpa - lost, 0.0), st.p_kpa)

        def physical(th: np.ndarray, c: ModelContext) -> dict[str, float]:
            rate, _ = c.estimates.get("leak_rate_per_s", (float("nan"), float("nan")))
            lost = c.measured["vacuum_loss_kpa"]
            top = c.pressure_kpa >= _top_kpa(c) - 1e-9
            return {"leak_rate_per_s": float(rate), "loss_at_top_kpa": float(np.nanmedian(lost[top]))}

        note = "vacuum at each peak measured on its trace (regulated hold minus the reading at the peak)"
        terms.append(measured("pressure_leak", "measured_loss", "vacuum", apply, physical, note))

    def hinge(th: np.ndarray, c: ModelContext, st: State) -> None:
        eq, frac = th
        st.p_kpa = np.where(c.gripping, st.p_kpa - frac * np.maximum(st.p_kpa - eq, 0.0), st.p_kpa)

    top = max(_top_kpa(ctx), 1.0)
    terms.append(parametric(
        "pressure_leak", "hinge", "vacuum",
        (("equilibrium_kpa", 0.0, 85.0, (0.3 * top, 0.7 * top)), ("loss_fraction", 0.0, 1.0, (0.2, 0.6))),
        hinge,
    ))
    return terms


# ---- pressure_offset ------------------------------------------------------------------------------------------


def _shift(c: ModelContext, st: State, offset_kpa: float) -> None:
    st.p_kpa = np.where(c.gripping, np.maximum(st.p_kpa - offset_kpa, 0.0), st.p_kpa)


def _offset_terms(ctx: ModelContext) -> list[Term]:
    terms: list[Term] = []
    est = ctx.estimates.get("offset_kpa")
    if est is not None and np.isfinite(est[0]):
        value = float(est[0])
        terms.append(measured(
            "pressure_offset", "vented_reading", "vacuum", lambda th, c, st: _shift(c, st, value),
            lambda th, c: {"offset_kpa": value},
            "offset = the recording's vented (phase 2) reading minus the simulation's",
        ))
    terms.append(parametric(
        "pressure_offset", "constant", "vacuum", (("offset_kpa", -25.0, 25.0, (-5.0, 5.0)),),
        lambda th, c, st: _shift(c, st, float(th[0])),
    ))
    return terms


# ---- frame_compliance (trace-only: its parameter comes from the grip stiffness) -------------------------------


def _compliance_terms(ctx: ModelContext) -> list[Term]:
    def physical(th: np.ndarray, c: ModelContext) -> dict[str, float]:
        return {"frame_stiffness_n_per_mm": c.estimates.get("frame_stiffness_n_per_mm", (float("nan"), 0.0))[0]}

    return [measured("frame_compliance", "series_spring", "add", lambda th, c, st: None, physical,
                     "frame stiffness from the lift's chord stiffness (force gained over the travel between two gains "
                     "both sides reach), in series with the simulated one; the peak force is unchanged")]


# ---- jamming_threshold ----------------------------------------------------------------------------------------


def _residual(c: ModelContext, st: State, h: np.ndarray, residual_n: float) -> None:
    st.add_n = st.add_n + residual_n * (1.0 - h) * c.gripping


def _threshold_terms(ctx: ModelContext) -> list[Term]:
    top = max(_top_kpa(ctx), 1.0)

    def logistic(th: np.ndarray, c: ModelContext, st: State) -> None:
        thr, width, res = th
        h = expit((st.p_kpa - thr) / width)
        st.factor = st.factor * h
        _residual(c, st, h, float(res))

    def logistic_phys(th: np.ndarray, c: ModelContext) -> dict[str, float]:
        return {"threshold_kpa": float(th[0]), "width_kpa": float(th[1]), "residual_n": float(th[2])}

    logi = parametric(
        "jamming_threshold", "logistic", "factor",
        (("threshold_kpa", 0.0, 85.0, (0.2 * top, 0.4 * top, 0.6 * top)), ("width_kpa", 0.2, 20.0, (1.0, 5.0)),
         ("residual_n", 0.0, RESIDUAL_MAX_N, (0.0,))),
        logistic, logistic_phys,
    )
    curve = _vacuum_curve(ctx, "rising")

    def apply(th: np.ndarray, c: ModelContext, st: State, cv: MonotoneCurve) -> None:
        h = cv(th[:-1], st.p_kpa)
        st.factor = st.factor * h
        _residual(c, st, h, float(th[-1]))

    def physical(th: np.ndarray, c: ModelContext, cv: MonotoneCurve) -> dict[str, float]:
        return {**_rising_summary(lambda p: cv(th[:-1], p), c), "residual_n": float(th[-1])}

    flex = flexible("jamming_threshold", "monotone", "factor", curve, SMOOTH_LAM, apply, physical,
                    extra=(("residual_n", 0.0, RESIDUAL_MAX_N, 0.0),))
    return [logi, flex]


# ---- packing_history ------------------------------------------------------------------------------------------


def _memory_vacuum(c: ModelContext, decay: float) -> np.ndarray:
    """Exponentially weighted vacuum of the earlier gripping cycles (weight decay^(lag-1)); own setpoint if none."""
    lag = c.memory_lag
    assert lag is not None and c.memory_vacuum_kpa is not None
    w = np.where(np.isfinite(lag), np.power(decay, np.maximum(np.nan_to_num(lag, posinf=0.0) - 1.0, 0.0)), 0.0)
    w = np.where(np.isfinite(lag), w, 0.0)
    tot = w.sum(axis=1)
    mem = (w @ c.memory_vacuum_kpa) / np.where(tot > 0, tot, 1.0)
    return np.where(tot > 0, mem, c.pressure_kpa)


def _history_terms(ctx: ModelContext) -> list[Term]:
    def difference(th: np.ndarray, c: ModelContext, st: State) -> None:
        st.factor = st.factor * np.maximum(1.0 + th[0] * (c.prev_pressure_kpa - c.pressure_kpa), 0.0)

    def memory(th: np.ndarray, c: ModelContext, st: State) -> None:
        gain, decay = th
        st.factor = st.factor * np.maximum(1.0 + gain * (_memory_vacuum(c, float(decay)) - c.pressure_kpa), 0.0)

    def step(th: np.ndarray, c: ModelContext, st: State) -> None:
        st.factor = st.factor * np.maximum(1.0 + th[0] * np.sign(c.prev_pressure_kpa - c.pressure_kpa) * c.changed,
                                           0.0)

    gain = ("gain_per_kpa", -0.1, 0.1, (-0.01, 0.01))
    terms = [
        parametric("packing_history", "difference", "factor", (gain,), difference),
        parametric("packing_history", "step", "factor", (("step_fraction", -0.9, 2.0, (-0.2, 0.2)),), step),
    ]
    if ctx.memory_lag is not None:
        terms.append(parametric("packing_history", "memory", "factor",
                                (gain, ("memory_decay", 0.0, 0.95, (0.3, 0.7))), memory))
    return terms


# ---- load_cell_drift ------------------------------------------------------------------------------------------


def _drift_terms(ctx: ModelContext) -> list[Term]:
    terms: list[Term] = []
    est = ctx.estimates.get("drift_n_per_s")
    if ctx.has_real_traces and est is not None and np.isfinite(est[0]):
        rate = float(est[0])
        terms.append(measured(
            "load_cell_drift", "measured_rate", "add",
            lambda th, c, st: setattr(st, "add_n", st.add_n + rate * c.t_since_tare_s),
            lambda th, c: {"drift_n_per_s": rate},
            "drift rate = the recording's pre-contact force slope minus the simulation's (median over cycles)",
        ))
        local = ctx.measured.get("drift_local_n_per_s")
        if local is not None and np.isfinite(local).all():

            def apply_local(th: np.ndarray, c: ModelContext, st: State) -> None:
                st.add_n = st.add_n + c.measured["drift_local_n_per_s"] * c.t_since_tare_s

            terms.append(measured(
                "load_cell_drift", "measured_per_cycle", "add", apply_local,
                lambda th, c: {"drift_n_per_s": float(np.median(c.measured["drift_local_n_per_s"]))},
                "each cycle's own pre-contact slope, smoothed over neighbouring cycles in run order",
            ))
    if ctx.has_real_traces:
        terms.append(parametric(
            "load_cell_drift", "fitted_rate", "add", (("drift_n_per_s", -2.0, 2.0, (-0.01, 0.01)),),
            lambda th, c, st: setattr(st, "add_n", st.add_n + th[0] * c.t_since_tare_s),
        ))
    else:
        terms.append(parametric(
            "load_cell_drift", "constant_bias", "add", (("bias_n", -20.0, 20.0, (-0.1, 0.1)),),
            lambda th, c, st: setattr(st, "add_n", st.add_n + th[0]),
        ))
    return terms


# ---- rate_dependence ------------------------------------------------------------------------------------------


def _rate_terms(ctx: ModelContext) -> list[Term]:
    def power(th: np.ndarray, c: ModelContext, st: State) -> None:
        st.factor = st.factor * c.lift_speed_ratio ** th[0]

    return [parametric("rate_dependence", "power", "factor", (("exponent", -0.5, 1.0, (0.05, 0.3)),), power,
                       lambda th, c: {"exponent": float(th[0]), "speed_ratio": float(c.lift_speed_ratio)})]


# ---- load_cell_saturation -------------------------------------------------------------------------------------


def _saturation_terms(ctx: ModelContext) -> list[Term]:
    terms: list[Term] = []
    top_force = float(np.nanmax(ctx.real_force_n)) if ctx.n else 1.0

    def clip(th: np.ndarray, c: ModelContext, st: State) -> None:
        assert st.force_n is not None
        st.force_n = np.minimum(st.force_n, th[0])

    def soft(th: np.ndarray, c: ModelContext, st: State) -> None:
        assert st.force_n is not None
        limit, sharp = th
        f = np.maximum(st.force_n, 0.0)
        st.force_n = np.where(st.force_n > 0, f / (1.0 + (f / limit) ** sharp) ** (1.0 / sharp), st.force_n)

    est = ctx.estimates.get("saturation_n")
    if est is not None and np.isfinite(est[0]):
        level = float(est[0])

        def measured_clip(th: np.ndarray, c: ModelContext, st: State) -> None:
            assert st.force_n is not None
            st.force_n = np.minimum(st.force_n, level)

        terms.append(measured("load_cell_saturation", "measured_clip", "sensor", measured_clip,
                              lambda th, c: {"limit_n": level}, "limit = the level of the flat-topped lifts"))
    lim = ("limit_n", 0.1, max(5.0 * top_force, 1.0), (0.9 * top_force, 1.05 * top_force))
    terms.append(parametric("load_cell_saturation", "clip", "sensor", (lim,), clip))
    terms.append(parametric("load_cell_saturation", "soft", "sensor", (lim, ("sharpness", 3.0, 12.0, (4.0, 8.0))),
                            soft))
    return terms


# ---- vacuum_overshoot -----------------------------------------------------------------------------------------


def _overshoot_terms(ctx: ModelContext) -> list[Term]:
    def over(c: ModelContext) -> np.ndarray:
        return np.clip(np.nan_to_num(c.measured["overshoot_kpa"]), 0.0, None) * c.gripping

    def gain(th: np.ndarray, c: ModelContext, st: State) -> None:
        st.factor = st.factor * np.maximum(1.0 + th[0] * over(c), 0.0)

    def packing(th: np.ndarray, c: ModelContext, st: State) -> None:
        assert st.grip_n is not None
        f0 = c.curve.no_grip_n
        denser = c.curve.force_n(st.p_kpa + th[0] * over(c)) - f0
        safe = np.where(np.abs(st.grip_n) > 1e-9, st.grip_n, 1.0)
        st.factor = st.factor * np.where(np.abs(st.grip_n) > 1e-9, denser / safe, 1.0)

    return [
        parametric("vacuum_overshoot", "gain", "factor", (("gain_per_kpa", -0.05, 0.3, (0.01, 0.05)),), gain),
        parametric("vacuum_overshoot", "packing_vacuum", "factor", (("vacuum_share", 0.0, 3.0, (0.5, 1.0)),),
                   packing),
    ]


# ---- wear -----------------------------------------------------------------------------------------------------


def _wear_terms(ctx: ModelContext) -> list[Term]:
    total = max(float(np.max(ctx.grips_before)) if ctx.n else 1.0, 1.0)

    def linear(th: np.ndarray, c: ModelContext, st: State) -> None:
        st.factor = st.factor * np.maximum(1.0 - th[0] * c.grips_before, 0.0)

    def expo(th: np.ndarray, c: ModelContext, st: State) -> None:
        st.factor = st.factor * np.exp(-c.grips_before / th[0])

    def lin_phys(th: np.ndarray, c: ModelContext) -> dict[str, float]:
        return {"loss_per_grip": float(th[0]), "loss_at_end": float(min(th[0] * total, 1.0))}

    def exp_phys(th: np.ndarray, c: ModelContext) -> dict[str, float]:
        return {"decay_grips": float(th[0]), "loss_at_end": float(1.0 - np.exp(-total / th[0]))}

    curve = MonotoneCurve(order_knots(ctx.grips_before), "falling")

    def apply(th: np.ndarray, c: ModelContext, st: State, cv: MonotoneCurve) -> None:
        st.factor = st.factor * cv(th, c.grips_before)

    def physical(th: np.ndarray, c: ModelContext, cv: MonotoneCurve) -> dict[str, float]:
        return {"loss_at_end": float(1.0 - cv(th, np.array([total]))[0])}

    return [
        parametric("wear", "linear", "factor", (("loss_per_grip", 0.0, 0.05, (0.001, 0.005)),), linear, lin_phys),
        parametric("wear", "exponential", "factor", (("decay_grips", 2.0, 1e5, (30.0, 300.0)),), expo, exp_phys),
        flexible("wear", "monotone", "factor", curve, SMOOTH_LAM, apply, physical),
    ]


# ---- reference shapes (not effects: they describe a discrepancy and test a family's signature) ----------------


def _gain_terms(ctx: ModelContext) -> list[Term]:
    return [parametric("uniform_gain", "gain", "factor", (("gain", 0.0, 5.0, (0.7, 1.3)),),
                       lambda th, c, st: setattr(st, "factor", st.factor * th[0]))]


def _additive_terms(ctx: ModelContext) -> list[Term]:
    return [parametric("additive_force", "constant", "add", (("force_n", -50.0, 50.0, (-0.5, 0.5)),),
                       lambda th, c, st: setattr(st, "add_n", st.add_n + th[0] * c.gripping))]


CANDIDATES: tuple[Family, ...] = (
    Family(
        "membrane_stretch",
        "the latex membrane is stretched more at higher vacuum and its friction on the object drops, so the holding "
        "force falls below the simulation's rise above an onset vacuum",
        "real/sim grip ratio 1 up to an onset vacuum, then falling with vacuum (any monotone shape); traces unchanged",
        (Param("onset_kpa", "kPa", "vacuum above which the grip falls (5 % lost)"),
         Param("loss_at_top", "1", "fraction of the grip lost at the highest setpoint"),
         Param("decay_kpa", "kPa", "e-folding vacuum of the friction loss (exponential form)")),
        _stretch_terms,
    ),
    Family(
        "seal_suction",
        "an airtight seal between membrane and object adds a suction force = vacuum × sealed area that the "
        "simulation's frictional contact lacks",
        "extra force growing with vacuum, from zero or above an onset where the seal closes (sealed area "
        "non-decreasing with vacuum); traces unchanged",
        (Param("sealed_area_mm2", "mm^2", "effective sealed area at the highest setpoint"),
         Param("onset_kpa", "kPa", "vacuum at which the seal forms")),
        _suction_terms,
    ),
    Family(
        "pressure_leak",
        "the bag leaks during the lift, so the vacuum (and the jamming stress) at the moment of the peak is lower "
        "than the setpoint",
        "pressure decays during phase 6 above the pump's equilibrium with the leak; force deficit there",
        (Param("leak_rate_per_s", "1/s", "extra vacuum decay rate in the lift (phase-6 decay minus pump-down rate)"),
         Param("loss_at_top_kpa", "kPa", "vacuum lost at the peak at the highest setpoint"),
         Param("equilibrium_kpa", "kPa", "vacuum the pump holds against the leak (summary form)")),
        _leak_terms,
        evidence=("pressure_drop_kpa",),
        evidence_required=True,
        evidence_sign=1.0,
        measured_when_seen=True,
    ),
    Family(
        "pressure_offset",
        "the vacuum gauge reads wrong by an offset, so the true vacuum is setpoint minus offset and the whole force "
        "curve is shifted along the vacuum axis (0 kPa cycles vent, whatever the gauge reads)",
        "force curve shifted in vacuum; vented (phase 2) reading offset when the gauge is not zeroed at vent",
        (Param("offset_kpa", "kPa", "gauge reading minus true vacuum"),),
        _offset_terms,
        evidence=("vented_pressure_kpa",),
        measured_when_seen=True,
    ),
    Family(
        "frame_compliance",
        "the frame and load cell deflect under load in series with the jammed bag, so the grip looks softer: the "
        "force rises more slowly with lift displacement and the bag lets go after more travel",
        "lower force-vs-lift-displacement slope in phase 6 than simulated; peak force unchanged",
        (Param("frame_stiffness_n_per_mm", "N/mm", "stiffness of frame + load cell"),),
        _compliance_terms,
        evidence=("grip_stiffness_n_per_mm", "chord_stiffness_n_per_mm"),
        evidence_required=True,
        evidence_sign=-1.0,
        needs=("real_traces", "sim_traces"),
        observable="grip_stiffness_n_per_mm",
    ),
    Family(
        "jamming_threshold",
        "below a threshold vacuum the grains do not jam, so there is almost no holding force (at most a small "
        "residual friction) until the threshold is passed",
        "force near the no-grip level (plus a residual) at low vacuum, following the simulation above a threshold "
        "(any monotone rise)",
        (Param("threshold_kpa", "kPa", "vacuum at which half the grip forms"),
         Param("width_kpa", "kPa", "vacuum span of the jamming transition (10 % to 90 %)"),
         Param("residual_n", "N", "residual friction force below the threshold")),
        _threshold_terms,
    ),
    Family(
        "packing_history",
        "the packing of the grains remembers earlier cycles' vacuum despite the conditioning pulses: a cycle after a "
        "higher (lower) vacuum holds more (less)",
        "cycles after a setpoint change deviate with the vacuum step (previous cycle, a decaying memory of several, "
        "or only the first after a change); repeats agree",
        (Param("gain_per_kpa", "1/kPa", "relative force change per kPa of earlier vacuum above this one"),
         Param("memory_decay", "1", "weight of each earlier cycle relative to the next (memory form)"),
         Param("step_fraction", "1", "relative change of the first cycle after a change (step form)")),
        _history_terms,
        requires_signal=("peak_force_history", "peak_force_serial"),
    ),
    Family(
        "load_cell_drift",
        "the load cell drifts after its tare, adding a force proportional to the time since tare to every reading, "
        "the peak included",
        "sloping force before contact and a non-zero force after release; every cycle biased alike",
        (Param("drift_n_per_s", "N/s", "zero drift rate after tare"),
         Param("bias_n", "N", "force bias at the peak (summary form)")),
        _drift_terms,
        evidence=("pre_force_slope_n_per_s", "post_release_force_n"),
        evidence_required=True,
        measured_when_seen=True,
        mechanical=False,
    ),
    Family(
        "rate_dependence",
        "the holding force depends on the lift speed (rate-dependent friction, membrane viscoelasticity), and the "
        "recording lifts at a different speed than the simulation",
        "force scales with (real lift speed / sim lift speed) to a power; lift speeds differ",
        (Param("exponent", "1", "exponent of force vs lift speed (viscous: > 0)"),
         Param("speed_ratio", "1", "real / simulated lift speed")),
        _rate_terms,
        needs=("speed_ratio",),
    ),
    Family(
        "load_cell_saturation",
        "the load cell or its amplifier saturates: forces above its limit read as the limit (or are compressed "
        "towards it), so the largest holding forces pile up at one level",
        "flat-topped lift traces; peaks at the high setpoints capped at one level with little scatter",
        (Param("limit_n", "N", "force at which the reading saturates"),
         Param("sharpness", "1", "how abruptly the reading approaches the limit (soft form)")),
        _saturation_terms,
        evidence=("saturated_peaks", "peak_plateau_fraction"),
        evidence_required=True,
        evidence_sign=1.0,
        mechanical=False,
    ),
    Family(
        "vacuum_overshoot",
        "while jamming, the pump overshoots the setpoint before the regulator settles; the grains jam denser at the "
        "overshoot, so the grip is stronger than at the setpoint alone",
        "phase-5 vacuum peak above the regulated hold; force excess growing with each cycle's overshoot",
        (Param("gain_per_kpa", "1/kPa", "relative grip gain per kPa of overshoot"),
         Param("vacuum_share", "1", "share of the overshoot that acts as extra vacuum (packing form)")),
        _overshoot_terms,
        evidence=("overshoot_kpa",),
        evidence_required=True,
        evidence_sign=1.0,
        needs=("real_traces", "measured:overshoot_kpa"),
    ),
    Family(
        "wear",
        "the membrane or the grains wear with use, so the holding force falls with the number of grips made so far, "
        "at every vacuum",
        "force falling with the cumulative number of grips (run order), across setpoints",
        (Param("loss_at_end", "1", "fraction of the grip lost by the last cycle"),
         Param("loss_per_grip", "1", "fraction lost per grip (linear form)"),
         Param("decay_grips", "grips", "e-folding number of grips (exponential form)")),
        _wear_terms,
        requires_signal=("peak_force_run_order",),
    ),
)

REFERENCES: tuple[Family, ...] = (
    Family("uniform_gain", "every grip scaled by one factor (e.g. a friction coefficient that differs)",
           "real/sim grip ratio constant over vacuum", (Param("gain", "1", "grip ratio"),), _gain_terms,
           vocabulary=False),
    Family("additive_force", "one force added to every grip", "constant force difference at every gripping setpoint",
           (Param("force_n", "N", "added force"),), _additive_terms, vocabulary=False),
)

CANDIDATE_NAMES: tuple[str, ...] = tuple(c.name for c in CANDIDATES)


def candidate(name: str) -> Family:
    """Look a candidate (or a reference shape) up by name."""
    for c in (*CANDIDATES, *REFERENCES):
        if c.name == name:
            return c
    raise KeyError(f"unknown candidate effect {name!r}; known: {', '.join(CANDIDATE_NAMES)}")


def true_vacuum_kpa(setpoint_kpa: np.ndarray, offset_kpa: float) -> np.ndarray:
    """True vacuum when the regulator holds the reading (true + offset) at the setpoint; a 0 kPa setpoint
    vents the bag instead of regulating, so its true vacuum is 0 whatever the gauge reads."""
    return np.where(setpoint_kpa > VENTED_KPA, np.maximum(setpoint_kpa - offset_kpa, 0.0), 0.0)
