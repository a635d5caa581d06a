"""Runs every benchmark group and writes build/bench.json and build/bench.md."""

from __future__ import annotations

import importlib
import json
import time
import traceback
from pathlib import Path

from jamrig.bench.figure import Figure

# module: what it measures; each module has figures() -> list[Figure]
GROUPS = {
    "jamrig.bench.wire_size": "wire bytes per sample vs Firmata and MAVLink v2",
    "jamrig.bench.firmware_size": "Uno flash and static RAM",
    "jamrig.bench.hil_speed": "firmware in simavr: safety timings, emulator speed, HIL smoke campaign",
    "jamrig.bench.firmware_timing": "firmware in simavr, cycle-exact: step ISR, jitter, command latency, loop period",
    "jamrig.bench.link_efficiency": "firmware in simavr at 115200 and 1 Mbaud: link efficiency, lossless rate",
    "jamrig.bench.host_speed": "host link decode rate, CPU at line rate, HDF5 write rate",
    "jamrig.bench.recording_cost": "recording: bytes written per cycle over a 72-cycle campaign at 4530 Hz",
    "jamrig.bench.sim_speed": "simulated rig speed on the smoke campaign",
    "jamrig.bench.startup": "start-up latency: jamrig --help, connecting to the simulated rig",
    "jamrig.bench.analysis_speed": "peak extraction, reconcile, reconcile-bench",
    "jamrig.bench.gui_speed": "live view redraw rate at the maximum sample rate",
    "jamrig.bench.dem_speed": "LIGGGHTS particle steps/s, ci and paper scales, 1 and 2 ranks",
}


REFERENCE_LOOP = "sum(range(10**6))"


def reference_speed() -> Figure:
    """The machine's speed at a fixed Python loop (as `python3 -m timeit "sum(range(10**6))"`), measured first
    in every run so that figures from different machines can be compared."""
    import timeit

    best = min(timeit.repeat(REFERENCE_LOOP, number=10, repeat=5)) / 10
    return Figure("machine reference: Python sum(range(10**6))", best * 1000.0, "ms", "", None,
                  note="best of 5 x 10 loops, as python3 -m timeit; lower is a faster machine")


def run_all(out_dir: Path, only: list[str] | None = None) -> list[Figure]:
    figures: list[Figure] = [reference_speed()]
    print(f"bench: {figures[0].name}: {figures[0].value:.3g} ms", flush=True)
    failures: list[str] = []
    for module, what in GROUPS.items():
        short = module.rsplit(".", 1)[1]
        if only and short not in only:
            continue
        print(f"bench: {short}: {what} ...", flush=True)
        t0 = time.monotonic()
        try:
            got = importlib.import_module(module).figures()
        except Exception as exc:  # one group failing must not hide the others' figures
            failures.append(f"{short}: {exc}")
            traceback.print_exc()
            continue
        for f in got:
            print(f"  {f.name}: {f.value:.4g} {f.unit}" + (f" (ratio {f.ratio:.3g} vs {f.compared_with})"
                                                           if f.ratio is not None else ""))
        figures += got
        print(f"  ({time.monotonic() - t0:.1f} s)")
    write(out_dir, figures, failures)
    return figures


def write(out_dir: Path, figures: list[Figure], failures: list[str]) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "bench.json").write_text(json.dumps([f.to_dict() for f in figures], indent=2) + "\n")
    lines = ["# jamrig benchmarks", "", f"machine: {figures[0].machine if figures else '-'}; "
             f"date: {figures[0].date if figures else '-'}; medians of repeated runs, ratios from the same run", "",
             "| figure | value | unit | compared with | ratio | target | met | note |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for f in figures:
        ratio = "" if f.ratio is None else f"{f.ratio:.3g}"
        met = "" if f.met is None else ("yes" if f.met else "**no**")
        lines.append(f"| {f.name} | {f.value:.4g} | {f.unit} | {f.compared_with} | {ratio} | {f.target} | {met} "
                     f"| {f.note} |")
    if failures:
        lines += ["", "## Groups that failed", ""] + [f"- {x}" for x in failures]
    (out_dir / "bench.md").write_text("\n".join(lines) + "\n")
    print(f"bench: wrote {out_dir / 'bench.json'} and {out_dir / 'bench.md'}")
