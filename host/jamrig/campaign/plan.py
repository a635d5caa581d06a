"""The plan: the ordered list of (setpoint, repeat) cycles a campaign runs."""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass

from jamrig.campaign.config import Campaign


@dataclass(frozen=True)
class PlannedCycle:
    index: int  # 1-based position in the plan
    setpoint_kpa: float
    repeat: int  # 1-based


def make_plan(campaign: Campaign, seed: int | None = None) -> tuple[list[PlannedCycle], int]:
    """Setpoints × repeats, as written (each setpoint's repeats consecutively, like the paper)
    or shuffled with a seed. Returns the plan and the seed used (-1 when as written)."""
    pr = campaign.pressures
    pairs = [(sp, r) for sp in pr.setpoints_kpa for r in range(1, pr.repeats + 1)]
    used = -1
    if pr.order == "random":
        if seed is None:
            seed = pr.seed if pr.seed is not None else random.SystemRandom().randrange(2**31)
        used = seed
        random.Random(used).shuffle(pairs)
        # repeat numbers stay in execution order within each setpoint
        counts: dict[float, int] = {}
        renumbered = []
        for sp, _ in pairs:
            counts[sp] = counts.get(sp, 0) + 1
            renumbered.append((sp, counts[sp]))
        pairs = renumbered
    return [PlannedCycle(i + 1, sp, r) for i, (sp, r) in enumerate(pairs)], used


def plan_to_json(plan: list[PlannedCycle]) -> list[dict]:
    return [asdict(p) for p in plan]
