"""Candidate physical effects: each a bounded, physically-parameterised correction of the simulation."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.special import expit

from jamrig_analysis.reconcile.align import SimCurve

VENTED_KPA = 0.5
PA_PER_KPA = 1.0e3
M2_PER_MM2 = 1.0e-6


@dataclass(frozen=True)
class Param:
    """One bounded physical parameter of a candidate."""

    name: str
    unit: str
    lo: float
    hi: float
    starts: tuple[float, ...]
    meaning: str


@dataclass
class ModelContext:
    """Per-cycle inputs a candidate may use (arrays aligned with the recording's cycles)."""

    curve: SimCurve
    pressure_kpa: np.ndarray
    repeat: np.ndarray
    run_index: np.ndarray
    t_lift_peak_s: np.ndarray
    t_since_tare_s: np.ndarray
    lift_speed_ratio: np.ndarray
    real_force_n: np.ndarray
    prev_pressure_kpa: np.ndarray
    sim_compliance_mm_per_n: float
    sim_release_intercept_mm: float
    has_real_traces: bool
    has_sim_traces: bool
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def subset(self, mask: np.ndarray) -> ModelContext:
        """Context restricted to the selected cycles (for cross-validation)."""
        pick = {
            k: getattr(self, k)[mask]
            for k in (
                "pressure_kpa",
                "repeat",
                "run_index",
                "t_lift_peak_s",
                "t_since_tare_s",
                "lift_speed_ratio",
                "real_force_n",
                "prev_pressure_kpa",
            )
        }
        return ModelContext(
            curve=self.curve,
            has_real_traces=self.has_real_traces,
            has_sim_traces=self.has_sim_traces,
            sim_compliance_mm_per_n=self.sim_compliance_mm_per_n,
            sim_release_intercept_mm=self.sim_release_intercept_mm,
            extra={k: v[mask] for k, v in self.extra.items()},
            **pick,
        )


Predict = Callable[[np.ndarray, ModelContext], np.ndarray]


@dataclass(frozen=True)
class Candidate:
    """A named effect: its correction model of the simulated peak force (or of a trace observable)."""

    name: str
    explanation: str
    signature: str
    params: tuple[Param, ...]
    predict: Predict
    observable: str = "peak_force_n"
    needs_real_traces: bool = False
    needs_sim_traces: bool = False
    trace_signals: tuple[str, ...] = ()

    def usable(self, ctx: ModelContext) -> bool:
        """Whether this candidate can be fitted with the detail both sides have."""
        if self.needs_real_traces and not ctx.has_real_traces:
            return False
        if self.needs_sim_traces and not ctx.has_sim_traces:
            return False
        return not (self.name == "rate_dependence" and np.allclose(ctx.lift_speed_ratio, 1.0, atol=0.02))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the parameter vector."""
        return np.array([p.lo for p in self.params]), np.array([p.hi for p in self.params])


def _sim(ctx: ModelContext, p_kpa: np.ndarray | None = None) -> np.ndarray:
    return ctx.curve.force_n(ctx.pressure_kpa if p_kpa is None else p_kpa)


def _scaled_grip(ctx: ModelContext, factor: np.ndarray) -> np.ndarray:
    """Scale the simulated grip (the peak above the no-grip level of an unheld lift) by a factor."""
    floor = ctx.curve.no_grip_n
    return floor + (_sim(ctx) - floor) * factor


def _membrane_stretch(th: np.ndarray, ctx: ModelContext) -> np.ndarray:
    onset_kpa, decay_kpa = th
    return _scaled_grip(ctx, np.exp(-np.maximum(ctx.pressure_kpa - onset_kpa, 0.0) / decay_kpa))


def _seal_suction(th: np.ndarray, ctx: ModelContext) -> np.ndarray:
    (sealed_area_mm2,) = th
    return _sim(ctx) + ctx.pressure_kpa * PA_PER_KPA * sealed_area_mm2 * M2_PER_MM2


def _pressure_leak(th: np.ndarray, ctx: ModelContext) -> np.ndarray:
    """Sim force at the vacuum left at the peak: the setpoint minus the loss measured on the trace (regulated
    hold of phase 5 minus the reading at the peak); a cycle without that measurement decays at the leak rate
    with no pump make-up (an upper bound of its loss)."""
    (leak_rate_per_s,) = th
    unpumped = ctx.pressure_kpa * np.exp(-leak_rate_per_s * ctx.t_lift_peak_s)
    measured = ctx.extra.get("vacuum_loss_kpa")
    if measured is None:
        return _sim(ctx, unpumped)
    ok = np.isfinite(measured)
    return _sim(ctx, np.where(ok, np.maximum(ctx.pressure_kpa - np.where(ok, measured, 0.0), 0.0), unpumped))


def true_vacuum_kpa(setpoint_kpa: np.ndarray, offset_kpa: float) -> np.ndarray:
    """True vacuum when the regulator holds the reading (true + offset) at the setpoint; a 0 kPa setpoint
    vents the bag instead of regulating, so its true vacuum is 0 whatever the gauge reads."""
    return np.where(setpoint_kpa > VENTED_KPA, np.maximum(setpoint_kpa - offset_kpa, 0.0), 0.0)


def _pressure_offset(th: np.ndarray, ctx: ModelContext) -> np.ndarray:
    (offset_kpa,) = th
    return _sim(ctx, true_vacuum_kpa(ctx.pressure_kpa, float(offset_kpa)))


def _frame_compliance(th: np.ndarray, ctx: ModelContext) -> np.ndarray:
    (frame_stiffness_n_per_mm,) = th
    return 1.0 / (ctx.sim_compliance_mm_per_n + 1.0 / frame_stiffness_n_per_mm) + 0.0 * ctx.pressure_kpa


def _jamming_threshold(th: np.ndarray, ctx: ModelContext) -> np.ndarray:
    threshold_kpa, width_kpa = th
    return _scaled_grip(ctx, expit((ctx.pressure_kpa - threshold_kpa) / width_kpa))


def _packing_history(th: np.ndarray, ctx: ModelContext) -> np.ndarray:
    (gain_per_kpa,) = th
    return _sim(ctx) * np.maximum(1.0 + gain_per_kpa * (ctx.prev_pressure_kpa - ctx.pressure_kpa), 0.0)


def _load_cell_drift(th: np.ndarray, ctx: ModelContext) -> np.ndarray:
    (drift_n_per_s,) = th
    return _sim(ctx) + drift_n_per_s * ctx.t_since_tare_s


def _rate_dependence(th: np.ndarray, ctx: ModelContext) -> np.ndarray:
    (exponent,) = th
    return _sim(ctx) * ctx.lift_speed_ratio**exponent


CANDIDATES: tuple[Candidate, ...] = (
    Candidate(
        name="membrane_stretch",
        explanation=(
            "the latex membrane is stretched more at higher vacuum and its friction on the object drops, "
            "so the holding force falls below the simulation's linear rise and collapses at high vacuum"
        ),
        signature="real/sim force ratio 1 up to an onset vacuum, then falling exponentially; traces unchanged",
        params=(
            Param("onset_kpa", "kPa", 0.0, 85.0, (5.0, 25.0, 45.0, 65.0), "vacuum above which friction is lost"),
            Param("decay_kpa", "kPa", 1.0, 500.0, (5.0, 30.0, 150.0), "e-folding vacuum of the friction loss"),
        ),
        predict=_membrane_stretch,
    ),
    Candidate(
        name="seal_suction",
        explanation=(
            "an airtight seal between membrane and object adds a suction force = vacuum × sealed area "
            "that the simulation's frictional contact lacks"
        ),
        signature="extra force growing linearly with vacuum from zero; traces unchanged otherwise",
        params=(Param("sealed_area_mm2", "mm^2", 0.0, 3000.0, (50.0, 400.0), "effective sealed area"),),
        predict=_seal_suction,
    ),
    Candidate(
        name="pressure_leak",
        explanation=(
            "the bag leaks during the lift, so the vacuum (and the jamming stress) at the moment of the peak "
            "is lower than the setpoint"
        ),
        signature="pressure decays during phase 6; force deficit grows with vacuum and with time to the peak",
        params=(
            Param(
                "leak_rate_per_s",
                "1/s",
                0.0,
                5.0,
                (0.02, 0.2, 1.0),
                "extra vacuum decay rate of the bag in the lift (phase-6 decay rate minus the pump-down rate)",
            ),
        ),
        predict=_pressure_leak,
        needs_real_traces=True,
        trace_signals=("pressure_drop_kpa",),
    ),
    Candidate(
        name="pressure_offset",
        explanation=(
            "the vacuum gauge reads high by a constant offset, so the true vacuum is setpoint minus offset "
            "and the whole force curve is shifted along the vacuum axis"
        ),
        signature="force curve shifted in vacuum (constant force offset for a linear sim); vented reading offset",
        params=(Param("offset_kpa", "kPa", -25.0, 25.0, (-5.0, 5.0), "gauge reading minus true vacuum"),),
        predict=_pressure_offset,
        trace_signals=("vented_pressure_kpa",),
    ),
    Candidate(
        name="frame_compliance",
        explanation=(
            "the frame and load cell deflect under load in series with the jammed bag, so the grip looks "
            "softer: the force rises more slowly with lift displacement and the bag lets go after more travel"
        ),
        signature="lower force-vs-lift-displacement slope in phase 6 than simulated; peak force unchanged",
        params=(
            Param("frame_stiffness_n_per_mm", "N/mm", 0.2, 1000.0, (1.0, 5.0, 30.0), "stiffness of frame + load cell"),
        ),
        predict=_frame_compliance,
        observable="grip_stiffness_n_per_mm",
        needs_real_traces=True,
        needs_sim_traces=True,
        trace_signals=("grip_stiffness_n_per_mm",),
    ),
    Candidate(
        name="jamming_threshold",
        explanation=(
            "below a threshold vacuum the grains do not jam, so there is almost no holding force until the "
            "threshold is passed"
        ),
        signature="force near zero at low vacuum, following the simulation above a threshold",
        params=(
            Param("threshold_kpa", "kPa", 0.0, 85.0, (10.0, 25.0, 45.0), "vacuum at which the grains jam"),
            Param("width_kpa", "kPa", 0.2, 20.0, (1.0, 5.0), "logistic width of the jamming transition"),
        ),
        predict=_jamming_threshold,
    ),
    Candidate(
        name="packing_history",
        explanation=(
            "the packing of the grains remembers the previous cycle's vacuum despite the conditioning pulses: "
            "a cycle after a higher (lower) vacuum holds more (less)"
        ),
        signature="cycles after a setpoint change deviate in proportion to the vacuum step; repeats agree",
        params=(
            Param(
                "gain_per_kpa",
                "1/kPa",
                -0.1,
                0.1,
                (-0.01, 0.01),
                "relative force change per kPa of previous-cycle vacuum above this one",
            ),
        ),
        predict=_packing_history,
    ),
    Candidate(
        name="load_cell_drift",
        explanation=(
            "the load cell drifts after its tare, adding a force proportional to the time since tare to every "
            "reading, the peak included"
        ),
        signature="sloping force before contact and a non-zero force after release",
        params=(Param("drift_n_per_s", "N/s", -2.0, 2.0, (-0.01, 0.01), "zero drift rate after tare"),),
        predict=_load_cell_drift,
        needs_real_traces=True,
        trace_signals=("pre_force_slope_n_per_s", "post_release_force_n"),
    ),
    Candidate(
        name="rate_dependence",
        explanation=(
            "the holding force depends on the lift speed (rate-dependent friction / membrane viscoelasticity), "
            "and the recording lifts at a different speed than the simulation"
        ),
        signature="force scales with (real lift speed / sim lift speed) to a power; lift speeds differ",
        params=(Param("exponent", "1", 0.0, 1.0, (0.05, 0.3), "exponent of force vs lift speed (viscous: > 0)"),),
        predict=_rate_dependence,
        needs_real_traces=True,
        needs_sim_traces=True,
        trace_signals=("lift_speed_mm_s",),
    ),
)

CANDIDATE_NAMES: tuple[str, ...] = tuple(c.name for c in CANDIDATES)


def candidate(name: str) -> Candidate:
    """Look a candidate up by name."""
    for c in CANDIDATES:
        if c.name == name:
            return c
    raise KeyError(f"unknown candidate effect {name!r}; known: {', '.join(CANDIDATE_NAMES)}")
