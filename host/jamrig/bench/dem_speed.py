"""DEM speed for `make bench`: LIGGGHTS particle steps per second (and per rank), ci and paper scales, 1 and 2 MPI
ranks, and the paper-scale sweep's wall time on N cores projected from the measured strong scaling.

Projection model: Amdahl's law fitted to the two measurements, speedup S(r) = 1 / (f + (1 - f) / r) with the serial
fraction f = 2 / S(2) - 1 (clipped to [0, 1]); a job of P particle steps on r ranks takes P / (R1 S(r)) with R1 the
1-rank rate; the sweep is two stages of independent jobs (the seeds' settle runs, then every cycle's pressure run),
each stage taking ceil(jobs / floor(N / r)) job times, with r the power of two <= N that makes the sweep shortest.
R1 is the paper deck's slice right after insertion (few contacts), so the projection is a lower bound."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

from jamrig.bench.figure import Figure
from jamrig.campaign.config import load_campaign
from jamrig.dem.deck import build_model, mesh_texts, settle_deck
from jamrig.dem.run import run_liggghts
from jamrig.dem.scale import get_scale
from jamrig.hil.build import REPO

CAMPAIGN = REPO / "tests" / "dem" / "data" / "campaign.toml"
PAPER_SLICE_STEPS = 3000
RANKS = (1, 2)
PROJECT_CORES = (2, 16, 64, 256, 1024)
PAPER_CAMPAIGN = REPO / "examples" / "paper-2.5mm-matte.toml"


def _settle_deck(scale: str, slice_steps: int | None) -> tuple[str, dict[str, str], int]:
    """The settle deck of the scale; with slice_steps, cut after insertion (`run 1`) + slice_steps steps."""
    model = build_model(load_campaign(CAMPAIGN), get_scale(scale), 1)
    deck = settle_deck(model, 0)
    if slice_steps is not None:
        lines = deck.splitlines()
        first = next(i for i, line in enumerate(lines) if line.startswith("run "))
        deck = "\n".join([*lines[:first], "run 1", f"run {slice_steps}"]) + "\n"
    return deck, mesh_texts(model), model.bed.n_beads


def measure(scale: str, ranks: int, slice_steps: int | None) -> tuple[float, int, int, float]:
    """(particle steps/s, time steps, atoms, loop s) of LIGGGHTS' own loop timing; the slice's insertion
    step (`run 1`, all beads inserted at once) is left out of a sliced run."""
    deck, meshes, _ = _settle_deck(scale, slice_steps)
    with tempfile.TemporaryDirectory(prefix="jamrig-bench-dem-") as tmp:
        wd = Path(tmp)
        (wd / "in.deck").write_text(deck)
        for name, text in meshes.items():
            (wd / name).write_text(text)
        run = run_liggghts(wd, "in.deck", ranks, timeout_s=600)
    segs = run.log.segments[1:] if slice_steps is not None else run.log.segments
    steps = sum(s.steps for s in segs)
    loop = sum(s.loop_s for s in segs)
    atoms = max(s.atoms for s in segs)
    return sum(s.steps * s.atoms for s in segs) / loop, steps, atoms, loop


def serial_fraction(rate_1: float, rate_2: float) -> float:
    """Amdahl serial fraction from the 1- and 2-rank rates (1 when two ranks are no faster)."""
    return min(max(2.0 * rate_1 / rate_2 - 1.0, 0.0), 1.0)


def sweep_projection_s(cores: int, rate_1: float, f: float, stages: list[tuple[int, float]]) -> tuple[float, int]:
    """(wall s, ranks per job) of stages of (jobs, particle steps per job) on `cores` cores, the shortest over
    ranks per job = powers of two <= cores."""
    best: tuple[float, int] | None = None
    r = 1
    while r <= cores:
        speed = rate_1 / (f + (1.0 - f) / r)
        wall = sum(math.ceil(jobs / (cores // r)) * steps / speed for jobs, steps in stages)
        if best is None or wall < best[0]:
            best = (wall, r)
        r *= 2
    assert best is not None
    return best


def figures() -> list[Figure]:
    out: list[Figure] = []
    rates: dict[tuple[str, int], float] = {}
    for scale, slice_steps in (("ci", None), ("paper", PAPER_SLICE_STEPS)):
        one: float | None = None
        for ranks in RANKS:
            rate, steps, atoms, loop = measure(scale, ranks, slice_steps)
            rates[(scale, ranks)] = rate
            what = ("the whole ci settle run (insertion fall, settling, cube in)" if slice_steps is None else
                    f"a {steps}-step slice of the paper settle deck right after inserting all beads (beads "
                    "falling, few contacts: faster than the contact-rich settle and pressure phases)")
            out.append(Figure(f"DEM {scale} scale, {ranks} MPI rank{'s' if ranks > 1 else ''}", rate,
                              "particle steps/s", "1 rank" if one is not None else "", one,
                              note=f"LIGGGHTS 3.8 loop time {loop:.2f} s for {steps} steps x {atoms} beads: {what}"))
            out.append(Figure(f"DEM {scale} scale, {ranks} MPI rank{'s' if ranks > 1 else ''}, per rank",
                              rate / ranks, "particle steps/s per rank", "", None,
                              note="the rate above divided by the ranks"))
            one = one if one is not None else rate
    out += projections(rates[("paper", 1)], rates[("paper", 2)])
    return out


def projections(rate_1: float, rate_2: float) -> list[Figure]:
    """The paper campaign's sweep (8 setpoints x 5 seeds) on N cores, from the measured paper-scale rates."""
    model = build_model(load_campaign(PAPER_CAMPAIGN), get_scale("paper"), None)
    n = model.bed.n_beads
    stages = [(model.n_seeds, float(n * model.steps.settle_run)),
              (model.n_seeds * len(model.setpoints_kpa), float(n * model.steps.pressure_run))]
    f = serial_fraction(rate_1, rate_2)
    out = []
    for cores in PROJECT_CORES:
        wall, r = sweep_projection_s(cores, rate_1, f, stages)
        out.append(Figure(f"DEM paper sweep projected wall time on {cores} cores", wall / 3600.0, "h", "", None,
                          note=f"{stages[0][0]} settle + {stages[1][0]} pressure jobs, {model.particle_steps:.3g} "
                               f"particle steps; best at {r} rank(s) per job; Amdahl serial fraction {f:.2f} from "
                               f"the 1- and 2-rank paper-slice rates ({rate_1:.3g}, {rate_2:.3g} particle steps/s); "
                               "a lower bound (the slice has few contacts)"))
    return out
