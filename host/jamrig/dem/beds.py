"""Settled beds kept for reuse.

A settle run (insert the grains, let them settle, move the cube in) depends only on its deck, the meshes, the MPI
ranks and the LIGGGHTS build, not on the campaign's setpoints, repeats or effects. Its outputs (the restart file
the pressure runs read, its history and logs) are kept under the SHA-256 of those inputs, so another campaign,
effect or seed count on the same grains and scale starts from the same bed without settling it again: the
plain and effect runs of a DEM loop share their seeds' beds. LIGGGHTS is deterministic on a fixed number of
ranks, so a reused bed is the bed the run would have settled.

The folder is `$JAMRIG_DEM_BED_CACHE` (empty: no cache), else `$XDG_CACHE_HOME/jamrig/dem-beds`, else
`~/.cache/jamrig/dem-beds`; `jamrig dem --no-bed-cache` settles every bed afresh. Entries are written to a
temporary folder and renamed into place, and a lock per entry makes a second process wait for the first one's
settle rather than run it twice; an entry missing a file is ignored and settled again.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from jamrig.dem.jobs import HISTORY, RESTART
from jamrig.dem.run import LIGGGHTS, LOG, SCREEN

CACHE_ENV = "JAMRIG_DEM_BED_CACHE"
META = "bed.json"
SETTLE_FILES = (RESTART, HISTORY, SCREEN, LOG)  # what a settle run leaves that later runs read or the recording keeps


def default_root() -> Path | None:
    """The cache folder from the environment (None when `$JAMRIG_DEM_BED_CACHE` is set empty)."""
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        return Path(env) if env.strip() else None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "jamrig" / "dem-beds"


def _executable_id() -> str:
    """The LIGGGHTS build: its resolved path, size and modification time (another build settles its own beds)."""
    exe = shutil.which(LIGGGHTS)
    if exe is None:
        return "missing"
    real = os.path.realpath(exe)
    st = os.stat(real)
    return f"{real}:{st.st_size}:{st.st_mtime_ns}"


@dataclass(frozen=True)
class BedCache:
    """Settle outputs by the hash of their inputs, under `root`."""

    root: Path
    files: tuple[str, ...] = SETTLE_FILES

    def key(self, deck: str, meshes: dict[str, str], ranks: int) -> str:
        """SHA-256 of everything that determines the settled bed."""
        h = hashlib.sha256()
        for part in (deck, json.dumps(sorted(meshes.items())), str(ranks), _executable_id()):
            h.update(part.encode())
            h.update(b"\0")
        return h.hexdigest()

    @contextmanager
    def claim(self, key: str) -> Iterator[None]:
        """Hold the entry's lock: a second process asking for the same bed waits here until the first has stored
        it (or failed)."""
        self.root.mkdir(parents=True, exist_ok=True)
        with (self.root / f"{key}.lock").open("a") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    def restore(self, key: str, folder: Path) -> float | None:
        """Copy a complete entry into folder; returns the wall seconds its settle took, None on a miss."""
        entry = self.root / key
        try:
            meta = json.loads((entry / META).read_text())
        except (OSError, ValueError):
            return None
        if not all((entry / name).is_file() for name in self.files):
            return None
        folder.mkdir(parents=True, exist_ok=True)
        for name in self.files:
            shutil.copyfile(entry / name, folder / name)
        return float(meta.get("wall_s", 0.0))

    def store(self, key: str, folder: Path, wall_s: float) -> None:
        """Keep folder's settle outputs as the entry (written aside, then renamed into place)."""
        entry = self.root / key
        if entry.exists():
            return
        self.root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{key[:12]}-", dir=self.root))
        try:
            for name in self.files:
                shutil.copyfile(folder / name, tmp / name)
            (tmp / META).write_text(json.dumps({"wall_s": wall_s}))
            os.rename(tmp, entry)
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)


def bed_cache(enabled: bool = True) -> BedCache | None:
    """The cache run_dem uses (None when disabled by the flag or the environment)."""
    root = default_root() if enabled else None
    return BedCache(root) if root is not None else None
