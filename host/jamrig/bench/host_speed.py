"""Host figures: frames decoded per second, CPU at the maximum link rate, HDF5 samples written per second."""

from __future__ import annotations

import os
import tempfile
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path

import numpy as np

from jamrig.bench.figure import Figure, at_least, at_most, median_time_s
from jamrig.link import Link
from jamrig.protocol import messages as m
from jamrig.protocol.frame import FrameReassembler, encode_frame
from jamrig.recording import CycleData, RecordingWriter, RunMeta
from jamrig.recording.model import TRACE_COLUMNS

MAX_BAUD = 1_000_000


def samples_stream(n_frames: int) -> bytes:
    frames = []
    for i in range(n_frames):
        samples = tuple(m.Sample(t_us=i * 6 + k, position_steps=i, vacuum_pa=40000 + k, load_counts=i * 3 - k,
                                 phase=6, flags=3) for k in range(6))
        frames.append(encode_frame(m.Samples(first_counter=i * 6, dropped_total=0, samples=samples), i & 0xFF))
    return b"".join(frames)


# The most samples any build can send: a 1 Mbaud line full of 6-sample frames (123 bytes each; the
# firmware's INFO maximum at 1 Mbaud, 4530 Hz, is 93 % of it).
MAX_SAMPLE_RATE_HZ = round(MAX_BAUD / 10 / len(samples_stream(1)) * 6)


def line_frame_rate(baud: int, frame_bytes: int) -> float:
    return baud / 10 / frame_bytes


def decode_figures() -> list[Figure]:
    n = 20_000
    stream = samples_stream(n)
    frame_bytes = len(stream) // n
    chunks = [stream[i : i + 4096] for i in range(0, len(stream), 4096)]

    def decode() -> None:
        r = FrameReassembler()
        count = 0
        for c in chunks:
            for _ in r.feed(c):
                count += 1
        assert count == n

    t = median_time_s(decode, repeats=5)
    rate = n / t
    limit = line_frame_rate(MAX_BAUD, frame_bytes)
    return [Figure("host frames decoded per second (SAMPLES, 6 per frame)", rate, "frame/s",
                   f"the line's frame rate at {MAX_BAUD} baud", limit, ">= 100 x", met=at_least(rate, 100 * limit),
                   note=f"line carries {limit:.0f} frames/s of {frame_bytes} B; per frame the reader thread's work: "
                        "COBS, CRC, header and length checks (the samples are unpacked by whoever reads them first)")]


def cpu_figure(seconds: float = 5.0) -> Figure:
    """Feeds a pty at the full 1 Mbaud byte rate into a Link and measures the CPU time of its reader thread (the
    thread's own clock: the feeder thread in the same process, and the pty's kernel work it causes, are not the
    host's cost on a real serial port)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    stream = samples_stream(1500)
    link = Link(os.ttyname(slave), baudrate=MAX_BAUD, on_receive=lambda item: None)
    bytes_per_s = MAX_BAUD / 10
    stop = threading.Event()
    feeder = threading.Thread(target=_pace, args=(lambda c: os.write(master, c), stream, bytes_per_s, stop.is_set),
                              daemon=True)
    time.sleep(0.2)
    feeder.start()
    time.sleep(0.2)  # past the first frames
    reader_clock = time.pthread_getcpuclockid(link.reader_thread_id)
    frames0, t0, cpu0 = link.stats.frames_ok, time.monotonic(), time.clock_gettime(reader_clock)
    time.sleep(seconds)
    cpu1, wall = time.clock_gettime(reader_clock), time.monotonic() - t0
    frames = link.stats.frames_ok - frames0
    stop.set()
    feeder.join()
    link.close()
    os.close(master)
    frac = (cpu1 - cpu0) / wall
    return Figure("host CPU at the maximum link rate (1 Mbaud, reader thread)", frac, "core",
                  "10 % of one core", 0.10, "<= 0.10", met=at_most(frac, 0.10),
                  note=f"{frames / wall:.0f} frames/s received; the reader thread's own CPU clock")


def _pace(write: Callable[[bytes], object], stream: bytes, bytes_per_s: float, done: Callable[[], bool]) -> None:
    """Writes the stream over and over at bytes_per_s until done()."""
    t0 = time.monotonic()
    sent = 0
    while not done():
        due = int((time.monotonic() - t0) * bytes_per_s)
        if due > sent:
            off = sent % len(stream)
            chunk = stream[off : off + min(due - sent, 4096)]
            write(chunk)
            sent += len(chunk)
        else:
            time.sleep(0.001)


def hdf5_figure() -> Figure:
    n = 200_000
    traces = {c: np.arange(n) for c in TRACE_COLUMNS}
    with tempfile.TemporaryDirectory() as tmp:
        def write() -> None:
            p = Path(tmp) / "b.h5"
            p.unlink(missing_ok=True)
            w = RecordingWriter(p)
            w.create(RunMeta("t", "0", "0", "0", "sim", "sim", "", "b", -1, "{}", "[]"))
            w.add_cycle(CycleData(1, 10.0, 1, "complete", "t", traces=traces))

        t = median_time_s(write, repeats=5)
    rate = n / t
    return Figure("samples written to HDF5 per second", rate, "sample/s",
                  f"a 1 Mbaud line full of samples ({MAX_SAMPLE_RATE_HZ} Hz)", MAX_SAMPLE_RATE_HZ, ">= 100 x",
                  met=at_least(rate, 100 * MAX_SAMPLE_RATE_HZ),
                  note="one cycle of 200k samples, atomic copy-and-replace")


def figures() -> list[Figure]:
    return [*decode_figures(), cpu_figure(), hdf5_figure()]
