"""Frame-rate figure: how often the live view redraws while samples stream in at a device maximum.

Usage: python -m jamrig.gui.bench SECONDS [RATE_HZ]   (default 520 Hz, the 115200-baud firmware's)
"""

from __future__ import annotations

import itertools
import json
import os
import sys
import threading
import time

from jamrig.gui.synthetic import CALIB, synthetic_rows

DEFAULT_RATE_HZ = 520
FRAME_SAMPLES = 6  # SAMPLES frames carry up to 6 samples (INFO.samples_per_frame)


def _app() -> object:
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6 import QtWidgets

    return QtWidgets.QApplication.instance() or QtWidgets.QApplication(["jamrig-bench"])


def measure_redraw_rate(seconds: float, rate_hz: int = DEFAULT_RATE_HZ) -> dict:
    """Streams device-like rows at rate_hz into the window's live path for `seconds`; counts redraws.

    The rows enter where Session.on_rows delivers them (the worker's row hand-over, fed from a
    thread in SAMPLES-frame sized chunks at the wall-clock rate), so the figure covers the whole UI
    side: hand-over, unit conversion, ring buffer, phase shading, three scrolling traces over a
    60 s window (rate x 60 points each), the force-lift curve and the status line.
    """
    app = _app()
    from PySide6 import QtCore, QtGui

    from jamrig.gui.window import MainWindow

    win = MainWindow(realtime=True)
    win.resize(1500, 950)
    win.show()
    win.calib = CALIB
    win.set_sample_rate(rate_hz)
    cycles_needed = max(2, int((seconds + 60) // 55) + 1)
    run = synthetic_rows((20.0, 40.0), repeats=(cycles_needed + 1) // 2, sample_rate_hz=rate_hz, seed=1)
    rows = [tuple(int(v) for v in r) for r in run.rows.tolist()]
    win.chart.set_setpoints([20.0, 40.0])
    prefill = int(win.live.window_s * rate_hz)  # a full window: every redraw draws window x rate points a trace
    win.feed_rows(rows[:prefill])
    win._frame()
    rows = rows[prefill:]
    stop = threading.Event()
    fed = [0]

    def feed() -> None:
        t0 = time.perf_counter()
        while not stop.is_set() and fed[0] < len(rows):
            due = min(len(rows), int((time.perf_counter() - t0) * rate_hz))
            while fed[0] + FRAME_SAMPLES <= due:
                win.worker._on_rows(rows[fed[0] : fed[0] + FRAME_SAMPLES])
                fed[0] += FRAME_SAMPLES
            time.sleep(FRAME_SAMPLES / rate_hz / 2)

    ticks: list[float] = []
    tick_timer = QtCore.QTimer()
    tick_timer.timeout.connect(lambda: ticks.append(time.perf_counter()))
    tick_timer.start(5)
    feeder = threading.Thread(target=feed, name="jamrig-bench-feed", daemon=True)
    frames0, frame_s0 = win.frames, win.frame_s
    start = time.perf_counter()
    feeder.start()
    loop = QtCore.QEventLoop()
    end_timer = QtCore.QTimer()
    end_timer.setSingleShot(True)
    end_timer.setTimerType(QtCore.Qt.TimerType.PreciseTimer)
    end_timer.timeout.connect(loop.quit)
    end_timer.start(round(seconds * 1000))
    loop.exec()
    elapsed = time.perf_counter() - start
    stop.set()
    feeder.join()
    tick_timer.stop()
    frames = win.frames - frames0
    gaps = [b - a for a, b in itertools.pairwise(ticks)]
    result = {
        "seconds": round(elapsed, 3),
        "sample_rate_hz": rate_hz,
        "samples_streamed": fed[0],
        "samples_buffered": len(win.buffer),
        "redraws": frames,
        "redraw_hz": round(frames / elapsed, 2),
        "target_hz": round(1000 / win.pump.timer.interval(), 2),
        "mean_redraw_ms": round(1000 * (win.frame_s - frame_s0) / frames, 2) if frames else float("nan"),
        "max_event_loop_gap_ms": round(1000 * max(gaps), 1) if gaps else float("nan"),
        "window_s": win.live.window_s,
        "platform": QtGui.QGuiApplication.platformName(),
    }
    win.close()
    win.deleteLater()
    app.processEvents()  # type: ignore[attr-defined]
    return result


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    seconds = float(args[0]) if args else 5.0
    rate_hz = int(args[1]) if len(args) > 1 else DEFAULT_RATE_HZ
    print(json.dumps(measure_redraw_rate(seconds, rate_hz), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
