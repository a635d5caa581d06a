"""Parses LIGGGHTS output: the `fix print ... file` cube-force history and the screen/log text."""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from jamrig.dem.deck import HISTORY_COLUMNS


class LiggghtsOutputError(ValueError):
    """The output is not what the deck writes (names the line and what is wrong)."""


@dataclass
class History:
    """The columns of one `fix print` history file (HISTORY_COLUMNS), one row per printed step."""

    columns: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __len__(self) -> int:
        return len(self.columns["step"])


def parse_history(text: str, source: str = "<history>") -> History:
    """Reads the history; a cut-off last line (run killed mid-write) is dropped, any other bad line raises."""
    lines = text.splitlines()
    if not lines or not lines[0].startswith("#"):
        raise LiggghtsOutputError(f"{source}: line 1 must be the '# {' '.join(HISTORY_COLUMNS)}' title")
    names = lines[0].lstrip("#").split()
    if tuple(names) != HISTORY_COLUMNS:
        raise LiggghtsOutputError(f"{source}: line 1 has columns {names}, expected {list(HISTORY_COLUMNS)}")
    rows: list[list[float]] = []
    body = [(i + 2, line) for i, line in enumerate(lines[1:]) if line.strip()]
    for k, (lineno, line) in enumerate(body):
        parts = line.split()
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) != len(HISTORY_COLUMNS) or not np.all(np.isfinite(values)):
            if k == len(body) - 1 and not text.endswith("\n"):
                break  # the last line was being written when the run stopped
            raise LiggghtsOutputError(f"{source}: line {lineno}: expected {len(HISTORY_COLUMNS)} finite numbers, "
                                      f"got {line.strip()!r}")
        rows.append(values)
    arr = np.asarray(rows, dtype=np.float64).reshape(-1, len(HISTORY_COLUMNS))
    cols = {name: arr[:, i] for i, name in enumerate(HISTORY_COLUMNS)}
    cols["step"] = cols["step"].astype(np.int64)
    cols["phase"] = cols["phase"].astype(np.int64)
    cols["atoms"] = cols["atoms"].astype(np.int64)
    if len(arr) > 1 and np.any(np.diff(cols["step"]) <= 0):
        bad = int(np.flatnonzero(np.diff(cols["step"]) <= 0)[0])
        raise LiggghtsOutputError(f"{source}: step {cols['step'][bad + 1]} after {cols['step'][bad]}: steps must rise")
    return History(cols)


@dataclass(frozen=True)
class RunSegment:
    """One `run` command as the log reports it."""

    loop_s: float
    procs: int
    steps: int
    atoms: int

    @property
    def particle_steps_per_s(self) -> float:
        return self.steps * self.atoms / self.loop_s if self.loop_s > 0 else float("nan")


@dataclass
class LogSummary:
    """What the screen/log says: version, runs, inserted beads, the time-step check, warnings, errors."""

    version: str = ""
    segments: list[RunSegment] = field(default_factory=list)
    inserted: int = 0
    rayleigh_fraction: float = float("nan")  # from `fix check/timestep/gran` (thermo column ts[1])
    hertz_fraction: float = float("nan")  # largest ts[2] seen
    warnings: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)

    @property
    def steps(self) -> int:
        return sum(s.steps for s in self.segments)

    @property
    def loop_s(self) -> float:
        return sum(s.loop_s for s in self.segments)

    @property
    def particle_steps(self) -> int:
        return sum(s.steps * s.atoms for s in self.segments)

    @property
    def particle_steps_per_s(self) -> float:
        t = self.loop_s
        return self.particle_steps / t if t > 0 else float("nan")


_LOOP = re.compile(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms")
_VERSION = re.compile(r"^LIGGGHTS \(Version (.+?)[,)]")
_INSERTED = re.compile(r"inserted (\d+) particle templates")


def parse_log(text: str) -> LogSummary:
    """Summarises LIGGGHTS screen or log text."""
    out = LogSummary()
    header: list[str] | None = None
    for raw in text.splitlines():
        line = raw.strip()
        if m := _VERSION.match(line):
            out.version = m.group(1)
        elif m := _LOOP.match(line):
            out.segments.append(RunSegment(float(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4))))
            header = None
        elif m := _INSERTED.search(line):
            if "so far" not in line:
                out.inserted += int(m.group(1))
        elif line.startswith("WARNING"):
            out.warnings.append(line)
        elif line.startswith("ERROR"):
            out.errors.append(line)
        elif line.startswith("Step ") or line == "Step":
            header = line.split()
        elif header is not None:
            parts = line.split()
            if len(parts) != len(header):
                continue
            try:
                row = dict(zip(header, (float(p) for p in parts), strict=True))
            except ValueError:
                continue
            if row.get("Atoms", 0.0) > 0:
                if "ts[1]" in row and row["ts[1]"] > 0:
                    out.rayleigh_fraction = row["ts[1]"]
                if "ts[2]" in row and row["ts[2]"] > 0:
                    h = out.hertz_fraction
                    out.hertz_fraction = row["ts[2]"] if h != h else max(h, row["ts[2]"])
    return out
