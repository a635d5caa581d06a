"""LIGGGHTS input decks of the paper's gripper model, generated from a campaign and a scale.

Two decks per insertion seed and setpoint: `settle_deck` (insert + settle, cube into the bed,
write a restart) once per seed, then `pressure_deck` (read the restart, apply the membrane
pressure with the wallforce regions and the servo top plate, settle, move the cube out while its
force is printed) once per (setpoint, seed). Geometry (z up, SI units): the container is the box
|x|, |y| <= L/2 above the bottom plate at z = 0; the bottom has a hole of the cube's edge in which
the cube (top face flush with z = 0 at the start) moves up into the bed and back out. Atom types: 1 the beads,
2 the container (side walls, bottom, top plate), 3 the cube, so that the membrane's friction on the cube can differ
from the container's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from jamrig.campaign.config import Campaign
from jamrig.dem.bed import BedPlan, plan_bed
from jamrig.dem.effects import (
    DemEffect,
    applied_kpa,
    consecutive_cycles,
    cube_friction_factor,
    frame_stiffness_n_per_m,
    leak_rate_per_s,
    sealed_area_mm2,
)
from jamrig.dem.mesh import bottom_triangles, cube_triangles, plate_triangles, stl_text
from jamrig.dem.scale import (
    GRAVITY_M_S2,
    PAPER_CONTAINER_FRICTION,
    PAPER_CUBE_EDGE_M,
    PAPER_DENSITY_KG_M3,
    PAPER_POISSON,
    PAPER_RESTITUTION,
    DemScale,
)
from jamrig.dem.timestep import TimestepCheck, check_timestep

WALLFORCE_THICKNESS_BEADS = 1.5  # one diameter collapses at 80 kPa; 1.5 holds
INSERT_PACKING = 0.22  # volume fraction of the insertion region (insert/pack placed only 92 % of 1000 beads at 0.30)
PRESSURE_RAMP_FRACTION = 1.0 / 3.0  # of the pressure-settle phase
SERVO_KP = 0.5  # servo plate PID gain (LIGGGHTS scales it by the relative force error and vel_max)
SERVO_SPEED_M_S = 2.0  # vel_max; must stay below skin / (2 dt)
HARD_PARTICLES_ABOVE_PA = 1e9  # LIGGGHTS refuses E above this without `hard_particles yes`
FIRST_PRIME_SEED = 10007  # LIGGGHTS insertion seeds must be primes above 10000
SEAL_TRAVEL_BEADS = 1.5  # seal_suction: pull-out travel (grain diameters) after which the membrane peels off the cube
FRAME_SETTLE_FRACTION = 0.02  # frame_compliance: the frame's damper time constant, as a fraction of the pull-out
FRAME_SNAP_SPEEDS = 10.0  # frame_compliance: the cube moves at most this many drive speeds faster or slower
BEAD_TYPE, CONTAINER_TYPE, CUBE_TYPE = 1, 2, 3
N_TYPES = 3

# Recorded phase numbers (the rig's six phases; 3, the conditioning pulses, has no DEM counterpart).
PHASE_INSERT, PHASE_SETTLE, PHASE_CUBE_IN, PHASE_PRESSURE, PHASE_CUBE_OUT = 1, 2, 4, 5, 6
# what each phase number means in a DEM recording (figures and reports name them so, not as the rig's phases)
PHASE_LABELS: dict[int, str] = {PHASE_INSERT: "1 insert", PHASE_SETTLE: "2 settle", PHASE_CUBE_IN: "4 cube in",
                                PHASE_PRESSURE: "5 pressure", PHASE_CUBE_OUT: "6 cube out"}

Vec = tuple[float, float, float]


def insertion_seed(index: int) -> int:
    """The index-th (0-based) prime above 10000: LIGGGHTS' insertion seeds must be such primes."""
    found, n = -1, FIRST_PRIME_SEED - 2
    while found < index:
        n += 2
        if all(n % p for p in range(3, math.isqrt(n) + 1, 2)):
            found += 1
    return n


