"""Reconcile's effects inside the DEM deck: parsed with reconcile's own parameter names, applied to the membrane
pressure of the pressure runs, refused with the reason when the DEM cannot apply them."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from jamrig.campaign.config import load_campaign
from jamrig.dem.deck import build_model, pressure_deck
from jamrig.dem.effects import EffectError, applied_kpa, effects_from_report, parse_effect
from jamrig.dem.scale import get_scale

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


def test_effects_use_reconciles_names_and_say_what_is_wrong() -> None:
    with pytest.raises(EffectError, match="unknown effect 'pressure_ofset'"):
        parse_effect("pressure_ofset:offset_kpa=5")
    with pytest.raises(EffectError, match="no parameter offset_pa; its parameters: offset_kpa"):
        parse_effect("pressure_offset:offset_pa=5")
    with pytest.raises(EffectError, match="needs offset_kpa"):
        parse_effect("pressure_offset")
    with pytest.raises(EffectError, match="is not a number"):
        parse_effect("pressure_offset:offset_kpa=five")
    with pytest.raises(EffectError, match="membrane_stretch has no DEM deck form yet"):
        parse_effect("membrane_stretch:onset_kpa=30")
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
                           "--effect", "seal_suction:sealed_area_mm2=100"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode != 0 and "seal_suction has no DEM deck form yet" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "d.h5").exists()
