"""Off-UI-thread work: run_campaign on a thread, device probes, file loads; results come back via a queue."""

from __future__ import annotations

import dataclasses
import queue
import threading
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from PySide6 import QtCore

from jamrig.backends import open_backend
from jamrig.campaign.config import Campaign
from jamrig.campaign.control import RunControl
from jamrig.campaign.runner import Progress, RunResult, run_campaign
from jamrig.campaign.session import Session
from jamrig.device import DeviceInfo
from jamrig.link import LinkError
from jamrig.protocol import messages as m
from jamrig.samples import Calib


class UiQueue:
    """Callables posted from any thread, run on the UI thread by `drain()` (a QTimer calls it)."""

    def __init__(self) -> None:
        self._q: queue.SimpleQueue[tuple[Callable[..., None], tuple[Any, ...]]] = queue.SimpleQueue()

    def post(self, fn: Callable[..., None], *args: Any) -> None:
        self._q.put((fn, args))

    def drain(self, limit: int = 10_000) -> int:
        n = 0
        while n < limit:
            try:
                fn, args = self._q.get_nowait()
            except queue.Empty:
                break
            fn(*args)
            n += 1
        return n


def in_background(uiq: UiQueue, fn: Callable[[], Any], on_done: Callable[[Any], None],
                  on_error: Callable[[str], None], name: str = "jamrig-gui-job") -> threading.Thread:
    """Runs fn on a daemon thread; its result or error message is handed to the UI thread."""

    def job() -> None:
        try:
            result = fn()
        except Exception as exc:
            uiq.post(on_error, f"{type(exc).__name__}: {exc}")
            return
        uiq.post(on_done, result)

    t = threading.Thread(target=job, name=name, daemon=True)
    t.start()
    return t


@dataclass(frozen=True)
class RigState:
    """The device's STATUS as the operator sees it."""

    state: str
    phase: int
    fault: str
    flags: int
    vacuum_kpa: float
    position_steps: int

    @classmethod
    def from_status(cls, st: m.Status) -> RigState:
        try:
            state = m.State(st.state).name.lower()
        except ValueError:
            state = f"unknown({st.state})"
        try:
            fault = m.FaultCode(st.fault).name.lower()
        except ValueError:
            fault = f"unknown({st.fault})"
        return cls(state, st.phase, fault, st.flags, st.vacuum_pa / 1000.0, st.position_steps)


@dataclass(frozen=True)
class SessionInfo:
    """What the UI learns when run_campaign has connected and configured the device."""

    backend: str
    url: str
    info: DeviceInfo
    calib: Calib
    sample_rate_hz: int


@dataclass(frozen=True)
class CycleDone:
    setpoint_kpa: float
    repeat: int
    peak_force_n: float
    done: int
    total: int


@dataclass
class RunRequest:
    """Arguments of one run_campaign call."""

    campaign: Campaign | None
    out: Path
    backend: str = "sim"
    port: str | None = None
    realtime: bool = True
    resume: bool = False
    seed: int = 0
    effects: Any = None


class RunSink(Protocol):
    """What the window implements; every method runs on the UI thread."""

    def run_session(self, s: SessionInfo) -> None: ...
    def run_progress(self, p: Progress) -> None: ...
    def run_cycle_done(self, c: CycleDone) -> None: ...
    def run_rig_state(self, r: RigState) -> None: ...
    def run_finished(self, result: RunResult | None, error: str | None) -> None: ...


