"""The raw telemetry sample row (the schema's Sample with its running counter) and its one conversion to physical units.

A raw row is what a SAMPLES frame carries for one sample, in wire units, plus the sample's running counter:
RAW_COLUMNS, in that order, as int64. The collector, the journal, the live view and the synthetic generators all
hold rows in this form, and all turn them into physical units through `to_physical` (the schema's scales, the
device's calibration) or build them back through `from_physical`.
"""

from __future__ import annotations

import dataclasses
import operator
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from jamrig.protocol import messages as m

RAW_COLUMNS: tuple[str, ...] = ("sample_counter", *(f.name for f in dataclasses.fields(m.Sample)))
COL: dict[str, int] = {name: i for i, name in enumerate(RAW_COLUMNS)}
_NUMPY_OF_STRUCT = {"B": "u1", "H": "<u2", "I": "<u4", "b": "i1", "h": "<i2", "i": "<i4"}
# the journal's on-disk row: the counter as u32, then each Sample field at its wire width
_WIRE_CODES = m.Sample._S.format.lstrip("<")
RAW_DTYPE = np.dtype([("sample_counter", "<u4"), *(
    (name, _NUMPY_OF_STRUCT[code]) for name, code in zip(RAW_COLUMNS[1:], _WIRE_CODES, strict=True))])
US_WRAP = 1 << 32  # the device clock (u32 microseconds) wraps every 71.6 min
assert m.Sample.UNITS["vacuum_pa"][0] == "kPa" and m.Sample.UNITS["t_us"][0] == "s"  # the columns' units


@dataclass(frozen=True)
class Calib:
    """What turns the device's position and load into millimetres and newtons (its configuration)."""

    steps_per_mm: float
    load_counts_per_n: float

    @classmethod
    def of(cls, config: m.DeviceConfig) -> Calib:
        """The calibration a device configuration carries."""
        return cls(float(config.steps_per_mm), float(config.load_counts_per_n))


_SAMPLE_FIELDS = operator.attrgetter(*RAW_COLUMNS[1:])


def row_of(counter: int, sample: m.Sample) -> tuple[int, ...]:
    """One raw row: the running counter and the sample's fields in RAW_COLUMNS order."""
    return (counter, *_SAMPLE_FIELDS(sample))


def rows_of(msg: m.Samples) -> list[tuple[int, ...]]:
    """The raw rows of one SAMPLES frame (counters from first_counter, wrapping at 2^32)."""
    return [row_of((msg.first_counter + i) & 0xFFFFFFFF, s) for i, s in enumerate(msg.samples)]


def as_array(rows: Iterable | np.ndarray) -> np.ndarray:
    """Rows as an (n, len(RAW_COLUMNS)) int64 array (a structured journal array is accepted too)."""
    if isinstance(rows, np.ndarray) and rows.dtype.names:
        return np.column_stack([rows[c].astype(np.int64) for c in RAW_COLUMNS]).reshape(-1, len(RAW_COLUMNS))
    return np.asarray(rows, dtype=np.int64).reshape(-1, len(RAW_COLUMNS))


def elapsed_s(t_us: np.ndarray, t0_us: int) -> np.ndarray:
    """Seconds since t0_us on the device clock, across its wrap."""
    return ((np.asarray(t_us, dtype=np.int64) - t0_us) % US_WRAP) * m.Sample.UNITS["t_us"][1]


def to_physical(rows: Iterable | np.ndarray, t0_us: int, calib: Calib) -> dict[str, np.ndarray]:
    """RECORDING.md's columns (t_s, position_mm, pressure_kpa, force_n, phase) and the raw ones, from raw rows."""
    a = as_array(rows)
    out = {
        "t_s": elapsed_s(a[:, COL["t_us"]], t0_us),
        "position_mm": a[:, COL["position_steps"]] / calib.steps_per_mm,
        "pressure_kpa": a[:, COL["vacuum_pa"]] * m.Sample.UNITS["vacuum_pa"][1],
        "force_n": a[:, COL["load_counts"]] / calib.load_counts_per_n,
        "phase": a[:, COL["phase"]],
    }
    out.update({name: a[:, COL[name]] for name in ("load_counts", "position_steps", "vacuum_pa",
                                                    "sample_counter", "flags")})
    return out


def from_physical(t_s: np.ndarray, position_mm: np.ndarray, pressure_kpa: np.ndarray, force_n: np.ndarray,
                  phase: np.ndarray, flags: np.ndarray, calib: Calib, first_counter: int = 0,
                  t0_us: int = 0) -> np.ndarray:
    """Raw rows of samples given in physical units (synthetic generators): the inverse of to_physical."""
    n = len(t_s)
    t_us = (t0_us + np.round(np.asarray(t_s) / m.Sample.UNITS["t_us"][1]).astype(np.int64)) % US_WRAP
    return np.column_stack([
        np.arange(first_counter, first_counter + n, dtype=np.int64) % US_WRAP,
        t_us,
        np.round(np.asarray(position_mm) * calib.steps_per_mm).astype(np.int64),
        np.round(np.asarray(pressure_kpa) / m.Sample.UNITS["vacuum_pa"][1]).astype(np.int64),
        np.round(np.asarray(force_n) * calib.load_counts_per_n).astype(np.int64),
        np.asarray(phase, dtype=np.int64),
        np.asarray(flags, dtype=np.int64),
    ])
