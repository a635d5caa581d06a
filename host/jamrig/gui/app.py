"""`jamrig gui [CAMPAIGN.toml] [--backend sim|serial] [--port PORT] [--out FILE.h5]`: opens the live view."""

from __future__ import annotations

import argparse
import sys

from jamrig.backends import BACKENDS


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="jamrig gui", description="Operate the rig and watch the campaign live.")
    p.add_argument("campaign", nargs="?", help="campaign TOML to load and validate")
    p.add_argument("--backend", choices=BACKENDS, default="sim", help="device backend (default: sim)")
    p.add_argument("--port", help="serial port for --backend serial (see `jamrig ports`)")
    p.add_argument("--out", help="recording file to write (default: NAME-DATE-TIME.h5 here)")
    p.add_argument("--recording", help="a finished recording to open in the Recordings tab")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Opens the window; returns the Qt event loop's exit status (2 for bad arguments)."""
    try:
        a = parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    from PySide6 import QtWidgets

    from jamrig.gui.window import MainWindow

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([sys.argv[0] if sys.argv else "jamrig"])
    win = MainWindow(realtime=True)
    win.connection.set_backend(a.backend)
    if a.port:
        win.connection.set_ports([], keep=a.port)
    if a.out:
        win.set_out(a.out)
    if a.campaign:
        win.load_campaign_file(a.campaign)
    if a.recording:
        win.open_recording(a.recording)
    win.resize(1500, 950)
    win.show()
    return int(app.exec())


if __name__ == "__main__":
    sys.exit(main())
