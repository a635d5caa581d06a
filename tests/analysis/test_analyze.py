"""analyze(): outputs exist and the tables/fit match the generated campaign."""

import json

import numpy as np
import pandas as pd
from helpers import campaign_traces, write_hdf5

from jamrig_analysis.summary import analyze


def test_analyze_outputs_and_values(tmp_path):
    sps = [0.0, 20.0, 40.0, 60.0]
    rng = np.random.default_rng(8)
    peaks = {(sp, r): 0.5 + 0.1 * sp + rng.normal(0, 0.2) for sp in sps for r in range(1, 6)}
    h5 = write_hdf5(tmp_path / "c.h5", campaign_traces(sps, 5, peaks))
    res = analyze(h5, tmp_path / "out")
    for name in ("cycles.csv", "setpoints.csv", "fit.json", "holding_force.png", "trace.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    tab = pd.read_csv(tmp_path / "out" / "setpoints.csv")
    for _, row in tab.iterrows():
        vals = np.array([peaks[(row["setpoint_kpa"], r)] for r in range(1, 6)])
        assert abs(row["median_n"] - np.median(vals)) < 0.05
        assert abs(row["std_n"] - np.std(vals, ddof=1)) < 0.05
        assert row["count"] == 5
    fit = json.loads((tmp_path / "out" / "fit.json").read_text())["fit"]
    assert abs(fit["slope_n_per_kpa"] - 0.1) < 4 * fit["slope_stderr_n_per_kpa"] + 0.005
    assert fit["slope_stderr_n_per_kpa"] > 0
    assert res.fit is not None and res.fit.n_points == 20
