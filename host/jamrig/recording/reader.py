"""Reads recordings into memory, with clear errors for files that are not jamrig recordings."""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from jamrig.recording.model import SCHEMA, TRACE_COLUMNS, CycleData
from jamrig.recording.transaction import UnsafePath, recover, undo_path

if TYPE_CHECKING:
    import pandas as pd

TRACE_CSV_COLUMNS = ["setpoint_kpa", "repeat", "t_s", "position_mm", "pressure_kpa", "force_n", "phase"]
SUMMARY_CSV_COLUMNS = ["setpoint_kpa", "repeat", "peak_force_n"]


PHYSICAL_COLUMNS = ("t_s", "position_mm", "pressure_kpa", "force_n", "phase")


class RecordingError(ValueError):
    """The file is missing, unreadable or not a jamrig recording."""


@dataclass
class Recording:
    path: Path
    attrs: dict[str, object]
    cycles: list[CycleData]
    link: dict[str, float] = field(default_factory=dict)  # summed over the run and its resumed runs
    run_events: list[dict] = field(default_factory=list)
    link_runs: list[dict] = field(default_factory=list)  # each run's own link counters, first run first

    @property
    def plan(self) -> list[dict]:
        return json.loads(str(self.attrs.get("plan", "[]")))

    @property
    def ended(self) -> str:
        return str(self.attrs.get("ended", ""))

    def complete(self) -> list[CycleData]:
        """The complete cycles, one per (setpoint, repeat): a later copy of one (a merged or edited file) is
        left out here, and so of every export and analysis, and listed by `duplicates()`."""
        seen: set[tuple[float, int]] = set()
        out = []
        for c in self.cycles:
            key = (float(c.setpoint_kpa), int(c.repeat))
            if c.status == "complete" and key not in seen:
                seen.add(key)
                out.append(c)
        return out

    def duplicates(self) -> list[tuple[int, int]]:
        """(index in the file, index of the cycle it repeats), both 1-based, of the left-out copies."""
        first: dict[tuple[float, int], int] = {}
        out = []
        for i, c in enumerate(self.cycles, start=1):
            if c.status != "complete":
                continue
            key = (float(c.setpoint_kpa), int(c.repeat))
            if key in first:
                out.append((i, first[key]))
            else:
                first[key] = i
        return out

    def completed_plan_indices(self) -> set[int]:
        return {c.plan_index for c in self.complete()}

    def trace_frame(self) -> pd.DataFrame:
        """Long trace table of the complete cycles (the `jamrig export --csv` columns)."""
        import pandas as pd  # here, not at the top: recording and status need no pandas

        parts = []
        for c in self.complete():
            n = c.n_samples
            parts.append(pd.DataFrame({
                "setpoint_kpa": np.full(n, c.setpoint_kpa), "repeat": np.full(n, c.repeat, dtype=int),
                "t_s": c.traces["t_s"], "position_mm": c.traces["position_mm"],
                "pressure_kpa": c.traces["pressure_kpa"], "force_n": c.traces["force_n"],
                "phase": c.traces["phase"].astype(int),
            }))
        if not parts:
            return pd.DataFrame({k: [] for k in TRACE_CSV_COLUMNS})
        return pd.concat(parts, ignore_index=True)[TRACE_CSV_COLUMNS]

    def summary_frame(self) -> pd.DataFrame:
        import pandas as pd

        rows = [(c.setpoint_kpa, c.repeat, c.peak_force_n) for c in self.complete()]
        return pd.DataFrame(rows, columns=SUMMARY_CSV_COLUMNS)


def _text(ds: h5py.Dataset) -> str:
    v = ds[()]
    return v.decode() if isinstance(v, bytes) else str(v)


def _lines(text: str) -> list[dict]:
    """JSON-lines records; a line that is not a JSON object is kept as {"kind": "unreadable", ...} (a damaged
    line must not make the whole recording unreadable)."""
    out: list[dict] = []
    for n, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            value = json.loads(line)
        except ValueError:
            value = None
        out.append(value if isinstance(value, dict) else {"kind": "unreadable", "line": n, "text": line[:200]})
    return out


OPEN_WAIT_S = 10.0  # how long a reader waits for a writer's update to finish


def check_self_contained(f: h5py.File, where: str) -> None:
    """Refuses a file that would make a reader open other files: external links, soft links, datasets with
    external storage and virtual datasets (a crafted file could pull any local file into an export)."""
    todo: list[tuple[str, h5py.Group]] = [("", f)]
    while todo:
        prefix, g = todo.pop()
        for name in g:
            link = g.get(name, getlink=True)
            full = f"{prefix}/{name}"
            if isinstance(link, h5py.ExternalLink):
                raise RecordingError(f"{where}: {full} is an external link to {link.filename}:{link.path}; a "
                                     "recording holds all its data itself, so the file is refused")
            if isinstance(link, h5py.SoftLink):
                raise RecordingError(f"{where}: {full} is a soft link to {link.path}; refused (a recording has "
                                     "none)")
            obj = g[name]
            if isinstance(obj, h5py.Group):
                todo.append((full, obj))
            elif isinstance(obj, h5py.Dataset):
                if obj.external:
                    files = ", ".join(str(e[0]) for e in obj.external)
                    raise RecordingError(f"{where}: {full} keeps its data in other files ({files}); refused")
                if obj.is_virtual:
                    raise RecordingError(f"{where}: {full} is a virtual dataset mapping other files; refused")


