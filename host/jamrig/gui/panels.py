"""Side panels: connection (backend, port, handshake, link), campaign (load/validate/run), status, fault banner."""

from __future__ import annotations

import math

from PySide6 import QtCore, QtWidgets

from jamrig.backends import BACKENDS
from jamrig.campaign.config import Campaign
from jamrig.campaign.runner import Progress
from jamrig.device import DeviceInfo
from jamrig.gui.labels import FaultMeaning, flags_text, phase_name
from jamrig.gui.worker import RigState

LINK_FIELDS = (("frames_ok", "frames ok"), ("crc_errors", "CRC errors"), ("framing_errors", "framing errors"),
               ("retransmits", "retransmits"), ("samples", "samples"), ("samples_lost", "samples lost"),
               ("events_lost", "events lost"))

BANNER_STYLES = {"fault": ("#b71c1c", "#ffffff"), "warning": ("#f9a825", "#000000"), "info": ("#2e7d32", "#ffffff")}


def _form(group: QtWidgets.QGroupBox) -> QtWidgets.QFormLayout:
    form = QtWidgets.QFormLayout(group)
    form.setContentsMargins(8, 6, 8, 6)
    form.setVerticalSpacing(3)
    form.setFieldGrowthPolicy(QtWidgets.QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
    return form


def _value_label(text: str = "—") -> QtWidgets.QLabel:
    lab = QtWidgets.QLabel(text)
    lab.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
    lab.setWordWrap(True)
    return lab


def format_duration(s: float) -> str:
    if not math.isfinite(s):
        return "—"
    s = max(0, round(s))
    h, rem = divmod(s, 3600)
    mi, sec = divmod(rem, 60)
    return f"{h}:{mi:02d}:{sec:02d}" if h else f"{mi}:{sec:02d}"


class ConnectionPanel(QtWidgets.QGroupBox):
    """Backend and port choice, a handshake check, the device's identity and the link counters."""

    check_requested = QtCore.Signal()
    refresh_ports_requested = QtCore.Signal()

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__("Connection", parent)
        form = _form(self)
        self.backend = QtWidgets.QComboBox()
        self.backend.addItems(list(BACKENDS))
        self.port = QtWidgets.QComboBox()
        self.port.setEditable(True)
        self.port.setMinimumContentsLength(12)
        self.refresh = QtWidgets.QPushButton("↻")
        self.refresh.setToolTip("Look for serial ports again")
        self.refresh.setFixedWidth(30)
        self.check = QtWidgets.QPushButton("Check")
        self.check.setToolTip("Handshake with the device (nothing moves)")
        row = QtWidgets.QHBoxLayout()
        row.addWidget(self.backend)
        row.addWidget(self.check)
        form.addRow("backend", row)
        prow = QtWidgets.QHBoxLayout()
        prow.addWidget(self.port, 1)
        prow.addWidget(self.refresh)
        form.addRow("port", prow)
        self.device = _value_label()
        self.link = _value_label()
        form.addRow("device", self.device)
        form.addRow("link", self.link)
        self.backend.currentTextChanged.connect(self._backend_changed)
        self.refresh.clicked.connect(self.refresh_ports_requested)
        self.check.clicked.connect(self.check_requested)
        self._backend_changed(self.backend.currentText())

    def _backend_changed(self, name: str) -> None:
        self.port.setEnabled(name in ("serial", "replay"))  # a serial port, or the recording to play back
        self.refresh.setEnabled(name == "serial")

    @property
    def backend_name(self) -> str:
        return self.backend.currentText()

    @property
    def port_name(self) -> str | None:
        text = self.port.currentText().strip()
        return text.split(" ", 1)[0] if text else None

    def set_backend(self, name: str) -> None:
        self.backend.setCurrentText(name)

    def set_ports(self, ports: list[tuple[str, str]], keep: str | None = None) -> None:
        current = keep or self.port_name
        self.port.clear()
        for device, description in ports:
            self.port.addItem(f"{device}  {description}" if description else device)
        if current:
            matches = [i for i in range(self.port.count()) if self.port.itemText(i).split(" ", 1)[0] == current]
            if matches:
                self.port.setCurrentIndex(matches[0])
            else:
                self.port.setEditText(current)

    def set_info(self, info: DeviceInfo | None, extra: str = "") -> None:
        if info is None:
            self.device.setText(extra or "—")
            return
        text = (f"{info.device_kind}, firmware {info.firmware_version}<br>"
                f"protocol {info.protocol_version}, schema 0x{info.schema_hash:08X}<br>"
                f"max {info.max_vacuum_kpa:g} kPa, {info.max_sample_rate_hz} Hz, travel {info.travel_mm:g} mm")
        self.device.setText(text + (f"<br>{extra}" if extra else ""))

    def set_stats(self, stats: dict[str, float] | None) -> None:
        if not stats:
            self.link.setText("—")
            return
        parts = [f"{label} {int(stats.get(key, 0))}" for key, label in LINK_FIELDS]
        rtt = float(stats.get("rtt_s", 0.0))
        parts.append(f"RTT {rtt * 1000:.1f} ms")
        self.link.setText(" · ".join(parts))

    def set_busy(self, busy: bool) -> None:
        for w in (self.backend, self.check):
            w.setEnabled(not busy)
        serial = self.backend_name == "serial"
        self.port.setEnabled(serial and not busy)
        self.refresh.setEnabled(serial and not busy)


class CampaignPanel(QtWidgets.QGroupBox):
    """Campaign file, its validation (every error listed), the output file, and run controls."""

    load_requested = QtCore.Signal()
    validate_requested = QtCore.Signal()
    browse_out_requested = QtCore.Signal()
    start_requested = QtCore.Signal()
    pause_requested = QtCore.Signal()
    abort_requested = QtCore.Signal()
    resume_requested = QtCore.Signal()

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__("Campaign", parent)
        lay = QtWidgets.QVBoxLayout(self)
        lay.setContentsMargins(8, 6, 8, 6)
        lay.setSpacing(4)
        row = QtWidgets.QHBoxLayout()
        self.path = QtWidgets.QLineEdit()
        self.path.setPlaceholderText("campaign .toml")
        self.load = QtWidgets.QPushButton("Load…")
        self.validate = QtWidgets.QPushButton("Validate")
        row.addWidget(self.path, 1)
        row.addWidget(self.load)
        row.addWidget(self.validate)
        lay.addLayout(row)
        self.summary = _value_label("no campaign loaded")
        lay.addWidget(self.summary)
        self.errors = QtWidgets.QPlainTextEdit()
        self.errors.setReadOnly(True)
        self.errors.setStyleSheet("QPlainTextEdit { color: #a00000; background: #fff0f0; border: 1px solid #d99; }")
        self.errors.setMaximumHeight(110)
        self.errors.setVisible(False)
        lay.addWidget(self.errors)
        orow = QtWidgets.QHBoxLayout()
        orow.addWidget(QtWidgets.QLabel("record to"))
        self.out = QtWidgets.QLineEdit()
        self.out.setPlaceholderText("recording .h5")
        self.browse_out = QtWidgets.QPushButton("…")
        self.browse_out.setFixedWidth(30)
        orow.addWidget(self.out, 1)
        orow.addWidget(self.browse_out)
        lay.addLayout(orow)
        brow = QtWidgets.QHBoxLayout()
        self.start = QtWidgets.QPushButton("Start")
        self.pause = QtWidgets.QPushButton("Pause after cycle")
        self.abort = QtWidgets.QPushButton("ABORT")
        self.abort.setToolTip("Abort now: the rig goes to the safe state at once (motor stop, pump off, vent open)")
        self.abort.setStyleSheet("QPushButton { background: #c62828; color: white; font-weight: bold; }"
                                 "QPushButton:disabled { background: #e8b4b4; color: #fff; }")
        self.resume = QtWidgets.QPushButton("Resume")
        for b in (self.start, self.pause, self.abort, self.resume):
            brow.addWidget(b)
        lay.addLayout(brow)
        self.load.clicked.connect(self.load_requested)
        self.validate.clicked.connect(self.validate_requested)
        self.path.returnPressed.connect(self.validate_requested)
        self.browse_out.clicked.connect(self.browse_out_requested)
        self.start.clicked.connect(self.start_requested)
        self.pause.clicked.connect(self.pause_requested)
        self.abort.clicked.connect(self.abort_requested)
        self.resume.clicked.connect(self.resume_requested)
        self.set_running(False, can_start=False, can_resume=False)

    def show_campaign(self, c: Campaign) -> None:
        sp = ", ".join(f"{s:g}" for s in c.pressures.setpoints_kpa)
        self.summary.setText(f"<b>{c.name}</b>: {sp} kPa × {c.pressures.repeats} repeats = {c.n_cycles} cycles "
                             f"({c.pressures.order}), {c.acquisition.sample_rate_hz} Hz")
        self.summary.setStyleSheet("")
        self.errors.setVisible(False)
        self.errors.setPlainText("")

    def show_errors(self, source: str, errors: list[str]) -> None:
        n = len(errors)
        self.summary.setText(f"<b>invalid</b>: {source}: {n} error{'s' if n != 1 else ''}; nothing will move")
        self.summary.setStyleSheet("color: #a00000;")
        self.errors.setPlainText("\n".join(f"• {e}" for e in errors))
        self.errors.setVisible(True)

    def set_running(self, running: bool, *, can_start: bool, can_resume: bool) -> None:
        for w in (self.path, self.load, self.validate, self.out, self.browse_out):
            w.setEnabled(not running)
        self.start.setEnabled(not running and can_start)
        self.resume.setEnabled(not running and can_resume)
        self.pause.setEnabled(running)
        self.abort.setEnabled(running)


class StatusPanel(QtWidgets.QGroupBox):
    """Where the campaign is: setpoint, repeat, phase, cycles done, elapsed time, ETA, the rig's valves."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__("Status", parent)
        form = _form(self)
        self.state = _value_label("idle")
        self.state.setStyleSheet("font-weight: bold;")
        self.setpoint = _value_label()
        self.repeat = _value_label()
        self.phase = _value_label()
        self.cycles = _value_label()
        self.time = _value_label()
        self.rig = _value_label()
        for label, w in (("run", self.state), ("setpoint", self.setpoint), ("repeat", self.repeat),
                         ("phase", self.phase), ("cycles", self.cycles), ("time", self.time), ("rig", self.rig)):
            form.addRow(label, w)
        for w in (self.setpoint, self.repeat, self.phase):  # what the operator glances at: larger
            w.setStyleSheet("font-size: 13pt; font-weight: bold;")
        self.repeats = 0

    def set_state(self, text: str, color: str = "#000") -> None:
        self.state.setText(text)
        self.state.setStyleSheet(f"font-weight: bold; color: {color};")

    def set_progress(self, p: Progress) -> None:
        if math.isfinite(p.setpoint_kpa):
            self.setpoint.setText(f"{p.setpoint_kpa:g} kPa")
        if p.repeat:
            self.repeat.setText(f"{p.repeat} of {self.repeats}" if self.repeats else str(p.repeat))
        self.phase.setText(f"{p.phase} {phase_name(p.phase)}" if p.phase else "—")
        last = f", last peak {p.last_peak_force_n:.2f} N" if math.isfinite(p.last_peak_force_n) else ""
        self.cycles.setText(f"{p.done} of {p.total} done{last}")
        self.time.setText(f"elapsed {format_duration(p.elapsed_s)}, ETA {format_duration(p.eta_s)}")

    def set_flags(self, flags: int) -> None:
        self.rig.setText(flags_text(flags))

    def set_rig_state(self, r: RigState) -> None:
        self.rig.setText(f"{r.state}: {flags_text(r.flags)}, {r.vacuum_kpa:.1f} kPa")


class FaultBanner(QtWidgets.QFrame):
    """A full-width banner: the device fault, what it means, and a clear-fault button; or a notice."""

    clear_requested = QtCore.Signal()

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("faultBanner")
        lay = QtWidgets.QHBoxLayout(self)
        lay.setContentsMargins(10, 6, 10, 6)
        self.text = QtWidgets.QLabel()
        self.text.setWordWrap(True)
        self.text.setTextFormat(QtCore.Qt.TextFormat.RichText)
        self.clear = QtWidgets.QPushButton("Clear fault")
        self.dismiss = QtWidgets.QPushButton("Dismiss")
        lay.addWidget(self.text, 1)
        lay.addWidget(self.clear)
        lay.addWidget(self.dismiss)
        self.clear.clicked.connect(self.clear_requested)
        self.dismiss.clicked.connect(self.hide_banner)
        self.level = ""
        self.fault: FaultMeaning | None = None
        self.setVisible(False)

    def _style(self, level: str) -> None:
        bg, fg = BANNER_STYLES[level]
        self.setStyleSheet(f"#faultBanner {{ background: {bg}; border-radius: 4px; }}"
                           f"#faultBanner QLabel {{ color: {fg}; font-size: 11pt; }}")

    def show_fault(self, f: FaultMeaning, context: str = "") -> None:
        self.level, self.fault = "fault", f
        self._style("fault")
        detail = f" ({f.details})" if f.details else ""
        ctx = f"<br>{context}" if context else ""
        self.text.setText(f"<b>FAULT {f.name}</b>: {f.meaning}{detail}. The rig is in the safe state.{ctx}")
        self.clear.setVisible(True)
        self.clear.setEnabled(True)
        self.dismiss.setVisible(False)
        self.setVisible(True)

    def show_notice(self, text: str, level: str = "warning") -> None:
        self.level, self.fault = level, None
        self._style(level)
        self.text.setText(text)
        self.clear.setVisible(False)
        self.dismiss.setVisible(True)
        self.setVisible(True)

    def hide_banner(self) -> None:
        self.level, self.fault = "", None
        self.setVisible(False)
