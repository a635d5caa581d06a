"""Several campaigns on one holding-force axis: `jamrig compare A.h5 B.h5 ... --out DIR`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from jamrig_analysis.figures import Series, compare_figure
from jamrig_analysis.io import InputError, load, write_csv
from jamrig_analysis.stats import campaign_fits, setpoint_table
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
    loaded = [load(path) for path in inputs]
    names = labels or [describe(d) for d in loaded]
    if len(set(names)) < len(names):  # two campaigns of one name: tell them apart by file
        names = [f"{n} ({p.name})" for n, p in zip(names, inputs, strict=True)]
    series, tables = [], []
    for name, data, path in zip(names, loaded, inputs, strict=True):
        table = setpoint_table(data.cycles)
        series.append(Series(name, data.cycles, table, campaign_fits(data.cycles)[1]))
        tables.append(table.assign(campaign=name, source=str(path)))
    out_dir.mkdir(parents=True, exist_ok=True)
    joint = pd.concat(tables, ignore_index=True)
    joint = joint[["campaign", *[c for c in joint.columns if c not in ("campaign", "source")], "source"]]
    paths = {"csv": out_dir / "compare.csv", "figure": out_dir / "compare.png"}
    write_csv(joint, paths["csv"])
    compare_figure(series, paths["figure"], title="holding force vs vacuum: " + " vs ".join(s.label for s in series))
    return Comparison(joint, paths)