@dataclass(frozen=True)
class WallForceRegion:
    """A block region whose beads are each pushed along `direction` with pressure x area / beads in it."""

    name: str
    lo_m: Vec
    hi_m: Vec
    direction: Vec  # unit vector, toward the container centre (or out of the cube's cavity)
    area: str  # deck expression for the membrane area in m² (a number or a deck variable)

    def deck_lines(self, pressure_var: str = "P") -> list[str]:
        """Region, bead count, per-bead force (division by zero guarded arithmetically) and addforce."""
        n = f"n_{self.name}"
        f = f"f_{self.name}"
        lo, hi = self.lo_m, self.hi_m
        lines = [
            f"region {self.name} block {lo[0]:.9g} {hi[0]:.9g} {lo[1]:.9g} {hi[1]:.9g} {lo[2]:.9g} {hi[2]:.9g} "
            "units box",
            f"variable {n} equal count(all,{self.name})",
            f"variable {f} equal v_{pressure_var}*({self.area})/(v_{n}+(v_{n}==0))",
        ]
        comps = []
        for axis, c in zip("xyz", self.direction, strict=True):
            if c == 0.0:
                comps.append("0")
            else:
                lines.append(f"variable {f}{axis} equal {c:g}*v_{f}")
                comps.append(f"v_{f}{axis}")
        lines.append(f"fix {self.name} all addforce {' '.join(comps)} region {self.name}")
        return lines


@dataclass(frozen=True)
class PhaseSteps:
    """Time steps of each phase."""

    insert: int
    settle: int
    cube_in: int
    hold: int
    pressure: int
    cube_out: int

    @property
    def settle_run(self) -> int:
        return self.insert + self.settle + self.cube_in + self.hold

    @property
    def pressure_run(self) -> int:
        return self.pressure + self.cube_out


