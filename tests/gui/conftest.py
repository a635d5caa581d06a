"""GUI test fixtures: a real window under Xvfb (pytest-xvfb), falling back to Qt's offscreen platform."""

from __future__ import annotations

import os
import shutil
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from jamrig.gui.window import MainWindow

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "examples" / "smoke.toml"
SCREENSHOTS = ROOT / "build" / "screenshots"


def pytest_sessionstart(session: pytest.Session) -> None:
    """Without an X display and without Xvfb, Qt's offscreen platform. Where Xvfb exists pytest-xvfb provides the
    display, in an xdist worker possibly only after this hook has run."""
    if not os.environ.get("DISPLAY") and not shutil.which("Xvfb"):
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


@pytest.fixture
def window(qtbot) -> Iterator[MainWindow]:  # type: ignore[no-untyped-def]
    """The main window, running the simulated rig accelerated (realtime=False) for speed."""
    win = MainWindow(realtime=False, seed=3)
    qtbot.addWidget(win)
    win.resize(1500, 950)
    win.show()
    qtbot.waitExposed(win)
    yield win
    if win.worker.running:
        win.worker.request_abort()
        win.worker.join(10.0)


class RowGate:
    """Holds the run thread inside Session.on_rows when `when(rows, state)` first holds, until released.

    The simulated device runs on; its samples queue up in the link and reach the window afterwards.
    This puts a test's UI action (screenshot, Abort click) at an exact point of the campaign.
    """

    def __init__(self, win: MainWindow, when: Callable[[list, dict], bool]) -> None:
        self.reached = threading.Event()
        self.release = threading.Event()
        self.state: dict = {"cycle": 0, "phase": 0, "lift_start_steps": None}
        original = win.worker._on_rows

        def gated(rows: list) -> None:
            original(rows)
            for r in rows:
                phase = int(r[5])
                if phase < self.state["phase"] or self.state["cycle"] == 0:  # phases only rise within a cycle
                    self.state["cycle"] += 1
                    self.state["lift_start_steps"] = None
                if phase == 6 and self.state["lift_start_steps"] is None:
                    self.state["lift_start_steps"] = int(r[2])
                self.state["phase"] = phase
            if not self.reached.is_set() and when(rows, self.state):
                self.reached.set()
                self.release.wait(20.0)

        win.worker._on_rows = gated  # type: ignore[method-assign]
