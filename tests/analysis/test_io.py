"""Loader: HDF5 complete cycles only, trace/summary CSVs, and every bad-input error names file/column/row/value."""

import numpy as np
import pandas as pd
import pytest
from helpers import campaign_traces, write_hdf5

from jamrig_analysis.io import InputError, load


def _traces():
    peaks = {(sp, r): 1.0 + 0.05 * sp for sp in (10.0, 20.0) for r in (1, 2)}
    return campaign_traces([10.0, 20.0], 2, peaks), peaks


def test_hdf5_only_complete_cycles(tmp_path):
    tr, peaks = _traces()
    path = write_hdf5(tmp_path / "r.h5", tr, statuses={(20.0, 2): "interrupted"})
    d = load(path)
    assert d.kind == "hdf5" and len(d.cycles) == 3
    for _, row in d.cycles.iterrows():
        assert abs(row["peak_force_n"] - peaks[(row["setpoint_kpa"], row["repeat"])]) < 0.06


def test_trace_and_summary_csv(tmp_path):
    tr, _ = _traces()
    tr.to_csv(tmp_path / "t.csv", index=False)
    d = load(tmp_path / "t.csv")
    assert d.kind == "traces" and d.has_traces and len(d.cycles) == 4
    pd.DataFrame({"setpoint_kpa": [0, 10], "repeat": [1, 1], "peak_force_n": [0.1, 1.2]}).to_csv(
        tmp_path / "s.csv", index=False
    )
    s = load(tmp_path / "s.csv")
    assert s.kind == "summary" and not s.has_traces
    assert list(s.cycles["peak_force_n"]) == [0.1, 1.2]


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("", "empty file"),
        ("setpoint_kpa,repeat,peak_force_n\n", "header only"),
        ("setpoint,repeat,force\n1,1,1\n", "wrong columns"),
        ("setpoint_kpa,repeat,peak_force_n\n10,1,1.0\n10,2,\n", r"'peak_force_n', data row 2 \(line 3\): missing/NaN"),
        ("setpoint_kpa,repeat,peak_force_n\n10,1,abc\n", "non-numeric value 'abc'"),
        ("setpoint_kpa,repeat,peak_force_n\n10,0,1.0\n", "'repeat', data row 1.*1-based"),
        ("setpoint_kpa,repeat,peak_force_n\n-5,1,1.0\n", "negative"),
        ("setpoint_kpa,repeat,t_s,position_mm,pressure_kpa,force_n,phase\n10,1,0,0,0,0,7\n", "outside the phases"),
    ],
)
def test_bad_csv_inputs(tmp_path, text, pattern):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=pattern) as ei:
        load(p)
    assert "bad.csv" in str(ei.value)


def test_hdf5_wrong_schema(tmp_path):
    import h5py

    with h5py.File(tmp_path / "x.h5", "w") as h5:
        h5.attrs["schema"] = "other"
    with pytest.raises(InputError, match="schema"):
        load(tmp_path / "x.h5")


def test_missing_file():
    with pytest.raises(InputError, match="no such file"):
        load("/nonexistent/file.csv")


def test_nan_in_hdf5(tmp_path):
    tr, _ = _traces()
    tr.loc[tr.index[5], "force_n"] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        load(write_hdf5(tmp_path / "n.h5", tr))
