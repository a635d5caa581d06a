"""A lift's highest sample against the grip's true peak: the sampling deficit the alignment reads as the other side."""

from __future__ import annotations

import numpy as np

from jamrig_analysis.reconcile.align import peak_sampling_deficit


def sampled_lift(rng: np.random.Generator, peak_n: float, rise_n_per_s: float, dt_s: float,
                 tau_s: float = 0.01) -> tuple[np.ndarray, np.ndarray, float]:
    """A linear rise that lets go at a random instant between two samples, then decays in tau_s."""
    release_s = peak_n / rise_n_per_s + rng.uniform(0.0, dt_s)
    t = np.arange(0.0, release_s + 1.0, dt_s) + rng.uniform(0.0, dt_s)
    f = np.where(t < release_s, np.minimum(rise_n_per_s * t, rise_n_per_s * release_s),
                 rise_n_per_s * release_s * np.exp(-(t - release_s) / tau_s))
    return t, f, rise_n_per_s * release_s


def test_the_deficit_is_half_a_sample_interval_of_the_rise_on_average() -> None:
    rng = np.random.default_rng(3)
    for dt_s, rise in ((0.05, 30.0), (0.01, 10.0), (0.05, 5.0)):
        short, said = [], []
        for _ in range(400):
            t, f, true_peak = sampled_lift(rng, 12.0, rise, dt_s)
            lift = np.arange(t.size)
            k = int(np.argmax(f))
            short.append((true_peak - f[k]) / true_peak)
            said.append(peak_sampling_deficit(t, f, lift, k))
        expected = rise * dt_s / 2.0 / 12.0
        assert abs(np.mean(short) - expected) < 0.15 * expected, (dt_s, rise, np.mean(short), expected)
        assert abs(np.mean(said) - np.mean(short)) < 0.15 * expected, (dt_s, rise, np.mean(said), np.mean(short))


def test_a_flat_top_or_a_peak_at_the_lifts_end_falls_short_of_nothing() -> None:
    t = np.arange(0.0, 3.0, 0.05)
    flat = np.minimum(10.0 * t, 8.0) + np.random.default_rng(1).normal(0.0, 0.002, t.size)  # a saturated reading
    lift = np.arange(t.size)
    k = int(np.argmax(flat))
    assert t[k] > 1.0  # the highest sample lies on the plateau
    assert peak_sampling_deficit(t, flat, lift, k) < 1e-3
    rising = 10.0 * t
    assert peak_sampling_deficit(t, rising, lift, int(lift[-1])) == 0.0
