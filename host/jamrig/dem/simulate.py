"""`jamrig dem`: runs a campaign's DEM model (settle once per seed, one pressure run per cycle) into a recording."""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from jamrig.campaign.config import Campaign, load_campaign
from jamrig.dem import slurm
from jamrig.dem.beds import BedCache, bed_cache
from jamrig.dem.deck import DemModel, build_model, mesh_texts
from jamrig.dem.effects import DemEffect, check_combination, provenance
from jamrig.dem.jobs import DECK, HISTORY, Job, job_deck, plan_jobs, write_job
from jamrig.dem.parse import History, LogSummary, parse_history, parse_log
from jamrig.dem.record import (
    CycleRun,
    DemRecordingWriter,
    now_iso,
    open_recording,
    write_cycle,
    write_settle_provenance,
)
from jamrig.dem.run import LOG, SCREEN, LiggghtsError, run_liggghts
from jamrig.dem.scale import get_scale
from jamrig.dem.slurm import SlurmOptions


@dataclass
class _Progress:
    """tqdm bar over all time steps of the campaign on a terminal; one line per finished run otherwise."""

    bar: tqdm
    lines: bool  # print a line per finished run (progress wanted, no terminal for the bar)
    done_steps: int = 0

    def step_cb(self, first_step: int) -> Callable[[int], None]:
        def cb(step: int) -> None:
            if step > first_step:
                self.bar.n = self.done_steps + step - first_step
                self.bar.refresh()
        return cb

    def finish_run(self, steps: int, label: str) -> None:
        self.done_steps += steps
        self.bar.n = self.done_steps
        self.bar.set_postfix_str(label)
        if self.lines:
            print(f"dem: {label}", file=sys.stderr, flush=True)


def _log_text(folder: Path) -> str:
    log, screen = folder / LOG, folder / SCREEN
    if log.exists():
        return log.read_text(errors="replace")
    return screen.read_text(errors="replace") if screen.exists() else ""


@dataclass
class _Done:
    """A finished job as its folder holds it (however it was run)."""

    folder: Path
    log: LogSummary
    wall_s: float
    history_text: str

    @classmethod
    def read(cls, folder: Path, wall_s: float) -> _Done:
        screen = folder / SCREEN
        log = parse_log(screen.read_text(errors="replace") if screen.exists() else "")
        if log.errors:
            raise LiggghtsError(f"LIGGGHTS failed in {folder}: {'; '.join(log.errors)}")
        return cls(folder, log, wall_s, (folder / HISTORY).read_text())


@dataclass
class _Gather:
    """Writes finished jobs into the recording in plan order (the recording opens with the first settle)."""

    out: Path
    campaign: Campaign
    model: DemModel
    plan: list[dict]
    writer: DemRecordingWriter | None = None
    particle_steps: int = 0
    loop_s: float = 0.0
    settled: dict[str, History] = field(default_factory=dict)
    reused: int = 0  # settles whose bed came from the cache

    def settle(self, job: Job, deck: str, done: _Done, reused: str = "") -> None:
        self.particle_steps += done.log.particle_steps
        self.loop_s += done.log.loop_s
        if done.log.inserted != self.model.bed.n_beads:
            raise ValueError(f"{done.folder}: LIGGGHTS inserted {done.log.inserted} of {self.model.bed.n_beads} "
                             "beads")
        self.settled[job.folder] = parse_history(done.history_text, str(done.folder / HISTORY))
        if self.writer is None:
            self.writer = open_recording(self.out, self.campaign, self.model, self.plan, done.log.version,
                                         mesh_texts(self.model))
        write_settle_provenance(self.writer, job.seed_index, job.insertion_seed, deck, _log_text(done.folder),
                                done.history_text, done.wall_s, reused)
        self.reused += bool(reused)

    def pressure(self, job: Job, deck: str, done: _Done, started: str) -> float:
        assert self.writer is not None and job.after is not None
        self.particle_steps += done.log.particle_steps
        self.loop_s += done.log.loop_s
        cycle = write_cycle(self.writer, self.model, self.campaign, CycleRun(
            plan_index=int(job.plan_index or 0), setpoint_kpa=float(job.setpoint_kpa or 0.0),
            seed_index=job.seed_index, insertion_seed=job.insertion_seed, settle=self.settled[job.after],
            pressure=parse_history(done.history_text, str(done.folder / HISTORY)), deck=deck,
            log_text=_log_text(done.folder), history_text=done.history_text, started=started, wall_s=done.wall_s,
            step_offset=self.model.cycle_start_step(job.bed_cycle) - self.model.steps.settle_run))
        return float(cycle.peak_force_n)


