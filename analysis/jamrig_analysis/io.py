"""Load jamrig HDF5 recordings, long trace CSVs and summary CSVs into one validated in-memory form.

Every loader checks values for the unit mistakes a hand-made file makes (quality.py), refuses rows out of
time order, and judges each cycle: excluded cycles are left out of `cycles` and `traces` and kept, with
their reasons, in `quality`, which the analysis and the reconcile reports state."""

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
from jamrig_analysis.quality import first_problem, judge_cycle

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
QUALITY_COLUMNS: tuple[str, ...] = ("setpoint_kpa", "repeat", "cycle", "verdict", "reasons")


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
    quality: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=list(QUALITY_COLUMNS)))

    @property
    def excluded(self) -> pd.DataFrame:
        """The cycles left out, with their reasons."""
        return self.quality[self.quality["verdict"] == "excluded"]

    @property
    def flagged(self) -> pd.DataFrame:
        """The cycles kept but named in reports (small losses, short gaps)."""
        return self.quality[self.quality["verdict"] == "flagged"]

    def quality_notes(self, what: str) -> list[str]:
        """One line per excluded or flagged cycle, for a report."""
        out = []
        for verdict, rows in (("excluded", self.excluded), ("flagged", self.flagged)):
            for r in rows.itertuples(index=False):
                out.append(f"{what} cycle {r.setpoint_kpa:g} kPa repeat {r.repeat} ({r.cycle}) {verdict}: {r.reasons}")
        return out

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


def _check_plausible(path: Path, num: pd.DataFrame, checks: dict[str, str]) -> None:
    """Unit-scale checks (quality.py): the first implausible value of each column, with its row and the fix."""
    for col, kind in checks.items():
        got = first_problem(num[col].to_numpy(), kind)  # type: ignore[arg-type]
        if got is not None:
            row, msg = got
            raise _fail(path, f"column '{col}', data row {row + 1} (line {row + 2}): {msg}")


def _validate_common(path: Path, num: pd.DataFrame) -> None:
    _check_integer_range(path, num["repeat"], "repeat", 1, None, "is not a 1-based integer repeat")
    _check_plausible(path, num, {"setpoint_kpa": "setpoint"})


def _check_time_order(path: Path, num: pd.DataFrame) -> None:
    """Within each cycle the rows must be in time order (a shuffled file changes every peak)."""
    back = num.groupby(["setpoint_kpa", "repeat"], sort=False)["t_s"].diff().to_numpy() < 0
    if back.any():
        row = int(np.flatnonzero(back)[0])
        sp, rep, t = num["setpoint_kpa"].iloc[row], int(num["repeat"].iloc[row]), num["t_s"].iloc[row]
        prev = num["t_s"].iloc[:row][(num["setpoint_kpa"].iloc[:row] == sp) & (num["repeat"].iloc[:row] == rep)]
        raise _fail(
            path,
            f"data row {row + 1} (line {row + 2}): t_s goes back to {t:g} s (after {prev.iloc[-1]:g} s) within the "
            f"cycle setpoint_kpa={sp:g}, repeat={rep}: the rows are out of time order, or two cycles share that "
            "setpoint and repeat (a duplicated cycle?); fix: sort the rows by setpoint_kpa, repeat, t_s, or give "
            "each cycle its own repeat number",
        )


