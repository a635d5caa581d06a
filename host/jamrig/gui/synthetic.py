"""Device-like raw sample rows from the vectorised rig generator, for the benchmark and the GUI tests."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from jamrig.campaign.collector import Calib
from jamrig.protocol import messages as m
from jamrig.sim import RigParams
from jamrig.sim.synth import synthesize_campaign

CALIB = Calib(steps_per_mm=400, load_counts_per_n=20000)
_PHASE_FLAGS = {
    1: m.Flag.VENT_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.MOVING,
    2: m.Flag.VENT_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.HOMED,
    3: m.Flag.PUMP_ON | m.Flag.VALVE_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.HOMED | m.Flag.TARED,
    4: m.Flag.VENT_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.MOVING | m.Flag.HOMED | m.Flag.TARED,
    5: m.Flag.PUMP_ON | m.Flag.VALVE_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.HOMED | m.Flag.TARED,
    6: m.Flag.PUMP_ON | m.Flag.VALVE_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.MOVING | m.Flag.HOMED | m.Flag.TARED,
}


@dataclass
class SyntheticRun:
    """Rows (counter, t_us, steps, Pa, counts, phase, flags) of consecutive cycles, and each cycle's identity."""

    rows: np.ndarray
    cycles: list[tuple[float, int, float]]  # (setpoint kPa, repeat, peak force N of phase 6)
    cycle_starts: list[int]  # row index where each cycle begins


def synthetic_rows(setpoints_kpa: Sequence[float] = (20.0, 40.0), repeats: int = 2, sample_rate_hz: float = 500.0,
                   seed: int = 0, gap_s: float = 0.2) -> SyntheticRun:
    """Cycles as the collector hands them to Session.on_rows: device clock running on between cycles."""
    sc = synthesize_campaign(RigParams(), setpoints_kpa, repeats, seed=seed, sample_rate_hz=sample_rate_hz)
    assert sc.traces is not None
    tr = sc.traces
    parts, cycles, starts = [], [], []
    t_offset_us = 1_000_000
    n = 0
    for (sp, rep), g in tr.groupby(["setpoint_kpa", "repeat"], sort=False):
        t_us = t_offset_us + np.round(g["t_s"].to_numpy() * 1e6).astype(np.int64)
        phase = g["phase"].to_numpy().astype(np.int64)
        flags = np.array([int(_PHASE_FLAGS.get(int(p), 0)) for p in range(7)], dtype=np.int64)[phase]
        rows = np.column_stack([
            np.arange(n, n + len(g), dtype=np.int64), t_us & 0xFFFFFFFF,
            np.round(g["position_mm"].to_numpy() * CALIB.steps_per_mm).astype(np.int64),
            np.round(g["pressure_kpa"].to_numpy() * 1000).astype(np.int64),
            np.round(g["force_n"].to_numpy() * CALIB.load_counts_per_n).astype(np.int64),
            phase, flags,
        ])
        starts.append(n)
        parts.append(rows)
        lift = phase == 6
        cycles.append((float(sp), int(rep), float(g["force_n"].to_numpy()[lift].max())))
        n += len(g)
        t_offset_us = int(t_us[-1]) + round(gap_s * 1e6)
    return SyntheticRun(np.concatenate(parts), cycles, starts)
