"""Whether a cycle's data can be trusted: a verdict per cycle, and plausibility checks on input values.

A cycle is `excluded` when what is missing could change its peak: a lift with too few samples, a gap inside
the lift longer than LIFT_GAP_EXCLUDE_S, a whole-cycle trace missing one of the phases that always last
seconds (approach, jam, lift: homing from home and tare can be shorter than a sample period), or more than
LOST_EXCLUDE of its samples lost. It is `flagged` (kept, and named in the report) for smaller losses or
gaps. Analysis and reconcile use only the cycles that are not excluded and state the others.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from jamrig.protocol.messages import Phase

Verdict = Literal["good", "flagged", "excluded"]

MIN_LIFT_SAMPLES = 10  # fewer and the lift's peak is a guess
LOST_FLAG = 0.01  # of the cycle's samples
LOST_EXCLUDE = 0.20
GAP_FLAG_PERIODS = 5.0  # a gap inside the lift, in sample periods
LIFT_GAP_EXCLUDE_S = 0.25  # at the paper's 1 mm/s lift, a quarter of a millimetre without a reading
AMBIENT_KPA = 101.325  # a vacuum below ambient cannot be larger
PLAUSIBLE_FORCE_N = 500.0  # a small-bag gripper on a micro load cell (the device's default rating is 50 N)
NOISE_BELOW_ZERO_KPA = 10.0  # gauge noise and an offset of several kPa (a gauge not zeroed at vent) below zero vacuum
ALWAYS_SAMPLED = (Phase.APPROACH, Phase.JAM, Phase.LIFT)  # phases that last seconds in every cycle


@dataclass(frozen=True)
class CycleQuality:
    """The verdict on one cycle and what led to it."""

    verdict: Verdict
    reasons: tuple[str, ...] = ()
    n_samples: int = 0
    lift_samples: int = 0
    samples_lost_fraction: float = 0.0
    lift_gap_s: float = 0.0
    phases_missing: tuple[int, ...] = field(default_factory=tuple)

    @property
    def text(self) -> str:
        return self.verdict if not self.reasons else f"{self.verdict}: " + "; ".join(self.reasons)


def judge_cycle(t_s: np.ndarray, phase: np.ndarray, samples_lost: int = 0, recorded: bool = False) -> CycleQuality:
    """The verdict on one cycle from its time and phase columns.

    samples_lost: what the link counted for this cycle (0 when unknown, as for a CSV); recorded: a rig
    recording, which must hold all six phases (a CSV or a simulation may hold the lift only)."""
    t = np.asarray(t_s, dtype=np.float64)
    ph = np.asarray(phase).astype(np.int64)
    n = len(t)
    lift = ph == int(Phase.LIFT)
    excluded: list[str] = []
    flagged: list[str] = []
    lost_fraction = samples_lost / (n + samples_lost) if n + samples_lost > 0 else 0.0
    if lost_fraction > LOST_EXCLUDE:
        excluded.append(f"{100 * lost_fraction:.0f} % of its samples lost")
    elif lost_fraction > LOST_FLAG:
        flagged.append(f"{100 * lost_fraction:.1f} % of its samples lost")
    missing = tuple(int(p) for p in ALWAYS_SAMPLED if not np.any(ph == int(p)))
    if recorded and missing:
        names = ", ".join(f"{p} {Phase(p).name.lower()}" for p in missing)
        excluded.append(f"phase(s) {names} missing")
    n_lift = int(lift.sum())
    gap_s = 0.0
    if n_lift < MIN_LIFT_SAMPLES:
        excluded.append(f"{n_lift} lift sample(s), at least {MIN_LIFT_SAMPLES} needed for a peak")
    else:
        tl = t[lift]
        dt = np.diff(tl)
        period = float(np.median(np.diff(t))) if n > 1 else 0.0
        gap_s = float(dt.max()) if len(dt) else 0.0
        if gap_s > LIFT_GAP_EXCLUDE_S:
            excluded.append(f"a {gap_s:.2f} s gap without samples inside the lift (the peak may be in it)")
        elif period > 0 and gap_s > GAP_FLAG_PERIODS * period:
            flagged.append(f"a {gap_s * 1000:.0f} ms gap inside the lift ({gap_s / period:.0f} sample periods)")
    verdict: Verdict = "excluded" if excluded else ("flagged" if flagged else "good")
    return CycleQuality(verdict, tuple(excluded + flagged), n, n_lift, lost_fraction, gap_s, missing)


# ---------------------------------------------------------------------------------------------
# Plausibility of input values (the unit-scale mistakes a hand-made file makes)

def setpoint_problem(value_kpa: float) -> str | None:
    """What is wrong with a setpoint, with the fix; None when it is plausible."""
    if value_kpa < 0:
        return (f"{value_kpa:g} is negative: a setpoint is the vacuum below ambient, 0 to 85 kPa on this rig "
                "(drop the sign)")
    if value_kpa > AMBIENT_KPA:
        return (f"{value_kpa:g} kPa is more than the atmosphere ({AMBIENT_KPA:g} kPa) holds: is it in Pa? "
                "divide by 1000")
    return None


def pressure_problem(value_kpa: float) -> str | None:
    if value_kpa < -NOISE_BELOW_ZERO_KPA:
        return (f"{value_kpa:g} kPa: the vacuum is recorded positive below ambient; a negative column is "
                "gauge pressure (flip the sign)")
    if value_kpa > AMBIENT_KPA:
        return f"{value_kpa:g} kPa is more than the atmosphere holds: is the column in Pa? divide by 1000"
    return None


def force_problem(value_n: float) -> str | None:
    if abs(value_n) > PLAUSIBLE_FORCE_N:
        return (f"{value_n:g} N is beyond any holding force this rig measures (at most {PLAUSIBLE_FORCE_N:g} N): "
                "is it in mN? divide by 1000")
    return None


# per kind, the masks in the order they are reported: a scale mistake first (a column in Pa also turns gauge
# noise around zero into large negative values), then a sign mistake
_IMPLAUSIBLE = {
    "setpoint": ((lambda v: v > AMBIENT_KPA), (lambda v: v < 0)),
    "pressure": ((lambda v: v > AMBIENT_KPA), (lambda v: v < -NOISE_BELOW_ZERO_KPA)),
    "force": ((lambda v: np.abs(v) > PLAUSIBLE_FORCE_N),),
}
_MESSAGE = {"setpoint": setpoint_problem, "pressure": pressure_problem, "force": force_problem}


def first_problem(values: np.ndarray, kind: Literal["setpoint", "pressure", "force"]) -> tuple[int, str] | None:
    """(row, message with the fix) of the first implausible value of a column; None when all are plausible."""
    v = np.asarray(values, dtype=np.float64)
    for mask in _IMPLAUSIBLE[kind]:
        bad = np.flatnonzero(mask(v))
        if len(bad):
            row = int(bad[0])
            return row, str(_MESSAGE[kind](float(v[row])))
    return None
