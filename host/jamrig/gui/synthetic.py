"""Device-like raw sample rows from the vectorised rig generator, for the benchmark and the GUI tests."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.samples import COL, Calib, from_physical
from jamrig.sim import RigParams
from jamrig.sim.synth import synthesize_campaign

CALIB = Calib.of(contract.DEFAULT_CONFIG)
_PHASE_FLAGS = {
    m.Phase.HOME: m.Flag.VENT_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.MOVING,
    m.Phase.TARE: m.Flag.VENT_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.HOMED,
    m.Phase.CONDITION: m.Flag.PUMP_ON | m.Flag.VALVE_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.HOMED | m.Flag.TARED,
    m.Phase.APPROACH: m.Flag.VENT_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.MOVING | m.Flag.HOMED | m.Flag.TARED,
    m.Phase.JAM: m.Flag.PUMP_ON | m.Flag.VALVE_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.HOMED | m.Flag.TARED,
    m.Phase.LIFT: m.Flag.PUMP_ON | m.Flag.VALVE_OPEN | m.Flag.MOTOR_ENABLED | m.Flag.MOVING | m.Flag.HOMED
    | m.Flag.TARED,
}


@dataclass
class SyntheticRun:
    """Raw rows (jamrig.samples.RAW_COLUMNS) of consecutive cycles, and each cycle's identity."""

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
        phase = g["phase"].to_numpy().astype(np.int64)
        flags = np.array([int(_PHASE_FLAGS.get(int(p), 0)) for p in range(len(m.Phase))], dtype=np.int64)[phase]
        rows = from_physical(g["t_s"].to_numpy(), g["position_mm"].to_numpy(), g["pressure_kpa"].to_numpy(),
                             g["force_n"].to_numpy(), phase, flags, CALIB, first_counter=n, t0_us=t_offset_us)
        t_us = rows[:, COL["t_us"]]
        starts.append(n)
        parts.append(rows)
        lift = phase == m.Phase.LIFT
        cycles.append((float(sp), int(rep), float(g["force_n"].to_numpy()[lift].max())))
        n += len(g)
        t_offset_us = int(t_us[-1]) + round(gap_s * 1e6)
    return SyntheticRun(np.concatenate(parts), cycles, starts)
