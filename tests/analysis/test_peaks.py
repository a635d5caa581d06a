"""Peak extraction: known true peak under noise, single-sample spikes, release displacement, errors."""

import numpy as np
import pytest
from helpers import simple_cycle

from jamrig_analysis.peaks import estimate_noise_n, extract_peak


def _arrays(df):
    return df["t_s"].to_numpy(), df["position_mm"].to_numpy(), df["force_n"].to_numpy(), df["phase"].to_numpy()


def test_known_peak_within_noise_and_release_displacement():
    rng = np.random.default_rng(3)
    cyc = simple_cycle(40.0, 1, peak_n=5.0, rng=rng, noise_n=0.02, release_mm=2.0, lift_speed_mm_s=1.0)
    r = extract_peak(*_arrays(cyc))
    assert abs(r.peak_force_n - 5.0) < 5 * 0.02
    assert abs(r.release_displacement_mm - 2.0) < 2.0 / 80 + 1e-9
    assert abs(r.noise_n - 0.02) < 0.006
    assert cyc["phase"].iloc[r.peak_index] == 6


def test_single_sample_spike_is_rejected():
    rng = np.random.default_rng(4)
    cyc = simple_cycle(40.0, 1, peak_n=3.0, rng=rng, noise_n=0.01)
    lift = np.flatnonzero(cyc["phase"].to_numpy() == 6)
    f = cyc["force_n"].to_numpy().copy()
    f[lift[5]] = 50.0
    f[lift[-3]] = 40.0
    cyc["force_n"] = f
    r = extract_peak(*_arrays(cyc))
    assert abs(r.peak_force_n - 3.0) < 0.1


def test_spike_outside_lift_ignored_and_explicit_noise():
    rng = np.random.default_rng(5)
    cyc = simple_cycle(20.0, 1, peak_n=2.0, rng=rng)
    f = cyc["force_n"].to_numpy().copy()
    f[10] = 99.0  # phase 1
    cyc["force_n"] = f
    r = extract_peak(*_arrays(cyc), noise_n=0.01)
    assert r.peak_force_n < 2.1
    assert r.noise_n == 0.01


def test_noise_estimate_ignores_drift():
    t = np.arange(2000) / 80.0
    f = 0.5 * t + np.random.default_rng(0).normal(0, 0.03, t.size)
    assert abs(estimate_noise_n(f, np.full(t.size, 2)) - 0.03) < 0.005


def test_no_lift_phase_is_an_error():
    with pytest.raises(ValueError, match="phase-6"):
        extract_peak(np.arange(5.0), np.zeros(5), np.zeros(5), np.full(5, 3))


def test_noise_of_a_load_cell_read_faster_than_it_converts():
    # 200 Hz samples of an 80 Hz converter: each conversion is held for 2-3 samples, so most sample-to-sample
    # differences are zero; the noise is that of the conversions, not none
    rng = np.random.default_rng(6)
    cyc = simple_cycle(40.0, 1, peak_n=3.0, rng=rng, noise_n=0.02, rate_hz=200.0)
    t = cyc["t_s"].to_numpy()
    conv = np.floor(t * 80.0)
    f = cyc["force_n"].to_numpy()
    first = np.concatenate(([0], np.flatnonzero(np.diff(conv)) + 1))
    held = f[first][np.searchsorted(first, np.arange(f.size), side="right") - 1]
    assert np.mean(np.diff(held) == 0) > 0.4
    cyc["force_n"] = held
    r = extract_peak(*_arrays(cyc))
    assert abs(r.noise_n - 0.02) < 0.008
    assert estimate_noise_n(held, cyc["phase"].to_numpy()) == r.noise_n
