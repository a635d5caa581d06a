"""Recording cost: bytes the writer puts on disk per finished cycle, over a 72-cycle campaign at 4530 Hz.

Each cycle is the raw rows a lift at the firmware's 1 Mbaud maximum rate sends (noise on the load cell and the
vacuum ADC as the rig has it), converted and written exactly as a run writes it: journalled while it runs,
then added to the file. "Bytes of the cycle" is what the cycle adds to the file.
"""

from __future__ import annotations

import json
import statistics
import tempfile
from pathlib import Path

import numpy as np

from jamrig.bench.figure import Figure, at_most
from jamrig.recording import CycleData, RecordingWriter, RunMeta
from jamrig.samples import RAW_DTYPE, Calib, to_physical

RATE_HZ = 4530
CYCLE_S = 40.0
CYCLES = 72
TARGET_RATIO = 2.0


def raw_cycle(seed: int) -> np.ndarray:
    """One cycle's raw rows: six phases, a carriage moving at 5 then 1 mm/s, a noisy load cell and gauge."""
    rng = np.random.default_rng(seed)
    n = int(RATE_HZ * CYCLE_S)
    t_us = (np.arange(n) * (1e6 / RATE_HZ)).astype(np.uint64) & 0xFFFFFFFF
    phase = np.minimum(6, 1 + (np.arange(n) * 6) // n).astype(np.uint8)
    speed_steps_s = np.where(phase == 4, 2000.0, np.where(phase == 6, -400.0, 0.0))
    position = np.cumsum(speed_steps_s / RATE_HZ).astype(np.int32)
    vacuum = np.where(phase >= 5, 40000, np.where(phase == 3, 20000, 0)) + rng.normal(0, 80, n)
    force_counts = np.where(phase == 6, np.linspace(0, 200000, n), 0) + rng.normal(0, 80, n)
    rows = np.zeros(n, dtype=RAW_DTYPE)
    rows["sample_counter"] = np.arange(n)
    rows["t_us"] = t_us
    rows["position_steps"] = position
    rows["vacuum_pa"] = (np.round(vacuum / 127) * 127).astype(np.int32)  # the 10-bit ADC's steps
    rows["load_counts"] = force_counts.astype(np.int32)
    rows["phase"] = phase
    rows["flags"] = np.where(speed_steps_s != 0, 8, 0).astype(np.uint8)
    return rows


def campaign_costs(path: Path, cycles: int = CYCLES) -> list[dict[str, int]]:
    meta = RunMeta(created="bench", host_version="bench", firmware_version="0.1.0", protocol_schema_hash="0x0",
                   device_kind="firmware", backend="serial", campaign_toml="", campaign_name="bench",
                   order_seed=-1, calibration="{}", plan=json.dumps([]))
    w = RecordingWriter(path)
    w.create(meta)
    calib = Calib(steps_per_mm=400.0, load_counts_per_n=20000.0)
    out = []
    for i in range(1, cycles + 1):
        rows = raw_cycle(i)
        before_file, before_journal, size = w.written.file, w.written.journal, path.stat().st_size
        w.begin_journal(i, 40.0, 1, "bench")
        for k in range(0, len(rows), 6 * 50):  # as a run journals it: a few frames at a time
            w.journal_samples(rows[k : k + 300].tolist())
        traces = to_physical(rows.tolist(), int(rows["t_us"][0]), calib)
        w.add_cycle(CycleData(plan_index=i, setpoint_kpa=40.0, repeat=1, status="complete", started="bench",
                              traces=traces))
        out.append({"file": w.written.file - before_file, "journal": w.written.journal - before_journal,
                    "grew": path.stat().st_size - size, "size": path.stat().st_size})
    return out


def figures() -> list[Figure]:
    with tempfile.TemporaryDirectory() as tmp:
        costs = campaign_costs(Path(tmp) / "bench.h5")
    ratio = [c["file"] / c["grew"] for c in costs]
    with_journal = [(c["file"] + c["journal"]) / c["grew"] for c in costs]
    copy_ratio = [c["size"] / c["grew"] for c in costs]  # a copy of the whole file per cycle
    first, last = statistics.median(ratio[:10]), statistics.median(ratio[-10:])
    note = (f"{CYCLES} cycles of {CYCLE_S:g} s at {RATE_HZ} Hz; a cycle adds "
            f"{statistics.median(c['grew'] for c in costs) / 1e6:.2f} MB; file {costs[-1]['size'] / 1e6:.0f} MB")
    return [
        Figure("recording: bytes written / bytes of the cycle (median)", statistics.median(ratio), "ratio",
               "copying the whole file at the last cycle", copy_ratio[-1], f"<= {TARGET_RATIO:g}",
               met=at_most(statistics.median(ratio), TARGET_RATIO), note=note),
        Figure("recording: bytes written / bytes of the cycle (worst cycle)", max(ratio), "ratio",
               f"target {TARGET_RATIO:g}", TARGET_RATIO, f"<= {TARGET_RATIO:g}",
               met=at_most(max(ratio), TARGET_RATIO), note="appended data + changed metadata pages + undo log"),
        Figure("recording: last 10 cycles / first 10 (flatness)", last / first, "ratio", "flat", 1.0, "<= 1.1",
               met=at_most(last / first, 1.1), note="medians of bytes written / bytes of the cycle"),
        Figure("recording: with the running cycle's journal (median)", statistics.median(with_journal), "ratio",
               f"target {TARGET_RATIO:g} (file only)", TARGET_RATIO, "",
               note="the journal keeps the cycle in progress for kill -9 and is deleted once it is in the file"),
    ]
