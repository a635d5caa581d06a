"""Recording browser: open a finished recording (read off the UI thread) and page through its cycles."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtWidgets

from jamrig.gui.plots import CycleForcePlot, HoldingForceChart, PhaseLegend, Segment, TimePlots
from jamrig.gui.worker import UiQueue, in_background
from jamrig.recording import Recording, read_recording
from jamrig.recording.model import CycleData

COLUMNS = ("#", "setpoint kPa", "repeat", "status", "peak N", "samples")


def cycle_segments(t: np.ndarray, phase: np.ndarray) -> list[Segment]:
    if len(t) == 0:
        return []
    change = np.flatnonzero(np.diff(phase.astype(int))) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change - 1, [len(t) - 1]))
    return [Segment(int(phase[s]), float(t[s]), float(t[e])) for s, e in zip(starts, ends, strict=True)]


class RecordingBrowser(QtWidgets.QWidget):
    """A table of the recording's cycles; the selected one's traces, its force-lift curve, and the chart."""

    loaded = QtCore.Signal(object)

    def __init__(self, uiq: UiQueue, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.uiq = uiq
        self.recording: Recording | None = None
        self.selected: CycleData | None = None
        lay = QtWidgets.QVBoxLayout(self)
        top = QtWidgets.QHBoxLayout()
        self.open = QtWidgets.QPushButton("Open recording…")
        self.summary = QtWidgets.QLabel("no recording open")
        self.summary.setWordWrap(True)
        self.summary.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
        top.addWidget(self.open)
        top.addWidget(self.summary, 1)
        lay.addLayout(top)
        split = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
        self.table = QtWidgets.QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(list(COLUMNS))
        self.table.verticalHeader().setVisible(False)
        self.table.setSelectionBehavior(QtWidgets.QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QtWidgets.QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.horizontalHeader().setSectionResizeMode(QtWidgets.QHeaderView.ResizeMode.ResizeToContents)
        split.addWidget(self.table)
        right = QtWidgets.QWidget()
        rlay = QtWidgets.QVBoxLayout(right)
        rlay.setContentsMargins(0, 0, 0, 0)
        self.traces = TimePlots()
        rlay.addWidget(self.traces, 3)
        rlay.addWidget(PhaseLegend())
        bottom = QtWidgets.QHBoxLayout()
        self.cycle_plot = CycleForcePlot("Selected cycle: force vs lift")
        self.chart = HoldingForceChart()
        bottom.addWidget(self.cycle_plot)
        bottom.addWidget(self.chart)
        rlay.addLayout(bottom, 2)
        split.addWidget(right)
        split.setStretchFactor(1, 1)
        split.setSizes([380, 900])
        lay.addWidget(split, 1)
        self.open.clicked.connect(self._ask_open)
        self.table.itemSelectionChanged.connect(self._selection_changed)

    def _ask_open(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open recording", "", "Recordings (*.h5);;All (*)")
        if path:
            self.open_recording(path)

    def open_recording(self, path: str | Path) -> None:
        """Reads the file on a thread; the table fills in when it is read."""
        self.summary.setText(f"reading {path} …")
        self.open.setEnabled(False)
        in_background(self.uiq, lambda: read_recording(path), self._show, self._failed, "jamrig-gui-read")

    def _failed(self, message: str) -> None:
        self.open.setEnabled(True)
        self.summary.setText(f'<span style="color:#a00000">cannot open: {message}</span>')
        self.loaded.emit(None)

    def _show(self, rec: Recording) -> None:
        self.open.setEnabled(True)
        self.recording = rec
        done = rec.complete()
        name = rec.attrs.get("campaign_name", "")
        self.summary.setText(f"<b>{rec.path.name}</b>: campaign {name}, ended <b>{rec.ended}</b>, "
                             f"{len(done)} of {len(rec.plan)} planned cycles complete, backend "
                             f"{rec.attrs.get('backend', '?')}, samples lost {int(rec.link.get('samples_lost', 0))}")
        self.table.setRowCount(len(rec.cycles))
        for row, c in enumerate(rec.cycles):
            peak = f"{c.peak_force_n:.3f}" if math.isfinite(c.peak_force_n) else "—"
            values = (str(c.plan_index), f"{c.setpoint_kpa:g}", str(c.repeat), c.status if c.fault == "none"
                      else f"{c.status} ({c.fault})", peak, str(c.n_samples))
            for col, v in enumerate(values):
                self.table.setItem(row, col, QtWidgets.QTableWidgetItem(v))
        self.chart.set_setpoints(sorted({float(p["setpoint_kpa"]) for p in rec.plan} or
                                        {c.setpoint_kpa for c in rec.cycles}))
        for c in done:
            self.chart.add_repeat(c.setpoint_kpa, c.peak_force_n)
        if rec.cycles:
            self.table.selectRow(0)
        self.loaded.emit(rec)

    def _selection_changed(self) -> None:
        rows = self.table.selectionModel().selectedRows()
        if rows and self.recording is not None:
            self.show_cycle(self.recording.cycles[rows[0].row()])

    def show_cycle(self, c: CycleData) -> None:
        tr = c.traces
        self.traces.set_traces(tr, cycle_segments(tr["t_s"], tr["phase"]))
        self.cycle_plot.setTitle(f"Cycle {c.plan_index} ({c.setpoint_kpa:g} kPa, repeat {c.repeat}): force vs lift",
                                 size="10pt")
        self.cycle_plot.set_cycle(tr["position_mm"], tr["force_n"], tr["phase"])
        self.selected = c
