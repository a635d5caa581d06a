"""Each effect is off by default and changes the data as EFFECTS.md says; synth agrees with the stepping plant."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from sim_client import cycle_params

from jamrig.protocol import messages as m
from jamrig.protocol.frame import encode_frame
from jamrig.sim import effects as fx
from jamrig.sim.effects import Effects
from jamrig.sim.firmware import SimFirmware
from jamrig.sim.params import RigParams
from jamrig.sim.synth import SUMMARY_COLUMNS, TRACE_COLUMNS, synthesize_campaign

QUIET = RigParams(scatter_rel=0.0, gauge_noise_kpa=0.0, load_noise_n_at_10hz=0.0)
SETPOINTS = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 85.0]


def peaks(eff: Effects, rig: RigParams = QUIET, **kw: object) -> dict[float, float]:
    c = synthesize_campaign(rig, SETPOINTS, 2, eff, seed=1, traces=False, **kw)  # type: ignore[arg-type]
    return c.truth.groupby("setpoint_kpa").true_peak_force_n.mean().to_dict()


BASE = peaks(Effects())


def test_all_effects_off_by_default() -> None:
    assert Effects().active() == {}
    assert all(getattr(Effects(), name) is None for name in fx.EFFECT_TYPES)


def test_synth_columns_speed_and_conventions() -> None:
    t0 = time.perf_counter()
    c = synthesize_campaign(RigParams(), SETPOINTS, 9, Effects(), seed=4)
    dt = time.perf_counter() - t0
    print(f"\nsynth: 8 setpoints x 9 repeats with traces in {dt * 1000:.0f} ms")
    assert c.traces is not None
    assert list(c.traces.columns) == TRACE_COLUMNS
    assert list(c.summary.columns) == SUMMARY_COLUMNS
    assert len(c.summary) == 72 and c.summary.repeat.min() == 1 and c.summary.repeat.max() == 9
    tr = c.traces
    assert set(tr.phase.unique()) == {1, 2, 3, 4, 5, 6}
    one = tr[(tr.setpoint_kpa == 40.0) & (tr.repeat == 3)]
    assert one.t_s.iloc[0] == 0.0 and np.all(np.diff(one.t_s) > 0)
    assert np.all(np.diff(one.phase.to_numpy()) >= 0)  # phases in order
    assert one.position_mm.min() >= 0.0  # travel down from home
    assert one[one.phase == 5].pressure_kpa.median() == pytest.approx(40.0, abs=0.5)  # vacuum positive
    lift = one[one.phase == 6]
    assert lift.force_n.max() > 1.0  # pull positive
    s = c.summary.set_index(["setpoint_kpa", "repeat"]).peak_force_n
    assert s[(40.0, 3)] == pytest.approx(lift.force_n.max())


def test_synth_scatter_is_a_parameter() -> None:
    for rel in (0.1, 0.3):
        c = synthesize_campaign(RigParams(scatter_rel=rel), [40.0], 200, Effects(), seed=2, traces=False)
        f = c.truth.true_peak_force_n.to_numpy()
        assert np.std(np.log(f)) == pytest.approx(rel, rel=0.2)


def test_membrane_stretch_collapses_the_force_above_the_onset() -> None:
    p = peaks(Effects(membrane_stretch=fx.MembraneStretch(onset_kpa=40.0, decay_kpa=8.0)))
    for sp in (10.0, 20.0, 30.0, 40.0):
        assert p[sp] == pytest.approx(BASE[sp], rel=1e-6)
    assert p[60.0] == pytest.approx(BASE[60.0] * math.exp(-20.0 / 8.0), rel=0.02)
    assert p[85.0] < 0.02 * BASE[85.0]


def test_seal_suction_adds_vacuum_times_area() -> None:
    p = peaks(Effects(seal_suction=fx.SealSuction(sealed_area_mm2=100.0)))
    for sp in (20.0, 40.0, 85.0):
        assert p[sp] - BASE[sp] == pytest.approx(sp * 100.0 * 1e-3, rel=0.01)
    assert p[0.0] == pytest.approx(BASE[0.0], abs=1e-9)


def test_pressure_leak_lowers_the_vacuum_during_the_lift() -> None:
    eff = Effects(pressure_leak=fx.PressureLeak(leak_rate_per_s=1.0))
    c = synthesize_campaign(QUIET, [20.0, 85.0], 1, eff, seed=1)
    base = synthesize_campaign(QUIET, [20.0, 85.0], 1, Effects(), seed=1)
    t = c.truth.set_index("setpoint_kpa")
    assert t.loc[85.0, "true_vacuum_kpa"] < 60.0  # decayed from 85 during the lift
    assert t.loc[85.0, "true_peak_force_n"] < 0.8 * base.truth.set_index("setpoint_kpa").loc[85.0, "true_peak_force_n"]
    tr, tb = c.traces, base.traces
    assert tr is not None and tb is not None
    lift = tr[(tr.setpoint_kpa == 85.0) & (tr.phase == 6)]
    assert lift.pressure_kpa.min() < 60.0
    assert tb[(tb.setpoint_kpa == 85.0) & (tb.phase == 6)].pressure_kpa.iloc[:50].min() > 84.0


def test_pressure_offset_shifts_the_vacuum_axis_and_reads_at_ambient() -> None:
    eff = Effects(pressure_offset=fx.PressureOffset(offset_kpa=3.0))
    c = synthesize_campaign(QUIET, [20.0, 40.0], 1, eff, seed=1)
    assert c.traces is not None
    assert c.traces[c.traces.phase == 2].pressure_kpa.mean() == pytest.approx(3.0, abs=1e-6)
    ref = synthesize_campaign(QUIET, [17.0, 37.0], 1, Effects(), seed=1)
    assert c.truth.true_peak_force_n.to_numpy() == pytest.approx(ref.truth.true_peak_force_n.to_numpy(), rel=1e-6)


def test_frame_compliance_softens_the_grip_but_keeps_the_peak() -> None:
    k_f = 5.0
    c = synthesize_campaign(QUIET, [40.0], 1, Effects(frame_compliance=fx.FrameCompliance(k_f)), seed=1,
                            traces=False)
    b = synthesize_campaign(QUIET, [40.0], 1, Effects(), seed=1, traces=False)
    f_hold = b.truth.true_peak_force_n.iloc[0]
    assert c.truth.true_peak_force_n.iloc[0] == pytest.approx(f_hold, rel=1e-3)
    assert c.truth.release_lift_mm.iloc[0] > b.truth.release_lift_mm.iloc[0] + 0.5 * f_hold / k_f


def test_jamming_threshold_removes_the_grip_below_it() -> None:
    p = peaks(Effects(jamming_threshold=fx.JammingThreshold(threshold_kpa=25.0, width_kpa=1.0)))
    assert p[10.0] < 0.01 * BASE[10.0] and p[20.0] < 0.05 * BASE[20.0]
    assert p[40.0] == pytest.approx(BASE[40.0], rel=0.01)


def test_packing_history_shows_on_the_first_repeat_after_a_setpoint_change() -> None:
    eff = Effects(packing_history=fx.PackingHistory(gain_per_kpa=0.01))
    c = synthesize_campaign(QUIET, [60.0, 20.0], 3, eff, seed=1, traces=False).truth
    b = synthesize_campaign(QUIET, [60.0, 20.0], 3, Effects(), seed=1, traces=False).truth
    ratio = (c.true_peak_force_n / b.true_peak_force_n).to_numpy()
    assert ratio[:3] == pytest.approx(1.0)  # first setpoint, nothing before it differs
    assert ratio[3] == pytest.approx(1.0 + 0.01 * (60.0 - 20.0), rel=1e-3)  # after the change
    assert ratio[4:] == pytest.approx(1.0)


def test_load_cell_drift_shifts_the_force_after_the_tare() -> None:
    drift = 0.01
    c = synthesize_campaign(QUIET, [40.0], 1, Effects(load_cell_drift=fx.LoadCellDrift(drift)), seed=1)
    assert c.traces is not None
    tr = c.traces
    end = tr[tr.phase == 6].iloc[-1]
    tare_end = tr[tr.phase == 2].t_s.max()
    assert end.force_n == pytest.approx(drift * (end.t_s - tare_end), abs=0.05)
    b = synthesize_campaign(QUIET, [40.0], 1, Effects(), seed=1)
    assert c.summary.peak_force_n.iloc[0] > b.summary.peak_force_n.iloc[0] + 0.5 * drift * 20.0


def test_rate_dependence_scales_with_lift_speed() -> None:
    eff = Effects(rate_dependence=fx.RateDependence(reference_speed_mm_s=1.0, exponent=0.15))
    fast = peaks(eff, lift_speed_mm_s=2.0)
    slow = peaks(eff, lift_speed_mm_s=0.5)
    assert fast[40.0] / slow[40.0] == pytest.approx(4.0**0.15, rel=1e-3)
    base_fast, base_slow = peaks(Effects(), lift_speed_mm_s=2.0), peaks(Effects(), lift_speed_mm_s=0.5)
    assert base_fast[40.0] == pytest.approx(base_slow[40.0], rel=1e-6)


def test_membrane_fatigue_decays_with_the_cycle_count() -> None:
    eff = Effects(membrane_fatigue=fx.MembraneFatigue(decay_cycles=20.0))
    c = synthesize_campaign(QUIET, [40.0], 10, eff, seed=1, traces=False).truth
    f = c.true_peak_force_n.to_numpy()
    assert f[1:] / f[:-1] == pytest.approx(math.exp(-1.0 / 20.0), rel=1e-3)
    assert c.fatigue_factor.iloc[0] == 1.0


def _plant_peak(rig: RigParams, eff: Effects, target_pa: int, lift_um_s: int = 1000) -> float:
    fw = SimFirmware(rig, eff, seed=5, wall_clock=lambda: 0.0)  # no host silence: the watchdog never trips
    fw.feed(encode_frame(m.Hello(schema_hash=m.SCHEMA_HASH), 0))
    fw.feed(encode_frame(m.RunCycle(params=cycle_params(target_vacuum_pa=target_pa, lift_speed_um_s=lift_um_s)), 1))
    while True:
        fw.tick()
        fw.wire.clear()
        if fw.cycle is None and fw.task is None:
            break
    tr = fw.cycle_truths[-1]
    assert tr.status == m.CycleStatus.COMPLETE
    return tr.peak_force_n


@pytest.mark.parametrize("eff", [Effects(), Effects(membrane_stretch=fx.MembraneStretch()),
                                 Effects(seal_suction=fx.SealSuction()),
                                 Effects(frame_compliance=fx.FrameCompliance())], ids=lambda e: ",".join(e.active())
                         or "none")
def test_synth_and_stepping_plant_share_the_peak_force_law(eff: Effects) -> None:
    for target in (20000, 50000):
        plant = _plant_peak(QUIET, eff, target)
        synth = synthesize_campaign(QUIET, [target / 1000], 1, eff, seed=1, traces=False,
                                    approach_depth_mm=35.0, lift_speed_mm_s=1.0).truth.true_peak_force_n.iloc[0]
        # the plant's regulator ripples +-tolerance/2 around the target; synth sits on it
        assert plant == pytest.approx(synth, rel=0.03, abs=0.02)
