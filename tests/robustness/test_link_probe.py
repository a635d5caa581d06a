"""Whole smoke campaigns through a byte-corrupting man in the middle (the fast part of `make soak`)."""

from __future__ import annotations

from pathlib import Path

import pytest
from probe import CONDITIONS, run_once


@pytest.mark.parametrize(("condition", "seed"), [("ber1e-3", 101), ("ber1e-2", 102), ("ber1e-2+outages", 103)])
def test_a_campaign_through_a_damaged_line_completes_and_counts_every_loss(tmp_path: Path, condition: str,
                                                                             seed: int) -> None:
    o = run_once(CONDITIONS[condition], seed, tmp_path)
    damage = o.damage["to_device"]["flipped"] + o.damage["to_host"]["flipped"] + o.damage["to_host"]["outage_bytes"]
    assert damage > 0, o.damage  # the line really was damaged
    assert o.completed, (o.ended, o.problems)
    assert o.file_ok and not o.problems, o.problems
    assert o.cycles_complete == 4
    assert o.samples_uncounted == 0 and o.samples_recorded_twice == 0
    assert o.executed_twice == 0
    if condition != "ber1e-3":
        assert o.samples_lost_counted > 0
