"""`jamrig dem`: runs a campaign's DEM model (settle once per seed, one pressure run per cycle) into a recording."""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from jamrig.campaign.config import load_campaign
from jamrig.dem.deck import build_model, mesh_texts
from jamrig.dem.jobs import DECK, HISTORY, plan_jobs, write_job
from jamrig.dem.parse import parse_history
from jamrig.dem.record import (
    CycleRun,
    DemRecordingWriter,
    now_iso,
    open_recording,
    write_cycle,
    write_settle_provenance,
)
from jamrig.dem.run import LOG, LiggghtsRun, run_liggghts
from jamrig.dem.scale import get_scale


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


def _log_text(run: LiggghtsRun) -> str:
    path = run.workdir / LOG
    return path.read_text(errors="replace") if path.exists() else run.screen_text


def run_dem(campaign_path: str | Path, out: str | Path, scale: str = "ci", np: int = 1, seeds: int | None = None,
            progress: bool = True, workdir: str | Path | None = None) -> Path:
    """Runs the DEM campaign and writes the recording `out`; returns its path.

    `seeds` insertion patterns per setpoint (default: the scale's), `np` MPI ranks per LIGGGHTS run,
    `workdir` keeps the decks and LIGGGHTS outputs there (default: a temporary folder, removed after).
    Raises CampaignError, UnstableTimestepError, LiggghtsError or FileExistsError before writing anything
    wrong; a recording interrupted by a failing run ends `interrupted: ...` with the cycles done so far.
    """
    campaign = load_campaign(campaign_path)
    if np < 1:
        raise ValueError(f"--np {np}: must be at least 1")
    if seeds is not None and seeds < 1:
        raise ValueError(f"--seeds {seeds}: must be at least 1")
    model = build_model(campaign, get_scale(scale), seeds)
    out = Path(out)
    if out.exists():
        raise FileExistsError(f"{out} exists; choose another --out")
    out.parent.mkdir(parents=True, exist_ok=True)
    base = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="jamrig-dem-"))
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
    if progress:
        for line in model.notes:
            print(f"dem: {line}", file=sys.stderr)
    writer: DemRecordingWriter | None = None
    t_start = time.monotonic()
    particle_steps = 0
    loop_s = 0.0
    try:
        for sjob in (j for j in jobs if j.kind == "settle"):
            k, seed = sjob.seed_index, sjob.insertion_seed
            sdir, deck = write_job(base, model, sjob)
            bar.set_postfix_str(f"seed {k + 1}/{model.n_seeds}: insert, settle, cube in")
            srun = run_liggghts(sdir, DECK, np, HISTORY, prog.step_cb(0))
            particle_steps += srun.log.particle_steps
            loop_s += srun.log.loop_s
            settle_text = (sdir / HISTORY).read_text()
            settle = parse_history(settle_text, str(sdir / HISTORY))
            if srun.log.inserted != model.bed.n_beads:
                raise ValueError(f"{sdir}: LIGGGHTS inserted {srun.log.inserted} of {model.bed.n_beads} beads")
            prog.finish_run(model.steps.settle_run, f"seed {k + 1} settled in {srun.wall_s:.1f} s")
            if writer is None:
                writer = open_recording(out, campaign, model, plan, srun.log.version, mesh_texts(model))
            write_settle_provenance(writer, k, seed, deck, _log_text(srun), settle_text, srun.wall_s)
            for pjob in (j for j in jobs if j.kind == "pressure" and j.after == sjob.folder):
                sp = float(pjob.setpoint_kpa or 0.0)
                pdir, pdeck = write_job(base, model, pjob)
                bar.set_postfix_str(f"{sp:g} kPa seed {k + 1}")
                started = now_iso()
                prun = run_liggghts(pdir, DECK, np, HISTORY, prog.step_cb(model.steps.settle_run))
                particle_steps += prun.log.particle_steps
                loop_s += prun.log.loop_s
                htext = (pdir / HISTORY).read_text()
                cycle = write_cycle(writer, model, campaign, CycleRun(
                    plan_index=int(pjob.plan_index or 0), setpoint_kpa=sp, seed_index=k, insertion_seed=seed,
                    settle=settle, pressure=parse_history(htext, str(pdir / HISTORY)), deck=pdeck,
                    log_text=_log_text(prun), history_text=htext, started=started, wall_s=prun.wall_s))
                prog.finish_run(model.steps.pressure_run,
                                f"{sp:g} kPa seed {k + 1}: peak {cycle.peak_force_n:.2f} N ({prun.wall_s:.1f} s)")
    except BaseException as exc:
        bar.close()
        if writer is not None:
            reason = "aborted" if isinstance(exc, KeyboardInterrupt) else f"interrupted: {type(exc).__name__}: {exc}"
            writer.finish(reason.splitlines()[0][:300], run_events=[{"kind": "end", "time": now_iso(),
                                                                     "ended": reason[:2000]}])
        raise
    bar.close()
    wall = time.monotonic() - t_start
    assert writer is not None
    rate = particle_steps / loop_s if loop_s > 0 else float("nan")
    writer.add_text("dem", {}, {"wall_s": wall, "liggghts_loop_s": loop_s, "particle_steps": particle_steps,
                                "particle_steps_per_s": rate, "ranks": np})
    writer.finish("complete", run_events=[{"kind": "end", "time": now_iso(), "ended": "complete",
                                           "wall_s": round(wall, 3), "particle_steps_per_s": round(rate)}])
    if progress:
        print(f"dem: {len(plan)} cycles in {wall:.1f} s wall, {particle_steps:.3g} particle steps at "
              f"{rate:.3g} particle-steps/s on {np} rank(s); recording {out}", file=sys.stderr)
    if workdir is None:
        shutil.rmtree(base, ignore_errors=True)
    return out