@dataclass(frozen=True)
class DemModel:
    """Every number of the DEM set-up for one campaign and scale."""

    scale: str
    bed: BedPlan
    youngs_modulus_pa: float
    poisson: float
    restitution: float
    friction_grain: float
    friction_wall: float
    cube_edge_m: float
    insert_depth_m: float
    out_travel_m: float
    timestep_s: float
    skin_m: float
    insert_speed_m_s: float
    insert_height_m: float
    steps: PhaseSteps
    print_every_steps: int
    setpoints_kpa: tuple[float, ...]
    n_seeds: int
    timestep_check: TimestepCheck
    notes: list[str] = field(default_factory=list)
    effects: tuple[DemEffect, ...] = ()  # named physics switched on in the pressure runs (effects.py)

    @property
    def radius_m(self) -> float:
        return self.bed.radius_m

    @property
    def diameter_m(self) -> float:
        return 2.0 * self.bed.radius_m

    @property
    def container_edge_m(self) -> float:
        return self.bed.container_edge_m

    @property
    def cube_in_speed_m_s(self) -> float:
        return self.insert_depth_m / (self.steps.cube_in * self.timestep_s)

    @property
    def cube_out_speed_m_s(self) -> float:
        return self.out_travel_m / (self.steps.cube_out * self.timestep_s)

    @property
    def wall_thickness_m(self) -> float:
        return WALLFORCE_THICKNESS_BEADS * self.diameter_m

    @property
    def domain_lo_m(self) -> Vec:
        a = self.container_edge_m / 2.0 + self.diameter_m
        return (-a, -a, -(self.cube_edge_m + self.out_travel_m - self.insert_depth_m + self.diameter_m))

    @property
    def domain_hi_m(self) -> Vec:
        a = self.container_edge_m / 2.0 + self.diameter_m
        return (a, a, self.insert_height_m + 2.0 * self.diameter_m)

    @property
    def consecutive(self) -> bool:
        """Each seed's cycles run one after another on one bed (packing_history)."""
        return consecutive_cycles(list(self.effects))

    @property
    def close_steps(self) -> int:
        """Steps to lift the pulled-out cube back flush with the bottom (at the cube-in speed)."""
        return max(1, round((self.out_travel_m - self.insert_depth_m) / self.insert_depth_m * self.steps.cube_in))

    @property
    def recycle_run(self) -> int:
        """Steps after a cycle whose bed the next one reuses: hole closed, vent ramp, rest, cube in, rest (a vented
        cycle skips the vent ramp but keeps its length, so that every cycle on a bed starts at the same step)."""
        s = self.steps
        return self.close_steps + s.pressure + s.hold + s.cube_in + s.hold

    def cycle_start_step(self, bed_cycle: int) -> int:
        """Time step at which the bed_cycle-th (0-based) cycle on one bed starts (its restart's step)."""
        return self.steps.settle_run + bed_cycle * (self.steps.pressure_run + self.recycle_run)

    @property
    def particle_steps(self) -> int:
        """Particle time steps of the whole campaign (settle once per seed, one pressure run per cycle, and the
        recycle runs between the cycles of a reused bed)."""
        n_sp = len(self.setpoints_kpa)
        runs = self.n_seeds * self.steps.settle_run + self.n_seeds * n_sp * self.steps.pressure_run
        if self.consecutive:
            runs += self.n_seeds * max(n_sp - 1, 0) * self.recycle_run
        return self.bed.n_beads * runs

    def cube_top_z_m(self, step: int) -> float:
        """Height of the cube's top face above the container bottom at a time step (piecewise linear)."""
        s = self.steps
        t0 = s.insert + s.settle
        if step <= t0:
            return 0.0
        if step <= t0 + s.cube_in:
            return self.insert_depth_m * (step - t0) / s.cube_in
        t1 = s.settle_run + s.pressure
        if step <= t1:
            return self.insert_depth_m
        return self.insert_depth_m - self.out_travel_m * min(step - t1, s.cube_out) / s.cube_out

    def phase_of_step(self, step: int) -> int:
        s = self.steps
        bounds = [(s.insert, PHASE_INSERT), (s.insert + s.settle, PHASE_SETTLE), (s.settle_run, PHASE_CUBE_IN),
                  (s.settle_run + s.pressure, PHASE_PRESSURE)]
        for end, ph in bounds:
            if step <= end:
                return ph
        return PHASE_CUBE_OUT

    # ------------------------------------------------------------------ wall forces

    def wallforce_regions(self, bed_top_var: str = "bedtop", bed_height_var: str = "bedh") -> list[WallForceRegion]:
        """The membrane: four side slabs and the bottom slab, each pushing its beads toward the centre.

        Side membrane area = L x bed height (`bed_height_var`), bottom = L² minus the cube's face (the
        membrane there presses on the cube, not on beads). Slabs are 1.5 diameters thick and overlap at
        the edges, where the forces add up as in the paper.
        """
        a, t = self.container_edge_m / 2.0, self.wall_thickness_m
        top = f"${{{bed_top_var}}}"
        side_area = f"{self.container_edge_m:.9g}*v_{bed_height_var}"
        bottom_area = f"{self.container_edge_m**2 - self.cube_edge_m**2:.9g}"
        regions = [
            WallForceRegion("wf_xlo", (-a, -a, 0.0), (-a + t, a, math.nan), (1.0, 0.0, 0.0), side_area),
            WallForceRegion("wf_xhi", (a - t, -a, 0.0), (a, a, math.nan), (-1.0, 0.0, 0.0), side_area),
            WallForceRegion("wf_ylo", (-a, -a, 0.0), (a, -a + t, math.nan), (0.0, 1.0, 0.0), side_area),
            WallForceRegion("wf_yhi", (-a, a - t, 0.0), (a, a, math.nan), (0.0, -1.0, 0.0), side_area),
            WallForceRegion("wf_bot", (-a, -a, 0.0), (a, a, t), (0.0, 0.0, 1.0), bottom_area),
        ]
        return [_with_top(r, top) for r in regions]

    def cavity_region(self) -> WallForceRegion:
        """Phase 6: beads entering the space the cube leaves are pushed back up (membrane over the cavity)."""
        h = self.cube_edge_m / 2.0
        return WallForceRegion("wf_cav", (-h, -h, 0.0), (h, h, self.insert_depth_m), (0.0, 0.0, 1.0),
                               f"{self.cube_edge_m**2:.9g}")


@dataclass(frozen=True)
class _ZExprRegion(WallForceRegion):
    """A WallForceRegion whose z bounds given as NaN are deck expressions (e.g. the measured bed top)."""

    lo_z_expr: str = ""
    hi_z_expr: str = ""

    def deck_lines(self, pressure_var: str = "P") -> list[str]:
        lines = super().deck_lines(pressure_var)
        words = lines[0].split(" ")  # region NAME block x0 x1 y0 y1 z0 z1 units box
        for i, expr in ((7, self.lo_z_expr), (8, self.hi_z_expr)):
            if words[i] == "nan":
                words[i] = expr
        lines[0] = " ".join(words)
        return lines


