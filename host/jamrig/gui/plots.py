"""Plots: scrolling force/vacuum/position traces with phase shading, force vs lift, holding force per setpoint."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from jamrig.gui.labels import PHASE_COLORS, phase_label
from jamrig.samples import COL, Calib, as_array, to_physical

pg.setConfigOptions(antialias=False, background="w", foreground="k")

LIFT = 6


@dataclass
class Segment:
    """A stretch of one phase on the time axis."""

    phase: int
    t0: float
    t1: float


class TraceBuffer:
    """The live samples in physical units (bounded; oldest dropped), device time unwrapped from 0 s."""

    COLUMNS = ("t_s", "force_n", "pressure_kpa", "position_mm", "phase", "flags")

    def __init__(self, capacity: int = 60_000) -> None:
        self.capacity = capacity
        self._data = {c: np.empty(2 * capacity, dtype=np.float64) for c in self.COLUMNS}
        self._n = 0
        self._origin_us: int | None = None
        self._last_us = 0
        self._elapsed_us = 0
        self.segments: list[Segment] = []
        self.total_samples = 0
        self.last_flags = 0

    def clear(self) -> None:
        self._n = 0
        self._origin_us = None
        self._elapsed_us = 0
        self.segments.clear()
        self.total_samples = 0

    def __len__(self) -> int:
        return min(self._n, self.capacity)

    def extend(self, rows: list | np.ndarray, calib: Calib) -> dict[str, np.ndarray]:
        """Appends raw rows (jamrig.samples.RAW_COLUMNS); returns the new columns."""
        a = as_array(rows)
        if len(a) == 0:
            return {c: np.empty(0) for c in self.COLUMNS}
        t_us = a[:, COL["t_us"]]
        if self._origin_us is None:
            self._origin_us = self._last_us = int(t_us[0])
        prev = np.concatenate(([self._last_us], t_us[:-1]))
        steps = (t_us - prev) & 0xFFFFFFFF  # the device clock wraps every 71.6 min
        elapsed = self._elapsed_us + np.cumsum(steps)
        self._elapsed_us = int(elapsed[-1])
        self._last_us = int(t_us[-1])
        phys = to_physical(a, 0, calib)  # the time axis is the live view's own (elapsed across cycles)
        new = {
            "t_s": elapsed * 1e-6,
            "force_n": phys["force_n"],
            "pressure_kpa": phys["pressure_kpa"],
            "position_mm": phys["position_mm"],
            "phase": phys["phase"].astype(np.float64),
            "flags": phys["flags"].astype(np.float64),
        }
        self._append(new)
        self._track_phases(new["t_s"], a[:, COL["phase"]])
        self.total_samples += len(a)
        self.last_flags = int(a[-1, COL["flags"]])
        return new

    def _append(self, new: dict[str, np.ndarray]) -> None:
        k = len(new["t_s"])
        if k >= self.capacity:
            for c in self.COLUMNS:
                self._data[c][: self.capacity] = new[c][-self.capacity :]
            self._n = self.capacity
            return
        if self._n + k > 2 * self.capacity:  # slide the newest samples to the front (amortised O(1))
            keep = self.capacity - k
            for c in self.COLUMNS:
                self._data[c][:keep] = self._data[c][self._n - keep : self._n]
            self._n = keep
        for c in self.COLUMNS:
            self._data[c][self._n : self._n + k] = new[c]
        self._n += k

    def _track_phases(self, t: np.ndarray, phase: np.ndarray) -> None:
        change = np.flatnonzero(np.diff(phase)) + 1
        starts = np.concatenate(([0], change))
        for i, s in enumerate(starts):
            e = starts[i + 1] - 1 if i + 1 < len(starts) else len(t) - 1
            ph = int(phase[s])
            last = self.segments[-1] if self.segments else None
            if last is not None and last.phase == ph and i == 0 and t[s] - last.t1 < 1.0:
                last.t1 = float(t[e])
            else:
                self.segments.append(Segment(ph, float(t[s]), float(t[e])))
        t_min = self.column("t_s")[0] if self._n else 0.0
        while len(self.segments) > 1 and self.segments[0].t1 < t_min:
            self.segments.pop(0)

    def column(self, name: str) -> np.ndarray:
        """The newest `capacity` samples (a view)."""
        return self._data[name][max(0, self._n - self.capacity) : self._n]

    @property
    def t_last(self) -> float:
        return float(self._data["t_s"][self._n - 1]) if self._n else 0.0


def _brush(phase: int, alpha: int = 45) -> QtGui.QBrush:
    r, g, b = PHASE_COLORS.get(phase, (200, 200, 200))
    return pg.mkBrush(r, g, b, alpha)


class PhaseBands(pg.GraphicsObject):
    """The phase shading of one plot: a band per segment over the view's full height, all drawn by this one item
    (a region item per segment and plot costs each redraw its own bounds and edge lines)."""

    def __init__(self) -> None:
        super().__init__()
        self.segments: list[Segment] = []
        self._brushes: dict[int, QtGui.QBrush] = {}
        self._rect = QtCore.QRectF()
        self.setZValue(-10)

    def set_segments(self, segments: list[Segment]) -> None:
        self.segments = [Segment(s.phase, s.t0, s.t1) for s in segments]
        self._fit()

    def viewRangeChanged(self) -> None:  # pyqtgraph calls it when the view's range changes
        self._fit()

    def _fit(self) -> None:
        vb = self.getViewBox()
        rect = QtCore.QRectF()
        if self.segments and vb is not None:
            (_, _), (y0, y1) = vb.viewRange()
            t0 = min(s.t0 for s in self.segments)
            t1 = max(s.t1 for s in self.segments)
            rect = QtCore.QRectF(t0, y0, t1 - t0, y1 - y0)
        self.prepareGeometryChange()
        self._rect = rect
        self.update()

    def boundingRect(self) -> QtCore.QRectF:
        return self._rect

    def paint(self, painter: QtGui.QPainter, *args: object) -> None:
        painter.setPen(QtCore.Qt.PenStyle.NoPen)
        top, height = self._rect.top(), self._rect.height()
        for seg in self.segments:
            brush = self._brushes.get(seg.phase)
            if brush is None:
                brush = self._brushes[seg.phase] = _brush(seg.phase)
            painter.setBrush(brush)
            painter.drawRect(QtCore.QRectF(seg.t0, top, seg.t1 - seg.t0, height))


def phase_legend_html() -> str:
    """A one-line legend: a coloured square and the name of each phase."""
    parts = []
    for ph, (r, g, b) in PHASE_COLORS.items():
        parts.append(f'<span style="color: rgb({r},{g},{b}); font-size: 14pt;">&#9632;</span>&nbsp;'
                     f"{phase_label(ph)}")
    return "&nbsp;&nbsp;&nbsp;".join(parts)


class TimePlots(pg.GraphicsLayoutWidget):
    """Force, vacuum and position against time, one above the other, x linked, phases shaded."""

    TRACES = (("force_n", "force", "N", (200, 30, 30)),
              ("pressure_kpa", "vacuum", "kPa", (30, 90, 200)),
              ("position_mm", "position", "mm", (40, 40, 40)))

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.plots: list[pg.PlotItem] = []
        self.curves: list[pg.PlotDataItem] = []
        for row, (_, label, unit, color) in enumerate(self.TRACES):
            p = self.addPlot(row=row, col=0)
            p.setLabel("left", f"{label} ({unit})")
            p.getAxis("left").setWidth(64)
            p.showGrid(x=True, y=True, alpha=0.25)
            p.setMenuEnabled(False)
            p.setClipToView(True)
            p.setDownsampling(auto=True, mode="peak")
            p.enableAutoRange(axis="y", enable=True)
            p.setAutoVisible(y=True)
            curve = p.plot(pen=pg.mkPen(color=color, width=1), skipFiniteCheck=True)
            curve.setDownsampling(auto=True, method="peak")
            curve.setClipToView(True)
            if row:
                p.setXLink(self.plots[0])
            if row < len(self.TRACES) - 1:
                p.getAxis("bottom").setStyle(showValues=False)
            self.plots.append(p)
            self.curves.append(curve)
        self.plots[-1].setLabel("bottom", "time (s)")
        self.plots[-1].invertY(True)  # position = travel down from home: down is down
        self._bands: list[PhaseBands] = []
        for p in self.plots:
            bands = PhaseBands()
            p.addItem(bands, ignoreBounds=True)
            self._bands.append(bands)

    def set_traces(self, columns: dict[str, np.ndarray], segments: list[Segment],
                   x_range: tuple[float, float] | None = None) -> None:
        t = columns["t_s"]
        for (key, *_), curve in zip(self.TRACES, self.curves, strict=True):
            curve.setData(t, columns[key])
        self._set_segments(segments)
        if x_range is not None:
            self.plots[0].setXRange(*x_range, padding=0)
        elif len(t):
            self.plots[0].setXRange(float(t[0]), float(t[-1]), padding=0.01)

    def _set_segments(self, segments: list[Segment]) -> None:
        for bands in self._bands:
            bands.set_segments(segments)

    @property
    def shaded_phases(self) -> list[int]:
        return [s.phase for s in self._bands[0].segments]


class LiveTimePlots(TimePlots):
    """TimePlots fed by a TraceBuffer, scrolling over the last `window_s` seconds."""

    def __init__(self, window_s: float = 60.0, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.window_s = window_s

    def redraw(self, buf: TraceBuffer) -> None:
        t_end = max(buf.t_last, self.window_s)
        t_start = t_end - self.window_s
        cols = {k: buf.column(k) for k in ("t_s", "force_n", "pressure_kpa", "position_mm")}
        segs = [s for s in buf.segments if s.t1 >= t_start]
        self.set_traces(cols, segs, (t_start, t_end))


class CycleForcePlot(pg.PlotWidget):
    """One cycle's force against lift displacement (phase 6), with its peak marked."""

    def __init__(self, title: str = "Current cycle: force vs lift", parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setTitle(title, size="10pt")
        self.setLabel("bottom", "lift displacement (mm)")
        self.setLabel("left", "force (N)")
        self.showGrid(x=True, y=True, alpha=0.25)
        self.setMenuEnabled(False)
        self.curve = self.plot(pen=pg.mkPen(color=(200, 30, 30), width=1.5), skipFiniteCheck=True)
        self.peak = pg.ScatterPlotItem(size=10, brush=pg.mkBrush(20, 20, 20), symbol="x")
        self.addItem(self.peak)
        self.peak_text = pg.TextItem(anchor=(0, 1), color=(20, 20, 20))
        self.addItem(self.peak_text)
        self._disp: list[np.ndarray] = []
        self._force: list[np.ndarray] = []
        self._start_mm: float | None = None
        self._last_phase = 0
        self._dirty = False

    def reset(self) -> None:
        self._disp, self._force, self._start_mm = [], [], None
        self._dirty = True

    def add_samples(self, position_mm: np.ndarray, force_n: np.ndarray, phase: np.ndarray) -> None:
        """Feeds live samples; a new cycle (the phase number falls, e.g. lift to home) starts a new curve."""
        if len(phase) == 0:
            return
        starts = np.flatnonzero(phase < np.concatenate(([self._last_phase], phase[:-1])))  # phases only rise
        if len(starts):
            self.reset()
            s = int(starts[-1])
            position_mm, force_n, phase = position_mm[s:], force_n[s:], phase[s:]
        self._last_phase = int(phase[-1])
        lift = phase == LIFT
        if not lift.any():
            return
        if self._start_mm is None:
            self._start_mm = float(position_mm[lift][0])
        self._disp.append(self._start_mm - position_mm[lift])
        self._force.append(force_n[lift])
        self._dirty = True

    def set_cycle(self, position_mm: np.ndarray, force_n: np.ndarray, phase: np.ndarray) -> None:
        """Shows a whole recorded cycle."""
        self.reset()
        self._last_phase = 0
        self.add_samples(position_mm, force_n, phase)
        self.redraw()

    def data(self) -> tuple[np.ndarray, np.ndarray]:
        if not self._disp:
            return np.empty(0), np.empty(0)
        return np.concatenate(self._disp), np.concatenate(self._force)

    def redraw(self) -> None:
        if not self._dirty:
            return
        self._dirty = False
        x, y = self.data()
        if len(self._disp) > 1:
            self._disp, self._force = [x], [y]
        self.curve.setData(x, y)
        if len(y):
            i = int(np.argmax(y))
            self.peak.setData([x[i]], [y[i]])
            self.peak_text.setText(f"max {y[i]:.2f} N")
            self.peak_text.setPos(float(x[i]), float(y[i]))
        else:
            self.peak.setData([], [])
            self.peak_text.setText("")


@dataclass
class HoldingEntry:
    """One setpoint's holding forces (peak force of each complete repeat)."""

    setpoint_kpa: float
    peaks_n: list[float] = field(default_factory=list)

    @property
    def median_n(self) -> float:
        return float(np.median(self.peaks_n)) if self.peaks_n else float("nan")

    @property
    def std_n(self) -> float:
        return float(np.std(self.peaks_n, ddof=1)) if len(self.peaks_n) > 1 else 0.0


class HoldingForceChart(pg.PlotWidget):
    """Holding force per setpoint as repeats finish: median bar, ±1 std whiskers, repeats as points."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setTitle("Holding force per setpoint (median, ±1 SD, repeats)", size="10pt")
        self.setLabel("bottom", "vacuum setpoint (kPa)")
        self.setLabel("left", "holding force (N)")
        self.showGrid(y=True, alpha=0.25)
        self.setMenuEnabled(False)
        self.bars = pg.BarGraphItem(x=[], height=[], width=1.0, brush=pg.mkBrush(90, 140, 200, 150),
                                    pen=pg.mkPen(40, 80, 140))
        self.whiskers = pg.ErrorBarItem(pen=pg.mkPen(20, 20, 20, width=1.5))
        self.points = pg.ScatterPlotItem(size=7, brush=pg.mkBrush(20, 20, 20, 200), pen=None)
        for item in (self.bars, self.whiskers, self.points):
            self.addItem(item)
        self._entries: dict[float, HoldingEntry] = {}
        self._setpoints: list[float] = []

    def set_setpoints(self, setpoints_kpa: list[float]) -> None:
        """Clears the chart and fixes the x axis to the campaign's setpoints."""
        self._setpoints = sorted(float(s) for s in setpoints_kpa)
        self._entries = {}
        ticks = [(s, f"{s:g}") for s in self._setpoints]
        self.getAxis("bottom").setTicks([ticks])
        self._redraw()

    def add_repeat(self, setpoint_kpa: float, peak_force_n: float) -> None:
        if not np.isfinite(peak_force_n):
            return
        sp = float(setpoint_kpa)
        if sp not in self._setpoints:
            self._setpoints = sorted([*self._setpoints, sp])
            self.getAxis("bottom").setTicks([[(s, f"{s:g}") for s in self._setpoints]])
        self._entries.setdefault(sp, HoldingEntry(sp)).peaks_n.append(float(peak_force_n))
        self._redraw()

    def entries(self) -> list[HoldingEntry]:
        return [self._entries[s] for s in sorted(self._entries)]

    def _width(self) -> float:
        if len(self._setpoints) > 1:
            return 0.6 * float(np.min(np.diff(self._setpoints)))
        return 6.0

    def _redraw(self) -> None:
        w = self._width()
        es = self.entries()
        x = np.array([e.setpoint_kpa for e in es], dtype=float)
        med = np.array([e.median_n for e in es], dtype=float)
        sd = np.array([e.std_n for e in es], dtype=float)
        self.bars.setOpts(x=x, height=med, width=w)
        self.whiskers.setData(x=x, y=med, top=sd, bottom=sd, beam=w / 3)
        px: list[float] = []
        py: list[float] = []
        for e in es:
            n = len(e.peaks_n)
            offsets = np.linspace(-w / 4, w / 4, n) if n > 1 else np.zeros(1)
            px.extend(e.setpoint_kpa + offsets)
            py.extend(e.peaks_n)
        self.points.setData(px, py)
        if self._setpoints:
            lo, hi = self._setpoints[0] - w, self._setpoints[-1] + w
            self.setXRange(lo, hi, padding=0.02)
        top = max([*py, *(med + sd)], default=1.0)
        self.setYRange(0, max(top * 1.1, 0.1), padding=0)


class PhaseLegend(QtWidgets.QLabel):
    """The phase colours, in one line."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(phase_legend_html(), parent)
        self.setTextFormat(QtCore.Qt.TextFormat.RichText)
        self.setAlignment(QtCore.Qt.AlignmentFlag.AlignCenter)
