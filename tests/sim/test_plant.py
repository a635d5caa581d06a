"""Plant physics: vacuum dynamics, limit switch, stick and release, friction from roughness, matte > polished."""

from __future__ import annotations

import math

import pytest

from jamrig.sim import physics as ph
from jamrig.sim.effects import Effects
from jamrig.sim.params import MATTE_2_5MM, RigParams, friction_from_roughness
from jamrig.sim.plant import Plant

QUIET = dict(gauge_noise_kpa=0.0, load_noise_n_at_10hz=0.0, scatter_rel=0.0)


def run(pl: Plant, seconds: float, steps_per_tick: int = 0, pump: bool = False, vent: bool = False) -> None:
    for _ in range(round(seconds / pl.dt_s)):
        pl.step(steps_per_tick, pump, pump, vent)


def regulate_and_lift(pl: Plant, target_kpa: float, lift_steps_per_tick: float, max_s: float = 60.0) -> list[float]:
    """Bang-bang regulation at target while lifting; returns the true force per tick."""
    forces, acc, on = [], 0.0, False
    for _ in range(round(max_s / pl.dt_s)):
        g = pl.read_gauge_kpa()
        on = True if g < target_kpa - 0.5 else (False if g > target_kpa + 0.5 else on)
        acc += lift_steps_per_tick
        s = int(acc)
        acc -= s
        pl.step(-s, on, on, False)
        forces.append(pl.force_n)
        if pl.position_mm <= 0:
            break
    return forces


def test_pump_is_first_order_towards_the_ultimate_vacuum() -> None:
    rig = RigParams(**QUIET)
    pl = Plant(rig)
    run(pl, rig.pump_tau_s, pump=True)
    drive, rate = ph.pressure_coeffs(rig, Effects(), 1.0, 0.0)
    p_eq = drive / rate
    assert pl.vacuum_kpa == pytest.approx(p_eq * (1 - math.exp(-rate * rig.pump_tau_s)), rel=1e-6)
    assert 0.6 * rig.pump_ultimate_kpa < pl.vacuum_kpa < 0.65 * rig.pump_ultimate_kpa
    run(pl, 10 * rig.pump_tau_s, pump=True)
    assert pl.vacuum_kpa == pytest.approx(p_eq, rel=1e-3)


def test_vent_relaxes_to_ambient_with_its_time_constant() -> None:
    rig = RigParams(**QUIET)
    pl = Plant(rig)
    run(pl, 8.0, pump=True)
    p0 = pl.vacuum_kpa
    run(pl, rig.vent_tau_s, vent=True)
    expected = p0 * math.exp(-rig.vent_tau_s * (1 / rig.vent_tau_s + 1 / rig.bag_leak_tau_s))
    assert pl.vacuum_kpa == pytest.approx(expected, rel=1e-6)
    run(pl, 10 * rig.vent_tau_s, vent=True)
    assert pl.vacuum_kpa < 0.01


def test_closed_valves_hold_the_vacuum_except_for_the_slow_bag_leak() -> None:
    rig = RigParams(**QUIET)
    pl = Plant(rig)
    run(pl, 5.0, pump=True)
    p0 = pl.vacuum_kpa
    run(pl, 1.0)
    assert pl.vacuum_kpa == pytest.approx(p0 * math.exp(-1.0 / rig.bag_leak_tau_s), rel=1e-6)


def test_time_to_reach_inverts_the_response() -> None:
    rig = RigParams()
    d, r = ph.pressure_coeffs(rig, Effects(), 1.0, 0.0)
    t = ph.time_to_reach_s(0.0, 40.0, d, r)
    assert ph.pressure_after_kpa(0.0, t, d, r) == pytest.approx(40.0)
    assert ph.time_to_reach_s(50.0, 40.0, d, r) == 0.0  # already past on the way up
    assert math.isinf(ph.time_to_reach_s(0.0, 99.0, d, r))  # beyond the pump


def test_limit_switch_closes_at_home_and_reopens_after_the_hysteresis() -> None:
    rig = RigParams(start_position_mm=1.0)
    pl = Plant(rig)
    assert not pl.limit_closed
    while not pl.limit_closed:
        pl.step(-1, False, False, True)
    assert pl.position_steps == 0
    hyst_steps = round(rig.limit_hysteresis_mm * rig.steps_per_mm)
    for _ in range(hyst_steps):
        pl.step(1, False, False, True)
    assert pl.limit_closed  # still inside the hysteresis
    pl.step(1, False, False, True)
    assert not pl.limit_closed
    pl.faults.limit_switch = True
    assert pl.limit_closed  # stuck closed


def test_hard_stop_above_the_switch() -> None:
    pl = Plant(RigParams(start_position_mm=0.0))
    for _ in range(10000):
        pl.step(-5, False, False, True)
    assert pl.position_mm == pytest.approx(RigParams().hard_stop_mm, abs=0.01)