class CampaignWorker:
    """Runs run_campaign (the one recording path) on a thread and forwards what it reports.

    Sample rows from the link thread are collected under a lock and taken by the UI once per frame
    (`take_rows`); everything else is posted to the UiQueue in order.
    """

    def __init__(self, uiq: UiQueue, sink: RunSink) -> None:
        self.uiq = uiq
        self.sink = sink
        self.control = RunControl()
        self._thread: threading.Thread | None = None
        self._session: Session | None = None
        self._rows: list[tuple[int, ...]] = []
        self._rows_lock = threading.Lock()
        self._done = 0

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, req: RunRequest) -> None:
        if self.running:
            raise RuntimeError("a campaign is already running")
        self.control = RunControl()
        self._session = None
        self._done = -1
        with self._rows_lock:
            self._rows = []
        self._thread = threading.Thread(target=self._run, args=(req, self.control), name="jamrig-gui-run",
                                        daemon=True)
        self._thread.start()

    def request_stop(self) -> None:
        self.control.request_stop()

    def request_abort(self) -> None:
        self.control.request_abort()

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def take_rows(self) -> list[tuple[int, ...]]:
        with self._rows_lock:
            rows, self._rows = self._rows, []
        return rows

    def link_stats(self) -> dict[str, float] | None:
        s = self._session
        return s.rig.link_counters() if s is not None else None

    # ------------------------------------------------------------------ run thread

    def _run(self, req: RunRequest, control: RunControl) -> None:
        result: RunResult | None = None
        error: str | None = None
        try:
            result = run_campaign(req.campaign, req.out, backend=req.backend, port=req.port, resume=req.resume,
                                  control=control, on_progress=self._on_progress, on_session=self._on_session,
                                  realtime=req.realtime, seed=req.seed, effects=req.effects)
        except Exception as exc:
            error = f"{type(exc).__name__}: {exc}"
            traceback.print_exc()
        finally:
            self._session = None
        self.uiq.post(self.sink.run_finished, result, error)

    def _on_rows(self, rows: list) -> None:
        with self._rows_lock:
            self._rows.extend(rows)

    def _on_session(self, session: Session) -> None:
        self._session = session
        session.on_rows = self._on_rows
        assert session.info is not None and session.config is not None
        self.uiq.post(self.sink.run_session, SessionInfo(session.rig.name, session.rig.url, session.info,
                                                         session.calib, session.config.sample_rate_hz))
        original_close = session.close

        def close_reporting_rig_state() -> None:
            """run_campaign closes the session last; read STATUS after the safe state, then close."""
            try:
                if session.rig.alive:
                    session.rig.safe_state()
                    self.uiq.post(self.sink.run_rig_state, RigState.from_status(session.rig.status()))
            except LinkError:
                pass
            finally:
                original_close()

        session.close = close_reporting_rig_state  # type: ignore[method-assign]

    def _on_progress(self, p: Progress) -> None:
        snap = dataclasses.replace(p)
        if self._done < 0:
            self._done = p.done
        elif p.done > self._done:
            self._done = p.done
            self.uiq.post(self.sink.run_cycle_done, CycleDone(p.setpoint_kpa, p.repeat, p.last_peak_force_n,
                                                              p.done, p.total))
        self.uiq.post(self.sink.run_progress, snap)


def probe_device(backend: str, port: str | None, campaign: Campaign | None) -> tuple[DeviceInfo, RigState]:
    """Handshake and STATUS (nothing moves): what is connected and in which state."""
    rig = open_backend(backend, campaign, port=port)
    try:
        info = rig.connect()
        return info, RigState.from_status(rig.status())
    finally:
        rig.close()


def clear_device_fault(backend: str, port: str | None, campaign: Campaign | None) -> RigState:
    """CLEAR_FAULT (the device stays in the safe state); returns the state afterwards."""
    rig = open_backend(backend, campaign, port=port)
    try:
        rig.connect()
        rig.clear_fault()
        return RigState.from_status(rig.status())
    finally:
        rig.close()


class Pump(QtCore.QObject):
    """The UI-thread timer: drains the UiQueue, then calls `frame()` (redraw) at about `fps`."""

    def __init__(self, uiq: UiQueue, frame: Callable[[], None], fps: float = 30.0,
                 parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.uiq = uiq
        self._frame = frame
        self.timer = QtCore.QTimer(self)
        self.timer.setTimerType(QtCore.Qt.TimerType.PreciseTimer)
        self.timer.setInterval(max(1, round(1000 / fps)))
        self.timer.timeout.connect(self.tick)
        self.timer.start()

    def tick(self) -> None:
        self.uiq.drain()
        self._frame()
