"""Reconcile a simulation with a recording: align, locate, diagnose, report (`reconcile`, `verdict_lines`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from jamrig_analysis.io import CampaignData, load
from jamrig_analysis.reconcile.align import align
from jamrig_analysis.reconcile.diagnose import diagnose
from jamrig_analysis.reconcile.locate import locate
from jamrig_analysis.reconcile.report import Report, write_report

__all__ = ["RECONCILE_STEPS", "Report", "reconcile", "reconcile_data", "verdict_lines"]


RECONCILE_STEPS = ("reading the simulation", "reading the recording", "locating the disagreement",
                   "fitting the candidate effects", "writing the report")


def _quiet(step: str) -> None:
    """No progress wanted."""


def reconcile_data(sim: CampaignData, real: CampaignData, out_dir: str | Path,
                   on_step: Callable[[str], None] = _quiet, with_figures: bool = True) -> Report:
    """Reconcile already-loaded campaigns and write the report files (the figures unless with_figures is
    False)."""
    on_step(RECONCILE_STEPS[2])
    al = align(sim, real)
    signals = locate(al)
    on_step(RECONCILE_STEPS[3])
    dg = diagnose(al, signals)
    on_step(RECONCILE_STEPS[4])
    return write_report(al, signals, dg, Path(out_dir), with_figures)


def reconcile(sim_path: str | Path, real_path: str | Path, out_dir: str | Path,
              on_step: Callable[[str], None] = _quiet) -> Report:
    """Load SIM and REAL (HDF5, trace CSV or summary CSV), reconcile them and write DIR/report.*.
    `on_step` hears each of RECONCILE_STEPS as it starts."""
    on_step(RECONCILE_STEPS[0])
    sim = load(sim_path)
    on_step(RECONCILE_STEPS[1])
    return reconcile_data(sim, load(real_path), out_dir, on_step)


def verdict_lines(report: Report) -> list[str]:
    """Three-line terminal verdict."""
    m, e, f = report.doc["mismatch"], report.doc["effect"], report.doc["fit"]
    if m["detected"]:
        rng = f"{m['pressure_kpa'][0]:g}-{m['pressure_kpa'][1]:g} kPa" if m["pressure_kpa"] else "all setpoints"
        first = f"mismatch: {m['signal']} ({m['feature']}) phase {m['phase']}, {rng}, {m['significance']:.1f} sigma"
    else:
        first = f"mismatch: none significant (largest {m['significance']:.1f} sigma vs repeat scatter)"
    parts = []
    for eff in report.doc["effects"] or [e]:
        par = ", ".join(f"{k}={v['value']:.3g}±{v['stderr']:.2g} {v['unit']}" for k, v in eff["parameters"].items())
        parts.append(eff["name"] + (f" ({par})" if par else ""))
    second = "effect: " + " + ".join(parts)
    if e["name"] == "unexplained":
        d = report.doc.get("discrepancy") or {}
        if d.get("text"):
            second += f" - {d['text']}"
        if e["alternatives"]:
            second += " - closest: " + ", ".join(a["name"] for a in e["alternatives"][:3])
    elif e["name"] == "insufficient_data":
        second += " - needs " + "; ".join(e.get("needs", []))
    third = (
        f"fit: RMSE {f['before']['rmse_n']:.3g} N -> {f['after']['rmse_n']:.3g} N ({f['after_kind']}), "
        f"BIC {f['before']['bic']:.1f} -> {f['after']['bic']:.1f}; report {report.paths['md']}"
    )
    return [first, second, third]
