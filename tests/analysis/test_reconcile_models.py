"""reconcile building blocks: vented cycles, the smoothed sim curve, the located tests' calibration."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from jamrig_analysis.io import from_frames
from jamrig_analysis.reconcile.align import sim_curve
from jamrig_analysis.reconcile.candidates import candidate, true_vacuum_kpa
from jamrig_analysis.reconcile.fit import predict
from jamrig_analysis.reconcile.locate import (
    _combine_t,
    _with_common_shift,
    combined_significance,
    locate,
    previous_vacuum_kpa,
    within_setpoint_z,
)
from jamrig_analysis.reconcile.measure import build_context

SPS = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0)


def _summary(rng: np.random.Generator, repeats: int, gain: float = 1.0) -> pd.DataFrame:
    rows = []
    for sp in SPS:
        for r in range(1, repeats + 1):
            grip = 0.3 * sp * gain * float(np.exp(rng.normal(0.0, 0.2))) if sp > 0 else 0.0
            rows.append((sp, r, 0.05 + grip + float(rng.normal(0.0, 0.005))))
    return pd.DataFrame(rows, columns=["setpoint_kpa", "repeat", "peak_force_n"])


def test_true_vacuum_vents_at_zero_and_shifts_by_the_offset():
    sp = np.array([0.0, 10.0, 40.0])
    assert np.allclose(true_vacuum_kpa(sp, -4.0), [0.0, 14.0, 44.0])
    assert np.allclose(true_vacuum_kpa(sp, 12.0), [0.0, 0.0, 28.0])


def test_previous_vacuum_skips_vented_cycles():
    sp = np.array([40.0, 0.0, 10.0, 70.0, 0.0, 0.0, 20.0])
    run = np.array([1, 2, 3, 4, 5, 6, 7], dtype=float)
    assert np.allclose(previous_vacuum_kpa(sp, run), [40.0, 40.0, 40.0, 10.0, 70.0, 70.0, 70.0])
    # run order, not row order
    perm = np.array([3, 0, 6, 1, 5, 2, 4])
    assert np.allclose(previous_vacuum_kpa(sp[perm], run[perm]), previous_vacuum_kpa(sp, run)[perm])


def test_sim_curve_line_through_gripping_setpoints_keeps_the_vented_mean():
    sim = from_frames("sim", summary=_summary(np.random.default_rng(3), 5))
    curve = sim_curve(sim)
    assert curve.smoothing == "line"
    assert abs(curve.mean_n[0] - 0.05) < 0.01  # vented cycles: the load cell's no-grip level, off the line
    assert abs(curve.no_grip_n - 0.05) < 0.01
    assert np.allclose(np.diff(curve.mean_n[1:], 2), 0.0, atol=1e-9)
    # a fitted line's error is shared between setpoints
    cov = curve.cov_at(np.array([30.0, 70.0]))
    assert cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1]) > 0.5


def test_no_grip_floor_below_a_jamming_threshold():
    sim = from_frames("sim", summary=_summary(np.random.default_rng(4), 5))
    real = from_frames("real", summary=_summary(np.random.default_rng(5), 9))
    from jamrig_analysis.reconcile.align import align

    al = align(sim, real)
    ctx = build_context(al, locate(al))
    logistic = next(t for t in candidate("jamming_threshold").build(ctx) if t.form == "logistic")
    pred = predict((logistic,), np.array([45.0, 1.0, 0.0]), ctx)
    low = ctx.pressure_kpa < 30.0
    assert np.allclose(pred[low], ctx.curve.no_grip_n, atol=1e-3)
    assert np.all(pred[ctx.pressure_kpa > 60.0] > 10.0)


def test_combined_significance_is_calibrated_and_catches_a_gain():
    rng = np.random.default_rng(8)
    sp = np.array(SPS)
    grip = 0.3 * sp
    se = 0.05 + 0.07 * grip
    shared = np.outer(0.04 * grip, 0.04 * grip)  # a sim line's slope error
    cov = np.diag(se**2) + shared
    chol = np.linalg.cholesky(cov)
    null = [combined_significance(sp, chol @ rng.normal(size=sp.size), cov, grip)[0] for _ in range(400)]
    assert np.mean(np.array(null) >= 3.0) < 0.01
    sig, parts = combined_significance(sp, -0.3 * grip + chol @ rng.normal(size=sp.size), cov, grip)
    assert sig >= 3.0 and parts["gain"] < -3.0


def test_a_trace_feature_shifted_alike_at_every_setpoint_is_seen_and_the_test_stays_calibrated():
    # seven setpoints of nine cycles; per setpoint t scores of the feature's mean difference
    rng = np.random.default_rng(3)
    dof = np.full(7, 8.0)

    def trace_z(shift_se: float) -> tuple[float, float]:
        t = shift_se + rng.standard_t(8.0, size=7)
        omnibus, z = _combine_t(t, dof)
        return omnibus, _with_common_shift(omnibus, z)

    null = np.array([trace_z(0.0) for _ in range(4000)])
    assert np.mean(null[:, 1] >= 3.0) < 3 * float(sps.norm.sf(3.0))  # the combined look keeps its false-alarm rate
    shifted = np.array([trace_z(1.8) for _ in range(400)])  # 1.8 standard errors at each setpoint, the same way
    assert np.median(shifted[:, 1]) >= 3.5 > np.median(shifted[:, 0])


def test_within_setpoint_history_test_finds_a_previous_cycle_dependence():
    rng = np.random.default_rng(9)
    sp = np.repeat(np.array(SPS[1:]), 9)
    run = rng.permutation(sp.size).astype(float)
    prev = previous_vacuum_kpa(sp, run)
    cycles = pd.DataFrame({"setpoint_kpa": sp})
    noise = rng.normal(0.0, 0.2, sp.size)
    z0, _ = within_setpoint_z(cycles, 0.3 * sp * noise, prev)
    z1, _ = within_setpoint_z(cycles, 0.3 * sp * (noise + 0.012 * (prev - sp)), prev)
    assert abs(z0) < 3.0 and z1 > 4.0


def _bed_rise(frame_n_per_mm: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Drive position and force of one lift: a preloaded bed whose grip stiffens then softens (a nonlinear curve
    of the cube's own travel), hung on the drive through a spring in series (None: a rigid drive)."""
    travel_mm = np.linspace(0.0, 4.0, 801)
    force_n = -6.0 + 14.0 * np.tanh(travel_mm / 1.5) ** 1.5
    stretch = 0.0 if frame_n_per_mm is None else (force_n - force_n[0]) / frame_n_per_mm
    return 20.0 - (travel_mm + stretch), force_n  # position falls as the drive lifts


def test_a_frame_in_series_lowers_the_chord_stiffness_by_the_series_law_and_saturation_does_not():
    from jamrig_analysis.reconcile.align import chord_levels_n, chord_stiffness

    x_rigid, f = _bed_rise(None)
    x_soft, f_soft = _bed_rise(4.0)
    levels = chord_levels_n(f[0], f.max())
    k_bed, k_real = chord_stiffness(x_rigid, f, levels), chord_stiffness(x_soft, f_soft, levels)
    assert 1.0 / k_real == pytest.approx(1.0 / k_bed + 1.0 / 4.0, rel=1e-3)  # whatever the bed's curve
    # a load cell that clips at -5 N and +7 N: between the same two forces inside that range the chord is the same
    clipped = np.clip(f, -5.0, 7.0)
    inside = chord_levels_n(-5.0, 7.0)
    assert chord_stiffness(x_rigid, clipped, inside) == pytest.approx(chord_stiffness(x_rigid, f, inside), rel=1e-3)
    assert np.isnan(chord_stiffness(x_rigid, f, (f[0] - 1.0, 0.0)))  # a level the lift starts above: not measured
