"""Named physics inside the DEM: the reconcile candidates that have a deck-level form, switched on with
`jamrig dem --effect NAME:param=value,...` or `--effects-from report.json` (reconcile's named effects with their
fitted parameters) and recorded in the recording's provenance.

An effect's meaning and parameter names are reconcile's (`jamrig_analysis.reconcile.candidates`); this module
only says how each acts on the deck:

- pressure_offset (offset_kpa): the gauge reads true + offset, so the membrane carries setpoint - offset;
- jamming_threshold (threshold_kpa): below the threshold the grains do not jam: no confining pressure;
- pressure_leak (leak_rate_per_s): the membrane pressure decays as exp(-rate t) while the cube is pulled out.

The recorded setpoint stays the nominal one (what the rig's gauge would read).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

# effect -> (its parameters the deck uses, each required)
DECK_FORMS: dict[str, tuple[str, ...]] = {
    "pressure_offset": ("offset_kpa",),
    "jamming_threshold": ("threshold_kpa",),
    "pressure_leak": ("leak_rate_per_s",),
}


class EffectError(ValueError):
    """An effect the DEM cannot apply (unknown, no deck form yet, missing or impossible parameters)."""


@dataclass(frozen=True)
class DemEffect:
    """One effect switched on in the DEM, with the parameters its deck form uses."""

    name: str
    params: dict[str, float] = field(default_factory=dict)

    def label(self) -> str:
        return self.name + ":" + ",".join(f"{k}={v:g}" for k, v in self.params.items())


def _check(name: str, params: dict[str, float], source: str) -> DemEffect:
    from jamrig_analysis.reconcile.candidates import CANDIDATE_NAMES, candidate

    if name not in CANDIDATE_NAMES:
        raise EffectError(f"{source}: unknown effect {name!r}; reconcile's effects: {', '.join(CANDIDATE_NAMES)}")
    if name not in DECK_FORMS:
        raise EffectError(f"{source}: {name} has no DEM deck form yet; the DEM can apply "
                          f"{', '.join(DECK_FORMS)}")
    known = {p.name for p in candidate(name).params}
    unknown = sorted(set(params) - known)
    if unknown:
        raise EffectError(f"{source}: {name} has no parameter {', '.join(unknown)}; its parameters: "
                          f"{', '.join(sorted(known))}")
    missing = [p for p in DECK_FORMS[name] if p not in params]
    if missing:
        raise EffectError(f"{source}: {name} in the DEM needs {', '.join(missing)} (e.g. "
                          f"{name}:{DECK_FORMS[name][0]}=...)")
    used = {p: float(params[p]) for p in DECK_FORMS[name]}
    for p, v in used.items():
        if not math.isfinite(v) or v < 0.0:
            raise EffectError(f"{source}: {name} {p} = {v:g}: must be finite and >= 0")
    return DemEffect(name, used)


def parse_effect(text: str) -> DemEffect:
    """`NAME:param=value,param=value` (the --effect syntax)."""
    name, _, rest = text.partition(":")
    params: dict[str, float] = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq:
            raise EffectError(f"--effect {text!r}: write parameters as name=value, e.g. pressure_offset:offset_kpa=5")
        try:
            params[key.strip()] = float(value)
        except ValueError:
            raise EffectError(f"--effect {text!r}: {key.strip()} = {value!r} is not a number") from None
    return _check(name.strip(), params, f"--effect {text!r}")


def effects_from_report(path: str | Path) -> list[DemEffect]:
    """The named effects of a reconcile report.json with their fitted parameters."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise EffectError(f"--effects-from {p}: not a readable reconcile report.json ({exc})") from None
    effects = doc.get("effects") if isinstance(doc, dict) else None
    if not isinstance(effects, list):
        raise EffectError(f"--effects-from {p}: no 'effects' list (is it reconcile's report.json?)")
    if not effects:
        raise EffectError(f"--effects-from {p}: the report names no effect (verdict {doc.get('verdict')!r}): "
                          "nothing to put into the DEM")
    out = []
    for e in effects:
        params = {k: float(v["value"]) for k, v in (e.get("parameters") or {}).items()
                  if isinstance(v, dict) and v.get("value") is not None and math.isfinite(float(v["value"]))}
        out.append(_check(str(e.get("name")), {k: v for k, v in params.items() if k in DECK_FORMS.get(
            str(e.get("name")), ())}, f"--effects-from {p}"))
    return out


def check_combination(effects: list[DemEffect]) -> None:
    names = [e.name for e in effects]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise EffectError(f"effect {', '.join(twice)} given twice")


def applied_kpa(effects: list[DemEffect], setpoint_kpa: float) -> float:
    """The vacuum the membrane carries at a setpoint (kPa)."""
    if setpoint_kpa <= 0.0:
        return 0.0
    p = setpoint_kpa
    for e in effects:
        if e.name == "pressure_offset":
            p = max(p - e.params["offset_kpa"], 0.0)
    for e in effects:
        if e.name == "jamming_threshold" and p < e.params["threshold_kpa"]:
            p = 0.0
    return p


def leak_rate_per_s(effects: list[DemEffect]) -> float:
    """Decay rate of the membrane pressure during the cube's pull-out (0 without a leak)."""
    return sum(e.params["leak_rate_per_s"] for e in effects if e.name == "pressure_leak")


def provenance(effects: list[DemEffect]) -> str:
    """JSON of the effects as recorded in the file."""
    return json.dumps([{"name": e.name, "parameters": e.params} for e in effects])
