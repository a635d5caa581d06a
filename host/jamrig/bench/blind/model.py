"""Names and result types of a blind reconcile case: the effect vocabulary, TrueEffect and BlindCase."""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

VOCABULARY: tuple[str, ...] = (
    "membrane_stretch",
    "seal_suction",
    "pressure_leak",
    "pressure_offset",
    "frame_compliance",
    "jamming_threshold",
    "packing_history",
    "load_cell_drift",
    "rate_dependence",
    "load_cell_saturation",
    "vacuum_overshoot",
    "wear",
)
OOV_KINDS: tuple[str, ...] = (
    "oov:mid_band",
    "oov:intermittent_slip",
    "oov:thermal_cycling",
    "oov:two_bags",
)
CASE_KINDS: tuple[str, ...] = ("none", "single", "pair", "oov")
KIND_SHARES: tuple[float, ...] = (0.20, 0.45, 0.20, 0.15)

TRACE_COLUMNS: tuple[str, ...] = ("setpoint_kpa", "repeat", "t_s", "position_mm", "pressure_kpa", "force_n", "phase")
SUMMARY_COLUMNS: tuple[str, ...] = ("setpoint_kpa", "repeat", "peak_force_n")
TRUTH_COLUMNS: tuple[str, ...] = (
    "setpoint_kpa",
    "repeat",
    "run_index",
    "true_vacuum_kpa",
    "force_without_n",
    "force_with_n",
    "sigma_n",
)


@dataclass(frozen=True)
class TrueEffect:
    """One effect put into the real recording, with the signal strength it achieved."""

    name: str
    form: str
    params: dict[str, float]
    delta_chi2_force: float
    delta_chi2_trace: float
    target_delta_chi2: float = float("nan")  # the strength it was scaled to
    clipped: bool = False  # target not reached: plausible range exhausted, a step jumped over it, or unseen here
    # beside the case's other effects: the delta-chi2 (force, plus trace where seen) that this effect adds to the
    # recording with the others already in (nan alone); what the data hold to tell it is there at all
    added_delta_chi2: float = float("nan")


@dataclass
class BlindCase:
    """A (simulation campaign, real campaign) pair and the truth about what the real one contains."""

    index: int
    seed: int
    kind: str
    effects: list[TrueEffect]
    sim_traces: pd.DataFrame | None
    sim_summary: pd.DataFrame
    real_traces: pd.DataFrame | None
    real_summary: pd.DataFrame
    shape: dict[str, object]
    real_truth: pd.DataFrame

    @property
    def strength(self) -> float:
        """Sum of the effects' force and trace delta-chi2 (0 for a case without effects)."""
        return float(sum(e.delta_chi2_force + e.delta_chi2_trace for e in self.effects))
