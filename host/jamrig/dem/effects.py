"""Named physics inside the DEM: the reconcile candidates that have a deck-level form, switched on with
`jamrig dem --effect NAME:param=value,...` or `--effects-from report.json` (reconcile's named effects with their
fitted parameters) and recorded in the recording's provenance.

An effect's meaning and parameter names are reconcile's (`jamrig_analysis.reconcile.candidates`); this module
only says how each acts on the deck:

- pressure_offset (offset_kpa): the gauge reads true + offset, so the membrane carries setpoint - offset;
- jamming_threshold (threshold_kpa): below the threshold the grains do not jam: no confining pressure;
- pressure_leak (leak_rate_per_s): the membrane pressure decays as exp(-rate t) while the cube is pulled out;
- membrane_stretch (onset_kpa with decay_kpa or loss_at_top): the membrane's friction on the cube (the cube is its
  own atom type) falls as exp(-(p - onset) / decay) above the onset, per setpoint; from loss_at_top the decay is the
  one that loses that fraction at the campaign's highest setpoint;
- seal_suction (sealed_area_mm2, optional onset_kpa): the sealed membrane pulls the cube into the bed with
  membrane pressure x sealed area until it peels off (deck.SEAL_TRAVEL_BEADS of pull-out), a force between
  membrane and cube that no grain carries. The area is the full sealed area from zero vacuum, or, with an
  onset, grows linearly from the onset to the highest setpoint;
- frame_compliance (frame_stiffness_n_per_mm): the cube hangs on its drive through the frame and load cell, a spring
  of that stiffness (with a damper that lets it settle within deck.FRAME_SETTLE_FRACTION of the pull-out), so the
  cube lags the drive by the spring's stretch while the grains hold it and catches up after the release; the
  recorded position stays the drive's, the recorded force the cube's;
- packing_history (no parameter): each insertion seed's cycles run one after another on the same bed, in the
  campaign's setpoint order (each pressure run starts from the previous cycle's restart file, vented with the cube
  back in), so any memory of earlier vacuum is the grains' own; reconcile's gain or memory parameters are not used.

The recorded setpoint stays the nominal one (what the rig's gauge would read).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

# effect -> the parameter sets its deck form accepts, the first complete one used (each set's parameters required)
DECK_FORMS: dict[str, tuple[tuple[str, ...], ...]] = {
    "pressure_offset": (("offset_kpa",),),
    "jamming_threshold": (("threshold_kpa",),),
    "pressure_leak": (("leak_rate_per_s",),),
    "membrane_stretch": (("onset_kpa", "decay_kpa"), ("onset_kpa", "loss_at_top")),
    "seal_suction": (("sealed_area_mm2", "onset_kpa"), ("sealed_area_mm2",)),
    "frame_compliance": (("frame_stiffness_n_per_mm",),),
    "packing_history": ((),),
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
    form = next((f for f in DECK_FORMS[name] if all(p in params for p in f)), None)
    if form is None:
        first = DECK_FORMS[name][0]
        alternatives = " or ".join("+".join(f) for f in DECK_FORMS[name])
        raise EffectError(f"{source}: {name} in the DEM needs {alternatives} (e.g. "
                          f"{name}:{','.join(p + '=...' for p in first)})")
    used = {p: float(params[p]) for p in form}
    for p, v in used.items():
        if not math.isfinite(v) or v < 0.0:
            raise EffectError(f"{source}: {name} {p} = {v:g}: must be finite and >= 0")
    if used.get("decay_kpa", 1.0) <= 0.0:
        raise EffectError(f"{source}: {name} decay_kpa must be > 0")
    if used.get("frame_stiffness_n_per_mm", 1.0) <= 0.0:
        raise EffectError(f"{source}: {name} frame_stiffness_n_per_mm must be > 0 (a frame of no stiffness holds "
                          "nothing)")
    if not used.get("loss_at_top", 0.0) < 1.0:
        raise EffectError(f"{source}: {name} loss_at_top = {used['loss_at_top']:g}: must be below 1 (a membrane that "
                          "loses all its friction has no finite decay)")
    return DemEffect(name, used)


def deck_params(name: str) -> set[str]:
    """Every parameter some deck form of `name` uses."""
    return {p for form in DECK_FORMS.get(name, ()) for p in form}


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
        name = str(e.get("name"))
        out.append(_check(name, {k: v for k, v in params.items() if k in deck_params(name)}, f"--effects-from {p}"))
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


def cube_friction_factor(effects: list[DemEffect], applied_kpa_: float, top_kpa: float) -> float:
    """Membrane-cube friction relative to the plain DEM's at a membrane vacuum (1 without membrane_stretch)."""
    factor = 1.0
    for e in effects:
        if e.name != "membrane_stretch":
            continue
        onset = e.params["onset_kpa"]
        if "decay_kpa" in e.params:
            decay = e.params["decay_kpa"]
        else:
            loss = e.params["loss_at_top"]
            if loss <= 0.0 or top_kpa <= onset:
                continue
            decay = (top_kpa - onset) / -math.log(1.0 - loss)
        factor *= math.exp(-max(applied_kpa_ - onset, 0.0) / decay)
    return factor


def sealed_area_mm2(effects: list[DemEffect], applied_kpa_: float, top_kpa: float) -> float:
    """Sealed membrane area on the cube at a membrane vacuum (0 without seal_suction or without vacuum)."""
    area = 0.0
    if applied_kpa_ <= 0.0:
        return area
    for e in effects:
        if e.name != "seal_suction":
            continue
        full, onset = e.params["sealed_area_mm2"], e.params.get("onset_kpa", 0.0)
        if onset <= 0.0:
            area += full
        elif top_kpa > onset:
            area += full * min(max((applied_kpa_ - onset) / (top_kpa - onset), 0.0), 1.0)
        elif applied_kpa_ >= onset:
            area += full
    return area


def frame_stiffness_n_per_m(effects: list[DemEffect]) -> float:
    """Stiffness of the frame between the cube and its drive (inf without frame_compliance: a rigid drive)."""
    compliance = sum(1.0 / (e.params["frame_stiffness_n_per_mm"] * 1000.0) for e in effects
                     if e.name == "frame_compliance")
    return 1.0 / compliance if compliance > 0.0 else math.inf


def consecutive_cycles(effects: list[DemEffect]) -> bool:
    """Cycles of one seed run on one bed, one after another (packing_history)."""
    return any(e.name == "packing_history" for e in effects)


def provenance(effects: list[DemEffect]) -> str:
    """JSON of the effects as recorded in the file."""
    return json.dumps([{"name": e.name, "parameters": e.params} for e in effects])
