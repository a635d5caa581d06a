"""Sim-test helpers: the shared protocol probe (jamrig.link.probe) as `Client`, and a short cycle's parameters."""

from __future__ import annotations

from jamrig.link.probe import Probe as Client
from jamrig.protocol import messages as m

__all__ = ["Client", "cycle_params"]


def cycle_params(**changes: int) -> m.CycleParams:
    """A short realistic cycle (the smoke campaign's shape)."""
    base = dict(target_vacuum_pa=40000, down_speed_um_s=5000, lift_speed_um_s=1000, approach_travel_um=35000,
                lift_travel_um=35000, settle_ms=2000, conditioning_pa=40000, conditioning_pulses=2, reapply_count=2,
                cycle_id=1)
    base.update(changes)
    return m.CycleParams(**base)
