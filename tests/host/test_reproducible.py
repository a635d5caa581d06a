"""The simulated rig is reproducible: one seed and campaign give the same recording sample for sample, however
long the host takes between cycles; another seed gives another one."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from jamrig.campaign.runner import run_campaign
from jamrig.recording import read_recording

SMOKE = Path(__file__).resolve().parents[2] / "examples" / "smoke.toml"
COLUMNS = ("t_s", "position_mm", "pressure_kpa", "force_n", "phase")


def record(out: Path, seed: int, pause_s: float = 0.0) -> list:
    def slow(_progress: object) -> None:
        time.sleep(pause_s)  # a host that dawdles between and inside cycles (idle ticks run on the rig)

    assert run_campaign(SMOKE, out, backend="sim", seed=seed, on_progress=slow if pause_s else None).ended == "complete"
    return read_recording(out).complete()


def test_same_seed_same_samples_whatever_the_host_timing(tmp_path: Path) -> None:
    a = record(tmp_path / "a.h5", 5)
    b = record(tmp_path / "b.h5", 5, pause_s=0.3)
    assert [(c.setpoint_kpa, c.repeat) for c in a] == [(c.setpoint_kpa, c.repeat) for c in b]
    for x, y in zip(a, b, strict=True):
        for col in COLUMNS:
            np.testing.assert_array_equal(x.traces[col], y.traces[col], err_msg=f"cycle {x.plan_index} {col}")
        assert x.peak_force_n == y.peak_force_n
    other = record(tmp_path / "c.h5", 6)
    assert any(x.peak_force_n != z.peak_force_n for x, z in zip(a, other, strict=True))
