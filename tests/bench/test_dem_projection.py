"""The paper sweep's projected wall time: Amdahl's law on the measured rates, jobs packed on the cores."""

import math

import pytest

from jamrig.bench.dem_speed import serial_fraction, sweep_projection_s


def test_serial_fraction_from_two_rates() -> None:
    assert serial_fraction(1.0, 2.0) == 0.0  # two ranks twice as fast: all parallel
    assert serial_fraction(1.0, 1.0) == 1.0  # no faster: all serial
    assert serial_fraction(1.0, 0.5) == 1.0  # slower on two ranks (a shared machine): clipped
    assert serial_fraction(1.0, 1.6) == pytest.approx(0.25)


def test_sweep_packs_independent_jobs_and_picks_the_ranks_per_job() -> None:
    stages = [(5, 1e9), (40, 3e9)]
    # perfectly parallel jobs: the sweep's core-seconds spread over every core
    projected_s, r = sweep_projection_s(64, 1e6, 0.0, stages)
    assert projected_s == pytest.approx((5 * 1e9 + 40 * 3e9) / 1e6 / 64) and r == 64
    # with a serial fraction of 1 more ranks never help: one rank per job, 40 jobs on 16 cores = 3 rounds
    projected_s, r = sweep_projection_s(16, 1e6, 1.0, stages)
    assert r == 1 and projected_s == pytest.approx(1 * 1e3 + math.ceil(40 / 16) * 3e3)
    # the shortest over the powers of two is no longer than one rank per job
    for f in (0.0, 0.1, 0.5):
        assert sweep_projection_s(256, 1e6, f, stages)[0] <= sweep_projection_s(256, 1e6, 1.0, stages)[0] + 1e-9
