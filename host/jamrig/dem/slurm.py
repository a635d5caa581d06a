"""DEM jobs on Slurm: each stage (the seeds' settle runs, then the pressure runs that read their restart files; on
reused beds, the first cycle of every seed, then the second, ...) is one `sbatch` job array written and tracked
here; each array waits for the one before (afterok).

Every array task runs LIGGGHTS in its job's folder (`mpirun -np $SLURM_NTASKS` above one rank) and writes
`exit_status` and `wall_s` there, so the state of a campaign is on disk: a job whose folder holds exit status 0 is
finished and is not submitted again. The folders must be on a file system the compute nodes share (a cluster's
home or scratch). `squeue` says when the arrays have left the queue; the status files say how each task ended
(no accounting database needed).
"""

from __future__ import annotations

import getpass
import os
import re
import shlex
import shutil
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from jamrig.dem.jobs import DECK, HISTORY, Job
from jamrig.dem.run import LOG, SCREEN, LiggghtsError

# LIGGGHTS 3.8 particle-steps per second per rank, the range DEM.md's measured cost gives (ci pressure runs to the
# paper-scale dense proxy): the basis of the core-hour estimate printed before anything is submitted
RATE_PER_RANK = (3e6, 9e6)
STATUS = "exit_status"
WALL = "wall_s"
SLURM_DIR = "slurm"
POLL_S = 2.0
TIME_LIMIT = re.compile(r"^(\d+-)?\d{1,3}(:\d{2}){0,2}$")


@dataclass(frozen=True)
class SlurmOptions:
    """Where and how the array tasks run: partition (default: the cluster's), MPI ranks per LIGGGHTS run, the time
    limit of one task (Slurm's D-HH:MM:SS forms), an account to charge, and extra `sbatch` arguments."""

    partition: str | None = None
    ranks: int = 1
    time_limit: str = "01:00:00"
    account: str | None = None
    extra: tuple[str, ...] = field(default_factory=tuple)
    poll_s: float = POLL_S

    def __post_init__(self) -> None:
        if self.ranks < 1:
            raise ValueError(f"--np {self.ranks}: must be at least 1")
        if not TIME_LIMIT.match(self.time_limit):
            raise ValueError(f"--time-limit {self.time_limit!r}: use Slurm's forms, e.g. 30, 01:00:00 or 1-12:00:00")


def finished(folder: Path) -> bool:
    """The job in this folder ran to the end (exit status 0 and its history written)."""
    try:
        return (folder / STATUS).read_text().strip() == "0" and (folder / HISTORY).exists()
    except FileNotFoundError:
        return False


def job_wall_s(folder: Path) -> float:
    """Wall time the array task measured for its LIGGGHTS run (NaN when it did not say)."""
    try:
        return float((folder / WALL).read_text().strip())
    except (FileNotFoundError, ValueError):
        return float("nan")


def _tool(name: str) -> str:
    exe = shutil.which(name)
    if exe is None:
        raise LiggghtsError(f"--executor slurm needs {name!r} on PATH (Slurm's client commands; on Debian "
                            "`apt-get install slurm-client`, on a cluster the login node has them)")
    return exe


def array_script(root: Path, name: str, folders: Sequence[str], opts: SlurmOptions) -> str:
    """The sbatch script of one stage: task i runs the job in line i of its task list."""
    tasks = root / SLURM_DIR / f"{name}.tasks"
    lines = ["#!/bin/sh", f"#SBATCH --job-name={name}", f"#SBATCH --array=1-{len(folders)}",
             f"#SBATCH --ntasks={opts.ranks}", f"#SBATCH --time={opts.time_limit}",
             f"#SBATCH --output={root / SLURM_DIR}/{name}_%A_%a.out"]
    if opts.partition:
        lines.append(f"#SBATCH --partition={opts.partition}")
    if opts.account:
        lines.append(f"#SBATCH --account={opts.account}")
    root_flag = " --allow-run-as-root" if getpass.getuser() == "root" else ""
    run = ("stdbuf -o0 liggghts" if opts.ranks == 1
           else f'mpirun{root_flag} -np "$SLURM_NTASKS" stdbuf -o0 liggghts')
    lines += [
        f'folder=$(sed -n "${{SLURM_ARRAY_TASK_ID}}p" {shlex.quote(str(tasks))})',
        f'cd {shlex.quote(str(root))}/"$folder" || exit 1',
        f"rm -f {STATUS} {WALL}",
        "t0=$(date +%s.%N)",
        f"{run} -in {DECK} -log {LOG} > {SCREEN} 2>&1",
        "status=$?",
        f'echo "$(date +%s.%N) $t0" | awk \'{{printf "%.3f\\n", $1 - $2}}\' > {WALL}',
        f'echo "$status" > {STATUS}',
        'exit "$status"',
    ]
    return "\n".join(lines) + "\n"


