"""Per-cycle inputs of the effect models (ModelContext) and the state a composite model passes through its terms."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from jamrig_analysis.reconcile.align import VENTED_KPA, SimCurve
from jamrig_analysis.reconcile.shapes import Knots

# per-cycle arrays of a ModelContext (subset() slices every one of them)
CYCLE_ARRAYS: tuple[str, ...] = (
    "pressure_kpa",
    "repeat",
    "run_index",
    "grips_before",
    "prev_pressure_kpa",
    "changed",
    "t_lift_peak_s",
    "t_since_tare_s",
    "real_force_n",
)


@dataclass
class ModelContext:
    """Everything a candidate model may use, per recording cycle (arrays aligned with Aligned.cycles).

    measured: per-cycle quantities read off the recording's traces (vacuum_loss_kpa, overshoot_kpa,
    pre_force_slope_n_per_s, ...; NaN where a cycle has none). estimates: campaign-level values measured on
    the traces, (value, standard error), e.g. offset_kpa from the vented reading. memory_lag: for each cycle,
    the run-order distance to each earlier gripping cycle (inf where none), for decaying packing memory.
    """

    curve: SimCurve
    pressure_kpa: np.ndarray
    repeat: np.ndarray
    run_index: np.ndarray
    grips_before: np.ndarray
    prev_pressure_kpa: np.ndarray
    changed: np.ndarray
    t_lift_peak_s: np.ndarray
    t_since_tare_s: np.ndarray
    real_force_n: np.ndarray
    vacuum_knots: Knots
    lift_speed_ratio: float = float("nan")
    lift_speed_z: float = 0.0
    has_real_traces: bool = False
    has_sim_traces: bool = False
    measured: dict[str, np.ndarray] = field(default_factory=dict)
    estimates: dict[str, tuple[float, float]] = field(default_factory=dict)
    memory_lag: np.ndarray | None = None
    memory_vacuum_kpa: np.ndarray | None = None
    _weights: dict[int, np.ndarray] = field(default_factory=dict, repr=False)
    _held_out_gp: dict[tuple[bytes, bytes], np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def n(self) -> int:
        """Number of cycles."""
        return int(self.pressure_kpa.size)

    @property
    def gripping(self) -> np.ndarray:
        """Cycles that applied vacuum (a vented cycle forms no grip)."""
        return self.pressure_kpa > VENTED_KPA

    def knot_weights(self, knots: Knots, x: np.ndarray) -> np.ndarray:
        """Interpolation weights of knots at x, cached per knot set for the setpoints themselves."""
        if x is self.pressure_kpa:
            key = id(knots)
            w = self._weights.get(key)
            if w is None:
                w = knots.weights(x)
                self._weights[key] = w
            return w
        return knots.weights(x)

    def subset(self, mask: np.ndarray) -> ModelContext:
        """Context restricted to the selected cycles (cross-validation); campaign-level values are kept."""
        pick = {k: getattr(self, k)[mask] for k in CYCLE_ARRAYS}
        lag = None if self.memory_lag is None else self.memory_lag[mask]
        return dataclasses.replace(
            self,
            **pick,
            measured={k: v[mask] for k, v in self.measured.items()},
            memory_lag=lag,
            _weights={},
            _held_out_gp={},
        )


@dataclass
class State:
    """What a composite model computes, stage by stage: true vacuum, grip factor, added force, reading."""

    p_kpa: np.ndarray
    factor: np.ndarray
    add_n: np.ndarray
    grip_n: np.ndarray | None = None
    force_n: np.ndarray | None = None

    @classmethod
    def start(cls, ctx: ModelContext) -> State:
        """The simulation as is: vacuum = setpoint, no factor, nothing added."""
        return cls(p_kpa=ctx.pressure_kpa.astype(np.float64).copy(), factor=np.ones(ctx.n), add_n=np.zeros(ctx.n))
