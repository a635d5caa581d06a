"""Session-wide settings for every test process.

Order: test files run largest first (by number of tests, as pytest-xdist's own reordering does), except the
files that run the DEM for minutes (few tests, long LIGGGHTS runs), which start before everything else: with
`make test`'s `--dist loadfile --no-loadscope-reorder`, a worker takes each of them at once instead of the suite
ending on them while the other workers idle.

DEM runs share one cache of settled beds for the session (the pytest-xdist workers inherit it from the controller
process), so a bed is settled once per session whatever the number of tests on it; it is new for every session
and removed after it, so no test depends on a bed settled outside it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections import Counter
from pathlib import Path

import pytest

from jamrig.dem.beds import CACHE_ENV

_OWNED: list[Path] = []
LONG_FILES = ("dem/test_dem_loop.py", "dem/test_dem_run.py", "dem/test_slurm.py")  # minutes of LIGGGHTS each


def pytest_configure(config: pytest.Config) -> None:
    if hasattr(config, "workerinput"):  # an xdist worker: the controller's cache, from the environment
        return
    root = Path(tempfile.mkdtemp(prefix="jamrig-test-beds-"))
    os.environ[CACHE_ENV] = str(root)
    _OWNED.append(root)


def pytest_unconfigure(config: pytest.Config) -> None:
    for root in _OWNED:
        shutil.rmtree(root, ignore_errors=True)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    def file_of(item: pytest.Item) -> str:
        return item.nodeid.split("::", 1)[0]

    counts = Counter(file_of(item) for item in items)

    def key(item: pytest.Item) -> tuple[int, int, str]:
        f = file_of(item)
        pinned = [i for i, end in enumerate(LONG_FILES) if f.endswith(end)]
        return (pinned[0] if pinned else len(LONG_FILES), -counts[f], f)

    items.sort(key=key)  # stable: the tests of a file keep their order
