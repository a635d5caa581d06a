"""Physical components that effects switch on (gauge error, frame spring, leak, clipping) and their sum, Modifiers."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

VacuumFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class GaugeError:
    """Gauge reading minus true vacuum (kPa); the regulator regulates the reading."""

    form: str  # "constant" | "gain" | "onset"
    offset_kpa: float = 0.0
    gain: float = 0.0
    onset_kpa: float = 0.0

    def error_kpa(self, vacuum_kpa: np.ndarray) -> np.ndarray:
        p = np.asarray(vacuum_kpa, dtype=float)
        if self.form == "constant":
            return np.full_like(p, self.offset_kpa)
        if self.form == "gain":
            return self.gain * p
        return self.gain * np.maximum(p - self.onset_kpa, 0.0)

    def true_vacuum_kpa(self, reading_kpa: np.ndarray) -> np.ndarray:
        """True vacuum at which the gauge reads `reading_kpa` (never below 0: the pump cannot pressurise)."""
        r = np.asarray(reading_kpa, dtype=float)
        if self.form == "constant":
            return np.maximum(r - self.offset_kpa, 0.0)
        if self.form == "gain":
            return r / (1.0 + self.gain)
        above = r > self.onset_kpa
        return np.where(above, self.onset_kpa + (r - self.onset_kpa) / (1.0 + self.gain), r)

    @property
    def vented_reading_kpa(self) -> float:
        return float(self.error_kpa(np.zeros(1))[0])


@dataclass(frozen=True)
class Compliance:
    """Frame / load-cell mount spring in series with the bag: deflection (mm) under a force (N)."""

    form: str  # "linear" | "progressive"
    compliance_mm_n: float  # at zero load
    stiffen_n: float = 1.0  # progressive: the stiffness doubles every stiffen_n of load

    def deflection_mm(self, force_n: np.ndarray) -> np.ndarray:
        f = np.asarray(force_n, dtype=float)
        if self.form == "linear":
            return self.compliance_mm_n * f
        return np.sign(f) * self.compliance_mm_n * self.stiffen_n * np.log1p(np.abs(f) / self.stiffen_n)

    def slope_mm_n(self, force_n: np.ndarray) -> np.ndarray:
        f = np.asarray(force_n, dtype=float)
        if self.form == "linear":
            return np.full_like(f, self.compliance_mm_n)
        return self.compliance_mm_n / (1.0 + np.abs(f) / self.stiffen_n)


@dataclass(frozen=True)
class Leak:
    """Leak of the bag while it is pulled in the lift: rate (1/s) constant, per mm lifted or per N of pull."""

    form: str  # "constant" | "displacement" | "tension"
    rate: float

    def rate_per_s(self, lift_mm: np.ndarray, force_n: np.ndarray) -> np.ndarray:
        if self.form == "constant":
            return np.full_like(np.asarray(lift_mm, dtype=float), self.rate)
        if self.form == "displacement":
            return self.rate * np.maximum(lift_mm, 0.0)
        return self.rate * np.maximum(force_n, 0.0)


@dataclass(frozen=True)
class Saturation:
    """Load cell / ADC range: hard clip at the limit, or a soft knee approaching it."""

    form: str  # "hard" | "soft"
    limit_n: float
    knee_fraction: float = 1.0

    def compress(self, force_n: np.ndarray) -> np.ndarray:
        """Soft compression of the signal before the ADC noise (identity for the hard form)."""
        f = np.asarray(force_n, dtype=float)
        if self.form == "hard":
            return f
        knee = self.knee_fraction * self.limit_n
        span = self.limit_n - knee
        a = np.abs(f)
        out = np.where(a > knee, knee + span * np.tanh((a - knee) / span), a)
        return np.sign(f) * out

    def reading(self, force_n: np.ndarray) -> np.ndarray:
        """What the load cell reports for a (noisy) force."""
        if self.form == "hard":
            return np.clip(force_n, -self.limit_n, self.limit_n)
        return np.asarray(force_n, dtype=float)

    def noise_free(self, force_n: np.ndarray) -> np.ndarray:
        return self.reading(self.compress(force_n))


@dataclass
class Modifiers:
    """The sum of the effects acting on one campaign (identity when empty)."""

    gauge: GaugeError | None = None
    compliance: Compliance | None = None
    leak: Leak | None = None
    saturation: Saturation | None = None
    vacuum_factors: list[VacuumFn] = field(default_factory=list)  # multiply the grains' grip at a true vacuum
    additive: list[VacuumFn] = field(default_factory=list)  # extra pull (N) at a true vacuum
    cycle_factor: np.ndarray | None = None  # multiplies the grains' grip per cycle
    overshoot_kpa: np.ndarray | None = None
    densify: float = 0.0  # fraction of the overshoot the grains keep as extra vacuum
    drift_n_s: np.ndarray | None = None

    def multiply_cycles(self, factor: np.ndarray) -> None:
        f = np.asarray(factor, dtype=float)
        self.cycle_factor = f.copy() if self.cycle_factor is None else self.cycle_factor * f
