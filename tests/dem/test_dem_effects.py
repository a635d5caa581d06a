"""Reconcile's effects inside the DEM deck: parsed with reconcile's own parameter names, applied to the membrane
pressure of the pressure runs, refused with the reason when the DEM cannot apply them."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from dem_campaigns import dem_campaign

from jamrig.campaign.config import load_campaign
from jamrig.dem.deck import build_model, pressure_deck
from jamrig.dem.effects import EffectError, applied_kpa, effects_from_report, parse_effect
from jamrig.dem.scale import get_scale
from jamrig.recording import read_recording

CAMPAIGN = Path(__file__).parent / "data" / "campaign.toml"


def _deck(effects: tuple, setpoint_kpa: float) -> str:
    model = build_model(load_campaign(CAMPAIGN), get_scale("ci"), 1, effects=effects)
    return pressure_deck(model, setpoint_kpa)


def _membrane_pa(deck: str) -> float:
    return float(re.search(r"^variable P equal ([0-9.eE+-]+)\*\(v_ramp", deck, re.M).group(1))


def test_offset_and_threshold_set_the_pressure_the_membrane_carries() -> None:
    plain = _deck((), 40.0)
    assert _membrane_pa(plain) == pytest.approx(40e3)
    shifted = _deck((parse_effect("pressure_offset:offset_kpa=5"),), 40.0)
    assert _membrane_pa(shifted) == pytest.approx(35e3)
    assert "-56" in shifted and "-64" in plain  # the top plate's servo target follows (pressure x 40 mm square)
    below = _deck((parse_effect("jamming_threshold:threshold_kpa=45"),), 40.0)
    assert "variable P equal 0" in below and "servo" not in below  # not jammed: no confining pressure at all
    above = _deck((parse_effect("jamming_threshold:threshold_kpa=45"),), 50.0)
    assert _membrane_pa(above) == pytest.approx(50e3)
    both = [parse_effect("pressure_offset:offset_kpa=10"), parse_effect("jamming_threshold:threshold_kpa=35")]
    assert applied_kpa(both, 40.0) == 0.0 and applied_kpa(both, 50.0) == 40.0  # the true vacuum decides


def test_a_leak_decays_the_membrane_pressure_during_the_pull_out_only() -> None:
    deck = _deck((parse_effect("pressure_leak:leak_rate_per_s=20"),), 40.0).splitlines()
    out = next(i for i, line in enumerate(deck) if line.startswith("fix cube_out"))
    pressure_run = next(i for i, line in enumerate(deck) if line.startswith("run "))
    leak = [i for i, line in enumerate(deck) if "exp(-20*(step-" in line]
    assert len(leak) == 1 and pressure_run < leak[0] < out  # redefined after the pressure phase, before the pull
    assert "*5e-06)" in deck[leak[0]]  # t = steps x the ci time step


def _friction(deck: str) -> list[float]:
    return [float(v) for v in re.search(r"coefficientFriction peratomtypepair 3 (.*)$", deck, re.M).group(1).split()]


def test_membrane_stretch_lowers_the_membrane_cube_friction_above_its_onset() -> None:
    plain = _friction(_deck((), 40.0))
    stretch = (parse_effect("membrane_stretch:onset_kpa=10,decay_kpa=20"),)
    at_40 = _friction(_deck(stretch, 40.0))
    assert at_40[2] == at_40[6] == pytest.approx(plain[2] * math.exp(-30.0 / 20.0), rel=1e-5)  # grain-cube pair
    assert at_40[:2] + at_40[3:6] + at_40[7:] == plain[:2] + plain[3:6] + plain[7:]  # the rest untouched
    assert _friction(_deck(stretch, 10.0)) == plain  # at the onset nothing is lost yet
    # from loss_at_top: that fraction lost at the campaign's highest setpoint (60 kPa in this campaign)
    by_loss = (parse_effect("membrane_stretch:onset_kpa=10,loss_at_top=0.6"),)
    assert _friction(_deck(by_loss, 60.0))[2] == pytest.approx(0.4 * plain[2], rel=1e-5)
    assert plain[2] > _friction(_deck(by_loss, 40.0))[2] > 0.4 * plain[2]


def test_seal_suction_pulls_the_cube_with_pressure_times_sealed_area_until_the_membrane_peels() -> None:
    deck = _deck((parse_effect("seal_suction:sealed_area_mm2=100"),), 40.0)
    # 100 mm² in m², times the pressure in Pa, until the cube is 1.5 grain diameters (6 mm at ci scale) out
    assert "variable suction equal v_Pnow*0.0001*(v_cubetop>0.004)" in deck
    assert "variable cfz equal f_cube[3]+v_suction" in deck
    cubetop = re.search(r"^variable cubetop equal (.*)$", deck, re.M).group(1)
    assert cubetop.startswith("0.01-")  # the inserted depth until the pull-out starts
    assert "v_suction" not in _deck((parse_effect("seal_suction:sealed_area_mm2=100"),), 0.0)  # vented: no seal
    onset = (parse_effect("seal_suction:sealed_area_mm2=100,onset_kpa=20"),)
    assert "v_suction" not in _deck(onset, 10.0)
    assert "v_Pnow*5e-05*" in _deck(onset, 40.0)  # half-way from the onset to the 60 kPa top: half the area


def test_effects_use_reconciles_names_and_say_what_is_wrong() -> None:
    with pytest.raises(EffectError, match="unknown effect 'pressure_ofset'"):
        parse_effect("pressure_ofset:offset_kpa=5")
    with pytest.raises(EffectError, match="no parameter offset_pa; its parameters: offset_kpa"):
        parse_effect("pressure_offset:offset_pa=5")
    with pytest.raises(EffectError, match="needs offset_kpa"):
        parse_effect("pressure_offset")
    with pytest.raises(EffectError, match="is not a number"):
        parse_effect("pressure_offset:offset_kpa=five")
    with pytest.raises(EffectError, match="load_cell_drift has no DEM deck form yet"):
        parse_effect("load_cell_drift:drift_n_per_s=0.01")
    with pytest.raises(EffectError, match="needs onset_kpa\\+decay_kpa or onset_kpa\\+loss_at_top"):
        parse_effect("membrane_stretch:onset_kpa=30")
    with pytest.raises(EffectError, match="must be below 1"):
        parse_effect("membrane_stretch:onset_kpa=30,loss_at_top=1")
    with pytest.raises(EffectError, match="must be finite and >= 0"):
        parse_effect("pressure_leak:leak_rate_per_s=-1")


def test_effects_from_a_report_carry_its_fitted_parameters(tmp_path: Path) -> None:
    report = tmp_path / "report.json"
    report.write_text(json.dumps({"verdict": "pressure_offset", "effects": [
        {"name": "pressure_offset", "parameters": {"offset_kpa": {"value": 4.2, "sigma": 0.3}}}]}))
    (effect,) = effects_from_report(report)
    assert effect.name == "pressure_offset" and effect.params == {"offset_kpa": 4.2}
    report.write_text(json.dumps({"verdict": "none", "effects": []}))
    with pytest.raises(EffectError, match="names no effect"):
        effects_from_report(report)


def test_the_cli_refuses_a_bad_effect_before_running_anything(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "jamrig", "dem", str(CAMPAIGN), "--out", str(tmp_path / "d.h5"),
                           "--effect", "frame_compliance:frame_stiffness_n_per_mm=50"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode != 0 and "frame_compliance has no DEM deck form yet" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "d.h5").exists()


@pytest.fixture(scope="module")
def effect_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[float, float]]:
    """Real ci-scale LIGGGHTS runs of one seed at 0 and 40 kPa: plain, with a sealed area, with a stretched
    membrane (run side by side)."""
    tmp = tmp_path_factory.mktemp("effects")
    (tmp / "c.toml").write_text(dem_campaign("effects", (0.0, 40.0), 1))
    runs = {"plain": [], "suction": ["--effect", "seal_suction:sealed_area_mm2=100"],
            "stretch": ["--effect", "membrane_stretch:onset_kpa=10,loss_at_top=0.6"]}
    procs = {name: subprocess.Popen([sys.executable, "-m", "jamrig", "dem", str(tmp / "c.toml"), "--out",
                                     str(tmp / f"{name}.h5"), "--seeds", "1", "--quiet", *args],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for name, args in runs.items()}
    peaks: dict[str, dict[float, float]] = {}
    for name, proc in procs.items():
        out, _ = proc.communicate(timeout=900)
        assert proc.returncode == 0, out
        peaks[name] = {c.setpoint_kpa: c.peak_force_n for c in read_recording(tmp / f"{name}.h5").complete()}
    return peaks


def test_in_liggghts_suction_adds_pressure_times_area_and_stretch_lowers_the_grip(
        effect_runs: dict[str, dict[float, float]]) -> None:
    plain, suction, stretch = effect_runs["plain"], effect_runs["suction"], effect_runs["stretch"]
    # the grains move exactly as without the seal (same insertion seed), and the seal adds 40 kPa x 100 mm² = 4 N
    assert suction[40.0] - plain[40.0] == pytest.approx(4.0, abs=0.01)
    assert suction[0.0] == plain[0.0] == stretch[0.0]  # vented: neither acts
    # the membrane-cube friction at 40 kPa is 0.4x the plain one: the grip falls, not to zero (the cavity membrane
    # and the grains above the cube still hold it)
    assert 0.25 * plain[40.0] < stretch[40.0] < 0.8 * plain[40.0]
