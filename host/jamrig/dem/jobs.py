"""A DEM campaign as its LIGGGHTS jobs: one settle run per insertion seed, then one pressure run per setpoint
that starts from that seed's restart file (with packing_history: from the previous cycle's on the same bed, so a
seed's cycles run one after another). `write_jobs` writes every job's deck and meshes without running
anything (`jamrig dem ... --write-deck DIR`), with a script that runs them in order, so a user can inspect them
or submit them by hand; `jamrig dem` runs the same decks itself.
"""

from __future__ import annotations

import shlex
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from jamrig.campaign.config import load_campaign
from jamrig.dem.deck import DemModel, build_model, insertion_seed, mesh_texts, pressure_deck, settle_deck
from jamrig.dem.effects import DemEffect, check_combination
from jamrig.dem.run import LOG
from jamrig.dem.scale import get_scale

DECK = "in.liggghts"
HISTORY = "history.txt"
RESTART = "settled.restart"
RECYCLED = "recycled.restart"  # a cycle's bed, vented with the cube back in, for the next cycle on it
SCRIPT = "run_all.sh"


@dataclass(frozen=True)
class Job:
    """One LIGGGHTS run: its folder (relative to the campaign's), what it is, and what it needs first."""

    folder: str
    kind: str  # settle or pressure
    seed_index: int
    insertion_seed: int
    setpoint_kpa: float | None = None
    plan_index: int | None = None
    after: str | None = None  # the settle job of this seed (its history opens the cycle's traces)
    restart_from: str | None = None  # the job whose restart file this one reads (the settle job, or the previous
    # cycle on a reused bed)
    bed_cycle: int = 0  # place of this cycle on its bed (0: the first, or a fresh bed)
    writes_restart: bool = False  # a later cycle reuses this one's bed

    @property
    def stage(self) -> int:
        """Jobs of one stage run side by side once the previous stage has finished: 0 the settle runs, then the
        pressure runs by their place on their bed."""
        return 0 if self.kind == "settle" else 1 + self.bed_cycle


def plan_jobs(model: DemModel) -> list[Job]:
    """Every job of the campaign in an order that runs: each seed's settle before its pressure runs, and on a
    reused bed each cycle after the one before it."""
    jobs = []
    index = 0
    n_sp = len(model.setpoints_kpa)
    for k in range(model.n_seeds):
        settle = f"seed{k + 1:02d}"
        jobs.append(Job(settle, "settle", k, insertion_seed(k)))
        previous = settle
        for i, sp in enumerate(model.setpoints_kpa):
            index += 1
            folder = f"{settle}/p{index:04d}"
            if model.consecutive:
                jobs.append(Job(folder, "pressure", k, insertion_seed(k), sp, index, settle, previous, i,
                                writes_restart=i < n_sp - 1))
                previous = folder
            else:
                jobs.append(Job(folder, "pressure", k, insertion_seed(k), sp, index, settle, settle))
    return jobs


def job_deck(model: DemModel, job: Job) -> str:
    if job.kind == "settle":
        return settle_deck(model, job.seed_index, history=HISTORY, restart=RESTART)
    assert job.setpoint_kpa is not None and job.restart_from is not None
    src = f"../{job.restart_from.rpartition('/')[2]}/{RECYCLED}" if job.bed_cycle else f"../{RESTART}"
    return pressure_deck(model, job.setpoint_kpa, history=HISTORY, restart=src, bed_cycle=job.bed_cycle,
                         write_restart=RECYCLED if job.writes_restart else None)


def write_job(root: Path, model: DemModel, job: Job) -> tuple[Path, str]:
    """The job's folder under root with its deck and meshes; returns the folder and the deck's text."""
    folder = root / job.folder
    folder.mkdir(parents=True, exist_ok=True)
    deck = job_deck(model, job)
    (folder / DECK).write_text(deck)
    for name, text in mesh_texts(model).items():
        (folder / name).write_text(text)
    return folder, deck


def write_jobs(campaign_path: str | Path, out_dir: str | Path, scale: str = "ci", seeds: int | None = None,
               np: int = 1, effects: Sequence[DemEffect] = ()) -> tuple[list[Job], int]:
    """Writes every job's deck and meshes under out_dir and `run_all.sh` (mpirun -np `np`); runs nothing.
    Refuses a folder that already holds files (nothing is overwritten). Returns the jobs and the campaign's
    particle steps."""
    if np < 1:
        raise ValueError(f"--np {np}: must be at least 1")
    campaign = load_campaign(campaign_path)
    check_combination(list(effects))
    model = build_model(campaign, get_scale(scale), seeds, effects=tuple(effects))
    root = Path(out_dir)
    if root.exists() and any(root.iterdir()):
        raise FileExistsError(f"{root} is not empty: choose a new folder for the decks")
    root.mkdir(parents=True, exist_ok=True)
    jobs = plan_jobs(model)
    for job in jobs:
        write_job(root, model, job)
    run = "liggghts" if np == 1 else f"mpirun -np {np} liggghts"
    lines = ["#!/bin/sh", f"# {len(jobs)} LIGGGHTS jobs of campaign {campaign.name!r} at {scale} scale, in order:",
             "# each seed's settle run writes settled.restart, which its pressure runs read (on a reused bed: "
             f"each cycle reads the previous one's {RECYCLED}).", "set -e",
             'cd "$(dirname "$0")"']
    for job in jobs:
        what = (f"settle, insertion seed {job.insertion_seed}" if job.kind == "settle"
                else f"{job.setpoint_kpa:g} kPa on {job.restart_from}'s bed")
        lines.append(f"( cd {shlex.quote(job.folder)} && {run} -in {DECK} -log {LOG} > screen.txt )  # {what}")
    script = root / SCRIPT
    script.write_text("\n".join(lines) + "\n")
    script.chmod(0o755)
    return jobs, model.particle_steps
