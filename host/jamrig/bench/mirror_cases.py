"""Mirror cases for the reconcile bench: hidden effects made by the simulated rig (jamrig.sim), one formula each.

These cases share their functional forms with the reconcile candidates' classic laws, so they measure how well
reconcile recovers its own formulas; the independent generator (blind_cases.py) measures what it is for.
"""

from __future__ import annotations

import numpy as np

from jamrig.bench.reconcile_case import Case
from jamrig_analysis.io import from_frames

SETPOINTS_KPA: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0)
REAL_REPEATS = 9
SIM_REPEATS = 5
SIM_LIFT_SPEED_MM_S = 2.0
REAL_LIFT_SPEED_MM_S = 1.0
# jamrig.sim effect -> the reconcile name it should get (membrane fatigue is wear with use)
EFFECT_NAMES: dict[str, str] = {
    "none": "none",
    "membrane_stretch": "membrane_stretch",
    "seal_suction": "seal_suction",
    "pressure_leak": "pressure_leak",
    "pressure_offset": "pressure_offset",
    "frame_compliance": "frame_compliance",
    "jamming_threshold": "jamming_threshold",
    "packing_history": "packing_history",
    "load_cell_drift": "load_cell_drift",
    "rate_dependence": "rate_dependence",
    "membrane_fatigue": "wear",
}


def _random_effect(name: str, rng: np.random.Generator) -> dict[str, float]:
    sign = float(rng.choice([-1.0, 1.0]))
    u = rng.uniform
    table: dict[str, dict[str, float]] = {
        "none": {},
        "membrane_stretch": {"onset_kpa": u(25.0, 55.0), "decay_kpa": u(5.0, 20.0)},
        "seal_suction": {"sealed_area_mm2": u(80.0, 300.0)},
        "pressure_leak": {"leak_rate_per_s": u(0.3, 1.5)},
        "pressure_offset": {"offset_kpa": sign * u(2.0, 6.0)},
        "frame_compliance": {"frame_stiffness_n_per_mm": u(2.0, 10.0)},
        "jamming_threshold": {"threshold_kpa": u(15.0, 40.0), "width_kpa": u(0.5, 3.0)},
        "packing_history": {"gain_per_kpa": sign * u(0.008, 0.015)},
        "load_cell_drift": {"drift_n_per_s": sign * u(0.003, 0.01)},
        "rate_dependence": {"reference_speed_mm_s": SIM_LIFT_SPEED_MM_S, "exponent": u(0.3, 0.6)},
        "membrane_fatigue": {"decay_cycles": u(30.0, 90.0)},
    }
    return table[name]


def draw_case(index: int, seed: int) -> Case:
    """One sim/real pair from the simulated rig with one hidden effect (or none), in random run order."""
    from jamrig.sim import Effects, RigParams
    from jamrig.sim.effects import EFFECT_TYPES
    from jamrig.sim.synth import synthesize_campaign

    rng = np.random.default_rng([seed, index])
    effect = str(rng.choice(list(EFFECT_NAMES)))
    params = _random_effect(effect, rng)
    grain = str(rng.choice(["polished", "matte"]))
    rough = 0.060 if grain == "polished" else 0.458
    rig = RigParams(
        grain_type=grain,
        roughness_rms_um=float(rough * rng.uniform(0.8, 1.2)),
        scatter_rel=float(rng.uniform(0.15, 0.30)),
        load_noise_n_at_10hz=float(rng.uniform(0.002, 0.01)),
        gauge_noise_kpa=float(rng.uniform(0.05, 0.15)),
    )
    effects = Effects(**{effect: EFFECT_TYPES[effect](**params)}) if effect != "none" else Effects()
    sim = synthesize_campaign(rig, SETPOINTS_KPA, SIM_REPEATS, Effects(), seed=int(rng.integers(1 << 31)),
                              lift_speed_mm_s=SIM_LIFT_SPEED_MM_S)
    real = synthesize_campaign(rig, SETPOINTS_KPA, REAL_REPEATS, effects, seed=int(rng.integers(1 << 31)),
                               lift_speed_mm_s=REAL_LIFT_SPEED_MM_S, order="random")
    name = EFFECT_NAMES[effect]
    return Case(
        index=index,
        kind="none" if name == "none" else "single",
        truth=[] if name == "none" else [name],
        forms=[] if name == "none" else ["mirror"],
        strength=float("nan"),
        shape=f"mirror-{grain}",
        detail="traces",
        sim=from_frames("sim", traces=sim.traces),
        real=from_frames("real", traces=real.traces),
        params=params,
    )