def _with_top(r: WallForceRegion, top: str) -> WallForceRegion:
    if not math.isnan(r.hi_m[2]):
        return r
    return _ZExprRegion(r.name, r.lo_m, r.hi_m, r.direction, r.area, hi_z_expr=top)


def build_model(campaign: Campaign, scale: DemScale, seeds: int | None = None,
                insert_depth_m: float | None = None, effects: tuple[DemEffect, ...] = ()) -> DemModel:
    """The DEM model of a campaign at a scale; checks the bed and the time step (raises when unstable)."""
    rig = campaign.rig
    rig_radius = rig.grain_diameter_mm / 2000.0
    bed = plan_bed(rig_radius, PAPER_DENSITY_KG_M3, rig.grain_mass_kg, scale.honours, radius_m=scale.radius_m,
                   n_beads=scale.n_beads, container_edge_m=scale.container_edge_m)
    cube = rig.cube_edge_mm / 1000.0 if rig.cube_edge_mm else PAPER_CUBE_EDGE_M
    if cube >= bed.container_edge_m - 4 * bed.radius_m:
        raise ValueError(f"rig.cube_edge_mm = {rig.cube_edge_mm:g}: the cube must be narrower than the "
                         f"{bed.container_edge_m:.4f} m container by 2 bead diameters")
    depth = cube / 2.0 if insert_depth_m is None else insert_depth_m
    if not 0.0 < depth < bed.bed_height_m:
        raise ValueError(f"insert depth {depth:g} m: must be between 0 and the bed height {bed.bed_height_m:.4f} m")
    d = 2.0 * bed.radius_m
    out_travel = depth + scale.out_extra_beads * d
    inner = bed.container_edge_m - 2.0 * bed.radius_m
    insert_height = bed.n_beads * 4.0 / 3.0 * math.pi * bed.radius_m**3 / (INSERT_PACKING * inner**2)
    fall_m = max(insert_height - bed.bed_height_m, 0.0) + bed.radius_m
    v0 = scale.insert_speed_m_s
    fall_speed = math.sqrt(v0**2 + 2.0 * GRAVITY_M_S2 * (insert_height + d))
    fall_s = (math.sqrt(v0**2 + 2.0 * GRAVITY_M_S2 * fall_m) - v0) / GRAVITY_M_S2
    dt = scale.timestep_s

    def n(seconds: float) -> int:
        return max(1, round(seconds / dt))

    steps = PhaseSteps(insert=n(fall_s), settle=n(scale.insert_settle_s), cube_in=n(scale.cube_in_s),
                       hold=n(scale.hold_s), pressure=n(scale.pressure_settle_s), cube_out=n(scale.cube_out_s))
    speeds = [fall_speed, depth / (steps.cube_in * dt), out_travel / (steps.cube_out * dt), SERVO_SPEED_M_S]
    check = check_timestep(dt, bed.radius_m, PAPER_DENSITY_KG_M3, scale.youngs_modulus_pa, PAPER_POISSON,
                           max(speeds))
    notes = [*bed.report(), check.describe()]
    if scale.youngs_modulus_pa != 6.40e10:
        notes.append(f"Young's modulus {scale.youngs_modulus_pa:.3g} Pa instead of the paper's 6.4e10 Pa "
                     "(softer beads allow a larger time step)")
    return DemModel(
        scale=scale.name, bed=bed, youngs_modulus_pa=scale.youngs_modulus_pa, poisson=PAPER_POISSON,
        restitution=PAPER_RESTITUTION, friction_grain=rig.friction_mu, friction_wall=PAPER_CONTAINER_FRICTION,
        cube_edge_m=cube, insert_depth_m=depth, out_travel_m=out_travel, timestep_s=dt, skin_m=scale.skin_m,
        insert_speed_m_s=v0, insert_height_m=insert_height, steps=steps, print_every_steps=scale.print_every_steps,
        setpoints_kpa=tuple(campaign.pressures.setpoints_kpa),
        n_seeds=scale.default_seeds if seeds is None else seeds, timestep_check=check, notes=notes,
        effects=tuple(effects),
    )


# ---------------------------------------------------------------------- deck text

MESH_FILES = ("bottom.stl", "cube.stl", "plate.stl")
HISTORY_COLUMNS = ("step", "phase", "cube_fx_n", "cube_fy_n", "cube_fz_n", "plate_fz_n", "pressure_pa",
                   "kinetic_j", "atoms")


