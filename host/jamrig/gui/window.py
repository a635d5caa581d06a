"""The main window: panels on the left, live plots on the right, a recordings tab; wires the worker to the UI."""

from __future__ import annotations

import datetime as dt
import math
import time
from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets

from jamrig.campaign.config import Campaign, CampaignError, load_campaign
from jamrig.campaign.runner import Progress, RunResult
from jamrig.gui.browser import RecordingBrowser
from jamrig.gui.labels import explain_fault, flags_text, is_safe
from jamrig.gui.panels import CampaignPanel, ConnectionPanel, FaultBanner, StatusPanel
from jamrig.gui.plots import CycleForcePlot, HoldingForceChart, LiveTimePlots, PhaseLegend, TraceBuffer
from jamrig.gui.worker import (
    CampaignWorker,
    CycleDone,
    Pump,
    RigState,
    RunRequest,
    SessionInfo,
    UiQueue,
    clear_device_fault,
    in_background,
    probe_device,
)
from jamrig.recording import read_recording
from jamrig.recording.model import CycleData

DEFAULT_SAMPLE_RATE_HZ = 520  # the default (115200-baud) firmware's maximum; a faster session grows the buffer


def list_serial_ports() -> list[tuple[str, str]]:
    from serial.tools import list_ports

    return [(p.device, p.description if p.description and p.description != "n/a" else "")
            for p in sorted(list_ports.comports(), key=lambda p: p.device)]


def _load_or_error(path: str) -> Campaign | CampaignError:
    try:
        return load_campaign(path)
    except CampaignError as exc:
        return exc


def last_fault(cycle: CycleData) -> tuple[str, int | None, int | None]:
    """The fault a cycle ended with, with the FAULT event's two values when it was recorded."""
    for ev in reversed(cycle.events):
        if ev.get("kind") == "FAULT":
            return str(ev.get("code_name", cycle.fault)), int(ev.get("value_a", 0)), int(ev.get("value_b", 0))
    return cycle.fault, None, None


