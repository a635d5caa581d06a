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

from jamrig.protocol.messages import Phase
from jamrig_analysis.reconcile.align import Aligned
from jamrig_analysis.reconcile.candidates import candidate
from jamrig_analysis.reconcile.diagnose import Diagnosis, EffectResult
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


UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_n_per_mm", "N/mm"),
    ("_n_per_s", "N/s"),
    ("_per_kpa", "1/kPa"),
    ("_per_s", "1/s"),
    ("_mm2", "mm^2"),
    ("_kpa", "kPa"),
    ("_mm_s", "mm/s"),
    ("_n", "N"),
)


def unit_of(name: str) -> str:
    """Unit of a parameter from its name's suffix (dimensionless when none matches)."""
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return "1"


def _mismatch(signals: list[Signal], dg: Diagnosis) -> dict[str, Any]:
    detected = [s for s in signals if s.detected]
    if dg.effects:
        wanted = {f for e in dg.effects for f in candidate(e.name).evidence} | {
            candidate(e.name).observable for e in dg.effects}
        preferred = [s for s in detected if s.feature in wanted]
        detected = preferred or detected
    main = max(detected, key=lambda s: s.significance) if detected else signals[0]
    return {
        "detected": bool([s for s in signals if s.detected]),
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


def _parameters(e: EffectResult) -> dict[str, Any]:
    fam = candidate(e.name)
    meanings = {p.name: (p.unit, p.meaning) for p in fam.params}
    out = {}
    for k, (v, err) in e.parameters.items():
        unit, meaning = meanings.get(k, (unit_of(k), k.replace("_", " ")))
        out[k] = {"value": float(v), "stderr": float(err), "unit": unit, "meaning": meaning}
    return out


def _effect_doc(e: EffectResult) -> dict[str, Any]:
    fam = candidate(e.name)
    return {
        "name": e.name,
        "form": e.form,
        "explanation": fam.explanation,
        "signature": fam.signature,
        "parameters": _parameters(e),
        "share": round(float(e.share), 4),
        "measured_on_traces": bool(e.measured),
        "notes": list(e.notes),
    }


def _onset_kpa(e: dict[str, Any]) -> float | None:
    for key in ("onset_kpa", "threshold_kpa"):
        if key in e["parameters"]:
            return float(e["parameters"][key]["value"])
    return None


def _effect(dg: Diagnosis, signals: list[Signal]) -> dict[str, Any]:
    alts = [{"name": n, "delta_score": round(float(d), 3), "delta_bic": round(float(d), 3)} for n, d in dg.alternatives]
    base = {"alternatives": alts, "reasons": dg.reasons, "caveats": list(dg.choice.caveats)}
    if dg.effects:
        doc = _effect_doc(dg.effects[0])
        doc.update(base)
        doc["onset_kpa"] = _onset_kpa(doc)
        return doc
    if dg.name == "none":
        expl = "the simulation explains the recording within its repeat-to-repeat scatter"
    elif dg.name == "insufficient_data":
        expl = ("no significant mismatch, but the data cannot support the verdict that the simulation explains "
                "the recording: needs " + "; ".join(dg.choice.needs))
    else:
        d = dg.discrepancy or {}
        expl = (
            "a significant mismatch that no candidate effect explains: " + str(d.get("text", signals[0].description))
            + ". " + "; ".join(dg.reasons)
        )
    return {"name": dg.name, "form": None, "explanation": expl, "parameters": {}, "onset_kpa": None,
            "needs": list(dg.choice.needs), **base}


def _fit(dg: Diagnosis) -> dict[str, Any]:
    # before and after weighted alike: by the recording's own repeat scatter (the sim curve's error is in the
    # after model's shift z and its penalty)
    before = {"rmse_n": float(dg.none_fit.rmse_n), "bic": float(dg.before_chi2), "chi2": float(dg.before_chi2)}
    if dg.after is None:
        return {"before": before, "after": dict(before), "after_kind": "none"}
    a = dg.after
    out: dict[str, Any] = {
        "before": before,
        "after": {"rmse_n": float(a.rmse_n), "bic": float(a.bic), "chi2": float(a.chi2 + a.penalty)},
        "after_kind": a.kind,
    }
    if a.kind != "joint":
        out["discrepancy"] = {
            "model": "Gaussian process over vacuum (constant x RBF + white noise, scikit-learn), fitted to the "
            "residuals by maximum marginal likelihood",
            "effective_df": float(a.discrepancy_df),
            "label": "non-parametric: describes the mismatch, names no physics",
        }
    if a.sim_shift_z.size:
        out["sim_curve_shift"] = {
            "z": [float(v) for v in a.sim_shift_z],
            "penalty_chi2": float(a.penalty),
            "chi2_after": float(a.chi2),
            "max_abs_shift_n": float(np.max(np.abs(a.sim_shift_n))) if a.sim_shift_n.size else 0.0,
            "note": "the corrected model is refitted jointly with the simulation curve's own error "
            "(z: shifts along its covariance's eigen-directions in units of their standard deviation, "
            "bounded to +-3; the penalty |z|^2 is in the after BIC)",
        }
    return out


def _observables(al: Aligned, dg: Diagnosis) -> list[dict[str, Any]]:
    """Every operating condition that differs between the campaigns: used, or why not."""
    c, sf = al.cycles, al.sim_features
    out: list[dict[str, Any]] = []

    def med(frame: Any, col: str) -> float | None:
        if col in frame and frame[col].notna().any():
            return float(np.nanmedian(frame[col]))
        return None

    vr = med(c, "lift_speed_mm_s") if al.real_has_traces else None
    vs = med(sf, "lift_speed_mm_s") if al.sim_has_traces else None
    rate = dg.choice.families.get("rate_dependence")
    out.append({
        "observable": "lift_speed_mm_s", "recording": vr, "simulation": vs,
        "ratio": (vr / vs) if vr and vs else None,
        "used": rate is not None and rate.excluded is None,
        "note": "by rate_dependence (force vs speed ratio)" if rate is not None and rate.excluded is None
        else (rate.excluded if rate is not None else ""),
    })
    fr = med(c, "sample_rate_hz") if al.real_has_traces else None
    fs = med(sf, "sample_rate_hz") if al.sim_has_traces else None
    note = "peaks are compared as sampled"
    k, v = med(c, "grip_stiffness_n_per_mm"), vr
    if fr and k and v:
        under = 0.5 * k * v / fr
        note = (f"a sampled peak reads low by about half a sample's rise: {under:.3g} N here "
                f"({under / al.repeat_std_n:.2g} x the repeat scatter)" if np.isfinite(al.repeat_std_n)
                and al.repeat_std_n > 0 else note)
    out.append({"observable": "sample_rate_hz", "recording": fr, "simulation": fs, "used": False, "note": note})
    reps = c.groupby("setpoint_kpa")["peak_force_n"].count()
    out.append({
        "observable": "repeats", "recording": [int(reps.min()), int(reps.max())],
        "simulation": [int(al.curve.count.min()), int(al.curve.count.max())], "used": True,
        "note": "the recording's repeat scatter and the simulation's seed scatter weight every test"
        + (f"; too few: needs {'; '.join(dg.choice.needs)}" if dg.choice.needs else ""),
    })
    out.append({
        "observable": "setpoints_kpa", "recording": sorted(float(s) for s in c["setpoint_kpa"].unique()),
        "simulation": [float(s) for s in al.curve.setpoints_kpa], "used": True,
        "note": "; ".join(al.messages) or "the same setpoints",
    })
    unusable = {n: ff.excluded for n, ff in dg.choice.families.items() if ff.excluded and ff.family.vocabulary}
    out.append({
        "observable": "traces", "recording": al.real_has_traces, "simulation": al.sim_has_traces, "used": True,
        "note": "; ".join(f"{n}: {why}" for n, why in unusable.items()) or "every candidate could be fitted",
    })
    return out


def build_doc(al: Aligned, signals: list[Signal], dg: Diagnosis) -> dict[str, Any]:
    """The report.json document (fixed keys plus context)."""
    doc: dict[str, Any] = {
        "verdict": dg.name,
        "mismatch": _mismatch(signals, dg),
        "effect": _effect(dg, signals),
        "effects": [_effect_doc(e) for e in dg.effects],
        "fit": _fit(dg),
        "discrepancy": dg.discrepancy,
        "observables": _observables(al, dg),
        "inputs": {
            "sim": {"path": al.sim.source, "kind": al.sim.kind, "cycles": len(al.sim.cycles)},
            "real": {"path": al.real.source, "kind": al.real.kind, "cycles": len(al.real.cycles)},
            "excluded_setpoints_kpa": al.excluded_setpoints_kpa,
            "messages": al.messages,
        },
        "repeat_scatter_n": float(al.repeat_std_n),
        "candidates": {
            name: {
                "vocabulary": ff.family.vocabulary,
                "observable": ff.family.observable,
                "excluded": ff.excluded or ff.signature_failed,
                "evidence_sigma": float(ff.evidence_z),
                "best_form": ff.best.forms[0] if ff.best is not None else None,
                "bic": float(ff.best.bic) if ff.best is not None else None,
                "effective_df": float(ff.best.df) if ff.best is not None else None,
                "rmse_n": float(ff.best.rmse_n) if ff.best is not None else None,
                "forms": {f.forms[0]: {"bic": float(f.bic), "df": float(f.df)} for f in ff.forms},
            }
            for name, ff in dg.choice.families.items()
        },
        "models": [{"model": m.label, "score": float(s), "bic": float(m.bic)} for s, m in dg.choice.ranked[:8]],
    }
    return doc


def after_label(dg: Diagnosis) -> str:
    """What the corrected curve is: the named effects, and whether a non-parametric discrepancy is added."""
    if dg.after is None:
        return "none"
    names = " + ".join(e.name for e in dg.effects)
    if dg.after.kind == "discrepancy":
        return "non-parametric discrepancy (GP)"
    if dg.after.kind == "joint+discrepancy":
        return f"{names} + non-parametric discrepancy"
    return names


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
        ax.plot(corr[0], corr[1], "-", color="#c44e52", lw=2, label=f"corrected: {after_label(dg)}")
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
        ax.scatter(c["setpoint_kpa"] + 0.6, after, s=10, color="#c44e52", label=f"after ({after_label(dg)})")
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
        sel = tr[(tr["setpoint_kpa"] == sp) & (tr["phase"] == Phase.LIFT)]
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


def _param_rows(params: dict[str, Any]) -> list[str]:
    rows = ["| parameter | value | stderr | unit | meaning |", "| --- | --- | --- | --- | --- |"]
    for k, v in params.items():
        rows.append(f"| {k} | {v['value']:.4g} | {v['stderr']:.2g} | {v['unit']} | {v['meaning']} |")
    return rows


def markdown(doc: dict[str, Any], paths: dict[str, Path]) -> str:
    """report.md: what differs, where, the physical explanation(s), parameters, before/after, conditions."""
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
    lines += ["", f"## Verdict: `{doc['verdict']}`", ""]
    if doc["effects"]:
        for i, eff in enumerate(doc["effects"]):
            head = "Primary effect" if i == 0 else "Second effect"
            lines += [
                f"### {head}: `{eff['name']}` ({eff['form']} form, {eff['share']:.0%} of the improvement)",
                "",
                eff["explanation"] + ".",
                "",
                f"Signature: {eff['signature']}.",
                "",
            ]
            if eff["parameters"]:
                lines += [*_param_rows(eff["parameters"]), ""]
            lines += [f"- {n}" for n in eff["notes"]]
            lines.append("")
    else:
        lines += [e["explanation"], ""]
    for cav in e.get("caveats", []):
        lines += [f"**Caveat:** {cav}.", ""]
    if doc.get("discrepancy"):
        d = doc["discrepancy"]
        lines += ["### The discrepancy in physical terms", "", d["text"] + ".", ""]
    if e["alternatives"]:
        lines += [
            "Alternatives (Δscore relative to the best model): "
            + ", ".join(f"{a['name']} ({a['delta_score']:+.1f})" for a in e["alternatives"]),
            "",
        ]
    lines += [
        "Reasoning: " + "; ".join(e.get("reasons", [])),
        "",
        "## Fit before / after",
        "",
        "| | RMSE [N] | BIC |",
        "| --- | --- | --- |",
        f"| simulation as is | {f['before']['rmse_n']:.4g} | {f['before']['bic']:.1f} |",
        f"| corrected ({f['after_kind']}) | {f['after']['rmse_n']:.4g} | {f['after']['bic']:.1f} |",
        "",
        f"Recording repeat scatter (pooled std): {doc['repeat_scatter_n']:.4g} N.",
    ]
    if "sim_curve_shift" in f:
        lines += [
            "",
            "The corrected model is refitted jointly with the simulation curve's own estimation error "
            "(the simulated curve may move along its covariance, penalised by its own chi-square "
            f"{f['sim_curve_shift']['penalty_chi2']:.2f}; largest shift "
            f"{f['sim_curve_shift']['max_abs_shift_n']:.3g} N).",
        ]
    if "discrepancy" in f:
        lines += ["", f"The corrected curve includes a {f['discrepancy']['model']} "
                  f"({f['discrepancy']['effective_df']:.1f} effective parameters): {f['discrepancy']['label']}."]
    lines += ["", "## Operating conditions compared", "", "| observable | recording | simulation | used | note |",
              "| --- | --- | --- | --- | --- |"]
    for o in doc["observables"]:
        lines.append(f"| {o['observable']} | {_fmt(o['recording'])} | {_fmt(o['simulation'])} | "
                     f"{'yes' if o['used'] else 'no'} | {o['note']} |")
    if paths:
        lines += ["", "## Figures", ""]
        lines += [f"![{k}]({p.name})" for k, p in paths.items()]
    return "\n".join(lines) + "\n"


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "-" if v is None else str(v)


def write_report(al: Aligned, signals: list[Signal], dg: Diagnosis, out_dir: Path, with_figures: bool = True
                 ) -> Report:
    """Write report.json, report.md and (unless with_figures is False) the figures."""
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = build_doc(al, signals, dg)
    paths = figures(al, dg, out_dir) if with_figures else {}
    (out_dir / "report.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    (out_dir / "report.md").write_text(markdown(doc, paths))
    paths["json"] = out_dir / "report.json"
    paths["md"] = out_dir / "report.md"
    return Report(doc=doc, paths=paths)
