"""DEM speed for `make bench`: LIGGGHTS particle steps per second, ci and paper scales, 1 and 2 MPI ranks."""

from __future__ import annotations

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


def figures() -> list[Figure]:
    out: list[Figure] = []
    for scale, slice_steps in (("ci", None), ("paper", PAPER_SLICE_STEPS)):
        one: float | None = None
        for ranks in RANKS:
            rate, steps, atoms, loop = measure(scale, ranks, slice_steps)
            what = ("the whole ci settle run (insertion fall, settling, cube in)" if slice_steps is None else
                    f"a {steps}-step slice of the paper settle deck right after inserting all beads (beads "
                    "falling, few contacts: faster than the contact-rich settle and pressure phases)")
            out.append(Figure(f"DEM {scale} scale, {ranks} MPI rank{'s' if ranks > 1 else ''}", rate,
                              "particle steps/s", "1 rank" if one is not None else "", one,
                              note=f"LIGGGHTS 3.8 loop time {loop:.2f} s for {steps} steps x {atoms} beads: {what}"))
            one = one if one is not None else rate
    return out
