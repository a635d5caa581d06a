"""The paper's DEM material table and the two bed scales (`ci`: reduced, `paper`: the full bed)."""

from __future__ import annotations

from dataclasses import dataclass

# Table 4 / 5 of the rig paper (../shared/reference/rig-paper-facts.md).
PAPER_YOUNGS_MODULUS_PA = 6.40e10
PAPER_DENSITY_KG_M3 = 2230.0
PAPER_POISSON = 0.2
PAPER_RESTITUTION = 0.95
PAPER_CONTAINER_FRICTION = 0.40  # container-particle mu_s, lowered by the authors to match the rig
PAPER_CONTAINER_EDGE_M = 0.04
PAPER_CUBE_EDGE_M = 0.02
PAPER_SKIN_M = 0.0015  # "neighbour distance"
PAPER_TIMESTEP_S = 1.2e-7
PAPER_INSERT_SETTLE_S = 0.0240
PAPER_CUBE_IN_S = 0.0312  # "move up"
PAPER_SETTLE_S = 0.0432
PAPER_CUBE_OUT_S = 0.382  # "move down"
PACKING_FRACTION = 0.6  # random close-ish packing of monodisperse spheres, used for bed volumes
GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class DemScale:
    """What a scale fixes; everything not fixed here comes from the campaign and the paper's table."""

    name: str
    honours: str  # "container": bead count + container edge kept, mass follows; "mass": mass + bead size kept
    radius_m: float | None  # None: half the campaign's grain diameter
    n_beads: int | None  # None: from the campaign's grain mass
    container_edge_m: float | None  # None: the cube that holds the bed at PACKING_FRACTION
    youngs_modulus_pa: float
    timestep_s: float
    skin_m: float
    insert_speed_m_s: float  # initial downward speed of inserted beads
    insert_settle_s: float  # minimum; lengthened to let the highest bead fall onto the bed
    cube_in_s: float
    hold_s: float  # rest after the cube entered, before the restart is written
    pressure_settle_s: float  # pressure ramped over the first third, then held
    cube_out_s: float
    out_extra_beads: float  # cube moves out this many diameters past the bed bottom
    print_every_steps: int
    default_seeds: int


CI = DemScale(
    name="ci", honours="container", radius_m=0.002, n_beads=1000, container_edge_m=PAPER_CONTAINER_EDGE_M,
    youngs_modulus_pa=6.4e7, timestep_s=5e-6, skin_m=0.001, insert_speed_m_s=1.0,
    insert_settle_s=0.02, cube_in_s=0.05, hold_s=0.005, pressure_settle_s=0.02, cube_out_s=0.05,
    out_extra_beads=0.5, print_every_steps=100, default_seeds=3,
)

PAPER = DemScale(
    name="paper", honours="mass", radius_m=None, n_beads=None, container_edge_m=None,
    youngs_modulus_pa=PAPER_YOUNGS_MODULUS_PA, timestep_s=PAPER_TIMESTEP_S, skin_m=PAPER_SKIN_M,
    insert_speed_m_s=1.0, insert_settle_s=PAPER_INSERT_SETTLE_S, cube_in_s=PAPER_CUBE_IN_S, hold_s=0.002,
    pressure_settle_s=PAPER_SETTLE_S, cube_out_s=PAPER_CUBE_OUT_S, out_extra_beads=1.0,
    print_every_steps=2000, default_seeds=5,
)

SCALES: dict[str, DemScale] = {"ci": CI, "paper": PAPER}


def get_scale(name: str) -> DemScale:
    """The named scale; a ValueError lists the known ones."""
    try:
        return SCALES[name]
    except KeyError:
        raise ValueError(f"--scale {name!r}: unknown, choose one of {', '.join(SCALES)}") from None
