"""The live view: a pyqtgraph/PySide6 window that operates the rig through run_campaign and browses recordings."""
