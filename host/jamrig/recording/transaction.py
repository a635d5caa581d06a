"""In-place HDF5 updates that a kill or a power cut cannot tear: writes staged in memory, an undo log, one commit.

h5py writes through `PagedFile`, which keeps every page it changes in memory and reads the unchanged ones
from the file. `commit()` then lands them in an order that leaves a complete file whatever stops it:

1. pages beyond the old end of the file (the new cycle's data: nothing on disk points at them yet), fsync;
2. the undo log `FILE.undo`: the old bytes of every page about to be overwritten and the old length,
   checksummed, fsynced;
3. the overwritten pages (HDF5's metadata: a few kB), the new length, fsync;
4. the undo log deleted: the commit point.

`recover()` (run before every read and every update) rolls a file back from a complete undo log and drops
an incomplete one. Only step 3 leaves the file inconsistent on disk, for the few page writes it takes;
the cost of a commit is the new data once plus twice the changed metadata, whatever the file's size.
Readers and the writer take an advisory lock (`flock`) so no reader opens the file inside step 3.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import struct
import time
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

PAGE = 4096
UNDO_MAGIC = b"JRU1"
UNDO_END = b"END!"
_HEAD = struct.Struct("<4sQ")  # magic, old length
_REC = struct.Struct("<QI")  # offset, length
LOCK_WAIT_S = 30.0  # a writer waits this long for readers to close before it gives up


class UnsafePath(OSError):
    """A path the recording will not write through (a symbolic link, or not a regular file)."""


def undo_path(path: Path) -> Path:
    return path.with_name(path.name + ".undo")


def open_no_follow(path: Path, flags: int, mode: int = 0o644) -> int:
    """os.open that refuses a symbolic link at `path` (and, with O_CREAT, anything already there)."""
    try:
        return os.open(path, flags | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0), mode)
    except OSError as exc:
        if path.is_symlink():
            raise UnsafePath(exc.errno, f"{path} is a symbolic link: refusing to write through it "
                                        "(remove it; recordings and their side files are plain files)") from None
        raise


def create_exclusive(path: Path) -> int:
    """A new file at `path`, created by this call (O_EXCL: never an existing file or a planted link).

    A leftover regular file of a killed run is removed first; a symbolic link is refused."""
    st = None
    with contextlib.suppress(FileNotFoundError):
        st = os.lstat(path)
    if st is not None:
        import stat

        if stat.S_ISLNK(st.st_mode):
            raise UnsafePath(40, f"{path} is a symbolic link: refusing to write through it (remove it)")
        if not stat.S_ISREG(st.st_mode):
            raise UnsafePath(21, f"{path} exists and is not a regular file: refusing to replace it")
        os.unlink(path)
    return open_no_follow(path, os.O_CREAT | os.O_EXCL | os.O_RDWR)


def fsync_dir(path: Path) -> None:
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@dataclass
class CommitStats:
    """Bytes one commit wrote: appended (new data), overwritten (changed pages) and the undo log."""

    appended: int = 0
    overwritten: int = 0
    undo: int = 0

    @property
    def total(self) -> int:
        return self.appended + self.overwritten + self.undo


class PagedFile:
    """A file object for h5py: writes go to in-memory pages, reads see them over the file on disk."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.base_size = os.fstat(fd).st_size
        self.size = self.base_size
        self.pos = 0
        self.dirty: dict[int, bytearray] = {}

    # the file-object protocol h5py's fileobj driver uses
    def seekable(self) -> bool:
        return True

    def readable(self) -> bool:
        return True

    def writable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        base = {os.SEEK_SET: 0, os.SEEK_CUR: self.pos, os.SEEK_END: self.size}[whence]
        self.pos = base + offset
        return self.pos

    def tell(self) -> int:
        return self.pos

    def _page(self, n: int) -> bytearray:
        page = self.dirty.get(n)
        if page is not None:
            return page
        data = os.pread(self.fd, PAGE, n * PAGE) if n * PAGE < self.base_size else b""
        return bytearray(data.ljust(PAGE, b"\0"))

    def readinto(self, buf: memoryview | bytearray) -> int:
        view = memoryview(buf).cast("B")
        n = max(0, min(len(view), self.size - self.pos))
        done = 0
        while done < n:
            at = self.pos + done
            page, off = divmod(at, PAGE)
            k = min(PAGE - off, n - done)
            view[done : done + k] = self._page(page)[off : off + k]
            done += k
        self.pos += n
        return n

    def read(self, size: int = -1) -> bytes:
        size = self.size - self.pos if size < 0 else size
        buf = bytearray(max(0, size))
        n = self.readinto(buf)
        return bytes(buf[:n])

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data).cast("B")
        done = 0
        while done < len(view):
            at = self.pos + done
            n, off = divmod(at, PAGE)
            k = min(PAGE - off, len(view) - done)
            page = self._page(n)
            page[off : off + k] = view[done : done + k]
            self.dirty[n] = page
            done += k
        self.pos += len(view)
        self.size = max(self.size, self.pos)
        return len(view)

    def truncate(self, size: int | None = None) -> int:
        size = self.pos if size is None else size
        if size < self.size:
            last = (size + PAGE - 1) // PAGE
            for n in [p for p in self.dirty if p >= last]:
                del self.dirty[n]
            if size % PAGE and size // PAGE in self.dirty:
                self.dirty[size // PAGE][size % PAGE :] = bytes(PAGE - size % PAGE)
        self.size = size
        return size

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass

    # ------------------------------------------------------------------ commit
    def commit(self, path: Path) -> CommitStats:
        """Lands the staged pages in the file (module docstring, steps 1 to 4)."""
        stats = CommitStats()
        old = self.base_size
        for n in sorted(p for p in self.dirty if p * PAGE >= old):  # 1. beyond the old end
            stats.appended += self._pwrite(n)
        if stats.appended:
            os.fsync(self.fd)
        changed = []
        for n in sorted(p for p in self.dirty if p * PAGE < old):
            before = os.pread(self.fd, min(PAGE, old - n * PAGE), n * PAGE)
            if bytes(self.dirty[n][: len(before)]) != before or (n + 1) * PAGE > old:
                changed.append((n, before))
        cut = b""
        if self.size < old:  # HDF5 shrank the file: the cut bytes go into the undo log too
            cut = os.pread(self.fd, old - self.size, self.size)
        if not changed and not cut and self.size >= old:
            if self.size != os.fstat(self.fd).st_size:
                os.ftruncate(self.fd, self.size)
                os.fsync(self.fd)
            return stats
        undo = undo_path(path)
        stats.undo = write_undo(undo, old, [(n * PAGE, b) for n, b in changed] + ([(self.size, cut)] if cut else []))
        for n, _ in changed:  # 3. the overwrites
            stats.overwritten += self._pwrite(n)
        os.ftruncate(self.fd, self.size)
        os.fsync(self.fd)
        os.unlink(undo)  # 4. the commit point
        fsync_dir(path)
        return stats

    def _pwrite(self, n: int) -> int:
        data = bytes(self.dirty[n][: max(0, min(PAGE, self.size - n * PAGE))])
        if data:
            os.pwrite(self.fd, data, n * PAGE)
        return len(data)


def write_undo(undo: Path, old_size: int, records: list[tuple[int, bytes]]) -> int:
    body = bytearray(_HEAD.pack(UNDO_MAGIC, old_size))
    for offset, data in records:
        body += _REC.pack(offset, len(data)) + data
    body += UNDO_END
    body += struct.pack("<I", zlib.crc32(body))
    fd = create_exclusive(undo)
    try:
        os.write(fd, body)
        os.fsync(fd)
    finally:
        os.close(fd)
    fsync_dir(undo)
    return len(body)


def _read_undo(undo: Path) -> tuple[int, list[tuple[int, bytes]]] | None:
    """The old length and records of a complete undo log; None when it is incomplete (the file is untouched)."""
    data = undo.read_bytes()
    if len(data) < _HEAD.size + 8 or data[-8:-4] != UNDO_END:
        return None
    if struct.unpack("<I", data[-4:])[0] != zlib.crc32(data[:-4]):
        return None
    magic, old_size = _HEAD.unpack_from(data, 0)
    if magic != UNDO_MAGIC:
        return None
    records = []
    at = _HEAD.size
    while at < len(data) - 8:
        offset, n = _REC.unpack_from(data, at)
        at += _REC.size
        records.append((offset, data[at : at + n]))
        at += n
    return old_size, records


def recover(path: Path) -> str | None:
    """Rolls `path` back from a complete undo log left by a commit that did not finish; drops an incomplete
    one. Returns what it did (None: nothing to do). Needs write access when there is something to do."""
    undo = undo_path(path)
    if not undo.exists():
        return None
    if undo.is_symlink():
        raise UnsafePath(40, f"{undo} is a symbolic link: refusing to read it (remove it)")
    with locked(path, exclusive=True) as fd:
        if not undo.exists():
            return None  # another process recovered it meanwhile
        got = _read_undo(undo)
        if got is None:
            os.unlink(undo)
            fsync_dir(path)
            return "dropped an incomplete undo log (the file had not been changed)"
        old_size, records = got
        for offset, data in records:
            os.pwrite(fd, data, offset)
        os.ftruncate(fd, old_size)
        os.fsync(fd)
        os.unlink(undo)
        fsync_dir(path)
        return f"rolled back a commit that did not finish ({len(records)} pages restored)"


@contextlib.contextmanager
def locked(path: Path, exclusive: bool, wait_s: float = LOCK_WAIT_S) -> Iterator[int]:
    """The file opened (no symlink followed) with an advisory lock: shared to read, exclusive to write."""
    fd = open_no_follow(path, os.O_RDWR if exclusive else os.O_RDONLY)
    try:
        kind = fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, kind | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{path}: still locked by another process after {wait_s:g} s") from None
                time.sleep(0.01)
        yield fd
    finally:
        os.close(fd)


@contextlib.contextmanager
def updating(path: Path) -> Iterator[tuple[PagedFile, CommitStats]]:
    """`with updating(p) as (fileobj, stats): h5py.File(fileobj, "r+") ...` — committed when the block ends
    without an exception, dropped (the file unchanged) when it raises."""
    recover(path)
    stats = CommitStats()
    with locked(path, exclusive=True) as fd:
        paged = PagedFile(fd)
        yield paged, stats
        got = paged.commit(path)
        stats.appended, stats.overwritten, stats.undo = got.appended, got.overwritten, got.undo
