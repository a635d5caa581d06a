"""Session-wide settings for every test process.

DEM runs share one cache of settled beds for the session (the pytest-xdist workers inherit it from the controller
process), so a bed is settled once per session whatever the number of tests on it; it is new for every session
and removed after it, so no test depends on a bed settled outside it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

from jamrig.dem.beds import CACHE_ENV

_OWNED: list[Path] = []


def pytest_configure(config: pytest.Config) -> None:
    if hasattr(config, "workerinput"):  # an xdist worker: the controller's cache, from the environment
        return
    root = Path(tempfile.mkdtemp(prefix="jamrig-test-beds-"))
    os.environ[CACHE_ENV] = str(root)
    _OWNED.append(root)


def pytest_unconfigure(config: pytest.Config) -> None:
    for root in _OWNED:
        shutil.rmtree(root, ignore_errors=True)
