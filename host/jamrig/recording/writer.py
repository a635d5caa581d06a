"""Writes recordings crash-safely: each change is one transaction (transaction.py); a journal holds the cycle in
progress. Side files (`FILE.h5.tmp`, `.journal`, `.undo`) are created exclusively and never through a link."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import struct
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import h5py
import numpy as np

from jamrig.protocol import messages as m
from jamrig.recording.model import SCHEMA, TRACE_COLUMNS, CycleData, RunMeta
from jamrig.recording.transaction import PagedFile, create_exclusive, fsync_dir, locked, open_no_follow, recover
from jamrig.samples import RAW_DTYPE

JOURNAL_ROW = struct.Struct("<I" + m.Sample._S.format.lstrip("<"))  # a raw row (jamrig.samples.RAW_DTYPE)
JOURNAL_MAGIC = b"JRJ1"


WRITER_LOCK_WAIT_S = 2.0  # a reader holding the file this long makes an update copy the file instead


@dataclass
class WriteCounts:
    """What this writer wrote, in bytes: the recording (new data, changed pages, undo logs), the journal,
    and whole-file copies (an update made while a reader held the file open)."""

    file: int = 0
    journal: int = 0
    copied: int = 0
    updates: int = 0
    copies: int = 0

    @property
    def total(self) -> int:
        return self.file + self.journal + self.copied


class RecordingWriter:
    """Creates or appends to a recording file.

    Each change is a transaction (transaction.py): the new data is appended, the changed metadata pages
    go through an undo log, so a kill or a power cut at any moment leaves the previous or the new file,
    and an update costs what it adds, not the file's size. While another process (a viewer) holds the
    file open, an update is made on a copy renamed over the original instead, as readers expect.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.journal_path = self.path.with_name(self.path.name + ".journal")
        self._journal: object | None = None
        self._earlier_runs: list[dict[str, float]] = []  # /link counters of the runs before this one
        self.written = WriteCounts()
        self.ended: str | None = None  # how this writer ended the run (finish), None while it runs

    def continue_run(self) -> None:
        """Appending to an existing file (resume): this run's link counters add to those of the earlier runs."""
        from jamrig.recording.reader import open_checked

        with open_checked(self.path) as f:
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
            raise FileExistsError(f"{self.path} exists: continue it (jamrig run --resume) or choose another file")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = create_exclusive(self.tmp)
        try:
            paged = PagedFile(fd)
            with h5py.File(paged, "w") as f:
                f.attrs["schema"] = SCHEMA
                for key, value in asdict(meta).items():
                    f.attrs[key] = value
                f.create_group("cycles")
                f.create_group("link")
                _write_lines(f, "run_events", [])
                self._set_link(f, link_stats or {})
            self.written.file += paged.commit(self.tmp).total
        finally:
            os.close(fd)
        os.replace(self.tmp, self.path)
        fsync_dir(self.path)

    @contextlib.contextmanager
    def _update(self) -> Iterator[h5py.File]:
        recover(self.path)
        try:
            lock = locked(self.path, exclusive=True, wait_s=WRITER_LOCK_WAIT_S)
            fd = lock.__enter__()
        except TimeoutError:  # a reader has the file open: change a copy and rename it over
            with self._update_copy() as f:
                yield f
            return
        try:
            with self._edit_paged(fd, self.path) as f:
                yield f
            self.written.updates += 1
        finally:
            lock.__exit__(None, None, None)

    @contextlib.contextmanager
    def _edit_paged(self, fd: int, target: Path) -> Iterator[h5py.File]:
        """The file behind fd opened for change through staged pages, committed to target afterwards."""
        paged = PagedFile(fd)
        with h5py.File(paged, "r+") as f:
            yield f
        self.written.file += paged.commit(target).total

    @contextlib.contextmanager
    def _update_copy(self) -> Iterator[h5py.File]:
        fd = create_exclusive(self.tmp)
        try:
            with os.fdopen(open_no_follow(self.path, os.O_RDONLY), "rb") as src, \
                    os.fdopen(os.dup(fd), "wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
            self.written.copied += os.fstat(fd).st_size
            with self._edit_paged(fd, self.tmp) as f:
                yield f
            self.written.copies += 1
        finally:
            os.close(fd)
        os.replace(self.tmp, self.path)
        fsync_dir(self.path)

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
                "quality": cycle.quality,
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
               run_events: list[dict] | None = None, plan: str | None = None) -> None:
        """Sets `ended` (and `plan` when given); any end but `running` is this writer's last word."""
        if ended != "running":
            self.ended = ended
        with self._update() as f:
            f.attrs["ended"] = ended
            if plan is not None:
                f.attrs["plan"] = plan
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
        fh = os.fdopen(create_exclusive(self.journal_path), "wb")  # kept open for the cycle
        head = json.dumps({"plan_index": plan_index, "setpoint_kpa": setpoint_kpa, "repeat": repeat,
                           "started": started}).encode()
        fh.write(JOURNAL_MAGIC + struct.pack("<I", len(head)) + head)
        fh.flush()
        self.written.journal += 8 + len(head)
        self._journal = fh

    def journal_samples(self, rows: list[tuple[int, ...]]) -> None:
        fh = self._journal
        if fh is None:
            return
        fh.write(b"".join(JOURNAL_ROW.pack(*r) for r in rows))  # type: ignore[attr-defined]
        fh.flush()  # type: ignore[attr-defined]
        self.written.journal += JOURNAL_ROW.size * len(rows)

    def discard_journal(self) -> None:
        if self._journal is not None:
            self._journal.close()  # type: ignore[attr-defined]
            self._journal = None
        with contextlib.suppress(FileNotFoundError):
            self.journal_path.unlink()


def read_journal(path: Path) -> tuple[dict, np.ndarray] | None:
    """The header and raw sample rows of a journal left by a killed run (None if absent/corrupt)."""
    if path.is_symlink():
        return None  # never read through a planted link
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


