"""The cache of settled beds: keyed by what determines the bed, complete entries only, one settle per bed when
processes ask for it at once."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from jamrig.dem.beds import CACHE_ENV, BedCache, bed_cache, default_root

FILES = ("settled.restart", "history.txt", "screen.txt", "log.liggghts")


def _settled(folder: Path, tag: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name in FILES:
        (folder / name).write_text(f"{name} of {tag}\n")
    return folder


def test_the_key_changes_with_the_deck_the_meshes_and_the_ranks(tmp_path: Path) -> None:
    cache = BedCache(tmp_path, FILES)
    base = cache.key("deck", {"cube.stl": "a"}, 1)
    assert base == cache.key("deck", {"cube.stl": "a"}, 1)
    assert len({base, cache.key("deck 2", {"cube.stl": "a"}, 1), cache.key("deck", {"cube.stl": "b"}, 1),
                cache.key("deck", {"cube.stl": "a"}, 2)}) == 4


def test_a_stored_bed_comes_back_with_its_settle_time(tmp_path: Path) -> None:
    cache = BedCache(tmp_path / "cache", FILES)
    cache.store("k", _settled(tmp_path / "run", "seed 1"), 6.5)
    assert cache.restore("k", tmp_path / "other") == 6.5
    assert (tmp_path / "other" / "settled.restart").read_text() == "settled.restart of seed 1\n"
    assert cache.restore("missing", tmp_path / "none") is None and not (tmp_path / "none").exists()


def test_an_entry_missing_a_file_is_not_used(tmp_path: Path) -> None:
    cache = BedCache(tmp_path / "cache", FILES)
    cache.store("k", _settled(tmp_path / "run", "seed 1"), 1.0)
    (tmp_path / "cache" / "k" / "settled.restart").unlink()
    assert cache.restore("k", tmp_path / "other") is None


def test_a_second_process_waits_for_the_first_settle_instead_of_running_it_again(tmp_path: Path) -> None:
    cache = BedCache(tmp_path / "cache", FILES)
    settles: list[str] = []
    got: dict[str, float | None] = {}

    def worker(name: str) -> None:
        with cache.claim("k"):
            hit = cache.restore("k", tmp_path / name)
            if hit is None:
                settles.append(name)
                time.sleep(0.2)  # the settle run
                cache.store("k", _settled(tmp_path / name, name), 2.0)
            got[name] = hit

    threads = [threading.Thread(target=worker, args=(f"w{i}",)) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(settles) == 1 and sorted(v for v in got.values() if v is not None) == [2.0, 2.0]


def test_the_folder_comes_from_the_environment_and_an_empty_value_turns_it_off(monkeypatch: pytest.MonkeyPatch,
                                                                               tmp_path: Path) -> None:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "beds"))
    assert default_root() == tmp_path / "beds"
    cache = bed_cache()
    assert cache is not None and cache.root == tmp_path / "beds"
    assert bed_cache(enabled=False) is None
    monkeypatch.setenv(CACHE_ENV, "")
    assert bed_cache() is None
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_root() == tmp_path / "xdg" / "jamrig" / "dem-beds"
