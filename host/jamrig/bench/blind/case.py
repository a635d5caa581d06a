"""Assemble one blind case: draw kind, shape, rigs and effects, scale the effects, render both campaigns."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from .effects import EffectModel, draw_vocabulary
from .law import draw_law
from .model import CASE_KINDS, KIND_SHARES, OOV_KINDS, TRUTH_COLUMNS, VOCABULARY, BlindCase, TrueEffect
from .mods import Modifiers
from .oov import draw_oov
from .physics import Solution, solve
from .rig import SideRig, draw_side
from .shape import Shape, draw_shape, make_rate_visible, make_traces_visible
from .strength import Reference, combined_mods, scale_to_target, sigma_n
from .traces import render

TARGET_RANGE = (10.0, 3000.0)
STREAM_KIND, STREAM_SHAPE, STREAM_RIG, STREAM_EFFECTS, STREAM_REAL_NOISE, STREAM_SIM_NOISE = range(6)


def _rng(seed: int, index: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index), stream]))


def draw_kind(index: int, seed: int) -> str:
    """The case kind draw_case(index, seed) draws when no kind is forced (cheap)."""
    rng = _rng(seed, index, STREAM_KIND)
    return CASE_KINDS[int(rng.choice(len(CASE_KINDS), p=np.asarray(KIND_SHARES)))]


def _resolve_kind(index: int, seed: int, kind: str | None, effect: str | None) -> str:
    if kind is None:
        if effect is None:
            return draw_kind(index, seed)
        return "oov" if effect in OOV_KINDS else "single"
    if kind not in CASE_KINDS:
        raise ValueError(f"unknown case kind {kind!r}; expected one of {CASE_KINDS}")
    return kind


def _effect_names(kind: str, effect: str | None, rng: np.random.Generator) -> list[str]:
    if effect is not None:
        known = OOV_KINDS if kind == "oov" else VOCABULARY
        if kind == "none" or effect not in known:
            raise ValueError(f"effect {effect!r} cannot be forced in a {kind!r} case")
    if kind == "none":
        return []
    if kind == "oov":
        return [effect or OOV_KINDS[int(rng.integers(len(OOV_KINDS)))]]
    first = effect or VOCABULARY[int(rng.integers(len(VOCABULARY)))]
    if kind == "single":
        return [first]
    others = [name for name in VOCABULARY if name != first]
    return [first, others[int(rng.integers(len(others)))]]


def _make_travel_fit(rig: SideRig, sol: Solution) -> bool:
    """Lower the cube (a longer gap) if a lift would have to pass the top reference; True when changed."""
    need = float(np.max(sol.end_mm - rig.indent_mm)) + 0.5
    if need <= rig.gap_mm:
        return False
    rig.gap_mm = need
    return True


def _truth(rig: SideRig, ref: Reference, sol: Solution) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "setpoint_kpa": rig.setpoint_kpa.astype(float),
            "repeat": rig.repeat.astype(np.int64),
            "run_index": np.arange(1, rig.n + 1, dtype=np.int64),
            "true_vacuum_kpa": sol.peak_vacuum_kpa,
            "force_without_n": ref.force_n,
            "force_with_n": sol.peak_n,
            "sigma_n": sigma_n(rig),
        },
        columns=list(TRUTH_COLUMNS),
    )


def build_case(
    index: int,
    seed: int,
    kind: str | None = None,
    effect: str | None = None,
    *,
    target: float | None = None,
    shape_overrides: dict[str, object] | None = None,
) -> BlindCase:
    """draw_case with two test hooks: a fixed target delta-chi2 for every effect, and overrides of the shape."""
    kind = _resolve_kind(index, seed, kind, effect)
    shape: Shape = draw_shape(_rng(seed, index, STREAM_SHAPE))
    if shape_overrides:
        shape = replace(shape, **shape_overrides)  # type: ignore[arg-type]
    rng_e = _rng(seed, index, STREAM_EFFECTS)
    names = _effect_names(kind, effect, rng_e)
    if "rate_dependence" in names:
        shape = make_rate_visible(shape, rng_e)
    if "frame_compliance" in names:
        shape = make_traces_visible(shape)
    rng_r = _rng(seed, index, STREAM_RIG)
    law = draw_law(rng_r, shape.sim_law, shape.grain)
    real = draw_side(rng_r, shape, law, real=True)
    sim = draw_side(rng_r, shape, law, real=False)
    ratio = shape.real_lift_speed_mm_s / shape.sim_lift_speed_mm_s

    models: list[EffectModel] = [
        draw_oov(name, rng_e, real) if name in OOV_KINDS else draw_vocabulary(name, rng_e, real, ratio)
        for name in names
    ]
    lo, hi = np.log(TARGET_RANGE[0]), np.log(TARGET_RANGE[1])
    targets = [float(target) if target is not None else float(np.exp(rng_e.uniform(lo, hi))) for _ in models]
    _make_travel_fit(real, solve(real, Modifiers(), actual=True))
    for _ in range(3):  # an effect that lengthens the lift (compliance, suction) may need a longer gap: rescale
        ref = Reference.of(real, compare_stiffness=shape.sim_has_traces)
        status = [scale_to_target(ref, m, t, shape.real_has_traces) for m, t in zip(models, targets, strict=True)]
        mods = combined_mods(models)
        real_sol = solve(real, mods, actual=True)
        if not _make_travel_fit(real, real_sol):
            break
    else:
        ref = Reference.of(real, compare_stiffness=shape.sim_has_traces)
        real_sol = solve(real, mods, actual=True)
    effects: list[TrueEffect] = []
    for i, (m, t, st) in enumerate(zip(models, targets, status, strict=True)):
        single = Modifiers()
        m.apply(single)
        d_force, d_trace, _ = ref.chi2(single)
        seen = shape.real_has_traces and m.trace_observable
        added = float("nan")
        if len(models) > 1:
            a_force, a_trace, _ = ref.chi2(mods, base=combined_mods(models[:i] + models[i + 1 :]))
            added = a_force + (a_trace if seen else 0.0)
        effects.append(TrueEffect(m.name, m.form, m.params(), d_force, d_trace if seen else 0.0, t, st != "ok",
                                  added))
    truth = _truth(real, ref, solve(real, mods))

    real_noise = _rng(seed, index, STREAM_REAL_NOISE)
    real_traces, real_summary = render(real, real_sol, mods, real_noise, shape.real_has_traces)
    sim_mods = Modifiers()
    sim_sol = solve(sim, sim_mods, actual=True)
    if _make_travel_fit(sim, sim_sol):
        sim_sol = solve(sim, sim_mods, actual=True)
    sim_traces, sim_summary = render(sim, sim_sol, sim_mods, _rng(seed, index, STREAM_SIM_NOISE), shape.sim_has_traces)
    return BlindCase(
        index=index,
        seed=seed,
        kind=kind,
        effects=effects,
        sim_traces=sim_traces,
        sim_summary=sim_summary,
        real_traces=real_traces,
        real_summary=real_summary,
        shape=shape.as_dict(),
        real_truth=truth,
    )


def draw_case(index: int, seed: int, kind: str | None = None, effect: str | None = None) -> BlindCase:
    """Deterministic in (index, seed); `kind` / `effect` force a case kind / a vocabulary (or oov:) effect."""
    return build_case(index, seed, kind, effect)
