"""`jamrig reconcile --sim dem.h5 --real rig.h5 --out DIR --resimulate`: the loop from a named effect back into the
simulation. Reconcile names the effect(s) and fits their parameters; the DEM campaign the simulation recording
came from is run again with those effects inside (effects.py), from the campaign, scale, seeds and ranks stored in
the recording; the new DEM recording is reconciled against the same real one. The answer compares three models of
the recording: the plain DEM, the DEM plus reconcile's analytic correction, and the DEM with the physics inside.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py

from jamrig.dem.effects import DECK_FORMS, DemEffect, EffectError, effects_from_report
from jamrig.dem.simulate import run_dem

RESIMULATED = "resimulated.h5"
RESULT = "resimulate.json"


@dataclass(frozen=True)
class DemProvenance:
    """How a DEM recording was made: its campaign file's text, scale, seeds, ranks and effects."""

    campaign_toml: str
    scale: str
    seeds: int
    ranks: int
    effects: list[DemEffect]


def provenance_of(path: str | Path) -> DemProvenance:
    """The DEM provenance stored in a `jamrig dem` recording; EffectError for anything else."""
    p = Path(path)
    try:
        with h5py.File(p, "r") as f:
            if f.attrs.get("backend") != "dem" or "dem" not in f:
                raise EffectError(f"--resimulate needs the simulation to be a `jamrig dem` recording; {p} is "
                                  f"backend {f.attrs.get('backend')!r}")
            g = f["dem"]
            model = json.loads(g["model"][()].decode() if isinstance(g["model"][()], bytes) else g["model"][()])
            effects = json.loads(str(g.attrs.get("effects", "[]")) or "[]")
            return DemProvenance(
                campaign_toml=str(f.attrs["campaign_toml"]), scale=str(g.attrs["scale"]),
                seeds=int(model["n_seeds"]), ranks=int(g.attrs.get("ranks", 1)),
                effects=[DemEffect(e["name"], {k: float(v) for k, v in e["parameters"].items()}) for e in effects])
    except OSError as exc:
        raise EffectError(f"--resimulate needs the simulation to be a `jamrig dem` recording; {p} is not an HDF5 "
                          f"recording ({exc})") from None


def _row(fit: dict[str, Any], extra_params: int = 0, n: int = 0) -> dict[str, float]:
    bic = float(fit["bic"]) + (extra_params * math.log(n) if extra_params and n > 0 else 0.0)
    return {"rmse_n": float(fit["rmse_n"]), "bic": bic}


def resimulate(sim_path: str | Path, real_path: str | Path, out_dir: str | Path, first: dict[str, Any],
               progress: bool = True) -> dict[str, Any]:
    """Runs the loop after a first reconcile (`first` = its report.json document, written in out_dir); writes
    out_dir/resimulated.h5, out_dir/resimulated/ (the second reconcile) and out_dir/resimulate.json."""
    from jamrig_analysis.reconcile import reconcile

    out = Path(out_dir)
    prov = provenance_of(sim_path)
    named = [e["name"] for e in first.get("effects", [])]
    if not named:
        raise EffectError(f"--resimulate: reconcile named no effect (verdict {first.get('verdict')!r}): there is no "
                          "physics to put into the DEM")
    missing = [n for n in named if n not in DECK_FORMS]
    if missing:
        raise EffectError(f"--resimulate: {', '.join(missing)} has no DEM deck form yet (the DEM can apply "
                          f"{', '.join(DECK_FORMS)}); the analytic correction in {out / 'report.json'} stands")
    effects = [*prov.effects, *effects_from_report(out / "report.json")]
    campaign = out / "resimulate-campaign.toml"
    campaign.write_text(prov.campaign_toml)
    dem_out = out / RESIMULATED
    if dem_out.exists():
        dem_out.unlink()  # this folder's own product of an earlier loop
    run_dem(campaign, dem_out, scale=prov.scale, np=prov.ranks, seeds=prov.seeds, progress=progress,
            effects=effects)
    second = reconcile(dem_out, real_path, out / "resimulated").doc
    n = int(first["inputs"]["real"]["cycles"])
    k = sum(len(e.params) for e in effects) - sum(len(e.params) for e in prov.effects)
    doc = {
        "effects": [{"name": e.name, "parameters": e.params} for e in effects],
        "dem": {"scale": prov.scale, "seeds": prov.seeds, "ranks": prov.ranks, "recording": str(dem_out)},
        "models": {
            "plain_dem": _row(first["fit"]["before"]),
            "dem_plus_correction": _row(first["fit"]["after"]),
            "dem_with_physics": _row(second["fit"]["before"], k, n),
        },
        "verdict_after": second["verdict"],
        "bic_note": (f"the DEM with the physics inside carries the {k} fitted parameter(s) in its BIC (k ln n, n = "
                     f"{n} cycles); the corrected model's BIC counts its own effective parameters"),
    }
    (out / RESULT).write_text(json.dumps(doc, indent=2) + "\n")
    return doc


def lines(doc: dict[str, Any]) -> list[str]:
    """The three-way comparison for the terminal."""
    m = doc["models"]
    out = ["resimulated with " + ", ".join(f"{e['name']}(" + ", ".join(f"{k}={v:.3g}" for k, v in
                                                                       e["parameters"].items()) + ")"
                                             for e in doc["effects"]) + f": {doc['dem']['recording']}"]
    for key, label in (("plain_dem", "plain DEM"), ("dem_plus_correction", "DEM + analytic correction"),
                       ("dem_with_physics", "DEM with the physics inside")):
        out.append(f"  {label:30s} RMSE {m[key]['rmse_n']:.3g} N, BIC {m[key]['bic']:.1f}")
    out.append(f"  reconcile of the resimulated DEM against the recording: {doc['verdict_after']}")
    return out