def submit(root: Path, name: str, folders: Sequence[str], opts: SlurmOptions, after: str | None = None) -> str:
    """Writes the stage's task list and script under root/slurm and submits it; returns the array's job id."""
    sdir = root / SLURM_DIR
    sdir.mkdir(parents=True, exist_ok=True)
    (sdir / f"{name}.tasks").write_text("\n".join(folders) + "\n")
    script = sdir / f"{name}.sbatch"
    script.write_text(array_script(root, name, folders, opts))
    cmd = [_tool("sbatch"), "--parsable", *opts.extra]
    if after:
        cmd.append(f"--dependency=afterok:{after}")
    cmd.append(str(script))
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    if proc.returncode != 0:
        raise LiggghtsError(f"sbatch refused {script}: {proc.stderr.strip() or proc.stdout.strip()}")
    return proc.stdout.strip().split(";")[0]


def _queued(job_ids: Sequence[str]) -> int:
    proc = subprocess.run([_tool("squeue"), "-h", "-o", "%i %t", "-j", ",".join(job_ids)], capture_output=True,
                          text=True, timeout=60)
    if proc.returncode != 0:
        if "Invalid job id" in proc.stderr:
            return 0  # gone from the controller's memory: finished long ago
        raise LiggghtsError(f"squeue failed: {proc.stderr.strip()}")
    return len([ln for ln in proc.stdout.splitlines() if ln.strip()])


def cancel(job_ids: Sequence[str]) -> None:
    """scancel the arrays (an interrupted `jamrig dem` does not leave them running)."""
    if job_ids and shutil.which("scancel"):
        subprocess.run(["scancel", *job_ids], capture_output=True, timeout=60)


def run_jobs(root: Path, jobs: Sequence[Job], opts: SlurmOptions, stage_name: str,
             on_poll: Callable[[int, int], None] | None = None, timeout_s: float | None = None) -> list[str]:
    """Submits the unfinished jobs, one array per stage (the settle runs, then the pressure runs; on reused beds one
    array per cycle of the seeds' sequences), each after the one before (afterok), and waits until all have left
    the queue; raises LiggghtsError naming every task that did not end with status 0. Returns the job ids
    (empty when every job had already finished). `on_poll(done, total)` reports progress."""
    stages = sorted({j.stage for j in jobs})
    chained = len(stages) > 2  # cycles on reused beds: one array per place in the seeds' sequences
    ids: list[str] = []
    todo: list[Path] = []
    try:
        for stage in stages:
            folders = [j.folder for j in jobs if j.stage == stage and not finished(root / j.folder)]
            if not folders:
                continue
            suffix = "settle" if stage == 0 else f"cycle{stage}" if chained else "pressure"
            ids.append(submit(root, f"{stage_name}-{suffix}", folders, opts, after=ids[-1] if ids else None))
            todo += [root / f for f in folders]
        t0 = time.monotonic()
        while ids and _queued(ids) > 0:
            if on_poll is not None:
                on_poll(sum(finished(f) for f in todo), len(todo))
            if timeout_s is not None and time.monotonic() - t0 > timeout_s:
                raise LiggghtsError(f"Slurm arrays {', '.join(ids)} still queued or running after {timeout_s:g} s")
            time.sleep(opts.poll_s)
    except BaseException:
        cancel(ids)
        raise
    failed = [j.folder for j in jobs if not finished(root / j.folder)]
    if failed:
        notes = []
        for f in failed[:5]:
            status = root / f / STATUS
            screen = root / f / SCREEN
            why = (f"exit status {status.read_text().strip()}" if status.exists()
                   else "never ran (a dependency failed, or the task was cancelled or timed out)")
            tail = "\n    ".join(screen.read_text(errors="replace").splitlines()[-5:]) if screen.exists() else ""
            notes.append(f"  {f}: {why}" + (f"\n    {tail}" if tail else ""))
        raise LiggghtsError(f"{len(failed)} of {len(jobs)} DEM jobs did not finish on Slurm (arrays "
                            f"{', '.join(ids) or 'none'}; task output under {root / SLURM_DIR}):\n" + "\n".join(notes)
                            + "\nrun the same command again to submit only the unfinished jobs")
    return ids


def core_hours(particle_steps: float) -> tuple[float, float]:
    """(low, high) core-hours for this many particle steps at RATE_PER_RANK, assuming ideal strong scaling (more
    ranks per job shorten the wall time, not the core-hours; a real MPI job spends more)."""
    return particle_steps / RATE_PER_RANK[1] / 3600.0, particle_steps / RATE_PER_RANK[0] / 3600.0


def environment_note() -> str:
    """Which Slurm the client commands talk to (SLURM_CONF when set)."""
    conf = os.environ.get("SLURM_CONF")
    return f"Slurm configuration {conf}" if conf else "the cluster's default Slurm configuration"
