"""The window against the simulated rig: smoke campaign to the end, screenshot, abort, bad campaign, fault."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SCREENSHOTS, SMOKE, RowGate
from PySide6 import QtCore, QtGui

from jamrig.gui.window import MainWindow
from jamrig.protocol import messages as m
from jamrig.recording import read_recording

RUN_TIMEOUT_MS = 40_000


def _load(qtbot, win: MainWindow, path: Path, ok: bool = True) -> None:  # type: ignore[no-untyped-def]
    with qtbot.waitSignal(win.campaign_checked, timeout=10_000) as sig:
        win.load_campaign_file(path)
    assert sig.args == [ok]


def test_window_starts_with_its_panels(window: MainWindow) -> None:
    assert window.isVisible() and window.windowTitle().startswith("jamrig")
    if shutil.which("Xvfb"):  # pytest-xvfb runs the suite on a real X server
        assert QtGui.QGuiApplication.platformName() == "xcb"
    assert [window.tabs.tabText(i) for i in range(window.tabs.count())] == ["Live", "Recordings"]
    assert window.connection.backend_name == "sim" and not window.connection.port.isEnabled()
    window.connection.set_backend("serial")
    assert window.connection.port.isEnabled()
    cp = window.campaign_panel
    assert not cp.start.isEnabled() and not cp.abort.isEnabled() and not cp.pause.isEnabled()
    assert not window.banner.isVisible()


def test_bad_campaign_shows_every_error_and_cannot_start(qtbot, window: MainWindow, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.toml"
    bad.write_text(SMOKE.read_text().replace("repeats = 2", "repeats = 0")
                   .replace("lift_speed_mm_s = 2.0", "lift_speed_mm_s = 2.0\nwobble = 3"))
    _load(qtbot, window, bad, ok=False)
    cp = window.campaign_panel
    assert cp.errors.isVisible()
    text = cp.errors.toPlainText()
    assert "pressures.repeats = 0: out of range, allowed 1 to 1000" in text
    assert "motion.wobble: unknown key" in text
    assert "2 errors" in cp.summary.text() and "nothing will move" in cp.summary.text()
    assert window.campaign is None and not cp.start.isEnabled()
    _load(qtbot, window, tmp_path / "missing.toml", ok=False)
    assert "cannot read" in cp.errors.toPlainText()
    _load(qtbot, window, SMOKE)  # a valid file clears the errors
    assert not cp.errors.isVisible() and cp.start.isEnabled()


def test_smoke_campaign_runs_to_the_end_with_a_screenshot_mid_campaign(qtbot, window: MainWindow,  # type: ignore[no-untyped-def]
                                                                       tmp_path: Path) -> None:
    out = tmp_path / "smoke.h5"
    _load(qtbot, window, SMOKE)
    window.set_out(out)
    lift_mm = 14.0
    gate = RowGate(window, lambda rows, st: st["cycle"] == 3 and st["phase"] == 6
                   and st["lift_start_steps"] - int(rows[-1][2]) >= lift_mm * 400)
    qtbot.mouseClick(window.campaign_panel.start, QtCore.Qt.MouseButton.LeftButton)
    assert window.worker.running and window.campaign_panel.abort.isEnabled()
    qtbot.waitUntil(gate.reached.is_set, timeout=RUN_TIMEOUT_MS)
    qtbot.wait(150)  # a few frames: the rows before the gate reach the plots
    assert window.worker.running
    assert [len(e.peaks_n) for e in window.chart.entries()] == [2]  # cycles 1 and 2 (20 kPa) are in
    x, y = window.cycle_plot.data()
    assert x.max() >= lift_mm - 0.5 and y.max() > 0.5
    assert "40 kPa" in window.status.setpoint.text() and "lift" in window.status.phase.text()
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    shot = SCREENSHOTS / "live-view-mid-campaign.png"
    assert window.grab().save(str(shot))
    gate.release.set()
    with qtbot.waitSignal(window.run_ended, timeout=RUN_TIMEOUT_MS) as sig:
        pass
    assert sig.args == ["complete"]
    assert shot.stat().st_size > 20_000
    rec = read_recording(out)
    assert rec.ended == "complete" and len(rec.complete()) == 4
    entries = window.chart.entries()
    assert [e.setpoint_kpa for e in entries] == [20.0, 40.0]  # one entry per setpoint
    for e in entries:
        peaks = [c.peak_force_n for c in rec.complete() if c.setpoint_kpa == e.setpoint_kpa]
        assert e.peaks_n == pytest.approx(peaks)  # the chart shows what was recorded
        assert e.median_n == pytest.approx(float(np.median(peaks)))
    assert window.buffer.total_samples == sum(c.n_samples for c in rec.cycles)  # every recorded sample shown
    assert window.rig_state is not None and window.rig_state.state == "idle"
    assert window.banner.level == "info" and "Campaign complete" in window.banner.text.text()
    assert "4 of 4 done" in window.status.cycles.text()
    assert "frames_ok" not in window.connection.link.text() and "frames ok" in window.connection.link.text()
    assert "simulated" in window.connection.device.text()
    assert window.campaign_panel.start.isEnabled() and not window.campaign_panel.resume.isEnabled()


def test_abort_reaches_the_safe_state_at_once(qtbot, window: MainWindow, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "abort.h5"
    # 11 x 60 s of jam: the accelerated rig keeps running while the gate holds the host, and the abort
    # must still land inside the jam on a loaded machine (it costs no test time: the abort ends it)
    toml = tmp_path / "long_jam.toml"
    toml.write_text(SMOKE.read_text().replace("settle_s = 2.0", "settle_s = 60.0")
                    .replace("reapply_count = 2", "reapply_count = 10"))
    _load(qtbot, window, toml)
    window.set_out(out)
    gate = RowGate(window, lambda rows, st: st["cycle"] == 1 and st["phase"] == 5 and int(rows[-1][3]) > 15_000)
    qtbot.mouseClick(window.campaign_panel.start, QtCore.Qt.MouseButton.LeftButton)
    qtbot.waitUntil(gate.reached.is_set, timeout=RUN_TIMEOUT_MS)
    window._frame()  # the rows up to the gate
    assert m.Flag.PUMP_ON in m.Flag(window.buffer.last_flags) or m.Flag.VALVE_OPEN in m.Flag(window.buffer.last_flags)
    qtbot.mouseClick(window.campaign_panel.abort, QtCore.Qt.MouseButton.LeftButton)
    assert "ABORTING" in window.status.state.text()
    clicked = time.monotonic()
    gate.release.set()
    with qtbot.waitSignal(window.run_ended, timeout=RUN_TIMEOUT_MS) as sig:
        pass
    assert sig.args == ["aborted"]
    assert time.monotonic() - clicked < 5.0
    rec = read_recording(out)
    assert rec.ended == "aborted"
    assert [c.status for c in rec.cycles] == ["aborted"]
    assert rec.cycles[0].fault == "aborted"
    assert any(e.get("kind") == "CYCLE_RESULT" and e.get("status_name") == "aborted" for e in rec.cycles[0].events)
    st = window.rig_state
    assert st is not None and st.state == "idle" and st.fault == "none"
    flags = m.Flag(st.flags)
    assert m.Flag.VENT_OPEN in flags and m.Flag.PUMP_ON not in flags and m.Flag.VALVE_OPEN not in flags
    assert m.Flag.MOVING not in flags
    assert "safe state" in window.banner.text.text() and "vent open" in window.banner.text.text()
    cp = window.campaign_panel
    assert cp.resume.isEnabled() and not cp.abort.isEnabled()


def test_device_fault_shows_its_meaning_and_can_be_cleared(qtbot, window: MainWindow, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    toml = tmp_path / "timeout.toml"
    toml.write_text(SMOKE.read_text().replace("timeout_s = 10.0", "timeout_s = 0.1"))  # vacuum cannot get there
    _load(qtbot, window, toml)
    window.set_out(tmp_path / "fault.h5")
    qtbot.mouseClick(window.campaign_panel.start, QtCore.Qt.MouseButton.LeftButton)
    with qtbot.waitSignal(window.run_ended, timeout=RUN_TIMEOUT_MS) as sig:
        pass
    (ended,) = sig.args
    assert ended.startswith("interrupted: device fault pressure_timeout: target vacuum not reached in time")
    assert "what to do: the target was not reached: look for a leak" in ended
    b = window.banner
    assert b.isVisible() and b.level == "fault" and b.fault is not None
    assert b.fault.name == "pressure_timeout"
    assert "target vacuum not reached in time" in b.text.text() and "target in Pa: 40000" in b.text.text()
    assert b.clear.isVisible() and b.clear.isEnabled()
    qtbot.mouseClick(b.clear, QtCore.Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: b.level == "info", timeout=10_000)
    assert "Fault cleared" in b.text.text()
    assert window.rig_state is not None and window.rig_state.state == "idle"


def test_pause_after_cycle_then_resume_completes_the_campaign(qtbot, window: MainWindow, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "paused.h5"
    _load(qtbot, window, SMOKE)
    window.set_out(out)
    gate = RowGate(window, lambda rows, st: st["cycle"] == 1 and st["phase"] == 4)
    qtbot.mouseClick(window.campaign_panel.start, QtCore.Qt.MouseButton.LeftButton)
    qtbot.waitUntil(gate.reached.is_set, timeout=RUN_TIMEOUT_MS)
    qtbot.mouseClick(window.campaign_panel.pause, QtCore.Qt.MouseButton.LeftButton)
    assert "pausing" in window.status.state.text()
    gate.release.set()
    with qtbot.waitSignal(window.run_ended, timeout=RUN_TIMEOUT_MS) as sig:
        pass
    assert sig.args == ["stopped"]
    assert [c.status for c in read_recording(out, traces=False).cycles] == ["complete"]  # the cycle ran to its end
    cp = window.campaign_panel
    assert cp.resume.isEnabled()
    with qtbot.waitSignal(window.run_ended, timeout=RUN_TIMEOUT_MS) as sig:
        qtbot.mouseClick(cp.resume, QtCore.Qt.MouseButton.LeftButton)
    assert sig.args == ["complete"]
    rec = read_recording(out, traces=False)
    assert rec.ended == "complete" and len(rec.complete()) == 4
    assert [(e.setpoint_kpa, len(e.peaks_n)) for e in window.chart.entries()] == [(20.0, 2), (40.0, 2)]