class MainWindow(QtWidgets.QMainWindow):
    """Operates the rig through run_campaign and shows the campaign as it happens."""

    run_ended = QtCore.Signal(str)
    campaign_checked = QtCore.Signal(bool)

    def __init__(self, *, realtime: bool = True, seed: int = 0, window_s: float = 60.0, fps: float = 30.0) -> None:
        super().__init__()
        self.setWindowTitle("jamrig — live view")
        self.realtime = realtime
        self.seed = seed
        self.uiq = UiQueue()
        self.worker = CampaignWorker(self.uiq, self)
        self.window_s = window_s
        self.buffer = TraceBuffer(capacity=self._capacity(DEFAULT_SAMPLE_RATE_HZ))
        self.campaign: Campaign | None = None
        self.calib = None
        self.result: RunResult | None = None
        self.run_error: str | None = None
        self.rig_state: RigState | None = None
        self.out_is_default = True
        self.frames = 0
        self.frame_s = 0.0
        self._dirty = False
        self._close_after_run = False
        self._stats_due = 0.0
        self._progress: Progress | None = None
        self._build(window_s)
        self.pump = Pump(self.uiq, self._frame, fps, self)
        self.refresh_ports()

    # ------------------------------------------------------------------ layout

    def _build(self, window_s: float) -> None:
        self.connection = ConnectionPanel()
        self.campaign_panel = CampaignPanel()
        self.status = StatusPanel()
        left = QtWidgets.QWidget()
        llay = QtWidgets.QVBoxLayout(left)
        llay.setContentsMargins(6, 6, 6, 6)
        for w in (self.connection, self.campaign_panel, self.status):
            llay.addWidget(w)
        llay.addStretch(1)
        left.setFixedWidth(400)
        self.banner = FaultBanner()
        self.live = LiveTimePlots(window_s)
        self.cycle_plot = CycleForcePlot()
        self.chart = HoldingForceChart()
        right = QtWidgets.QWidget()
        rlay = QtWidgets.QVBoxLayout(right)
        rlay.setContentsMargins(0, 6, 6, 6)
        rlay.setSpacing(4)
        rlay.addWidget(self.banner)
        rlay.addWidget(self.live, 3)
        rlay.addWidget(PhaseLegend())
        bottom = QtWidgets.QHBoxLayout()
        bottom.addWidget(self.cycle_plot)
        bottom.addWidget(self.chart)
        rlay.addLayout(bottom, 2)
        live_tab = QtWidgets.QWidget()
        hl = QtWidgets.QHBoxLayout(live_tab)
        hl.setContentsMargins(0, 0, 0, 0)
        hl.addWidget(left)
        hl.addWidget(right, 1)
        self.browser = RecordingBrowser(self.uiq)
        self.tabs = QtWidgets.QTabWidget()
        self.tabs.addTab(live_tab, "Live")
        self.tabs.addTab(self.browser, "Recordings")
        self.setCentralWidget(self.tabs)
        self.statusBar().showMessage("ready")

        menu = self.menuBar().addMenu("&File")
        for text, slot, key in (("Open &campaign…", self.ask_campaign, "Ctrl+O"),
                                ("Open &recording…", self.ask_recording, "Ctrl+R"),
                                ("&Quit", self.close, "Ctrl+Q")):
            act = QtGui.QAction(text, self)
            act.setShortcut(QtGui.QKeySequence(key))
            act.triggered.connect(slot)
            menu.addAction(act)

        cp = self.campaign_panel
        cp.load_requested.connect(self.ask_campaign)
        cp.validate_requested.connect(lambda: self.load_campaign_file(cp.path.text().strip()))
        cp.browse_out_requested.connect(self.ask_out)
        cp.start_requested.connect(self.start_campaign)
        cp.pause_requested.connect(self.pause_after_cycle)
        cp.abort_requested.connect(self.abort)
        cp.resume_requested.connect(self.resume_campaign)
        cp.out.textEdited.connect(self._out_edited)
        self.connection.check_requested.connect(self.check_connection)
        self.connection.refresh_ports_requested.connect(self.refresh_ports)
        self.banner.clear_requested.connect(self.clear_fault)

    # ------------------------------------------------------------------ campaign file

    def ask_campaign(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open campaign", "", "Campaigns (*.toml);;All (*)")
        if path:
            self.load_campaign_file(path)

    def load_campaign_file(self, path: str | Path) -> None:
        """Reads and validates the file off the UI thread; the panel shows the campaign or every error."""
        path = str(path)
        self.campaign_panel.path.setText(path)
        if not path:
            self._campaign_checked(CampaignError("<no file>", ["give a campaign .toml file"]))
            return
        self.statusBar().showMessage(f"validating {path} …")
        in_background(self.uiq, lambda: _load_or_error(path), self._campaign_checked,
                      lambda msg: self._campaign_checked(CampaignError(path, [msg])), "jamrig-gui-load")

    def _campaign_checked(self, result: Campaign | CampaignError) -> None:
        cp = self.campaign_panel
        if isinstance(result, CampaignError):
            self.campaign = None
            source = str(result).split(":", 1)[0]
            cp.show_errors(source, result.errors)
            self.statusBar().showMessage("campaign invalid: nothing will move")
            self._update_controls()
            self.campaign_checked.emit(False)
            return
        self.campaign = result
        cp.show_campaign(result)
        if self.out_is_default or not cp.out.text().strip():
            stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
            cp.out.setText(str(Path.cwd() / f"{result.name}-{stamp}.h5"))
            self.out_is_default = True
        self.chart.set_setpoints(list(result.pressures.setpoints_kpa))
        self.status.repeats = result.pressures.repeats
        self.statusBar().showMessage(f"campaign {result.name}: valid, {result.n_cycles} cycles")
        self._update_controls()
        self.campaign_checked.emit(True)

    def ask_out(self) -> None:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Record to", self.campaign_panel.out.text(),
                                                        "Recordings (*.h5)")
        if path:
            self.set_out(path)

    def set_out(self, path: str | Path) -> None:
        self.campaign_panel.out.setText(str(path))
        self.out_is_default = False
        self._update_controls()

    def _out_edited(self, _: str) -> None:
        self.out_is_default = False
        self._update_controls()

    def _update_controls(self) -> None:
        running = self.worker.running
        out = self.campaign_panel.out.text().strip()
        can_resume = bool(out) and self.result is not None and self.result.ended != "complete" \
            and Path(out) == self.result.path
        self.campaign_panel.set_running(running, can_start=self.campaign is not None and bool(out),
                                        can_resume=can_resume)
        self.connection.set_busy(running)
        self.banner.clear.setEnabled(not running)

    # ------------------------------------------------------------------ running

    def _request(self, resume: bool) -> RunRequest:
        return RunRequest(campaign=None if resume else self.campaign,
                          out=Path(self.campaign_panel.out.text().strip()),
                          backend=self.connection.backend_name, port=self.connection.port_name,
                          realtime=self.realtime, resume=resume, seed=self.seed)

    def _reset_live(self) -> None:
        self.buffer.clear()
        self.cycle_plot.reset()
        self.cycle_plot.redraw()
        self.live.redraw(self.buffer)
        self.banner.hide_banner()
        self.result, self.run_error, self.rig_state, self._progress = None, None, None, None

    def start_campaign(self) -> None:
        if self.campaign is None or self.worker.running:
            return
        req = self._request(resume=False)
        if req.out.exists():
            self.banner.show_notice(f"{req.out} exists: choose another file to record to, or Resume it.")
            return
        self._reset_live()
        self.chart.set_setpoints(list(self.campaign.pressures.setpoints_kpa))
        self.status.repeats = self.campaign.pressures.repeats
        self._launch(req, f"running {self.campaign.name} → {req.out.name}")

    def resume_campaign(self) -> None:
        if self.worker.running:
            return
        req = self._request(resume=True)
        self.campaign_panel.set_running(True, can_start=False, can_resume=False)
        in_background(self.uiq, lambda: read_recording(req.out, traces=False),
                      lambda rec: self._resume_with(req, rec),
                      lambda msg: self._run_failed_to_start(f"cannot resume: {msg}"), "jamrig-gui-resume")

    def _resume_with(self, req: RunRequest, rec: object) -> None:
        self._reset_live()
        plan = rec.plan  # type: ignore[attr-defined]
        self.chart.set_setpoints(sorted({float(p["setpoint_kpa"]) for p in plan}))
        self.status.repeats = max((int(p["repeat"]) for p in plan), default=0)
        for c in rec.complete():  # type: ignore[attr-defined]
            self.chart.add_repeat(c.setpoint_kpa, c.peak_force_n)
        self._launch(req, f"resuming {req.out.name}")

    def _run_failed_to_start(self, msg: str) -> None:
        self.banner.show_notice(msg)
        self._update_controls()

    def _launch(self, req: RunRequest, text: str) -> None:
        self.worker.start(req)
        self.status.set_state(text, "#1565c0")
        self.statusBar().showMessage(text)
        self._update_controls()

    def pause_after_cycle(self) -> None:
        if self.worker.running:
            self.worker.request_stop()
            self.status.set_state("pausing after this cycle …", "#ef6c00")
            self.campaign_panel.pause.setEnabled(False)

    def abort(self) -> None:
        if self.worker.running:
            self.worker.request_abort()
            self.status.set_state("ABORTING: rig to the safe state", "#b71c1c")
            self.campaign_panel.pause.setEnabled(False)

    # ------------------------------------------------------------------ RunSink (UI thread)

    def _capacity(self, sample_rate_hz: float) -> int:
        return int(self.window_s * sample_rate_hz * 1.25)

    def set_sample_rate(self, sample_rate_hz: float) -> None:
        """Grows the live buffer to hold the window at this rate (e.g. 4530 Hz from a 1 Mbaud build)."""
        if self._capacity(sample_rate_hz) > self.buffer.capacity:
            self.buffer = TraceBuffer(capacity=self._capacity(sample_rate_hz))

    def run_session(self, s: SessionInfo) -> None:
        self.calib = s.calib
        self.set_sample_rate(s.sample_rate_hz)
        self.connection.set_info(s.info, f"{s.backend} at {s.url}, {s.sample_rate_hz} Hz")

    def run_progress(self, p: Progress) -> None:
        self._progress = p
        self.status.set_progress(p)

    def run_cycle_done(self, c: CycleDone) -> None:
        self.chart.add_repeat(c.setpoint_kpa, c.peak_force_n)

    def run_rig_state(self, r: RigState) -> None:
        self.rig_state = r
        self.status.set_rig_state(r)

    def run_finished(self, result: RunResult | None, error: str | None) -> None:
        self.result, self.run_error = result, error
        self._frame()
        self.connection.set_stats(result.link if result is not None else None)
        if result is None:
            self.status.set_state("failed", "#b71c1c")
            self.banner.show_notice(f"The campaign did not run: {error}")
            ended = f"error: {error}"
        else:
            ended = result.ended
            self._show_end(result)
        self._update_controls()
        self.statusBar().showMessage(f"ended: {ended}")
        self.run_ended.emit(ended)
        if self._close_after_run:
            self.close()

    def _show_end(self, result: RunResult) -> None:
        last = result.cycles[-1] if result.cycles else None
        done = sum(c.status == "complete" for c in result.cycles)
        safe = ""
        if self.rig_state is not None:
            word = "safe state" if is_safe(self.rig_state.flags) else "NOT in the safe state"
            safe = f" Rig left in the {word}: {flags_text(self.rig_state.flags)}."
        if last is not None and last.status == "faulted":
            code, a, b = last_fault(last)
            self.banner.show_fault(explain_fault(code, a, b),
                                   f"cycle {last.plan_index} ({last.setpoint_kpa:g} kPa, repeat {last.repeat}) "
                                   f"recorded as faulted; clear the fault, then Resume.")
            self.status.set_state(f"faulted: {code}", "#b71c1c")
        elif result.ended == "complete":
            self.banner.show_notice(f"Campaign complete: {done} cycles recorded to {result.path}.{safe}", "info")
            self.status.set_state("complete", "#2e7d32")
        elif result.ended == "aborted":
            self.banner.show_notice(f"Aborted. {done} cycles complete this run; the cycle in progress is recorded "
                                    f"as aborted.{safe} Resume continues the campaign.")
            self.status.set_state("aborted", "#b71c1c")
        elif result.ended == "stopped":
            self.banner.show_notice(f"Paused after cycle {done} of this run.{safe} Resume continues.", "info")
            self.status.set_state("paused", "#ef6c00")
        else:
            self.banner.show_notice(f"{result.ended}.{safe} Resume continues the campaign.")
            self.status.set_state(result.ended, "#b71c1c")

    # ------------------------------------------------------------------ device tools

    def check_connection(self) -> None:
        be, port = self.connection.backend_name, self.connection.port_name
        self.connection.set_info(None, f"connecting to {be} …")
        self.connection.check.setEnabled(False)
        in_background(self.uiq, lambda: probe_device(be, port, self.campaign), self._probed, self._probe_failed,
                      "jamrig-gui-probe")

    def _probed(self, found: tuple) -> None:
        info, state = found
        self.connection.set_info(info, f"state {state.state}, fault {state.fault}")
        self.status.set_rig_state(state)
        self._update_controls()

    def _probe_failed(self, msg: str) -> None:
        self.connection.set_info(None, f'<span style="color:#a00000">{msg}</span>')
        self._update_controls()

    def clear_fault(self) -> None:
        if self.worker.running:
            return
        be, port = self.connection.backend_name, self.connection.port_name
        self.banner.clear.setEnabled(False)
        in_background(self.uiq, lambda: clear_device_fault(be, port, self.campaign), self._fault_cleared,
                      lambda msg: self.banner.show_notice(f"Clear fault failed: {msg}"), "jamrig-gui-clear")

    def _fault_cleared(self, state: RigState) -> None:
        self.rig_state = state
        self.status.set_rig_state(state)
        self.banner.show_notice(f"Fault cleared; device {state.state}, {flags_text(state.flags)}.", "info")
        self.status.set_state("idle", "#000")

    def refresh_ports(self) -> None:
        in_background(self.uiq, list_serial_ports, self.connection.set_ports,
                      lambda msg: self.statusBar().showMessage(f"port list: {msg}"), "jamrig-gui-ports")

    def ask_recording(self) -> None:
        self.tabs.setCurrentWidget(self.browser)
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open recording", "", "Recordings (*.h5);;All (*)")
        if path:
            self.browser.open_recording(path)

    def open_recording(self, path: str | Path) -> None:
        self.tabs.setCurrentWidget(self.browser)
        self.browser.open_recording(path)

    # ------------------------------------------------------------------ frames

    def feed_rows(self, rows: list) -> None:
        """Adds raw sample rows to the live view (the worker's rows arrive here once per frame)."""
        if not rows or self.calib is None:
            return
        new = self.buffer.extend(rows, self.calib)
        self.cycle_plot.add_samples(new["position_mm"], new["force_n"], new["phase"])
        self._dirty = True

    def _frame(self) -> None:
        self.feed_rows(self.worker.take_rows())
        now = time.monotonic()
        if now >= self._stats_due and self.worker.running:
            self._stats_due = now + 0.5
            self.connection.set_stats(self.worker.link_stats())
            if self._progress is not None:
                self.status.set_progress(self._progress)  # elapsed time and ETA tick on between phases
        if not self._dirty:
            return
        self._dirty = False
        t0 = time.perf_counter()
        self.live.redraw(self.buffer)
        self.cycle_plot.redraw()
        if self.worker.running:
            self.status.set_flags(self.buffer.last_flags)
        self.frames += 1
        self.frame_s += time.perf_counter() - t0

    @property
    def mean_frame_ms(self) -> float:
        return 1000 * self.frame_s / self.frames if self.frames else math.nan

    def closeEvent(self, event: QtGui.QCloseEvent) -> None:
        if self.worker.running:
            self._close_after_run = True
            self.worker.request_abort()
            self.status.set_state("closing: aborting the run first …", "#b71c1c")
            event.ignore()
            return
        self.pump.timer.stop()
        event.accept()