@contextlib.contextmanager
def open_checked(path: str | Path) -> Iterator[h5py.File]:
    """A recording opened for reading: an update cut short is rolled back first (transaction.py), a writer's
    update in progress is waited for, and a file that reaches into other files is refused."""
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such file")
    if undo_path(p).exists():
        try:
            recover(p)
        except (PermissionError, UnsafePath) as exc:
            raise RecordingError(f"{p}: an update was cut short ({undo_path(p).name} is there) and it cannot be "
                                 f"rolled back here ({exc}); open it where it can be written, or run "
                                 "jamrig run --resume on it") from None
    deadline = time.monotonic() + OPEN_WAIT_S
    while True:
        try:
            f = h5py.File(p, "r")
            break
        except BlockingIOError:
            if time.monotonic() > deadline:
                raise RecordingError(f"{p}: still being written after {OPEN_WAIT_S:g} s") from None
            time.sleep(0.02)
        except OSError as exc:
            if "unable to lock file" in str(exc) and time.monotonic() < deadline:
                time.sleep(0.02)
                continue
            raise RecordingError(f"{p}: not an HDF5 file ({exc})") from None
    with f:
        check_self_contained(f, str(p))
        yield f


def read_recording(path: str | Path, traces: bool = True) -> Recording:
    """The whole recording in memory; any file that is not a well-formed recording raises RecordingError."""
    p = Path(path)
    try:
        return _read(p, traces)
    except RecordingError:
        raise
    except (KeyError, ValueError, TypeError, AttributeError, IndexError, OSError) as exc:
        raise RecordingError(f"{p}: not a well-formed jamrig recording ({type(exc).__name__}: {exc})") from None


def _read(p: Path, traces: bool) -> Recording:
    with open_checked(p) as f:
        schema = f.attrs.get("schema")
        if schema != SCHEMA:
            raise RecordingError(f"{p}: schema attribute is {schema!r}, expected {SCHEMA!r}")
        attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
        cycles = []
        if "cycles" not in f:
            raise RecordingError(f"{p}: no /cycles group")
        for name in sorted(f["cycles"]):
            try:
                cycles.append(_read_cycle(f["cycles"][name], traces))
            except (KeyError, ValueError, TypeError) as exc:
                raise RecordingError(f"{p}: /cycles/{name}: {exc}") from None
        link_attrs = dict(f["link"].attrs) if "link" in f else {}
        runs_text = link_attrs.pop("runs", None)
        link = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in link_attrs.items()}
        try:
            link_runs = [dict(r) for r in json.loads(runs_text)] if runs_text is not None else [dict(link)]
        except (ValueError, TypeError):
            link_runs = [dict(link)]
        run_events = _lines(_text(f["run_events"])) if "run_events" in f else []
    return Recording(p, attrs, cycles, link, run_events, link_runs)


def _read_cycle(g: h5py.Group, traces: bool) -> CycleData:
    a = g.attrs
    missing = [k for k in ("setpoint_kpa", "repeat", "status") if k not in a]
    if missing:
        raise KeyError(f"missing attribute(s) {missing}")
    data: dict[str, np.ndarray] = {}
    if traces:
        absent = [c for c in PHYSICAL_COLUMNS if c not in g]
        if absent:
            raise KeyError(f"missing dataset(s) {absent}")
        n = len(g["t_s"])
        # raw device columns are optional (files from other tools): zero-filled when absent
        data = {col: g[col][()] if col in g else np.zeros(n, dtype=TRACE_COLUMNS[col][0]) for col in TRACE_COLUMNS}
    nan = float("nan")
    return CycleData(
        plan_index=int(a.get("plan_index", a.get("index", 0))),
        setpoint_kpa=float(a["setpoint_kpa"]), repeat=int(a["repeat"]),
        status=str(a["status"]), started=str(a.get("started", "")), fault=str(a.get("fault", "none")),
        peak_force_n=float(a.get("peak_force_n", nan)), peak_position_mm=float(a.get("peak_position_mm", nan)),
        release_displacement_mm=float(a.get("release_displacement_mm", nan)),
        firmware_peak_force_n=float(a.get("firmware_peak_force_n", nan)),
        samples_lost=int(a.get("samples_lost", 0)), traces=data,
        events=_lines(_text(g["events"])) if "events" in g else [],
        cycle_params=_json_attr(a, "cycle_params"), ran_on=_json_attr(a, "ran_on"),
        quality=str(a.get("quality", "")),
    )


def _json_attr(a: h5py.AttributeManager, name: str) -> dict:
    """A JSON-object attribute; {} when a file (an older one, another tool's) lacks it or it is not an object."""
    raw = a.get(name)
    if raw is None:
        return {}
    try:
        value = json.loads(raw.decode() if isinstance(raw, bytes) else str(raw))
    except ValueError:
        return {}
    return value if isinstance(value, dict) else {}