def _judge(path: Path, traces: pd.DataFrame, names: dict[tuple[float, int], str],
           lost: dict[tuple[float, int], int] | None = None,
           extra: list[dict] | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(traces of the cycles kept, quality table of every cycle); raises when no cycle is usable."""
    rows = list(extra or [])
    keep: list[tuple[float, int]] = []
    for (sp, rep), g in traces.groupby(["setpoint_kpa", "repeat"], sort=False):
        key = (float(sp), int(rep))
        ph = g["phase"].to_numpy()
        full = bool(np.any(ph != int(Phase.LIFT)))  # a whole-cycle trace must hold all six phases
        q = judge_cycle(g["t_s"].to_numpy(), ph, (lost or {}).get(key, 0), recorded=full)
        rows.append({"setpoint_kpa": key[0], "repeat": key[1], "cycle": names.get(key, f"{key[0]:g} kPa/{key[1]}"),
                     "verdict": q.verdict, "reasons": "; ".join(q.reasons)})
        if q.verdict != "excluded":
            keep.append(key)
    quality = pd.DataFrame(rows, columns=list(QUALITY_COLUMNS))
    if not keep:
        why = "; ".join(f"{r['cycle']}: {r['reasons']}" for r in rows[:5])
        raise _fail(path, f"no usable cycle: every cycle is excluded ({why})")
    kept = pd.MultiIndex.from_frame(traces[["setpoint_kpa", "repeat"]]).isin(keep)
    return traces[kept].reset_index(drop=True), quality


def _with_quality(cycles: pd.DataFrame, quality: pd.DataFrame) -> pd.DataFrame:
    q = quality.loc[quality["verdict"] != "excluded", ["setpoint_kpa", "repeat", "verdict"]]
    q = q.drop_duplicates(["setpoint_kpa", "repeat"]).rename(columns={"verdict": "quality"})
    out = cycles.merge(q, on=["setpoint_kpa", "repeat"], how="left")
    out["quality"] = out["quality"].fillna("good")
    return out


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
    except UnicodeDecodeError as exc:
        raise _fail(path, f"not a text (UTF-8) file: byte {exc.start} is 0x{exc.object[exc.start]:02X}; expected a "
                          f"CSV with the header '{','.join(TRACE_COLUMNS)}' or '{','.join(SUMMARY_COLUMNS)}', or a "
                          ".h5 recording") from None
    df.columns = [str(c).strip() for c in df.columns]
    return df


def _traces_checked(p: Path, num: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Long traces: phases, units, time order, then a verdict per cycle."""
    _check_integer_range(p, num["phase"], "phase", FIRST, LAST, f"is outside the phases {FIRST}-{LAST}")
    _check_plausible(p, num, {"pressure_kpa": "pressure", "force_n": "force"})
    _check_time_order(p, num)
    num["phase"] = num["phase"].astype(np.uint8)
    traces = num[list(TRACE_COLUMNS)].reset_index(drop=True)
    span = traces.reset_index().groupby(["setpoint_kpa", "repeat"], sort=False)["index"].agg(["min", "max"])
    names = {(float(sp), int(rep)): f"data rows {lo + 1}-{hi + 1}" for (sp, rep), lo, hi in
             zip(span.index, span["min"], span["max"], strict=True)}
    return _judge(p, traces, names)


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
        traces, quality = _traces_checked(p, num)
        cycles = _with_quality(cycles_from_traces(traces, order_map), quality)
        return CampaignData(source=str(p), kind="traces", cycles=cycles, traces=traces, quality=quality)
    _check_plausible(p, num, {"peak_force_n": "force"})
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
    cycles["quality"] = "good"  # a summary has no samples to judge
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
    names: dict[tuple[float, int], str] = {}
    lost: dict[tuple[float, int], int] = {}
    dups = dict(rec.duplicates())
    extra = [{"setpoint_kpa": float(rec.cycles[i - 1].setpoint_kpa), "repeat": int(rec.cycles[i - 1].repeat),
              "cycle": f"/cycles/{i:04d}", "verdict": "excluded",
              "reasons": f"a second copy of /cycles/{first:04d} (same setpoint and repeat): left out"}
             for i, first in dups.items()]
    for i, c in enumerate(rec.cycles):
        if c.status != "complete" or (i + 1) in dups:
            continue
        name = f"/cycles/{i + 1:04d}"
        for col, kind in (("pressure_kpa", "pressure"), ("force_n", "force")):
            got = first_problem(c.traces[col], kind)  # type: ignore[arg-type]
            if got is not None:
                raise _fail(p, f"{name}/{col}: sample {got[0]}: {got[1]}")
        got = first_problem(np.array([c.setpoint_kpa]), "setpoint")
        if got is not None:
            raise _fail(p, f"{name}: attribute 'setpoint_kpa': {got[1]}")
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
        key = (float(c.setpoint_kpa), int(c.repeat))
        order_map[key] = i + 1
        names[key] = name
        lost[key] = int(c.samples_lost)
    if not order_map:
        raise _fail(p, "no cycle with status 'complete'")
    traces = rec.trace_frame()
    traces["phase"] = traces["phase"].astype(np.uint8)
    traces, quality = _judge(p, traces, names, lost, extra)
    meta = {k: _attr_str(rec.attrs[k]) for k in ("ended", "backend", "campaign_name", "created") if k in rec.attrs}
    meta.update(_grain(_attr_str(rec.attrs.get("campaign_toml", ""))))
    cycles = _with_quality(cycles_from_traces(traces, order_map), quality)
    return CampaignData(source=str(p), kind="hdf5", cycles=cycles, traces=traces, meta=meta, quality=quality)


def _grain(campaign_toml: str) -> dict[str, str]:
    """The grain a recording's campaign names ([rig] grain_type, grain_diameter_mm), for titles and legends."""
    import tomllib

    try:
        rig = tomllib.loads(campaign_toml).get("rig", {})
    except (tomllib.TOMLDecodeError, TypeError):
        return {}
    out = {}
    if isinstance(rig.get("grain_type"), str):
        out["grain_type"] = rig["grain_type"]
    if isinstance(rig.get("grain_diameter_mm"), int | float):
        out["grain_diameter_mm"] = f"{rig['grain_diameter_mm']:g}"
    return out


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
    if p.suffix.lower() == ".toml" or _looks_like_a_campaign(p):
        raise InputError(f"{p}: a campaign file, not data: run it first (jamrig run {p} --out FILE.h5), then "
                         "analyze the recording")
    return load_csv(p)


def _looks_like_a_campaign(p: Path) -> bool:
    """A TOML campaign under another name: a [section] header or a `name =` line before any CSV header."""
    try:
        head = p.read_bytes()[:4096].decode("utf-8", errors="replace")
    except OSError:
        return False
    lines = [ln.strip() for ln in head.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    return bool(lines) and (lines[0].startswith("[") or lines[0].replace(" ", "").startswith("name="))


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
        traces, quality = _traces_checked(p, num)
        cycles = _with_quality(cycles_from_traces(traces, order_map), quality)
        return CampaignData(source=source, kind="traces", cycles=cycles, traces=traces, quality=quality)
    _check_plausible(p, num, {"peak_force_n": "force"})
    cycles = pd.DataFrame({c: np.full(len(num), np.nan) for c in CYCLE_COLUMNS})
    cycles["setpoint_kpa"] = num["setpoint_kpa"].to_numpy()
    cycles["repeat"] = num["repeat"].to_numpy().astype(int)
    cycles["peak_force_n"] = num["peak_force_n"].to_numpy()
    cycles["run_index"] = np.arange(1, len(num) + 1, dtype=np.float64)
    cycles["quality"] = "good"  # a summary has no samples to judge
    return CampaignData(
        source=source, kind="summary", cycles=cycles.sort_values(["setpoint_kpa", "repeat"]).reset_index(drop=True)
    )


# Decimals a CSV column is written with, by its unit suffix: the instrument's resolution (1 us, one step at
# 400 steps/mm, 1 Pa, one load-cell count at 20,000 counts/N), so values read as measured (0.014, not
# 0.013999999999999999).
CSV_DECIMALS = {"_s": 6, "_mm": 4, "_kpa": 3, "_n": 5}
CSV_DEFAULT_DECIMALS = 6


def write_csv(df: pd.DataFrame, path: str | Path) -> None:
    """Writes a frame as CSV with each float column at its unit's precision."""
    decimals = {}
    for col in df.columns:
        if pd.api.types.is_float_dtype(df[col]):
            decimals[col] = next((d for suffix, d in CSV_DECIMALS.items() if str(col).endswith(suffix)),
                                 CSV_DEFAULT_DECIMALS)
    df.round(decimals).to_csv(path, index=False)

