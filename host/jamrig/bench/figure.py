"""A benchmark figure and the helpers that time things (medians of repeats, one run)."""

from __future__ import annotations

import datetime as dt
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass


def machine() -> str:
    import os

    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


@dataclass
class Figure:
    """One measured figure compared with a limit or a peer; ratio = value / compared value."""

    name: str
    value: float
    unit: str
    compared_with: str  # what the ratio is against: a target, a physical limit or a peer
    reference: float | None = None
    target: str = ""  # the target as written in the issue, e.g. ">= 0.80"
    ratio: float | None = None
    met: bool | None = None
    note: str = ""
    machine: str = ""
    date: str = ""

    def __post_init__(self) -> None:
        if self.ratio is None and self.reference:
            self.ratio = self.value / self.reference
        self.machine = self.machine or machine()
        self.date = self.date or dt.datetime.now(dt.UTC).isoformat(timespec="seconds")

    def to_dict(self) -> dict:
        return asdict(self)


def median_time_s(fn: Callable[[], object], repeats: int = 5, warmup: int = 1) -> float:
    """Median wall time of fn over repeats (after warm-up calls)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def at_least(value: float, target: float) -> bool:
    return value >= target


def at_most(value: float, target: float) -> bool:
    return value <= target