def _jam_at(pl: Plant, target_kpa: float, depth_mm: float) -> None:
    rig = pl.rig
    while pl.position_mm < depth_mm:
        pl.step(2, False, False, True)
    on = False
    for _ in range(8000):
        g = pl.read_gauge_kpa()
        on = True if g < target_kpa - 0.5 else (False if g > target_kpa + 0.5 else on)
        pl.step(0, on, on, False)
    assert pl.gripped
    assert pl.force_n == pytest.approx(-rig.bag_stiffness_n_per_mm * (depth_mm - rig.contact_depth_mm))


def test_force_rises_with_the_grip_stiffness_then_releases_suddenly() -> None:
    rig = RigParams(**QUIET)
    pl = Plant(rig)
    _jam_at(pl, 40.0, rig.contact_depth_mm + 5.0)
    forces = regulate_and_lift(pl, 40.0, 0.4)  # 1 mm/s
    g = pl.grips[-1]
    assert g.released
    expected_hold = g.hold_terms["force_n"]
    assert max(forces) == pytest.approx(expected_hold, abs=rig.grip_stiffness_n_per_mm * 0.0025 * 2)
    i = forces.index(max(forces))
    # rising ramp: slope = grip stiffness (N per mm of lift; 0.4 steps = 1 um per tick)
    slope = (forces[i - 100] - forces[i - 1100]) / (1000 * 0.001)
    assert slope == pytest.approx(rig.grip_stiffness_n_per_mm, rel=0.02)
    assert forces[i + 100] < 0.01 * max(forces)  # dropped to ~0 within 0.1 s
    assert g.release_position_mm == pytest.approx(
        g.position_formed_mm - (expected_hold - g.preload_n) / rig.grip_stiffness_n_per_mm, abs=0.01)


def test_no_grip_without_vacuum() -> None:
    rig = RigParams(**QUIET)
    pl = Plant(rig)
    while pl.position_mm < rig.contact_depth_mm + 5.0:
        pl.step(2, False, False, True)
    assert not pl.gripped
    forces = regulate_and_lift(pl, 0.0, 0.4)
    assert max(forces) <= 1e-9


def test_friction_from_roughness_is_the_papers_equation() -> None:
    assert friction_from_roughness(0.060) == pytest.approx(0.12, abs=0.005)
    assert friction_from_roughness(0.458) == pytest.approx(0.92, abs=0.005)
    assert friction_from_roughness(1.063) == pytest.approx(2.14, abs=0.005)
    assert RigParams(roughness_rms_um=0.458).mu_s == pytest.approx(2.012 * 0.458 - 0.0026)
    assert RigParams(roughness_rms_um=None, friction=0.5).mu_s == 0.5
    assert RigParams(roughness_rms_um=0.458, friction=0.3).mu_s == 0.3  # explicit friction wins
    with pytest.raises(ValueError, match="roughness_rms_um or friction"):
        RigParams(roughness_rms_um=None, friction=None)


def test_matte_holds_more_than_polished_and_magnitudes_match_the_paper() -> None:
    out = {}
    for rig in (RigParams(**QUIET), RigParams(**{**QUIET, "grain_type": "matte", "roughness_rms_um": 0.458})):
        pl = Plant(rig)
        _jam_at(pl, 40.0, rig.contact_depth_mm + 5.0)
        out[rig.grain_type] = max(regulate_and_lift(pl, 40.0, 0.4))
    assert out["matte"] > 3 * out["polished"]
    assert 1.0 < out["polished"] < 10.0  # a few N
    assert 8.0 < out["matte"] < 40.0  # tens of N near 40 kPa
    assert MATTE_2_5MM.mu_s > RigParams().mu_s


def test_holding_force_is_linear_in_vacuum_without_effects() -> None:
    rig = RigParams()
    area = ph.contact_area_mm2(rig, 5.0)
    f = [ph.holding_force(rig, Effects(), p, area).force_n for p in (10.0, 20.0, 40.0, 80.0)]
    assert f[1] == pytest.approx(2 * f[0]) and f[2] == pytest.approx(4 * f[0]) and f[3] == pytest.approx(8 * f[0])


def test_hx711_quantises_to_counts_with_noise_at_its_rate() -> None:
    rig = RigParams()
    for rate, n in ((80.0, 80), (10.0, 10)):
        pl = Plant(rig, seed=3)
        pl.set_hx711_rate(rate)
        got = []
        for _ in range(1000):
            pl.step(0, False, False, True)
            c = pl.take_conversion()
            if c is not None:
                got.append(c)
        assert abs(len(got) - n) <= 1  # conversions per second
        assert all(isinstance(c, int) for c in got)
        mean = sum(got) / len(got)
        assert mean == pytest.approx(rig.load_zero_n * rig.load_cell_counts_per_n, rel=0.01)
        sd = math.sqrt(sum((c - mean) ** 2 for c in got) / (len(got) - 1))
        expect = rig.load_noise_n(rate) * rig.load_cell_counts_per_n
        assert 0.5 * expect < sd < 1.6 * expect
    assert ph.hx711_counts(rig, 1000.0, 0.0, 0.0) == ph.HX711_MAX  # 24-bit saturation
