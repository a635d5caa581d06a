"""Writes recordings crash-safely: every change lands by atomic replace; a journal holds the cycle in progress."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import struct
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path

import h5py
import numpy as np

from jamrig.protocol import messages as m
from jamrig.recording.model import SCHEMA, TRACE_COLUMNS, CycleData, RunMeta
from jamrig.samples import RAW_DTYPE

JOURNAL_ROW = struct.Struct("<I" + m.Sample._S.format.lstrip("<"))  # a raw row (jamrig.samples.RAW_DTYPE)
JOURNAL_MAGIC = b"JRJ1"


def _fsync_dir(path: Path) -> None:
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class RecordingWriter:
    """Creates or appends to a recording file.

    The file on disk is never modified in place: `_update()` copies it, changes the copy, fsyncs it
    and renames it over the original, so a kill at any moment leaves a complete file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.journal_path = self.path.with_name(self.path.name + ".journal")
        self._journal: object | None = None
        self._earlier_runs: list[dict[str, float]] = []  # /link counters of the runs before this one

    def continue_run(self) -> None:
        """Appending to an existing file (resume): this run's link counters add to those of the earlier runs."""
        with h5py.File(self.path, "r") as f:
            link = f.get("link")
            if link is None:
                return
            runs = link.attrs.get("runs")
            if runs is not None:
                self._earlier_runs = [dict(r) for r in json.loads(runs)]
            else:  # a file from before per-run counters: what it holds is its one run so far
                self._earlier_runs = [{k: float(v) for k, v in link.attrs.items()}]

    def _set_link(self, f: h5py.File, stats: dict[str, float]) -> None:
        """`/link`: each counter summed over this run and the earlier ones; `runs` keeps every run's own."""
        link = f.require_group("link")
        runs = [*self._earlier_runs, dict(stats)]
        for key in {k for r in runs for k in r}:
            link.attrs[key] = sum(r.get(key, 0) for r in runs)
        link.attrs["runs"] = json.dumps(runs, sort_keys=True)

    # ------------------------------------------------------------------ creation

    def create(self, meta: RunMeta, link_stats: dict[str, float] | None = None) -> None:
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists; use --resume to continue it or choose another --out")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(self.tmp, "w") as f:
            f.attrs["schema"] = SCHEMA
            for key, value in asdict(meta).items():
                f.attrs[key] = value
            f.create_group("cycles")
            f.create_group("link")
            _write_lines(f, "run_events", [])
            self._set_link(f, link_stats or {})
        self._commit()

    @contextlib.contextmanager
    def _update(self) -> Iterator[h5py.File]:
        shutil.copyfile(self.path, self.tmp)
        with h5py.File(self.tmp, "r+") as f:
            yield f
        self._commit()

    def _commit(self) -> None:
        with open(self.tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(self.tmp, self.path)
        _fsync_dir(self.path)

    # ------------------------------------------------------------------ cycles

    def add_cycle(self, cycle: CycleData, link_stats: dict[str, float] | None = None,
                  run_events: list[dict] | None = None) -> str:
        """Adds one finished (or interrupted) cycle; returns its group name."""
        with self._update() as f:
            cycles = f["cycles"]
            name = f"{len(cycles) + 1:04d}"
            g = cycles.create_group(name)
            attrs = {
                "index": len(cycles),
                "plan_index": cycle.plan_index,
                "setpoint_kpa": float(cycle.setpoint_kpa),
                "repeat": int(cycle.repeat),
                "status": cycle.status,
                "fault": cycle.fault,
                "started": cycle.started,
                "peak_force_n": float(cycle.peak_force_n),
                "peak_position_mm": float(cycle.peak_position_mm),
                "release_displacement_mm": float(cycle.release_displacement_mm),
                "firmware_peak_force_n": float(cycle.firmware_peak_force_n),
                "samples_lost": int(cycle.samples_lost),
                "cycle_params": json.dumps(cycle.cycle_params, sort_keys=True),
                "ran_on": json.dumps(cycle.ran_on, sort_keys=True),
            }
            for k, v in attrs.items():
                g.attrs[k] = v
            for col, (dtype, unit) in TRACE_COLUMNS.items():
                ds = g.create_dataset(col, data=cycle.traces[col].astype(dtype), compression="gzip",
                                      compression_opts=1, shuffle=True)
                ds.attrs["unit"] = unit
            _write_lines(g, "events", cycle.events)
            if link_stats is not None:
                self._set_link(f, link_stats)
            if run_events:
                _append_lines(f, "run_events", run_events)
        self.discard_journal()
        return name

    def finish(self, ended: str, link_stats: dict[str, float] | None = None,
               run_events: list[dict] | None = None) -> None:
        with self._update() as f:
            f.attrs["ended"] = ended
            if link_stats is not None:
                self._set_link(f, link_stats)
            if run_events:
                _append_lines(f, "run_events", run_events)

    def log(self, run_events: list[dict]) -> None:
        with self._update() as f:
            _append_lines(f, "run_events", run_events)

    # ------------------------------------------------------------------ journal

    def begin_journal(self, plan_index: int, setpoint_kpa: float, repeat: int, started: str) -> None:
        self.discard_journal()
        fh = open(self.journal_path, "wb")  # noqa: SIM115 - kept open for the cycle
        head = json.dumps({"plan_index": plan_index, "setpoint_kpa": setpoint_kpa, "repeat": repeat,
                           "started": started}).encode()
        fh.write(JOURNAL_MAGIC + struct.pack("<I", len(head)) + head)
        fh.flush()
        self._journal = fh

    def journal_samples(self, rows: list[tuple[int, ...]]) -> None:
        fh = self._journal
        if fh is None:
            return
        fh.write(b"".join(JOURNAL_ROW.pack(*r) for r in rows))  # type: ignore[attr-defined]
        fh.flush()  # type: ignore[attr-defined]

    def discard_journal(self) -> None:
        if self._journal is not None:
            self._journal.close()  # type: ignore[attr-defined]
            self._journal = None
        with contextlib.suppress(FileNotFoundError):
            self.journal_path.unlink()


def read_journal(path: Path) -> tuple[dict, np.ndarray] | None:
    """The header and raw sample rows of a journal left by a killed run (None if absent/corrupt)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    if not data.startswith(JOURNAL_MAGIC) or len(data) < 8:
        return None
    (n,) = struct.unpack_from("<I", data, 4)
    try:
        head = json.loads(data[8 : 8 + n])
    except ValueError:
        return None
    body = data[8 + n :]
    body = body[: len(body) - len(body) % JOURNAL_ROW.size]  # a row cut by the kill is dropped
    return head, np.frombuffer(body, dtype=RAW_DTYPE)


def _write_lines(g: h5py.Group, name: str, items: list[dict]) -> None:
    text = "\n".join(json.dumps(i, sort_keys=True) for i in items)
    g.create_dataset(name, data=text, dtype=h5py.string_dtype())


def _append_lines(g: h5py.Group, name: str, items: list[dict]) -> None:
    old = g[name][()].decode() if name in g else ""
    del g[name]
    lines = [old] if old else []
    lines += [json.dumps(i, sort_keys=True) for i in items]
    g.create_dataset(name, data="\n".join(lines), dtype=h5py.string_dtype())


