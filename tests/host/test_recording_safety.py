"""Recording updates as transactions (a cut at every write leaves the old or the new file), write cost per
cycle, side files that never follow a planted link, and files that reach into other files refused."""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np
import pytest
from test_recording import cycle, meta

from jamrig.recording import RecordingError, RecordingWriter, read_recording
from jamrig.recording import transaction as tx
from jamrig.recording.transaction import UnsafePath, undo_path


def new_recording(tmp_path: Path, cycles: int = 2) -> tuple[RecordingWriter, Path]:
    path = tmp_path / "r.h5"
    w = RecordingWriter(path)
    w.create(meta())
    for i in range(1, cycles + 1):
        w.add_cycle(cycle(i, n=400))
    return w, path


def h5py_view(path: Path) -> tuple[list[str], list[float]]:
    """What plain h5py (not jamrig's reader) sees: cycle names and their peak forces."""
    with h5py.File(path, "r") as f:
        names = sorted(f["cycles"])
        return names, [float(f["cycles"][n].attrs["peak_force_n"]) for n in names]


class Cut(Exception):
    """The process 'dies' here."""


@pytest.mark.parametrize("cut_at", range(0, 40))
def test_an_update_cut_at_any_write_leaves_the_old_or_the_new_file(tmp_path: Path, cut_at: int,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    w, path = new_recording(tmp_path)
    before = h5py_view(path)
    real_pwrite, real_write = os.pwrite, os.write
    calls = {"n": 0}

    def dying(real):
        def call(*args):
            if calls["n"] == cut_at:
                if len(args) == 3 and len(args[1]) > 1:  # a torn write: half of it landed
                    real(args[0], args[1][: len(args[1]) // 2], *args[2:])
                raise Cut
            calls["n"] += 1
            return real(*args)
        return call

    monkeypatch.setattr(tx.os, "pwrite", dying(real_pwrite))
    monkeypatch.setattr(tx.os, "write", dying(real_write))
    try:
        w.add_cycle(cycle(3, n=400))
        finished = True
    except Cut:
        finished = False
    monkeypatch.undo()
    if finished:  # fewer writes than cut_at: nothing to cut
        assert h5py_view(path)[0] == [*before[0], "0003"]
        return
    tx.recover(path)  # what every read and update does first
    assert not undo_path(path).exists()
    after = h5py_view(path)
    assert after == before or after[0] == [*before[0], "0003"], (cut_at, after)
    rec = read_recording(path)  # and jamrig's own reader agrees
    assert [c.plan_index for c in rec.cycles] in ([1, 2], [1, 2, 3])


def test_a_file_left_with_its_undo_log_is_rolled_back_by_the_reader(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    w, path = new_recording(tmp_path)
    before = h5py_view(path)
    real_unlink = tx.os.unlink

    def never_commit(p: os.PathLike) -> None:
        if str(p).endswith(".undo"):
            raise Cut
        real_unlink(p)

    monkeypatch.setattr(tx.os, "unlink", never_commit)
    with pytest.raises(Cut):
        w.add_cycle(cycle(3, n=400))
    monkeypatch.undo()
    assert undo_path(path).exists()  # killed after the overwrites, before the commit point
    rec = read_recording(path)
    assert [c.plan_index for c in rec.cycles] == [1, 2]
    assert h5py_view(path) == before and not undo_path(path).exists()


def test_an_incomplete_undo_log_is_dropped_and_the_file_kept(tmp_path: Path) -> None:
    _, path = new_recording(tmp_path)
    size = path.stat().st_size
    undo_path(path).write_bytes(b"JRU1" + b"\x00" * 20)  # cut while it was being written
    assert "incomplete" in (tx.recover(path) or "")
    assert path.stat().st_size == size and not undo_path(path).exists()
    assert len(read_recording(path).cycles) == 2


def test_bytes_written_per_cycle_follow_the_cycle_not_the_file(tmp_path: Path) -> None:
    w, path = new_recording(tmp_path, cycles=0)
    per_cycle = []
    for i in range(1, 41):
        before = w.written.file
        size = path.stat().st_size
        w.add_cycle(cycle(i, n=2000))
        per_cycle.append((w.written.file - before, path.stat().st_size - size))
    ratios = [written / grew for written, grew in per_cycle]
    assert max(ratios[30:]) <= 1.5 * np.median(ratios[:10]), ratios  # flat: no growth with the file
    assert max(ratios) < 3.0, ratios
    assert w.written.copies == 0


def test_an_update_while_a_viewer_holds_the_file_goes_to_a_copy(tmp_path: Path, monkeypatch) -> None:
    w, path = new_recording(tmp_path)
    monkeypatch.setattr("jamrig.recording.writer.WRITER_LOCK_WAIT_S", 0.1)
    with h5py.File(path, "r") as viewer:  # HDF5 holds a shared lock while it is open
        w.add_cycle(cycle(3, n=400))
        assert sorted(viewer["cycles"]) == ["0001", "0002"]  # the viewer still reads its (old) file
    assert w.written.copies == 1
    assert h5py_view(path)[0] == ["0001", "0002", "0003"]


@pytest.mark.parametrize("side", ["tmp", "undo"])
def test_a_planted_symlink_is_never_written_through(tmp_path: Path, side: str) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    path = tmp_path / "r.h5"
    w = RecordingWriter(path)
    if side != "tmp":
        w.create(meta())
    (tmp_path / f"r.h5.{side}").symlink_to(victim)
    with pytest.raises(UnsafePath, match="symbolic link"):
        if side == "tmp":
            w.create(meta())
        else:
            w.add_cycle(cycle(1))
    assert victim.read_text() == "precious"


def test_a_planted_journal_link_is_removed_not_followed(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    w = RecordingWriter(tmp_path / "r.h5")
    w.create(meta())
    journal = tmp_path / "r.h5.journal"
    journal.symlink_to(victim)
    w.begin_journal(1, 20.0, 1, "t")  # a new journal of its own, created exclusively
    w.journal_samples([(k, k, k, k, k, 6, 0) for k in range(10)])
    w.discard_journal()
    assert victim.read_text() == "precious"
    journal.symlink_to(victim)
    from jamrig.recording.writer import read_journal

    assert read_journal(journal) is None  # resume does not read through a link either
    assert victim.read_text() == "precious"


def test_files_that_reach_into_other_files_are_refused(tmp_path: Path) -> None:
    secret = tmp_path / "secret.bin"
    secret.write_bytes(np.arange(50, dtype="f8").tobytes())
    _, path = new_recording(tmp_path)
    hostile = {}
    for kind in ("external_link", "soft_link", "external_storage", "virtual"):
        p = tmp_path / f"{kind}.h5"
        p.write_bytes(path.read_bytes())
        with h5py.File(p, "r+") as f:
            g = f["cycles/0001"]
            if kind == "external_link":
                f["cycles/0002/force_n_ext"] = h5py.ExternalLink(str(secret), "/x")
            elif kind == "soft_link":
                f["cycles/alias"] = h5py.SoftLink("/cycles/0001")
            elif kind == "external_storage":
                del g["force_n"]
                g.create_dataset("force_n", shape=(50,), dtype="f8", external=[(str(secret), 0, 400)])
            else:
                layout = h5py.VirtualLayout(shape=(50,), dtype="f8")
                layout[:] = h5py.VirtualSource(str(secret), "x", shape=(50,))
                del g["force_n"]
                g.create_virtual_dataset("force_n", layout)
        hostile[kind] = p
    needles = {"external_link": "external link", "soft_link": "soft link", "external_storage": "other files",
               "virtual": "virtual dataset"}
    for kind, p in hostile.items():
        with pytest.raises(RecordingError, match=needles[kind]):
            read_recording(p)