def mesh_texts(model: DemModel) -> dict[str, str]:
    """STL text of each mesh file the decks read."""
    return {
        "bottom.stl": stl_text("bottom", bottom_triangles(model.container_edge_m, model.cube_edge_m)),
        "cube.stl": stl_text("cube", cube_triangles(model.cube_edge_m)),
        "plate.stl": stl_text("plate", plate_triangles(model.container_edge_m)),
    }


def _header(model: DemModel, title: str) -> list[str]:
    lines = [f"# jamrig DEM deck: {title}", f"# scale {model.scale}; " + "; ".join(model.notes),
             "atom_style granular", "atom_modify map array", "boundary f f f", "newton off",
             "communicate single vel yes", "units si"]
    if model.youngs_modulus_pa > HARD_PARTICLES_ABOVE_PA:
        lines.append("hard_particles yes")
    lines.append("processors * * 1")
    return lines


def _friction_matrix(model: DemModel, cube_factor: float) -> str:
    """coefficientFriction values, row by row over the atom types: grain-grain, grain-container, grain-cube; walls
    never touch each other (their entries are the container's)."""
    mg, mw = model.friction_grain, model.friction_wall
    mc = mw * cube_factor
    rows = [[mg, mw, mc], [mw, mw, mw], [mc, mw, mw]]
    return " ".join(f"{v:.6g}" for row in rows for v in row)


def _physics(model: DemModel, cube_factor: float = 1.0) -> list[str]:
    e, nu, cor = model.youngs_modulus_pa, model.poisson, model.restitution
    a = model.container_edge_m / 2.0
    n = N_TYPES
    return [
        f"neighbor {model.skin_m:.6g} bin",
        "neigh_modify delay 0",
        f"fix m1 all property/global youngsModulus peratomtype {' '.join([f'{e:.6g}'] * n)}",
        f"fix m2 all property/global poissonsRatio peratomtype {' '.join([f'{nu:g}'] * n)}",
        f"fix m3 all property/global coefficientRestitution peratomtypepair {n} {' '.join([f'{cor:g}'] * n * n)}",
        f"fix m4 all property/global coefficientFriction peratomtypepair {n} {_friction_matrix(model, cube_factor)}",
        "pair_style gran model hertz tangential history",
        "pair_coeff * *",
        f"timestep {model.timestep_s:.6g}",
        f"fix gravity all gravity {GRAVITY_M_S2:g} vector 0 0 -1",
        f"fix wall_xlo all wall/gran model hertz tangential history primitive type {CONTAINER_TYPE} xplane {-a:.9g}",
        f"fix wall_xhi all wall/gran model hertz tangential history primitive type {CONTAINER_TYPE} xplane {a:.9g}",
        f"fix wall_ylo all wall/gran model hertz tangential history primitive type {CONTAINER_TYPE} yplane {-a:.9g}",
        f"fix wall_yhi all wall/gran model hertz tangential history primitive type {CONTAINER_TYPE} yplane {a:.9g}",
    ]


def thermo_every(model: DemModel) -> int:
    return max(model.print_every_steps * 10, 1000)


def _suction_lines(model: DemModel, area_mm2: float, out_step: int) -> list[str]:
    """A sealed membrane's pull on the cube: membrane pressure x sealed area, added to the cube's z force (a
    membrane-cube force that no grain carries), until the cube has been pulled SEAL_TRAVEL_BEADS grain diameters
    out, where the membrane peels off its face (past the grains' own peak, so that the force after the release is
    the grains' alone). The pull-out starts at out_step."""
    v = model.cube_out_speed_m_s * model.timestep_s  # m per step
    return [
        f"variable cubetop equal {model.insert_depth_m:.9g}-{v:.9g}*(step-{out_step})*(step>{out_step})",
        f"variable suction equal v_Pnow*{area_mm2 * 1e-6:.9g}*(v_cubetop>"
        f"{model.insert_depth_m - SEAL_TRAVEL_BEADS * model.diameter_m:.9g})",
        "variable cfz equal f_cube[3]+v_suction",
    ]


