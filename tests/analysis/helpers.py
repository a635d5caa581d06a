"""Simple numpy test-data builders for the analysis tests (cycle traces, CSVs, HDF5 recordings)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd

TRACE_HEADER = "setpoint_kpa,repeat,t_s,position_mm,pressure_kpa,force_n,phase"


def simple_cycle(
    setpoint_kpa: float,
    repeat: int,
    peak_n: float,
    rng: np.random.Generator,
    noise_n: float = 0.01,
    rate_hz: float = 80.0,
    release_mm: float = 2.0,
    lift_speed_mm_s: float = 1.0,
) -> pd.DataFrame:
    """One six-phase cycle: flat tared pre-contact, linear rise during the lift, sudden release."""
    durations_s = {1: 0.5, 2: 0.5, 3: 1.0, 4: 1.0, 5: 1.0, 6: 2.0 * release_mm / lift_speed_mm_s}
    phases = np.concatenate([np.full(int(d * rate_hz), p, dtype=np.uint8) for p, d in durations_s.items()])
    n = phases.size
    t = np.arange(n) / rate_hz
    lift = phases == 6
    t6 = t[lift][0]
    pos = np.where(phases >= 4, 30.0, 0.0)
    pos[lift] = 30.0 - lift_speed_mm_s * (t[lift] - t6)
    disp = 30.0 - pos
    force = np.zeros(n)
    holding = lift & (disp <= release_mm)
    force[holding] = peak_n * disp[holding] / release_mm
    force += rng.normal(0.0, noise_n, n)
    pressure = np.where((phases == 5) | lift, setpoint_kpa, 0.0)
    return pd.DataFrame(
        {
            "setpoint_kpa": setpoint_kpa,
            "repeat": repeat,
            "t_s": t,
            "position_mm": pos,
            "pressure_kpa": pressure,
            "force_n": force,
            "phase": phases,
        }
    )


def campaign_traces(
    setpoints_kpa: list[float], repeats: int, peaks_n: dict[tuple[float, int], float], seed: int = 0
) -> pd.DataFrame:
    """Long traces for a campaign with given true peaks."""
    rng = np.random.default_rng(seed)
    parts = [simple_cycle(sp, r, peaks_n[(sp, r)], rng) for sp in setpoints_kpa for r in range(1, repeats + 1)]
    return pd.concat(parts, ignore_index=True)


def write_hdf5(path: Path, traces: pd.DataFrame, statuses: dict[tuple[float, int], str] | None = None) -> Path:
    """Write traces as a jamrig-recording/1 file (RECORDING.md layout, the datasets analysis reads)."""
    with h5py.File(path, "w") as h5:
        h5.attrs["schema"] = "jamrig-recording/1"
        h5.attrs["ended"] = "complete"
        h5.attrs["backend"] = "synthetic"
        cyc = h5.create_group("cycles")
        for i, ((sp, rep), g) in enumerate(traces.groupby(["setpoint_kpa", "repeat"], sort=False), start=1):
            grp = cyc.create_group(f"{i:04d}")
            grp.attrs["index"] = i
            grp.attrs["setpoint_kpa"] = float(sp)
            grp.attrs["repeat"] = int(rep)
            grp.attrs["status"] = (statuses or {}).get((float(sp), int(rep)), "complete")
            for col, unit in (("t_s", "s"), ("position_mm", "mm"), ("pressure_kpa", "kPa"), ("force_n", "N")):
                ds = grp.create_dataset(col, data=g[col].to_numpy(dtype=np.float64))
                ds.attrs["unit"] = unit
            grp.create_dataset("phase", data=g["phase"].to_numpy(dtype=np.uint8)).attrs["unit"] = "1"
    return path
