"""Run control: stop after the current cycle (first Ctrl-C) or abort at once (second Ctrl-C)."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType


class RunControl:
    """Thread-safe flags the runner polls; the GUI and the CLI's SIGINT handler set them."""

    def __init__(self) -> None:
        self.stop_requested = threading.Event()
        self.abort_requested = threading.Event()

    def request_stop(self) -> None:
        self.stop_requested.set()

    def request_abort(self) -> None:
        self.stop_requested.set()
        self.abort_requested.set()

    def interrupt(self) -> str:
        """One Ctrl-C press: the first stops after the cycle, the second aborts."""
        if self.stop_requested.is_set():
            self.request_abort()
            return "abort"
        self.request_stop()
        return "stop"


@contextmanager
def sigint_control(control: RunControl, notify: Callable[[str], None] | None = None) -> Iterator[RunControl]:
    """Routes SIGINT to `control.interrupt()` while the block runs (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield control
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        what = control.interrupt()
        if notify is not None:
            notify(what)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield control
    finally:
        signal.signal(signal.SIGINT, previous)
