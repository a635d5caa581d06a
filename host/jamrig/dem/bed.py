"""Bead count, mass and container volume: checks them against each other and says which the DEM bed honours."""

from __future__ import annotations

import math
from dataclasses import dataclass

from jamrig.dem.scale import PACKING_FRACTION, PAPER_CONTAINER_EDGE_M

CONSISTENT_TOLERANCE = 0.10  # relative disagreement still called consistent


def bead_volume_m3(radius_m: float) -> float:
    return 4.0 / 3.0 * math.pi * radius_m**3


@dataclass(frozen=True)
class BedPlan:
    """The bed the deck simulates and how it relates to the rig's grain mass and the paper's container."""

    radius_m: float
    density_kg_m3: float
    n_beads: int
    container_edge_m: float
    honours: str  # "container" or "mass"
    rig_mass_kg: float  # the campaign's grain mass
    rig_radius_m: float  # the campaign's grain radius
    beads_from_rig_mass: int  # what the rig's mass is in beads of rig_radius_m
    beads_in_paper_container: int  # how many beads of rig_radius_m fill the paper's 0.04 m cube at PACKING_FRACTION
    consistent: bool  # rig mass and the paper's container agree within CONSISTENT_TOLERANCE

    @property
    def mass_kg(self) -> float:
        return self.n_beads * bead_volume_m3(self.radius_m) * self.density_kg_m3

    @property
    def bed_volume_m3(self) -> float:
        return self.n_beads * bead_volume_m3(self.radius_m) / PACKING_FRACTION

    @property
    def bed_height_m(self) -> float:
        """Expected settled height in the container at PACKING_FRACTION."""
        return self.bed_volume_m3 / self.container_edge_m**2

    def report(self) -> list[str]:
        """Human-readable lines: the inconsistency (if any) and what this bed keeps and drops."""
        d_mm = 2000.0 * self.radius_m
        rig_d_mm = 2000.0 * self.rig_radius_m
        lines = [
            f"rig grain mass {self.rig_mass_kg:.3f} kg = {self.beads_from_rig_mass} beads of {rig_d_mm:g} mm "
            f"= {self.beads_from_rig_mass * bead_volume_m3(self.rig_radius_m) / PACKING_FRACTION:.3g} m³ of bed at "
            f"packing fraction {PACKING_FRACTION:g}; the paper's {PAPER_CONTAINER_EDGE_M:g} m container holds "
            f"{self.beads_in_paper_container} such beads: "
            + ("consistent" if self.consistent else
               f"inconsistent by a factor {self.beads_from_rig_mass / max(self.beads_in_paper_container, 1):.2f}"),
        ]
        expected = f"expected bed height {self.bed_height_m:.4f} m at packing fraction {PACKING_FRACTION:g}"
        if self.honours == "mass":
            lines.append(f"honours the mass and the bead size: {self.n_beads} beads ({self.mass_kg:.3f} kg) in a "
                         f"{self.container_edge_m:.4f} m container (not the paper's {PAPER_CONTAINER_EDGE_M:g} m), "
                         f"{expected}")
        else:
            lines.append(f"honours the container and the bead count: {self.n_beads} beads of {d_mm:g} mm in the "
                         f"{self.container_edge_m:g} m container, {expected}; the mass is {self.mass_kg:.3f} kg, "
                         f"not the rig's {self.rig_mass_kg:.3f} kg")
        return lines


def plan_bed(rig_radius_m: float, density_kg_m3: float, rig_mass_kg: float, honours: str,
             radius_m: float | None = None, n_beads: int | None = None,
             container_edge_m: float | None = None) -> BedPlan:
    """Plans the bed. honours="mass": the rig's beads and mass, in the cube that holds them;
    honours="container": n_beads of radius_m (default the rig's) in the given container edge (the mass follows)."""
    rig_vb = bead_volume_m3(rig_radius_m)
    from_mass = round(rig_mass_kg / (density_kg_m3 * rig_vb))
    in_paper_container = round(PACKING_FRACTION * PAPER_CONTAINER_EDGE_M**3 / rig_vb)
    if honours == "mass" or radius_m is None:
        radius_m = rig_radius_m
    vb = bead_volume_m3(radius_m)
    consistent = abs(from_mass - in_paper_container) <= CONSISTENT_TOLERANCE * in_paper_container
    if honours == "mass":
        n = from_mass
        edge = (n * vb / PACKING_FRACTION) ** (1.0 / 3.0)
    elif honours == "container":
        if n_beads is None or container_edge_m is None:
            raise ValueError("honours='container' needs n_beads and container_edge_m")
        n, edge = n_beads, container_edge_m
        if n * vb / PACKING_FRACTION > edge**3:
            raise ValueError(f"{n} beads of radius {radius_m:g} m need {n * vb / PACKING_FRACTION:.3g} m³ at packing "
                             f"fraction {PACKING_FRACTION:g}; the {edge:g} m container holds {edge**3:.3g} m³")
    else:
        raise ValueError(f"honours={honours!r}: must be 'mass' or 'container'")
    if n < 10:
        raise ValueError(f"a bed of {n} beads is too small to simulate (radius {radius_m:g} m, "
                         f"mass {rig_mass_kg:g} kg)")
    return BedPlan(radius_m=radius_m, density_kg_m3=density_kg_m3, n_beads=n, container_edge_m=edge, honours=honours,
                   rig_mass_kg=rig_mass_kg, rig_radius_m=rig_radius_m, beads_from_rig_mass=from_mass,
                   beads_in_paper_container=in_paper_container, consistent=consistent)
