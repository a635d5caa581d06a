"""Reconcile report: report.json with the fixed keys, report.md for a person, before/after PNG figures."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from jamrig_analysis.reconcile.align import Aligned
from jamrig_analysis.reconcile.candidates import candidate
from jamrig_analysis.reconcile.diagnose import Diagnosis
from jamrig_analysis.reconcile.locate import Signal


@dataclass
class Report:
    """What reconcile found: the report.json document plus where the files went."""

    doc: dict[str, Any]
    paths: dict[str, Path] = field(default_factory=dict)

    @property
    def effect_name(self) -> str:
        """Chosen effect: none, unexplained or a candidate name."""
        return str(self.doc["effect"]["name"])


def _mismatch(signals: list[Signal], dg: Diagnosis) -> dict[str, Any]:
    detected = [s for s in signals if s.detected]
    if dg.chosen is not None and dg.name not in ("none",):
        wanted = set(candidate(dg.chosen.name).trace_signals) | {dg.chosen.observable}
        preferred = [s for s in detected if s.feature in wanted]
        detected = preferred or detected
    main = max(detected, key=lambda s: s.significance) if detected else signals[0]
    return {
        "detected": bool(detected),
        "signal": main.signal,
        "feature": main.feature,
        "pressure_kpa": main.pressure_kpa,
        "phase": main.phase,
        "repeats": main.repeats,
        "significance": round(float(main.significance), 3),
        "description": main.description,
        "all_signals": [
            {
                "feature": s.feature,
                "signal": s.signal,
                "significance": round(float(s.significance), 3),
                "pressure_kpa": s.pressure_kpa,
                "phase": s.phase,
                "detected": s.detected,
            }
            for s in signals
        ],
    }


def _onset_kpa(al: Aligned, dg: Diagnosis) -> float | None:
    if dg.chosen is None:
        return None
    names = [p.name for p in candidate(dg.chosen.name).params]
    for key in ("onset_kpa", "threshold_kpa"):
        if key in names:
            return float(dg.chosen.values[names.index(key)])
    return None


def _effect(al: Aligned, dg: Diagnosis, signals: list[Signal]) -> dict[str, Any]:
    if dg.name == "none":
        expl = "the simulation explains the recording within its repeat-to-repeat scatter"
        params: dict[str, Any] = {}
    elif dg.name == "unexplained":
        s = signals[0]
        rng = f"{s.pressure_kpa[0]:g}-{s.pressure_kpa[1]:g} kPa" if s.pressure_kpa else "no single vacuum range"
        expl = (
            f"a significant, structured mismatch that no candidate explains well enough: {s.description}; "
            f"carried by {rng}. " + "; ".join(dg.reasons)
        )
        params = {}
    else:
        cand = candidate(dg.name)
        assert dg.chosen is not None
        expl = cand.explanation
        # peak-force corrections: the joint refit with the sim curve's error (values and stderr include it)
        joint = dg.after is not None and dg.chosen.observable == "peak_force_n"
        vals = dg.after.values if joint and dg.after is not None else dg.chosen.values
        errs = dg.after.stderr if joint and dg.after is not None else dg.chosen.stderr
        params = {
            p.name: {"value": float(v), "stderr": float(e), "unit": p.unit, "meaning": p.meaning}
            for p, v, e in zip(cand.params, vals, errs, strict=True)
        }
    return {
        "name": dg.name,
        "explanation": expl,
        "parameters": params,
        "alternatives": [{"name": n, "delta_bic": round(float(d), 3)} for n, d in dg.alternatives],
        "reasons": dg.reasons,
        "onset_kpa": _onset_kpa(al, dg),
    }


def _fit(dg: Diagnosis) -> dict[str, Any]:
    before = {"rmse_n": float(dg.none_fit.rmse_n), "bic": float(dg.none_fit.bic)}
    if dg.after is None:
        return {"before": before, "after": dict(before)}
    a = dg.after
    return {
        "before": before,
        "after": {"rmse_n": float(a.rmse_n), "bic": float(a.bic)},
        "sim_curve_shift": {
            "z": [float(v) for v in a.sim_shift_z],
            "penalty_chi2": float(a.penalty),
            "chi2_after": float(a.chi2),
            "max_abs_shift_n": float(np.max(np.abs(a.sim_shift_n))) if a.sim_shift_n.size else 0.0,
            "note": "the corrected model is refitted jointly with the simulation curve's own error "
            "(z: shifts along its covariance's eigen-directions in units of their standard deviation, "
            "bounded to +-3; the penalty |z|^2 is in the after BIC)",
        },
    }


def build_doc(al: Aligned, signals: list[Signal], dg: Diagnosis) -> dict[str, Any]:
    """The report.json document (fixed keys plus context)."""
    return {
        "mismatch": _mismatch(signals, dg),
        "effect": _effect(al, dg, signals),
        "fit": _fit(dg),
        "inputs": {
            "sim": {"path": al.sim.source, "kind": al.sim.kind, "cycles": len(al.sim.cycles)},
            "real": {"path": al.real.source, "kind": al.real.kind, "cycles": len(al.real.cycles)},
            "excluded_setpoints_kpa": al.excluded_setpoints_kpa,
            "messages": al.messages,
        },
        "repeat_scatter_n": float(al.repeat_std_n),
        "candidates": {
            name: {
                "bic": float(f.bic),
                "rmse_n": float(f.rmse_n),
                "cv_rmse_n": float(f.cv_rmse),
                "observable": f.observable,
                "signature_ok": bool(f.signature_ok),
                "values": [float(v) for v in f.values],
            }
            for name, f in dg.fits.items()
        },
    }


def _corrected_curve(al: Aligned, dg: Diagnosis) -> tuple[np.ndarray, np.ndarray] | None:
    if dg.after is None:
        return None
    c = al.cycles
    mean = c.assign(pred=dg.after.prediction).groupby("setpoint_kpa")["pred"].mean()
    return mean.index.to_numpy(), mean.to_numpy()


def figures(al: Aligned, dg: Diagnosis, out: Path) -> dict[str, Path]:
    """Sim vs real vs corrected over vacuum, residuals before/after, trace overlay when trace-level."""
    paths: dict[str, Path] = {}
    c = al.cycles
    sp = np.sort(c["setpoint_kpa"].unique())
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    ax.scatter(c["setpoint_kpa"], c["peak_force_n"], s=10, color="0.5", label="recording (repeats)")
    med = c.groupby("setpoint_kpa")["peak_force_n"].median()
    ax.plot(med.index, med.to_numpy(), "ks-", label="recording median")
    ax.errorbar(
        al.curve.setpoints_kpa,
        al.curve.mean_n,
        yerr=al.curve.std_n,
        fmt="o--",
        color="#4c72b0",
        capsize=3,
        label="simulation mean ± std",
    )
    corr = _corrected_curve(al, dg)
    if corr is not None:
        ax.plot(corr[0], corr[1], "-", color="#c44e52", lw=2, label=f"corrected: {dg.name}")
    ax.set_xlabel("vacuum below ambient [kPa]")
    ax.set_ylabel("holding force [N]")
    ax.set_title(f"simulation vs recording vs corrected model (verdict: {dg.name})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths["comparison"] = out / "comparison.png"
    fig.savefig(paths["comparison"])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    before = c["peak_force_n"] - dg.none_fit.prediction
    ax.scatter(c["setpoint_kpa"] - 0.6, before, s=10, color="#4c72b0", label="before (recording - sim)")
    if corr is not None and dg.after is not None:
        after = c["peak_force_n"] - dg.after.prediction
        ax.scatter(c["setpoint_kpa"] + 0.6, after, s=10, color="#c44e52", label=f"after ({dg.name})")
    ax.axhline(0, color="k", lw=0.8)
    s = c.groupby("setpoint_kpa")["peak_force_n"].std(ddof=1).reindex(sp).to_numpy()
    ax.fill_between(sp, -s, s, color="0.85", label="± repeat scatter", zorder=0)
    ax.set_xlabel("vacuum below ambient [kPa]")
    ax.set_ylabel("residual [N]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths["residuals"] = out / "residuals.png"
    fig.savefig(paths["residuals"])
    plt.close(fig)

    if al.real_has_traces:
        paths["traces"] = _trace_overlay(al, out / "traces.png")
    return paths


def _trace_overlay(al: Aligned, path: Path) -> Path:
    """Lift phase on physical axes: force vs lift displacement and pressure vs time in phase 6."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), dpi=110)
    sps_ = np.sort(al.cycles["setpoint_kpa"].unique())
    pick = sps_[np.argmin(np.abs(sps_ - 0.75 * sps_.max()))]
    for data, color, label in ((al.real, "#c44e52", "recording"), (al.sim, "#4c72b0", "simulation")):
        if not data.has_traces or data.traces is None:
            continue
        tr = data.traces
        avail = np.sort(tr["setpoint_kpa"].unique())
        sp = avail[np.argmin(np.abs(avail - pick))]
        sel = tr[(tr["setpoint_kpa"] == sp) & (tr["phase"] == 6)]
        for i, (_, g) in enumerate(sel.groupby("repeat")):
            x0 = g["position_mm"].iloc[0]
            t0 = g["t_s"].iloc[0]
            lab = f"{label} {sp:g} kPa" if i == 0 else None
            a1.plot(x0 - g["position_mm"], g["force_n"], color=color, lw=0.7, alpha=0.6, label=lab)
            a2.plot(g["t_s"] - t0, g["pressure_kpa"], color=color, lw=0.7, alpha=0.6, label=lab)
    a1.set_xlabel("lift displacement from start of phase 6 [mm]")
    a1.set_ylabel("force [N]")
    a2.set_xlabel("time in phase 6 [s]")
    a2.set_ylabel("vacuum [kPa]")
    for a in (a1, a2):
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def markdown(doc: dict[str, Any], paths: dict[str, Path]) -> str:
    """report.md: what differs, where, the physical explanation, parameters, before/after."""
    m, e, f = doc["mismatch"], doc["effect"], doc["fit"]
    lines = ["# jamrig reconcile report", ""]
    lines += [
        f"- simulation: `{doc['inputs']['sim']['path']}` ({doc['inputs']['sim']['kind']}, "
        f"{doc['inputs']['sim']['cycles']} cycles)",
        f"- recording: `{doc['inputs']['real']['path']}` ({doc['inputs']['real']['kind']}, "
        f"{doc['inputs']['real']['cycles']} cycles)",
    ]
    lines += [f"- note: {msg}" for msg in doc["inputs"]["messages"]]
    lines += ["", "## What differs and where", ""]
    if m["detected"]:
        rng = f"{m['pressure_kpa'][0]:g}–{m['pressure_kpa'][1]:g} kPa" if m["pressure_kpa"] else "all setpoints"
        lines += [
            f"Signal **{m['signal']}** ({m['feature']}), phase {m['phase']}, vacuum {rng}, "
            f"repeats {m['repeats'] or 'all'}: {m['significance']:.1f} σ against the recording's "
            "repeat-to-repeat scatter.",
            "",
            m["description"],
        ]
    else:
        lines += ["No significant mismatch: every signal is within the recording's repeat scatter."]
    lines += [
        "",
        "| signal | feature | phase | vacuum range [kPa] | significance [σ] | detected |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for s in m["all_signals"]:
        lines.append(
            f"| {s['signal']} | {s['feature']} | {s['phase']} | {s['pressure_kpa'] or '-'} | "
            f"{s['significance']:.1f} | {'yes' if s['detected'] else 'no'} |"
        )
    lines += ["", f"## Verdict: `{e['name']}`", "", e["explanation"], ""]
    if e.get("onset_kpa") is not None:
        lines += [f"Onset located at **{e['onset_kpa']:.1f} kPa**.", ""]
    if e["parameters"]:
        lines += ["| parameter | value | stderr | unit | meaning |", "| --- | --- | --- | --- | --- |"]
        for k, v in e["parameters"].items():
            lines.append(f"| {k} | {v['value']:.4g} | {v['stderr']:.2g} | {v['unit']} | {v['meaning']} |")
        lines.append("")
    if e["alternatives"]:
        lines += [
            "Alternatives (ΔBIC relative to the choice): "
            + ", ".join(f"{a['name']} ({a['delta_bic']:+.1f})" for a in e["alternatives"])
        ]
    lines += [
        "",
        "Reasoning: " + "; ".join(e.get("reasons", [])),
        "",
        "## Fit before / after",
        "",
        "| | RMSE [N] | BIC |",
        "| --- | --- | --- |",
        f"| simulation as is | {f['before']['rmse_n']:.4g} | {f['before']['bic']:.1f} |",
        f"| corrected | {f['after']['rmse_n']:.4g} | {f['after']['bic']:.1f} |",
        "",
        f"Recording repeat scatter (pooled std): {doc['repeat_scatter_n']:.4g} N.",
        *(
            [
                "",
                "The corrected model is refitted jointly with the simulation curve's own estimation error "
                "(the simulated curve may move along its covariance, penalised by its own chi-square "
                f"{f['sim_curve_shift']['penalty_chi2']:.2f}; largest shift "
                f"{f['sim_curve_shift']['max_abs_shift_n']:.3g} N).",
            ]
            if "sim_curve_shift" in f
            else []
        ),
        "",
        "## Figures",
        "",
    ]
    lines += [f"![{k}]({p.name})" for k, p in paths.items()]
    return "\n".join(lines) + "\n"


def write_report(al: Aligned, signals: list[Signal], dg: Diagnosis, out_dir: Path) -> Report:
    """Write report.json, report.md and the figures."""
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = build_doc(al, signals, dg)
    paths = figures(al, dg, out_dir)
    (out_dir / "report.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    (out_dir / "report.md").write_text(markdown(doc, paths))
    paths["json"] = out_dir / "report.json"
    paths["md"] = out_dir / "report.md"
    return Report(doc=doc, paths=paths)
