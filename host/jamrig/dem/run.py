"""Runs LIGGGHTS on a deck (mpirun for several ranks, unbuffered stdout to a screen file) and reports progress."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from jamrig.dem.parse import LogSummary, parse_log

LIGGGHTS = "liggghts"
POLL_S = 0.25
SCREEN = "screen.txt"
LOG = "log.liggghts"


class LiggghtsError(RuntimeError):
    """LIGGGHTS is missing, failed, or stopped early; the message carries its error lines."""


@dataclass(frozen=True)
class LiggghtsRun:
    """One finished LIGGGHTS run."""

    workdir: Path
    deck_name: str
    command: tuple[str, ...]
    ranks: int
    wall_s: float
    screen_text: str
    log: LogSummary


def liggghts_command(deck_name: str, ranks: int = 1, executable: str = LIGGGHTS) -> list[str]:
    """The command line: `stdbuf -o0` so errors before an MPI_Abort reach the screen file; `mpirun` above 1 rank."""
    exe = shutil.which(executable)
    if exe is None:
        raise LiggghtsError(f"{executable!r} not found on PATH; install it with `apt-get install liggghts`")
    stdbuf = shutil.which("stdbuf")
    base = ([stdbuf, "-o0"] if stdbuf else []) + [exe, "-in", deck_name, "-log", LOG]
    if ranks <= 1:
        return base
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        raise LiggghtsError(f"--np {ranks} needs mpirun; install it with `apt-get install openmpi-bin`")
    cmd = [mpirun, "--allow-run-as-root", "-np", str(ranks)]
    if ranks > (os.cpu_count() or 1):
        cmd.append("--oversubscribe")
    return cmd + base


def _last_step(history: Path) -> int:
    """Step of the last complete line of a history file (0 when none yet)."""
    try:
        with history.open("rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - 512))
            tail = fh.read().decode(errors="replace")
    except FileNotFoundError:
        return 0
    for line in reversed(tail.splitlines()[:-1] if not tail.endswith("\n") else tail.splitlines()):
        parts = line.split()
        if parts and parts[0].isdigit():
            return int(parts[0])
    return 0


def run_liggghts(workdir: Path, deck_name: str, ranks: int = 1, history_name: str = "history.txt",
                 on_step: Callable[[int], None] | None = None, timeout_s: float | None = None) -> LiggghtsRun:
    """Runs the deck in `workdir` (screen to SCREEN); calls `on_step(step)` as the history file grows."""
    cmd = liggghts_command(deck_name, ranks)
    t0 = time.monotonic()
    with (workdir / SCREEN).open("wb") as screen:
        proc = subprocess.Popen(cmd, cwd=workdir, stdout=screen, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        try:
            while proc.poll() is None:
                time.sleep(POLL_S)
                if on_step is not None:
                    on_step(_last_step(workdir / history_name))
                if timeout_s is not None and time.monotonic() - t0 > timeout_s:
                    proc.kill()
                    proc.wait()
                    raise LiggghtsError(f"{workdir / deck_name}: still running after {timeout_s:g} s, killed")
        except BaseException:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            raise
    wall = time.monotonic() - t0
    text = (workdir / SCREEN).read_text(errors="replace")
    log = parse_log(text)
    if proc.returncode != 0 or log.errors:
        tail = "\n".join(text.splitlines()[-15:])
        what = "; ".join(log.errors) or f"exit status {proc.returncode}"
        raise LiggghtsError(f"LIGGGHTS failed on {workdir / deck_name}: {what}\n--- last screen lines ---\n{tail}")
    if on_step is not None:
        on_step(_last_step(workdir / history_name))
    return LiggghtsRun(workdir=workdir, deck_name=deck_name, command=tuple(cmd), ranks=ranks, wall_s=wall,
                       screen_text=text, log=log)