def _output(model: DemModel, history: str, plate: bool, first_phase: int, thermo_extra: str = "",
            sealed_area_mm2_: float = 0.0, out_step: int = 0) -> list[str]:
    plate_f = "f_plate[3]" if plate else "0"
    cfz = (_suction_lines(model, sealed_area_mm2_, out_step) if sealed_area_mm2_ > 0.0
           else ["variable cfz equal f_cube[3]"])
    return [
        f"variable phase equal {first_phase}",
        "variable step equal step",
        "variable cfx equal f_cube[1]",
        "variable cfy equal f_cube[2]",
        *cfz,
        f"variable pfz equal {plate_f}",
        "variable kin equal ke",
        "variable natoms equal atoms",
        f"thermo_style custom step atoms ke f_cube[3] {thermo_extra}cpu",
        "thermo_modify lost ignore norm no",
        f"thermo {thermo_every(model)}",
        f'fix history all print {model.print_every_steps} "${{step}} ${{phase}} ${{cfx}} ${{cfy}} ${{cfz}} '
        f'${{pfz}} ${{Pnow}} ${{kin}} ${{natoms}}" file {history} screen no title "# {" ".join(HISTORY_COLUMNS)}"',
    ]


def settle_deck(model: DemModel, seed_index: int, history: str = "history.txt",
                restart: str = "settled.restart") -> str:
    """Insert and settle the bed with the seed-th insertion pattern, move the cube in, write a restart."""
    lo, hi = model.domain_lo_m, model.domain_hi_m
    r, a = model.radius_m, model.container_edge_m / 2.0
    s = model.steps
    seed = insertion_seed(seed_index)
    lines = _header(model, f"insert, settle, cube in (seed index {seed_index}, insertion seed {seed})")
    lines += [
        f"region domain block {lo[0]:.9g} {hi[0]:.9g} {lo[1]:.9g} {hi[1]:.9g} {lo[2]:.9g} {hi[2]:.9g} units box",
        f"create_box {N_TYPES} domain",
        *_physics(model),
        f"fix bottom all mesh/surface file bottom.stl type {CONTAINER_TYPE}",
        f"fix cube all mesh/surface/stress file cube.stl type {CUBE_TYPE}",
        "fix walls all wall/gran model hertz tangential history mesh n_meshes 2 meshes bottom cube limitForce on",
        f"region insert block {-a + r:.9g} {a - r:.9g} {-a + r:.9g} {a - r:.9g} 0 {model.insert_height_m:.9g} "
        "units box",
        f"fix pts all particletemplate/sphere {insertion_seed(100)} atom_type {BEAD_TYPE} density constant "
        f"{model.bed.density_kg_m3:g} radius constant {r:.9g}",
        f"fix pdd all particledistribution/discrete {insertion_seed(101)} 1 pts 1.0",
        f"fix ins all insert/pack seed {seed} distributiontemplate pdd vel constant 0 0 {-model.insert_speed_m_s:g} "
        f"insert_every once overlapcheck yes all_in yes particles_in_region {model.bed.n_beads} region insert",
        "fix integrate all nve/sphere",
        f"fix ts all check/timestep/gran {thermo_every(model)} 0.15 0.15",
        "variable Pnow equal 0",
        *_output(model, history, plate=False, first_phase=PHASE_INSERT, thermo_extra="f_ts[1] f_ts[2] "),
        f"run {s.insert}",
        f"variable phase equal {PHASE_SETTLE}",
        f"run {s.settle}",
        f"variable phase equal {PHASE_CUBE_IN}",
        f"fix cube_in all move/mesh mesh cube linear 0 0 {model.cube_in_speed_m_s:.9g}",
        f"run {s.cube_in}",
        "unfix cube_in",
        f"run {s.hold}",
        f"write_restart {restart}",
    ]
    return "\n".join(lines) + "\n"


def _leak_lines(model: DemModel, p_pa: float, out_step: int) -> list[str]:
    """A leaking membrane: the pressure decays as exp(-rate t) from the start of the pull-out (the top plate's
    servo keeps its target)."""
    rate = leak_rate_per_s(list(model.effects))
    if rate <= 0.0:
        return []
    return [f"variable P equal {p_pa:.9g}*exp(-{rate:.9g}*(step-{out_step})*{model.timestep_s:.9g})"]


