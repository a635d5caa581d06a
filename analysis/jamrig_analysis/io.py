"""Load jamrig HDF5 recordings, long trace CSVs and summary CSVs into one validated in-memory form."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import h5py
import numpy as np
import pandas as pd

from jamrig.protocol.contract import FIRST_PHASE, LAST_PHASE
from jamrig.protocol.messages import Phase
from jamrig.recording import RecordingError, read_recording
from jamrig_analysis.peaks import extract_peak

FIRST, LAST = int(FIRST_PHASE), int(LAST_PHASE)

TRACE_COLUMNS: tuple[str, ...] = (
    "setpoint_kpa",
    "repeat",
    "t_s",
    "position_mm",
    "pressure_kpa",
    "force_n",
    "phase",
)
SUMMARY_COLUMNS: tuple[str, ...] = ("setpoint_kpa", "repeat", "peak_force_n")
CYCLE_COLUMNS: tuple[str, ...] = (
    "setpoint_kpa",
    "repeat",
    "run_index",
    "peak_force_n",
    "peak_t_s",
    "peak_position_mm",
    "release_displacement_mm",
    "noise_n",
)

SourceKind = Literal["hdf5", "traces", "summary"]


class InputError(ValueError):
    """A SIM/REAL input that cannot be used; the message names the file, the column/row and the value."""


@dataclass
class CampaignData:
    """One campaign (simulation or recording): a per-cycle table and, when present, the long traces."""

    source: str
    kind: SourceKind
    cycles: pd.DataFrame
    traces: pd.DataFrame | None = None
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def has_traces(self) -> bool:
        """True when per-sample traces are available."""
        return self.traces is not None and len(self.traces) > 0

    @property
    def setpoints_kpa(self) -> np.ndarray:
        """Sorted unique setpoints in kPa of vacuum."""
        return np.sort(self.cycles["setpoint_kpa"].unique())

    def cycle_trace(self, setpoint_kpa: float, repeat: int) -> pd.DataFrame:
        """Samples of one cycle, in time order."""
        if self.traces is None:
            raise InputError(f"{self.source}: has no traces (summary only)")
        tr = self.traces
        sel = tr[(tr["setpoint_kpa"] == setpoint_kpa) & (tr["repeat"] == repeat)]
        return sel


def _fail(path: Path | str, msg: str) -> InputError:
    return InputError(f"{path}: {msg}")


def _check_numeric(path: Path, df: pd.DataFrame, columns: tuple[str, ...]) -> pd.DataFrame:
    """Convert columns to float, raising on the first non-numeric or missing value with its row."""
    out = pd.DataFrame(index=df.index)
    for col in columns:
        raw = df[col]
        num = raw.astype(np.float64) if pd.api.types.is_numeric_dtype(raw) else pd.to_numeric(raw, errors="coerce")
        num = num.astype(np.float64)
        bad = ~np.isfinite(num.to_numpy())
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            value = raw.iloc[row]
            kind = (
                "missing/NaN"
                if pd.isna(value) or str(value).strip().lower() in ("", "nan")
                else ("non-finite" if str(value).strip().lower() in ("inf", "-inf", "+inf") else "non-numeric")
            )
            raise _fail(
                path,
                f"column '{col}', data row {row + 1} (line {row + 2}): {kind} value {value!r} "
                f"({int(bad.sum())} bad value(s) in this column)",
            )
        out[col] = num
    return out


def _check_integer_range(path: Path, values: pd.Series, col: str, lo: int, hi: int | None, what: str) -> None:
    v = values.to_numpy()
    bad = (v != np.round(v)) | (v < lo) | ((v > hi) if hi is not None else False)
    if np.any(bad):
        row = int(np.flatnonzero(bad)[0])
        raise _fail(path, f"column '{col}', data row {row + 1} (line {row + 2}): value {v[row]!r} {what}")


def _validate_common(path: Path, num: pd.DataFrame) -> None:
    _check_integer_range(path, num["repeat"], "repeat", 1, None, "is not a 1-based integer repeat")
    sp = num["setpoint_kpa"].to_numpy()
    if np.any(sp < 0):
        row = int(np.flatnonzero(sp < 0)[0])
        raise _fail(
            path,
            f"column 'setpoint_kpa', data row {row + 1} (line {row + 2}): value {sp[row]!r} "
            "is negative (setpoints are vacuum below ambient, >= 0 kPa)",
        )


def _run_order(num: pd.DataFrame) -> dict[tuple[float, int], int]:
    """Run index of each (setpoint, repeat) cycle in order of first appearance in the file (1-based)."""
    first = num[["setpoint_kpa", "repeat"]].drop_duplicates()
    keys = zip(first["setpoint_kpa"].to_numpy(), first["repeat"].to_numpy(), strict=True)
    return {(float(s), int(r)): i + 1 for i, (s, r) in enumerate(keys)}


def cycles_from_traces(traces: pd.DataFrame, run_index: dict[tuple[float, int], int] | None = None) -> pd.DataFrame:
    """Per-cycle peak table from long traces (one extract_peak per cycle)."""
    rows: list[dict[str, float]] = []
    for (sp, rep), g in traces.groupby(["setpoint_kpa", "repeat"], sort=True):
        pk = extract_peak(
            g["t_s"].to_numpy(), g["position_mm"].to_numpy(), g["force_n"].to_numpy(), g["phase"].to_numpy()
        )
        key = (float(sp), int(rep))
        rows.append(
            {
                "setpoint_kpa": float(sp),
                "repeat": int(rep),
                "run_index": float(run_index[key]) if run_index and key in run_index else np.nan,
                "peak_force_n": pk.peak_force_n,
                "peak_t_s": pk.peak_t_s,
                "peak_position_mm": pk.peak_position_mm,
                "release_displacement_mm": pk.release_displacement_mm,
                "noise_n": pk.noise_n,
            }
        )
    cyc = pd.DataFrame(rows, columns=list(CYCLE_COLUMNS))
    cyc["repeat"] = cyc["repeat"].astype(int)
    return cyc


def _read_csv(path: Path) -> pd.DataFrame:
    if path.stat().st_size == 0:
        raise _fail(path, "empty file (no header, no data)")
    try:
        df = pd.read_csv(path, skipinitialspace=True)
    except pd.errors.EmptyDataError as exc:
        raise _fail(path, "empty file (no header, no data)") from exc
    except pd.errors.ParserError as exc:
        raise _fail(path, f"not a readable CSV: {exc}") from exc
    df.columns = [str(c).strip() for c in df.columns]
    return df


def load_csv(path: str | Path) -> CampaignData:
    """Load a long trace CSV or a summary CSV (detected from the header)."""
    p = Path(path)
    df = _read_csv(p)
    cols = tuple(df.columns)
    if set(cols) == set(TRACE_COLUMNS) and len(cols) == len(TRACE_COLUMNS):
        kind: SourceKind = "traces"
        need = TRACE_COLUMNS
    elif set(cols) == set(SUMMARY_COLUMNS) and len(cols) == len(SUMMARY_COLUMNS):
        kind = "summary"
        need = SUMMARY_COLUMNS
    else:
        target = TRACE_COLUMNS if "t_s" in cols or len(cols) > 3 else SUMMARY_COLUMNS
        missing = [c for c in target if c not in cols]
        extra = [c for c in cols if c not in target]
        raise _fail(
            p,
            f"wrong columns {list(cols)}: missing {missing}, unexpected {extra}; expected exactly "
            f"'{','.join(TRACE_COLUMNS)}' (traces) or '{','.join(SUMMARY_COLUMNS)}' (summary)",
        )
    if len(df) == 0:
        raise _fail(p, "empty file (header only, no data rows)")
    num = _check_numeric(p, df, need)
    _validate_common(p, num)
    num["repeat"] = num["repeat"].astype(int)
    order_map = _run_order(num)
    if kind == "traces":
        _check_integer_range(p, num["phase"], "phase", FIRST, LAST, f"is outside the phases {FIRST}-{LAST}")
        num["phase"] = num["phase"].astype(np.uint8)
        traces = num[list(TRACE_COLUMNS)].reset_index(drop=True)
        no_lift = [k for k, g in traces.groupby(["setpoint_kpa", "repeat"])["phase"]
                   if not (g.to_numpy() == Phase.LIFT).any()]
        if no_lift:
            sp, rep = no_lift[0]
            raise _fail(p, f"cycle setpoint_kpa={sp}, repeat={rep} has no phase-6 (lift) samples")
        cycles = cycles_from_traces(traces, order_map)
        return CampaignData(source=str(p), kind="traces", cycles=cycles, traces=traces)
    dup = num.duplicated(["setpoint_kpa", "repeat"])
    if dup.any():
        row = int(np.flatnonzero(dup.to_numpy())[0])
        raise _fail(
            p,
            f"data row {row + 1} (line {row + 2}): duplicate cycle "
            f"setpoint_kpa={num['setpoint_kpa'].iloc[row]}, repeat={num['repeat'].iloc[row]}",
        )
    cycles = pd.DataFrame({c: np.full(len(num), np.nan) for c in CYCLE_COLUMNS})
    cycles["setpoint_kpa"] = num["setpoint_kpa"].to_numpy()
    cycles["repeat"] = num["repeat"].to_numpy().astype(int)
    cycles["peak_force_n"] = num["peak_force_n"].to_numpy()
    cycles["run_index"] = [
        float(order_map[(float(s), int(r))]) for s, r in zip(cycles["setpoint_kpa"], cycles["repeat"], strict=True)
    ]
    cycles = cycles.sort_values(["setpoint_kpa", "repeat"]).reset_index(drop=True)
    return CampaignData(source=str(p), kind="summary", cycles=cycles, traces=None)


def _attr_str(value: object) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return str(value)


def load_hdf5(path: str | Path) -> CampaignData:
    """Load the complete cycles of a jamrig-recording/1 HDF5 file (read with the host's reader)."""
    p = Path(path)
    if p.stat().st_size == 0:
        raise _fail(p, "empty file")
    try:
        rec = read_recording(p)
    except RecordingError as exc:
        raise InputError(str(exc)) from None
    order_map: dict[tuple[float, int], int] = {}
    for i, c in enumerate(rec.cycles):
        if c.status != "complete":
            continue
        name = f"/cycles/{i + 1:04d}"
        if c.repeat < 1:
            raise _fail(p, f"{name}: attribute 'repeat' = {c.repeat} is not 1-based")
        for d in ("t_s", "position_mm", "pressure_kpa", "force_n"):
            v = c.traces[d]
            if not np.all(np.isfinite(v)):
                row = int(np.flatnonzero(~np.isfinite(v))[0])
                raise _fail(p, f"{name}/{d}: sample {row}: non-finite value {v[row]!r}")
        ph = c.traces["phase"].astype(np.int64)
        if np.any((ph < FIRST) | (ph > LAST)):
            row = int(np.flatnonzero((ph < FIRST) | (ph > LAST))[0])
            raise _fail(p, f"{name}/phase: sample {row}: value {ph[row]} is outside the phases {FIRST}-{LAST}")
        if not (ph == Phase.LIFT).any():
            raise _fail(p, f"{name}: complete cycle without phase-6 (lift) samples")
        order_map[(float(c.setpoint_kpa), int(c.repeat))] = i + 1
    if not order_map:
        raise _fail(p, "no cycle with status 'complete'")
    traces = rec.trace_frame()
    traces["phase"] = traces["phase"].astype(np.uint8)
    meta = {k: _attr_str(rec.attrs[k]) for k in ("ended", "backend", "campaign_name", "created") if k in rec.attrs}
    cycles = cycles_from_traces(traces, order_map)
    return CampaignData(source=str(p), kind="hdf5", cycles=cycles, traces=traces, meta=meta)


def load(path: str | Path) -> CampaignData:
    """Load any supported input: HDF5 recording, long trace CSV or summary CSV."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file")
    if p.is_dir():
        raise InputError(f"{p}: is a directory, expected a .h5 or .csv file")
    if p.stat().st_size == 0:
        raise _fail(p, "empty file")
    if h5py.is_hdf5(p):
        return load_hdf5(p)
    return load_csv(p)


def from_frames(source: str, traces: pd.DataFrame | None = None, summary: pd.DataFrame | None = None) -> CampaignData:
    """In-memory campaign from a long trace frame (preferred) or a summary frame, validated like a CSV."""
    p = Path(source)
    if traces is not None:
        df, cols, kind = traces, TRACE_COLUMNS, "traces"
    elif summary is not None:
        df, cols, kind = summary, SUMMARY_COLUMNS, "summary"
    else:
        raise _fail(p, "neither traces nor summary given")
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise _fail(p, f"missing columns {missing}")
    if len(df) == 0:
        raise _fail(p, "empty (no rows)")
    num = _check_numeric(p, df.reset_index(drop=True), cols)
    _validate_common(p, num)
    num["repeat"] = num["repeat"].astype(int)
    order_map = _run_order(num)
    if kind == "traces":
        _check_integer_range(p, num["phase"], "phase", FIRST, LAST, f"is outside the phases {FIRST}-{LAST}")
        num["phase"] = num["phase"].astype(np.uint8)
        return CampaignData(source=source, kind="traces", cycles=cycles_from_traces(num, order_map), traces=num)
    cycles = pd.DataFrame({c: np.full(len(num), np.nan) for c in CYCLE_COLUMNS})
    cycles["setpoint_kpa"] = num["setpoint_kpa"].to_numpy()
    cycles["repeat"] = num["repeat"].to_numpy().astype(int)
    cycles["peak_force_n"] = num["peak_force_n"].to_numpy()
    cycles["run_index"] = np.arange(1, len(num) + 1, dtype=np.float64)
    return CampaignData(
        source=source, kind="summary", cycles=cycles.sort_values(["setpoint_kpa", "repeat"]).reset_index(drop=True)
    )
