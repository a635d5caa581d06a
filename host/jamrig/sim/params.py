"""RigParams: the physical description of a simulated rig (grains, bag, cube, actuators, sensors)."""

from __future__ import annotations

import math
from dataclasses import dataclass


def friction_from_roughness(roughness_rms_um: float) -> float:
    """Static friction from flattened-surface RMS roughness (the paper's eq. 1): 2.012*RMS - 0.0026."""
    return 2.012 * roughness_rms_um - 0.0026


@dataclass(frozen=True)
class RigParams:
    """One rig: the campaign's [rig] fields first (same names), then physics with documented defaults.

    Defaults describe the paper's rig with 2.5 mm polished glass beads. Forces come out at a few N
    (polished) to ~14 N (matte) near 40 kPa and rise linearly with vacuum unless an effect says
    otherwise; see EFFECTS.md for the force law.
    """

    # --- the campaign's [rig] table -------------------------------------------------------------
    grain_type: str = "polished"
    grain_diameter_mm: float = 2.5
    roughness_rms_um: float | None = 0.060
    friction: float | None = None  # None: from roughness via friction_from_roughness
    grain_mass_kg: float = 0.310
    bag_radius_mm: float = 25.0
    cube_edge_mm: float = 20.0
    contact_depth_mm: float = 30.0  # travel down from home where the bag first touches the cube

    # --- motion and limit switch -----------------------------------------------------------------
    steps_per_mm: float = 400.0  # the lead screw's true steps per mm (the device config may differ)
    start_position_mm: float = 10.0  # where the carriage is at power-up (below the switch)
    limit_hysteresis_mm: float = 0.2  # switch closes at 0, reopens beyond this travel down
    hard_stop_mm: float = -5.0  # mechanical end stop above the switch

    # --- vacuum ---------------------------------------------------------------------------------
    pump_ultimate_kpa: float = 95.0  # vacuum the pump pulls towards through the open valve
    pump_tau_s: float = 1.0  # bag + line time constant with the pump connected
    vent_tau_s: float = 0.5  # time constant of the vent valve towards ambient
    bag_leak_tau_s: float = 600.0  # the healthy bag's own slow leak
    gauge_noise_kpa: float = 0.08  # vacuum sensor noise (1 sigma)

    # --- bag on cube and holding force -----------------------------------------------------------
    bag_stiffness_n_per_mm: float = 1.5  # soft (unjammed) bag pressed onto the cube
    grip_stiffness_n_per_mm: float = 4.0  # jammed bag pulled by the lift (before release)
    base_wrap_mm: float = 4.0  # how far the soft bag flows down the cube's sides on touching
    wrap_per_indent: float = 0.5  # extra side wrap per mm pressed below the contact depth
    friction_gain: float = 0.40  # fraction of membrane normal force turned into friction
    interlock_coeff: float = 0.05  # geometric interlocking, per unit normal force
    jam_onset_kpa: float = 1.0  # vacuum above which the bag's shape freezes (grip forms)
    release_tau_s: float = 0.015  # how fast the force falls to zero after the grip lets go
    scatter_rel: float = 0.20  # repeat-to-repeat scatter of the holding force (lognormal sigma)

    # --- load cell (HX711) -------------------------------------------------------------------------
    load_cell_counts_per_n: float = 20000.0  # true sensitivity; a pull increases the counts
    load_zero_n: float = 0.6  # cube + fixture weight seen before the tare
    load_noise_n_at_10hz: float = 0.004  # HX711 noise (1 sigma) at 10 Hz; x sqrt(8) at 80 Hz

    def __post_init__(self) -> None:
        if self.friction is None and self.roughness_rms_um is None:
            raise ValueError("RigParams: give roughness_rms_um or friction (both are None)")
        for name in ("grain_diameter_mm", "bag_radius_mm", "cube_edge_mm", "pump_tau_s", "vent_tau_s",
                     "bag_leak_tau_s", "grip_stiffness_n_per_mm", "bag_stiffness_n_per_mm", "steps_per_mm"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RigParams: {name} must be > 0 (got {getattr(self, name)!r})")
        if self.contact_depth_mm < 0:
            raise ValueError(f"RigParams: contact_depth_mm must be >= 0 (got {self.contact_depth_mm!r})")
        if self.mu_s < 0:
            raise ValueError(f"RigParams: friction from roughness is negative ({self.mu_s:.4f})")

    @property
    def mu_s(self) -> float:
        """Static friction of the grains: `friction` when given, else from the roughness (paper eq. 1)."""
        if self.friction is not None:
            return float(self.friction)
        assert self.roughness_rms_um is not None
        return friction_from_roughness(self.roughness_rms_um)

    @property
    def max_contact_area_mm2(self) -> float:
        """The bag cannot touch more than its own footprint."""
        return math.pi * self.bag_radius_mm**2

    def load_noise_n(self, hx711_rate_hz: float) -> float:
        """HX711 noise (1 sigma) at its conversion rate: white noise grows with sqrt(rate)."""
        return self.load_noise_n_at_10hz * math.sqrt(max(hx711_rate_hz, 1.0) / 10.0)


POLISHED_2_5MM = RigParams()
MATTE_2_5MM = RigParams(grain_type="matte", roughness_rms_um=0.458)