def _settle(sdir: Path, deck: str, model: DemModel, np: int, prog: _Progress, cache: BedCache | None
            ) -> tuple[float, str]:
    """Run the settle deck in sdir, or copy its bed from the cache; (wall seconds of the settle, cache key or "")"""
    if cache is None:
        return run_liggghts(sdir, DECK, np, HISTORY, prog.step_cb(0)).wall_s, ""
    key = cache.key(deck, mesh_texts(model), np)
    with cache.claim(key):
        wall = cache.restore(key, sdir)
        if wall is not None:
            return wall, key
        wall = run_liggghts(sdir, DECK, np, HISTORY, prog.step_cb(0)).wall_s
        cache.store(key, sdir, wall)
    return wall, ""


def _run_local(base: Path, jobs: list[Job], model: DemModel, np: int, prog: _Progress, gather: _Gather,
               cache: BedCache | None) -> None:
    """Each job in order on this machine, written into the recording as it finishes."""
    for sjob in (j for j in jobs if j.kind == "settle"):
        k = sjob.seed_index
        sdir, deck = write_job(base, model, sjob)
        prog.bar.set_postfix_str(f"seed {k + 1}/{model.n_seeds}: insert, settle, cube in")
        wall, reused = _settle(sdir, deck, model, np, prog, cache)
        gather.settle(sjob, deck, _Done.read(sdir, wall), reused)
        prog.finish_run(model.steps.settle_run, f"seed {k + 1}: settled bed reused from the cache" if reused
                        else f"seed {k + 1} settled in {wall:.1f} s")
        for pjob in (j for j in jobs if j.kind == "pressure" and j.after == sjob.folder):
            sp = float(pjob.setpoint_kpa or 0.0)
            pdir, pdeck = write_job(base, model, pjob)
            prog.bar.set_postfix_str(f"{sp:g} kPa seed {k + 1}")
            started = now_iso()
            prun = run_liggghts(pdir, DECK, np, HISTORY, prog.step_cb(model.cycle_start_step(pjob.bed_cycle)))
            peak = gather.pressure(pjob, pdeck, _Done.read(pdir, prun.wall_s), started)
            prog.finish_run(model.steps.pressure_run, f"{sp:g} kPa seed {k + 1}: peak {peak:.2f} N "
                            f"({prun.wall_s:.1f} s)")


def _run_slurm(base: Path, jobs: list[Job], model: DemModel, opts: SlurmOptions, prog: _Progress,
               gather: _Gather, name: str) -> list[str]:
    """Every unfinished job submitted as Slurm job arrays and waited for; then all gathered in plan order."""
    decks = {}
    for job in jobs:
        deck = job_deck(model, job)
        old = base / job.folder / DECK
        if old.exists() and old.read_text() != deck:
            raise FileExistsError(f"{old} holds another job (another campaign, scale, seeds or effects) than this "
                                  "run would write: give another --jobs-dir (or --out) for this one")
        if slurm.finished(base / job.folder):
            decks[job.folder] = deck  # finished with this very deck: its folder is left as it ran
        else:
            decks[job.folder] = write_job(base, model, job)[1]
    total = len(jobs)

    def poll(done: int, todo: int) -> None:
        prog.bar.set_postfix_str(f"Slurm: {total - todo + done}/{total} jobs finished")
        prog.bar.refresh()

    ids = slurm.run_jobs(base, jobs, opts, name, on_poll=poll)
    for job in jobs:
        done = _Done.read(base / job.folder, slurm.job_wall_s(base / job.folder))
        if job.kind == "settle":
            gather.settle(job, decks[job.folder], done)
            prog.finish_run(model.steps.settle_run, f"seed {job.seed_index + 1} settled")
        else:
            peak = gather.pressure(job, decks[job.folder], done, now_iso())
            prog.finish_run(model.steps.pressure_run, f"{job.setpoint_kpa:g} kPa seed {job.seed_index + 1}: "
                            f"peak {peak:.2f} N")
    return ids