def _cube_out_lines(model: DemModel, out_step: int) -> list[str]:
    """Phase 6's cube motion: with the drive (rigid), or hanging on it through the frame (frame_compliance).

    The frame is a spring k with a damper c = k tau in parallel between drive and cube, the cube massless: the grains'
    force on it (cfz) is balanced by the spring's preload F0 (what it held when the pull-out began), its stretch s
    (drive travel minus cube travel) and the damper, so the cube moves at the drive's speed + (F0 + k s - cfz) / c,
    settling to force balance within tau (FRAME_SETTLE_FRACTION of the pull-out, far faster than the lift), its speed
    relative to the drive capped at FRAME_SNAP_SPEEDS drive speeds when the grains let go. The stretch is kept by two
    fix ave/time: frame_rel holds this step's relative speed, frame_sum its running mean since the pull-out began,
    which x steps x dt is the stretch the cube has when it next moves."""
    v_d = model.cube_out_speed_m_s
    k = frame_stiffness_n_per_m(list(model.effects))
    if not math.isfinite(k):
        return [f"fix cube_out all move/mesh mesh cube linear 0 0 {-v_d:.9g}"]
    dt = model.timestep_s
    c = k * FRAME_SETTLE_FRACTION * model.steps.cube_out * dt
    cap = FRAME_SNAP_SPEEDS * v_d
    return [
        "variable frame_f0 equal ${cfz}",
        f"variable frame_s equal -f_frame_sum*(step-{out_step}+1)*{dt:.9g}",
        f"variable frame_raw equal (v_frame_f0+{k:.9g}*v_frame_s-v_cfz)/{c:.9g}",
        f"variable frame_relnow equal v_frame_raw*(abs(v_frame_raw)<={cap:.9g})"
        f"+{cap:.9g}*((v_frame_raw>{cap:.9g})-(v_frame_raw<-{cap:.9g}))",
        "fix frame_rel all ave/time 1 1 1 v_frame_relnow",
        "fix frame_sum all ave/time 1 1 1 f_frame_rel ave running",
        f"variable frame_vz equal -({v_d:.9g}+f_frame_rel)",
        "variable frame_zero equal 0",
        "fix cube_out all move/mesh mesh cube linear/variable v_frame_zero v_frame_zero v_frame_vz",
        "thermo_style custom step atoms ke f_cube[3] v_frame_s cpu",  # the frame's stretch in the log
        "thermo_modify lost ignore norm no",
    ]


def _recycle_lines(model: DemModel, pressurised: bool, restart: str, out_end_step: int) -> list[str]:
    """After a cycle whose bed the next one reuses (the pull-out ended at out_end_step): stop printing; lift the cube
    back flush with the bottom (closing the hole, as the membrane over it does); vent, the pressure ramped to zero
    with the top plate replaced by a top wall force of the same pressure; rest; move the cube into the bed as the
    settle run does; rest; write the restart the next cycle reads."""
    s = model.steps
    v_in = model.cube_in_speed_m_s
    close_v = (model.out_travel_m - model.insert_depth_m) / (model.close_steps * model.timestep_s)
    lines = ["unfix history", "unfix cube_out"]
    if math.isfinite(frame_stiffness_n_per_m(list(model.effects))):  # the cube lags the drive by the frame's stretch
        lines += ["variable frame_s_end equal ${frame_s}", "unfix frame_sum", "unfix frame_rel",
                  f"variable close_v equal {close_v:.9g}+${{frame_s_end}}/{model.close_steps * model.timestep_s:.9g}"]
        close = "${close_v}"
    else:
        close = f"{close_v:.9g}"
    lines += [f"fix cube_close all move/mesh mesh cube linear 0 0 {close}", f"run {model.close_steps}",
              "unfix cube_close"]
    if pressurised:
        vent0 = out_end_step + model.close_steps
        a, t = model.container_edge_m / 2.0, model.wall_thickness_m
        lines += [
            "variable Pvent0 equal ${P}",
            f"variable vent equal (step-{vent0})/{s.pressure}",
            "variable P equal v_Pvent0*(1-v_vent)*(v_vent<1)",
            "variable vtop0 equal bound(all,zmax)",
            f"variable vtop_lo equal ${{vtop0}}+{model.radius_m - t:.9g}",
            "unfix walls", "unfix plate",
            "fix walls all wall/gran model hertz tangential history mesh n_meshes 2 meshes bottom cube limitForce on",
            *_ZExprRegion("wf_vtop", (-a, -a, math.nan), (a, a, model.domain_hi_m[2]), (0.0, 0.0, -1.0),
                          f"{model.container_edge_m**2:.9g}", lo_z_expr="${vtop_lo}").deck_lines("P"),
        ]
    lines += [
        f"run {s.pressure}",
        f"run {s.hold}",
        f"fix cube_back all move/mesh mesh cube linear 0 0 {v_in:.9g}",
        f"run {s.cube_in}",
        "unfix cube_back",
        f"run {s.hold}",
        f"write_restart {restart}",
    ]
    return lines


