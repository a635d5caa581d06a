"""Switchable hidden physics of the plant: one small dataclass per effect, all off (None) by default."""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass(frozen=True)
class MembraneStretch:
    """Stretched latex grips less: grain friction x exp(-(p - onset)/decay) above the onset vacuum."""

    onset_kpa: float = 40.0
    decay_kpa: float = 8.0


@dataclass(frozen=True)
class SealSuction:
    """Airtight seal around the cube: extra force = vacuum x sealed area."""

    sealed_area_mm2: float = 100.0


@dataclass(frozen=True)
class PressureLeak:
    """The stretched bag leaks while the lift pulls on it: extra vent rate (1/s) while gripped and lifted."""

    leak_rate_per_s: float = 0.5


@dataclass(frozen=True)
class PressureOffset:
    """The gauge reads the true vacuum plus an offset (the regulator regulates the reading)."""

    offset_kpa: float = 3.0


@dataclass(frozen=True)
class FrameCompliance:
    """The frame deflects F/k: the stepper's displacement includes it, so the apparent grip is softer."""

    frame_stiffness_n_per_mm: float = 5.0


@dataclass(frozen=True)
class JammingThreshold:
    """The grains do not jam below a threshold vacuum: grain grip x logistic((p - threshold)/width)."""

    threshold_kpa: float = 20.0
    width_kpa: float = 1.0


@dataclass(frozen=True)
class PackingHistory:
    """The previous cycle's vacuum leaves a denser/looser packing: force x (1 + gain*(p_prev - p))."""

    gain_per_kpa: float = 0.01


@dataclass(frozen=True)
class LoadCellDrift:
    """The load-cell zero drifts linearly in time, so the tared force drifts after each tare."""

    drift_n_per_s: float = 0.005


@dataclass(frozen=True)
class RateDependence:
    """Viscous grain contacts: force x (lift speed / reference speed) ** exponent."""

    reference_speed_mm_s: float = 1.0
    exponent: float = 0.15


@dataclass(frozen=True)
class MembraneFatigue:
    """Out-of-list effect: the latex ages with use, force x exp(-(grips so far)/decay_cycles)."""

    decay_cycles: float = 60.0


@dataclass(frozen=True)
class Effects:
    """Which hidden effects the plant has; None means off."""

    membrane_stretch: MembraneStretch | None = None
    seal_suction: SealSuction | None = None
    pressure_leak: PressureLeak | None = None
    pressure_offset: PressureOffset | None = None
    frame_compliance: FrameCompliance | None = None
    jamming_threshold: JammingThreshold | None = None
    packing_history: PackingHistory | None = None
    load_cell_drift: LoadCellDrift | None = None
    rate_dependence: RateDependence | None = None
    membrane_fatigue: MembraneFatigue | None = None

    def active(self) -> dict[str, object]:
        """The effects that are on, by name."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}


EFFECT_TYPES: dict[str, type] = {
    "membrane_stretch": MembraneStretch,
    "seal_suction": SealSuction,
    "pressure_leak": PressureLeak,
    "pressure_offset": PressureOffset,
    "frame_compliance": FrameCompliance,
    "jamming_threshold": JammingThreshold,
    "packing_history": PackingHistory,
    "load_cell_drift": LoadCellDrift,
    "rate_dependence": RateDependence,
    "membrane_fatigue": MembraneFatigue,
}
