"""Several campaigns on one holding-force axis: `jamrig compare A.h5 B.h5 ... --out DIR`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from jamrig_analysis.figures import Series, compare_figure
from jamrig_analysis.io import InputError, load, write_csv
from jamrig_analysis.stats import setpoint_table, weighted_linear_fit
from jamrig_analysis.summary import describe


@dataclass
class Comparison:
    table: pd.DataFrame  # one row per campaign and setpoint: label, setpoint_kpa, count, median_n, q1_n, q3_n, ...
    paths: dict[str, Path] = field(default_factory=dict)


def compare(inputs: list[Path], out_dir: Path, labels: list[str] | None = None) -> Comparison:
    """Loads each input (its quality verdicts applied), draws them together and writes the joint table."""
    if len(inputs) < 2:
        raise InputError("compare needs two or more inputs (e.g. polished.h5 matte.h5)")
    if labels is not None and len(labels) != len(inputs):
        raise InputError(f"{len(labels)} --label for {len(inputs)} inputs: give one per input, in order")
    series, tables = [], []
    for i, path in enumerate(inputs):
        data = load(path)
        label = labels[i] if labels else describe(data)
        cycles = data.cycles
        table = setpoint_table(cycles)
        fit = None
        if len(cycles) >= 3 and cycles["setpoint_kpa"].nunique() >= 2:
            fit = weighted_linear_fit(cycles["setpoint_kpa"].to_numpy(), cycles["peak_force_n"].to_numpy())
        series.append(Series(label, cycles, table, fit))
        tables.append(table.assign(campaign=label, source=str(path)))
    if len({s.label for s in series}) < len(series):
        series = [Series(f"{s.label} ({Path(p).name})", s.cycles, s.setpoints, s.fit) for s, p in zip(series, inputs,
                                                                                                     strict=True)]
        for t, s in zip(tables, series, strict=True):
            t["campaign"] = s.label
    out_dir.mkdir(parents=True, exist_ok=True)
    joint = pd.concat(tables, ignore_index=True)
    joint = joint[["campaign", *[c for c in joint.columns if c not in ("campaign", "source")], "source"]]
    paths = {"csv": out_dir / "compare.csv", "figure": out_dir / "compare.png"}
    write_csv(joint, paths["csv"])
    compare_figure(series, paths["figure"], title="holding force vs vacuum: " + " vs ".join(s.label for s in series))
    return Comparison(joint, paths)
