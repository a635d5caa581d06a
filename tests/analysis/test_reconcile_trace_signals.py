"""Trace-feature signals read against a physical zero: the pooled repeat scatter and the phase-5 overshoot
(campaigns built here from the rig's description, not by jamrig.sim)."""

import numpy as np
from campaigns import SPS, linear_law, peaks, plan, traces

from jamrig.bench.reconcile_accuracy import independent_case
from jamrig_analysis.io import from_frames
from jamrig_analysis.reconcile.align import align
from jamrig_analysis.reconcile.diagnose import diagnose
from jamrig_analysis.reconcile.locate import detection_level, locate, trace_signal

DROP = "pressure_drop_kpa"


def _drop_signal(drop_of, seed: int, repeats: int = 5):
    """The pressure-drop signal of a recording whose lift loses drop_of(cycles, rng) kPa per cycle, against a
    simulation that loses none."""
    rng = np.random.default_rng(seed)
    sim = peaks(plan(SPS, 3, rng, "as_written"), linear_law, rng, scatter_rel=0.08)
    real = peaks(plan(SPS, repeats, rng), linear_law, rng)
    al = align(from_frames("sim", traces=traces(sim, rng)),
               from_frames("real", traces=traces(real, rng, lift_drop_kpa=drop_of(real, rng))))
    return trace_signal(al, DROP)


def _blind_drop(index: int, seed: int, truth: list[str]):
    """A case of the independent generator (its truth checked), aligned, its located signals and its drop."""
    case = independent_case(index, seed)
    assert case.truth == truth
    al = align(case.sim, case.real)
    sig = locate(al)
    return al, sig, next(s for s in sig if s.feature == DROP)


def _top_two(real, rng):
    # a leak while the lift pulls: the vacuum lost grows with the pull (scatter 50 %), only where the grip is high
    sp = real["setpoint_kpa"].to_numpy()
    mean = np.select([sp == 70.0, sp == 60.0], [2.0, 0.8], 0.0)
    return mean * np.exp(rng.normal(0.0, 0.5, sp.size))


def test_a_drop_at_the_top_setpoints_is_found_on_the_pooled_scatter():
    # 5 repeats: each setpoint's own scatter has 4 degrees of freedom, too few for a t-test to reach the level at
    # any one of them; the gauge's scatter, alike at every setpoint, pooled over all 8 has 32
    s = _drop_signal(_top_two, 3)
    level = detection_level(DROP)
    assert s.detected and s.direction > 0, s.description
    assert float(np.abs(s.per_setpoint["z"]).max()) < level  # no setpoint alone
    assert set(s.pressure_kpa or []) <= {60.0, 70.0}


def test_an_erratic_drop_keeps_its_own_scatter():
    # a blind case (independent generator): a sharp jamming threshold at 50 kPa and no leak. Below it the bag
    # holds nothing, the "peak" is the load cell's noise and falls anywhere in the lift, after the vent in some
    # cycles: the drop reads 0 or the whole vacuum. Against the pooled scatter, which those setpoints dominate,
    # 42 kPa read as a drop at 4.2 sigma; against its own scatter it is 2.5 sigma
    al, sig, drop = _blind_drop(60, 904941, ["jamming_threshold"])
    tab = drop.per_setpoint.set_index("setpoint_kpa")
    assert tab.loc[42.0, "difference"] > 10.0 and tab.loc[42.0, "se"] > 3.0
    assert not drop.detected, drop.description
    # named first; a drift fitted to the force follows, just past the per-effect penalty, on a 2.5 sigma
    # force-after-release reading of the no-grip cycles
    assert diagnose(al, sig).effects[0].name == "jamming_threshold"


def test_no_drop_no_detection_on_the_pooled_scatter():
    # without a drop the gauge's scatter is alike at every setpoint and the pooled test is exact: in 20 campaigns
    # none reaches the 3.5-sigma level (a false alarm in 2e-4 of campaigns)
    sig = [_drop_signal(lambda real, rng: np.zeros(len(real)), seed).significance for seed in range(20)]
    assert max(sig) < detection_level(DROP)


def test_a_leak_seen_only_in_the_lift_vacuum_is_named():
    # a blind case (independent generator): a leak in proportion to the pull, whose vacuum drop shows at the two
    # highest setpoints only (9 kPa at 70 kPa, t = 13 on 4 degrees of freedom) and whose peak force moves within
    # scatter; read against each setpoint's own scatter it was 3.2 sigma and the verdict was `none`
    al, sig, drop = _blind_drop(12, 183560, ["pressure_leak"])
    assert drop.detected and set(drop.pressure_kpa or []) <= {60.0, 70.0}, drop.description
    dg = diagnose(al, sig)
    assert dg.choice.verdict == "named" and [e.name for e in dg.effects] == ["pressure_leak"]


OVERSHOOT = "overshoot_kpa"


def _overshoot_signal(overshoot_kpa: float, seed: int, gauge_noise_kpa: float = 0.08):
    """The phase-5 overshoot signal of a 9-repeat recording whose hold overshoots by overshoot_kpa at every
    gripping setpoint, against a 3-seed simulation with no overshoot and a quieter gauge (0.01 kPa)."""
    rng = np.random.default_rng(seed)
    sim = peaks(plan(SPS, 3, rng, "as_written"), linear_law, rng, scatter_rel=0.08)
    real = peaks(plan(SPS, 9, rng), linear_law, rng)
    over = np.where(real["setpoint_kpa"].to_numpy() > 0.5, overshoot_kpa, 0.0)
    al = align(from_frames("sim", traces=traces(sim, rng, gauge_noise_kpa=0.01)),
               from_frames("real", traces=traces(real, rng, overshoot_kpa=over, gauge_noise_kpa=gauge_noise_kpa)))
    return trace_signal(al, OVERSHOOT)


def test_a_small_overshoot_read_over_nine_repeats_is_found():
    # 0.3 kPa above the hold at every gripping setpoint, read over 9 repeats
    s = _overshoot_signal(0.3, 4)
    assert s.detected and s.direction > 0, s.description


def test_a_noisier_gauge_alone_is_not_an_overshoot():
    # a recording's gauge 8 times noisier than the simulation's: the noise raises the peak of phase 5 and that of
    # its second half almost alike, so 20 campaigns read no overshoot
    sig = [_overshoot_signal(0.0, seed).significance for seed in range(20)]
    assert max(sig) < detection_level(OVERSHOOT)


def test_an_overshoot_of_a_few_tenths_of_a_kpa_is_named_from_a_blind_case():
    # a blind case (independent generator): the vacuum overshoots by 0.32 kPa while jamming at every gripping
    # setpoint; 9 repeats read 0.18 kPa, the simulation's 5 seeds none, and the peak force moves within scatter
    # (1.3 sigma). Against a floor of 0.2 kPa a cycle the verdict was none
    case = independent_case(154, 374102)
    assert case.truth == ["vacuum_overshoot"]
    al = align(case.sim, case.real)
    sig = locate(al)
    over = next(s for s in sig if s.feature == OVERSHOOT)
    assert over.detected, over.description
    assert [e.name for e in diagnose(al, sig).effects] == ["vacuum_overshoot"]
