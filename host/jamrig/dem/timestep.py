"""Rayleigh and Hertz times of a bead and the 15 % rule the DEM time step must meet (refused with numbers)."""

from __future__ import annotations

import math
from dataclasses import dataclass

STABLE_FRACTION = 0.15  # the paper: time step below 15 % of the Rayleigh and of the Hertz time


class UnstableTimestepError(ValueError):
    """The time step is too large for the beads' stiffness; the message gives every number."""


def rayleigh_time_s(radius_m: float, density_kg_m3: float, youngs_modulus_pa: float, poisson: float) -> float:
    """Rayleigh wave time T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766), G = E / (2 (1 + nu))."""
    shear_pa = youngs_modulus_pa / (2.0 * (1.0 + poisson))
    return math.pi * radius_m * math.sqrt(density_kg_m3 / shear_pa) / (0.1631 * poisson + 0.8766)


def hertz_time_s(radius_m: float, density_kg_m3: float, youngs_modulus_pa: float, poisson: float,
                 impact_speed_m_s: float) -> float:
    """Hertz contact duration of two equal beads at the given relative speed.

    t_H = 2.87 (m*^2 / (R* E*^2 v))^(1/5) with m* = m/2, R* = R/2, E* = E / (2 (1 - nu^2)).
    """
    mass_kg = density_kg_m3 * 4.0 / 3.0 * math.pi * radius_m**3
    m_eff, r_eff = mass_kg / 2.0, radius_m / 2.0
    e_eff = youngs_modulus_pa / (2.0 * (1.0 - poisson**2))
    return 2.87 * (m_eff**2 / (r_eff * e_eff**2 * impact_speed_m_s)) ** 0.2


@dataclass(frozen=True)
class TimestepCheck:
    """The time step against both times; `ok` when below STABLE_FRACTION of the smaller one."""

    timestep_s: float
    rayleigh_s: float
    hertz_s: float
    impact_speed_m_s: float

    @property
    def rayleigh_fraction(self) -> float:
        return self.timestep_s / self.rayleigh_s

    @property
    def hertz_fraction(self) -> float:
        return self.timestep_s / self.hertz_s

    @property
    def limit_s(self) -> float:
        return STABLE_FRACTION * min(self.rayleigh_s, self.hertz_s)

    @property
    def ok(self) -> bool:
        return self.timestep_s <= self.limit_s

    def describe(self) -> str:
        return (f"time step {self.timestep_s:.3g} s = {100 * self.rayleigh_fraction:.1f} % of the Rayleigh time "
                f"{self.rayleigh_s:.4g} s and {100 * self.hertz_fraction:.1f} % of the Hertz time {self.hertz_s:.4g} s "
                f"(at {self.impact_speed_m_s:.3g} m/s); the limit is {100 * STABLE_FRACTION:.0f} % of the smaller, "
                f"{self.limit_s:.3g} s")


def check_timestep(timestep_s: float, radius_m: float, density_kg_m3: float, youngs_modulus_pa: float,
                   poisson: float, impact_speed_m_s: float) -> TimestepCheck:
    """Checks the 15 % rule; raises UnstableTimestepError with the numbers when the step is too large."""
    if not timestep_s > 0.0:
        raise UnstableTimestepError(f"time step {timestep_s!r} s: must be positive")
    check = TimestepCheck(
        timestep_s=timestep_s,
        rayleigh_s=rayleigh_time_s(radius_m, density_kg_m3, youngs_modulus_pa, poisson),
        hertz_s=hertz_time_s(radius_m, density_kg_m3, youngs_modulus_pa, poisson, impact_speed_m_s),
        impact_speed_m_s=impact_speed_m_s,
    )
    if not check.ok:
        raise UnstableTimestepError(
            f"unstable DEM time step refused: {check.describe()}; beads of radius {radius_m:g} m, "
            f"E = {youngs_modulus_pa:.3g} Pa, rho = {density_kg_m3:g} kg/m³, nu = {poisson:g}. "
            f"Use a time step of at most {check.limit_s:.3g} s (or softer beads).")
    return check