def pressure_deck(model: DemModel, setpoint_kpa: float, history: str = "history.txt",
                  restart: str = "settled.restart", bed_cycle: int = 0, write_restart: str | None = None) -> str:
    """From the settled bed: apply `setpoint_kpa` (ramped), settle, move the cube out while printing its force.

    `bed_cycle` > 0: `restart` is the previous cycle's on this bed (vented, cube back in), this cycle starts at
    `model.cycle_start_step(bed_cycle)`. `write_restart`: after the cycle, vent, move the cube back in and write
    that restart file for the next cycle on this bed."""
    s = model.steps
    r = model.radius_m
    effects = list(model.effects)
    applied = applied_kpa(effects, setpoint_kpa)
    top = applied_kpa(effects, max(model.setpoints_kpa, default=setpoint_kpa))
    cube_factor = cube_friction_factor(effects, applied, top)
    area = sealed_area_mm2(effects, applied, top)
    p_pa = applied * 1000.0
    s0, ramp = model.cycle_start_step(bed_cycle), max(1, round(s.pressure * PRESSURE_RAMP_FRACTION))
    title = f"pressure {setpoint_kpa:g} kPa, settle, cube out"
    if model.effects:
        title += f" (effects {' '.join(e.label() for e in model.effects)}: membrane at {applied:g} kPa"
        if cube_factor != 1.0:
            title += f", membrane-cube friction x {cube_factor:.4g}"
        if area > 0.0:
            title += f", sealed area {area:.4g} mm2"
        title += ")"
    lines = _header(model, title)
    lines += [
        f"read_restart {restart}",
        *_physics(model, cube_factor),
        f"fix bottom all mesh/surface file bottom.stl type {CONTAINER_TYPE}",
        f"fix cube all mesh/surface/stress file cube.stl type {CUBE_TYPE} move 0 0 {model.insert_depth_m:.9g}",
    ]
    pressurised = p_pa > 0.0
    if pressurised:
        lines += [
            "variable bedtop0 equal bound(all,zmax)",
            f"variable bedtop equal ${{bedtop0}}+{r:.9g}",
            "variable zcm0 equal xcm(all,z)",
            "variable bedh equal 2*${zcm0}",
            f"variable plate_z equal ${{bedtop}}+{0.1 * r:.9g}",
            f"fix plate all mesh/surface/stress/servo file plate.stl type {CONTAINER_TYPE} move 0 0 ${{plate_z}} "
            f"com 0 0 ${{plate_z}} ctrlPV force axis 0 0 1 target_val {-p_pa * model.container_edge_m**2:.9g} "
            f"vel_max {SERVO_SPEED_M_S:g} kp {SERVO_KP:g}",
            "fix walls all wall/gran model hertz tangential history mesh n_meshes 3 meshes bottom cube plate "
            "limitForce on",
            f"variable ramp equal (step-{s0})/{ramp}",
            f"variable P equal {p_pa:.9g}*(v_ramp*(v_ramp<1)+(v_ramp>=1))",
        ]
        for region in model.wallforce_regions():
            lines += region.deck_lines("P")
    else:  # no vacuum: no membrane forces and no top plate, the bed stays as it settled
        lines += [
            "fix walls all wall/gran model hertz tangential history mesh n_meshes 2 meshes bottom cube limitForce on",
            "variable P equal 0",
        ]
    lines += [
        "variable Pnow equal v_P",
        "fix integrate all nve/sphere",
        *_output(model, history, plate=pressurised, first_phase=PHASE_PRESSURE, sealed_area_mm2_=area,
                 out_step=s0 + s.pressure),
        f"run {s.pressure}",
        f"variable phase equal {PHASE_CUBE_OUT}",
        *(_leak_lines(model, p_pa, s0 + s.pressure) if pressurised else []),
        *(model.cavity_region().deck_lines("P") if pressurised else []),
        *_cube_out_lines(model, s0 + s.pressure),
        f"run {s.cube_out}",
    ]
    if write_restart is not None:
        lines += _recycle_lines(model, pressurised, write_restart, s0 + s.pressure_run)
    return "\n".join(lines) + "\n"
