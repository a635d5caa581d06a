"""The bridge's emulated-time look-back: the first reading above a trip level, through the gauge's noise."""

from __future__ import annotations

from collections import deque
from types import SimpleNamespace

from jamrig.hil.bridge import TICK_CYCLES, Bridge
from jamrig.sim import RigParams


def bridge_with(readings_pa: list[int]) -> Bridge:
    b = Bridge.__new__(Bridge)  # no harness: only the log of applied readings
    b.vacuum_log = deque(enumerate(readings_pa))
    b.plant = SimpleNamespace(rig=RigParams(gauge_noise_kpa=0.08))
    return b


def test_the_first_crossing_reading_counts_even_when_noise_dips_below_after_it() -> None:
    # clearly below, then crossing 20 kPa with the noise: above at tick 6, a dip, and a dip at the trip itself
    b = bridge_with([15000] * 5 + [19900, 20100, 19950, 20200, 20300, 19980])
    assert b.first_above(20000, 10 * TICK_CYCLES + 5) == 6 * TICK_CYCLES
    assert b.first_above(20000, 8 * TICK_CYCLES) == 6 * TICK_CYCLES  # readings after the edge are not looked at


def test_no_reading_above_the_level_is_none() -> None:
    assert bridge_with([15000] * 5 + [19900, 19990]).first_above(20000, 6 * TICK_CYCLES) is None
    # a reading above the level before the last clearly-below one belongs to an earlier run
    assert bridge_with([20500, 15000, 19990]).first_above(20000, 2 * TICK_CYCLES) is None
