"""Recordings: crash-safe HDF5 files of campaigns (layout in RECORDING.md)."""

from jamrig.recording.model import CycleData, RunMeta
from jamrig.recording.reader import Recording, RecordingError, read_recording
from jamrig.recording.writer import RecordingWriter

__all__ = ["CycleData", "Recording", "RecordingError", "RecordingWriter", "RunMeta", "read_recording"]
