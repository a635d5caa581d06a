"""A rig that does not speak the jamrig protocol: a recording played back through Session and the runner."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jamrig.campaign import load_campaign
from jamrig.campaign.runner import run_campaign
from jamrig.campaign.session import Session
from jamrig.recording import read_recording
from jamrig.rigs.base import CycleInterrupted
from jamrig.rigs.replay import ReplayRig

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "examples" / "smoke.toml"


@pytest.fixture(scope="module")
def measured(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay") / "measured.h5"
    assert run_campaign(SMOKE, out, backend="sim", seed=3).ended == "complete"
    return out


def test_a_replayed_campaign_records_the_same_cycles(measured: Path, tmp_path: Path) -> None:
    out = tmp_path / "replayed.h5"
    result = run_campaign(SMOKE, out, backend="replay", port=str(measured))
    assert result.ended == "complete"
    a, b = read_recording(measured), read_recording(out)
    assert b.attrs["backend"] == "replay" and b.attrs["port"] == str(measured)
    pairs = {(c.setpoint_kpa, c.repeat): c for c in a.complete()}
    assert len(b.complete()) == len(pairs) == 4
    for c in b.complete():
        src = pairs[(c.setpoint_kpa, c.repeat)]
        assert c.ran_on["backend"] == "replay" and c.ran_on["device_kind"] == src.ran_on["device_kind"]
        assert c.peak_force_n == pytest.approx(src.peak_force_n)
        assert c.samples_lost == src.samples_lost
        for col in ("t_s", "position_mm", "pressure_kpa", "force_n", "phase", "sample_counter"):
            np.testing.assert_allclose(c.traces[col], src.traces[col], atol=1e-6)


def test_a_setpoint_the_recording_lacks_interrupts_with_the_reason(measured: Path) -> None:
    campaign = load_campaign(SMOKE)
    with Session.open(ReplayRig(measured), campaign) as s:
        assert s.run_cycle(20.0, 1).status == "complete"
        with pytest.raises(CycleInterrupted, match=r"no further complete cycle at 55 kPa"):
            s.run_cycle(55.0, 1)
        s.run_cycle(20.0, 2)
        with pytest.raises(CycleInterrupted, match="20 kPa"):  # both 20 kPa repeats are used up
            s.run_cycle(20.0, 3)


def test_replay_of_a_file_that_is_not_a_recording_is_refused_by_name(tmp_path: Path) -> None:
    bogus = tmp_path / "notes.h5"
    bogus.write_text("not HDF5\n")
    proc = subprocess.run([sys.executable, "-m", "jamrig", "run", str(SMOKE), "--backend", "replay", "--port",
                           str(bogus), "--out", str(tmp_path / "o.h5"), "--quiet"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "notes.h5" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "o.h5").exists()