def run_dem(campaign_path: str | Path, out: str | Path, scale: str = "ci", np: int = 1, seeds: int | None = None,
            progress: bool = True, workdir: str | Path | None = None, executor: str = "local",
            slurm_options: SlurmOptions | None = None, effects: Sequence[DemEffect] = (),
            reuse_beds: bool = True) -> Path:
    """Runs the DEM campaign and writes the recording `out`; returns its path.

    `seeds` insertion patterns per setpoint (default: the scale's), `np` MPI ranks per LIGGGHTS run,
    `workdir` keeps the decks and LIGGGHTS outputs there (default: a temporary folder, removed after, for the
    local executor; `OUT.jobs` beside the recording for Slurm, which needs them on a shared file system and
    resumes from them: finished jobs are not run again). `executor` is `local` (one job after another here) or
    `slurm` (job arrays, `slurm_options`). `effects` switches named physics on in the pressure runs (effects.py),
    recorded in the file (`/dem` attr `effects`). `reuse_beds`: the local executor takes each seed's settled bed
    from the cache of settled beds (beds.py) when it holds it, and keeps the ones it settles there.
    Raises CampaignError, UnstableTimestepError, LiggghtsError or FileExistsError before writing anything
    wrong; a recording interrupted by a failing run ends `interrupted: ...` with the cycles done so far.
    """
    campaign = load_campaign(campaign_path)
    if np < 1:
        raise ValueError(f"--np {np}: must be at least 1")
    if seeds is not None and seeds < 1:
        raise ValueError(f"--seeds {seeds}: must be at least 1")
    if executor not in ("local", "slurm"):
        raise ValueError(f"--executor {executor!r}: local or slurm")
    check_combination(list(effects))
    model = build_model(campaign, get_scale(scale), seeds, effects=tuple(effects))
    out = Path(out)
    if out.exists():
        raise FileExistsError(f"{out} exists; choose another --out")
    out.parent.mkdir(parents=True, exist_ok=True)
    if workdir is not None:
        base = Path(workdir)
    elif executor == "slurm":
        base = out.with_name(out.name + ".jobs")
    else:
        base = Path(tempfile.mkdtemp(prefix="jamrig-dem-"))
    base.mkdir(parents=True, exist_ok=True)
    jobs = plan_jobs(model)
    plan = [{"index": j.plan_index, "setpoint_kpa": j.setpoint_kpa, "repeat": j.seed_index + 1}
            for j in jobs if j.kind == "pressure"]
    total = model.n_seeds * model.steps.settle_run + len(plan) * model.steps.pressure_run
    on_tty = sys.stderr.isatty()
    bar = tqdm(total=total, unit="step", unit_scale=True, dynamic_ncols=True, file=sys.stderr,
               disable=not (progress and on_tty),
               desc=f"dem {model.scale}", bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}] "
               "{postfix}")
    prog = _Progress(bar, lines=progress and not on_tty)
    opts = slurm_options or SlurmOptions(ranks=np)
    if progress:
        for line in model.notes:
            print(f"dem: {line}", file=sys.stderr)
        for e in model.effects:
            print(f"dem: effect {e.label()} in every pressure run", file=sys.stderr)
        if executor == "slurm":
            todo = sum(not slurm.finished(base / j.folder) for j in jobs)
            lo, hi = slurm.core_hours(model.particle_steps)
            print(f"dem: Slurm, {slurm.environment_note()}: {todo} of {len(jobs)} jobs to run in {base} "
                  f"({opts.ranks} rank(s) each, time limit {opts.time_limit}"
                  f"{', partition ' + opts.partition if opts.partition else ''}); the whole campaign is "
                  f"{model.particle_steps:.3g} particle steps, {lo:.3g}-{hi:.3g} core-hours at "
                  f"{slurm.RATE_PER_RANK[0]:.0e}-{slurm.RATE_PER_RANK[1]:.0e} particle-steps/s per rank",
                  file=sys.stderr)
    gather = _Gather(out, campaign, model, plan)
    t_start = time.monotonic()
    slurm_ids: list[str] = []
    try:
        if executor == "slurm":
            slurm_ids = _run_slurm(base, jobs, model, opts, prog, gather, f"jamrig-{_slug(campaign.name)}")
        else:
            _run_local(base, jobs, model, np, prog, gather, bed_cache(reuse_beds))
    except BaseException as exc:
        bar.close()
        if gather.writer is not None:
            reason = "aborted" if isinstance(exc, KeyboardInterrupt) else f"interrupted: {type(exc).__name__}: {exc}"
            gather.writer.finish(reason.splitlines()[0][:300], run_events=[
                {"kind": "end", "time": now_iso(), "ended": reason[:2000]}])
        raise
    bar.close()
    wall = time.monotonic() - t_start
    writer = gather.writer
    assert writer is not None
    rate = gather.particle_steps / gather.loop_s if gather.loop_s > 0 else float("nan")
    ranks = opts.ranks if executor == "slurm" else np
    writer.add_text("dem", {}, {"wall_s": wall, "liggghts_loop_s": gather.loop_s,
                                "particle_steps": gather.particle_steps, "particle_steps_per_s": rate,
                                "ranks": ranks, "executor": executor, "slurm_jobs": ",".join(slurm_ids),
                                "settles_reused": gather.reused,
                                "jobs_dir": str(base) if workdir is not None or executor == "slurm" else "",
                                "effects": provenance(list(model.effects))})
    writer.finish("complete", run_events=[{"kind": "end", "time": now_iso(), "ended": "complete",
                                           "wall_s": round(wall, 3), "particle_steps_per_s": round(rate)}])
    if progress:
        print(f"dem: {len(plan)} cycles in {wall:.1f} s wall, {gather.particle_steps:.3g} particle steps at "
              f"{rate:.3g} particle-steps/s on {ranks} rank(s) ({executor}); recording {out}", file=sys.stderr)
    if workdir is None and executor == "local":
        shutil.rmtree(base, ignore_errors=True)
    return out


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in name.lower()).strip("-")[:40] or "campaign"
