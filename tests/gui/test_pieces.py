"""GUI pieces on synthetic rows and hand-made recordings: buffer, plots, chart, labels, browser, entry point."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets

from jamrig.gui.app import main, parse_args
from jamrig.gui.browser import RecordingBrowser, cycle_segments
from jamrig.gui.labels import explain_fault, flags_text, is_safe
from jamrig.gui.plots import CycleForcePlot, HoldingForceChart, TraceBuffer
from jamrig.gui.synthetic import CALIB, synthetic_rows
from jamrig.gui.window import MainWindow
from jamrig.gui.worker import UiQueue
from jamrig.protocol import messages as m
from jamrig.recording import CycleData, RecordingWriter, RunMeta
from jamrig.samples import to_physical


def test_trace_buffer_unwraps_the_device_clock_and_keeps_the_newest() -> None:
    buf = TraceBuffer(capacity=1000)
    t_us = (np.arange(3000, dtype=np.int64) * 2000 + 0xFFFFFFFF - 3_000_000) & 0xFFFFFFFF  # wraps at i = 1500
    rows = np.column_stack([np.arange(3000), t_us, np.full(3000, 4000), np.full(3000, 20000),
                            np.arange(3000) * 10, np.repeat([1, 2, 6], 1000), np.zeros(3000)])
    for i in range(0, 3000, 7):
        buf.extend(rows[i : i + 7], CALIB)
    assert len(buf) == 1000 and buf.total_samples == 3000
    t = buf.column("t_s")
    assert np.allclose(np.diff(t), 0.002)  # no jump at the wrap
    assert t[-1] == pytest.approx(2999 * 0.002)
    assert buf.column("force_n")[-1] == pytest.approx(29990 / CALIB.load_counts_per_n)
    assert buf.column("position_mm")[0] == pytest.approx(10.0)
    assert buf.column("pressure_kpa")[0] == pytest.approx(20.0)
    assert [s.phase for s in buf.segments] == [6]  # older segments scrolled out with their samples
    assert buf.segments[0].t0 == pytest.approx(2000 * 0.002)


def test_cycle_plot_follows_the_lift_and_restarts_each_cycle(qtbot) -> None:  # type: ignore[no-untyped-def]
    run = synthetic_rows((20.0, 40.0), repeats=1, sample_rate_hz=200.0, seed=2)
    plot = CycleForcePlot()
    qtbot.addWidget(plot)
    buf = TraceBuffer(capacity=100_000)
    first = run.rows[: run.cycle_starts[1]]
    for i in range(0, len(first), 6):
        new = buf.extend(first[i : i + 6], CALIB)
        plot.add_samples(new["position_mm"], new["force_n"], new["phase"])
    plot.redraw()
    x, y = plot.data()
    assert y.max() == pytest.approx(run.cycles[0][2], abs=1e-4)
    assert x[0] == pytest.approx(0.0) and x[-1] > 10.0  # displacement from the lift's start, upwards positive
    second = run.rows[run.cycle_starts[1] : run.cycle_starts[1] + 50]  # the next cycle's first phase
    new = buf.extend(second, CALIB)
    plot.add_samples(new["position_mm"], new["force_n"], new["phase"])
    plot.redraw()
    assert len(plot.data()[0]) == 0


def test_holding_chart_has_median_std_and_points_per_setpoint(qtbot) -> None:  # type: ignore[no-untyped-def]
    chart = HoldingForceChart()
    qtbot.addWidget(chart)
    chart.set_setpoints([0.0, 20.0, 40.0])
    for sp, f in ((20.0, 4.0), (20.0, 5.0), (20.0, 9.0), (40.0, 12.0)):
        chart.add_repeat(sp, f)
    chart.add_repeat(0.0, float("nan"))  # an incomplete cycle adds nothing
    es = chart.entries()
    assert [e.setpoint_kpa for e in es] == [20.0, 40.0]
    assert es[0].median_n == 5.0 and es[0].std_n == pytest.approx(np.std([4, 5, 9], ddof=1))
    assert es[1].std_n == 0.0
    assert list(chart.bars.opts["height"]) == [5.0, 12.0]
    assert len(chart.points.data) == 4


def test_fault_meanings_come_from_the_schema() -> None:
    f = explain_fault(m.FaultCode.PRESSURE_TIMEOUT, 8916, 40000)
    assert f.name == "pressure_timeout"
    assert f.meaning == "target vacuum not reached in time"
    assert f.details == "vacuum in Pa: 8916, target in Pa: 40000"
    assert explain_fault("estop").meaning == "emergency stop input active"
    safe = int(m.Flag.VENT_OPEN | m.Flag.HOMED)
    assert is_safe(safe) and "vent open" in flags_text(safe) and "pump off" in flags_text(safe)
    assert not is_safe(int(m.Flag.PUMP_ON | m.Flag.VALVE_OPEN))


def _write_recording(path: Path) -> list[CycleData]:
    run = synthetic_rows((20.0, 40.0), repeats=2, sample_rate_hz=100.0, seed=5)
    bounds = [*run.cycle_starts, len(run.rows)]
    cycles = []
    plan = []
    for i, (sp, rep, peak) in enumerate(run.cycles):
        rows = run.rows[bounds[i] : bounds[i + 1]]
        status = "complete" if i < 3 else "aborted"
        cycles.append(CycleData(plan_index=i, setpoint_kpa=sp, repeat=rep, status=status, started="t",
                                peak_force_n=peak if status == "complete" else float("nan"),
                                traces=to_physical(rows, int(rows[0, 1]), CALIB)))
        plan.append({"index": i, "setpoint_kpa": sp, "repeat": rep})
    w = RecordingWriter(path)
    w.create(RunMeta(created="t", host_version="0", firmware_version="0.0.0", protocol_schema_hash="0x0",
                     device_kind="simulated", backend="sim", campaign_toml='name = "x"\n', campaign_name="synthetic",
                     order_seed=-1, calibration="{}", plan=json.dumps(plan)))
    for c in cycles:
        w.add_cycle(c)
    w.finish("aborted")
    return cycles


def test_browser_opens_a_recording_and_shows_each_cycle(qtbot, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "rec.h5"
    cycles = _write_recording(path)
    browser = RecordingBrowser(UiQueue())
    qtbot.addWidget(browser)
    timer = QtCore.QTimer()
    timer.timeout.connect(browser.uiq.drain)
    timer.start(10)
    with qtbot.waitSignal(browser.loaded, timeout=10_000):
        browser.open_recording(path)
    assert browser.table.rowCount() == 4
    assert browser.table.item(3, 3).text() == "aborted"
    assert "ended <b>aborted</b>" in browser.summary.text()
    assert [(e.setpoint_kpa, len(e.peaks_n)) for e in browser.chart.entries()] == [(20.0, 2), (40.0, 1)]
    browser.table.selectRow(2)
    assert browser.selected is not None and browser.selected.plan_index == 2
    _, y = browser.cycle_plot.data()
    assert y.max() == pytest.approx(cycles[2].peak_force_n, abs=1e-3)
    present = sorted(set(cycles[2].traces["phase"].tolist()))
    assert present[-4:] == [3, 4, 5, 6]
    assert browser.traces.shaded_phases == present
    assert len(browser.traces.curves[0].getOriginalDataset()[0]) == cycles[2].n_samples
    segs = cycle_segments(cycles[2].traces["t_s"], cycles[2].traces["phase"])
    assert [s.phase for s in segs] == present
    with qtbot.waitSignal(browser.loaded, timeout=10_000):
        browser.open_recording(tmp_path / "missing.h5")
    assert "cannot open" in browser.summary.text() and "no such file" in browser.summary.text()
    timer.stop()


def test_entry_point_arguments_and_window(qtbot, tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    a = parse_args(["c.toml", "--backend", "serial", "--port", "/dev/ttyACM0", "--out", "x.h5"])
    assert (a.campaign, a.backend, a.port, a.out) == ("c.toml", "serial", "/dev/ttyACM0", "x.h5")
    assert main(["--backend", "hil-nonexistent"]) == 2
    out = tmp_path / "o.h5"
    smoke = Path(__file__).resolve().parents[2] / "examples" / "smoke.toml"
    seen: dict = {}

    def exec_until_validated(app: QtWidgets.QApplication) -> int:
        """Stands in for the event loop (quitting the shared QApplication would end every later test)."""
        win = next(w for w in QtWidgets.QApplication.topLevelWidgets() if isinstance(w, MainWindow))
        qtbot.addWidget(win)
        qtbot.waitUntil(lambda: win.campaign is not None, timeout=10_000)
        seen.update(visible=win.isVisible(), backend=win.connection.backend_name, port=win.connection.port_name,
                    out=win.campaign_panel.out.text(), campaign=win.campaign.name)
        return 0

    monkeypatch.setattr(QtWidgets.QApplication, "exec", exec_until_validated)
    assert main([str(smoke), "--backend", "serial", "--port", "/dev/ttyUSB9", "--out", str(out)]) == 0
    assert seen == {"visible": True, "backend": "serial", "port": "/dev/ttyUSB9", "out": str(out),
                    "campaign": "smoke"}
