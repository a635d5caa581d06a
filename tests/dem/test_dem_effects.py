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
from jamrig.recording import CycleData, read_recording

CAMPAIGN = Path(__file__).parent / "data" / "campaign.toml"
FRAME_N_PER_MM = 10.0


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


def test_frame_compliance_hangs_the_cube_on_a_spring_to_its_drive() -> None:
    plain = _deck((), 40.0)
    assert "linear 0 0 -0.24" in plain and "frame_" not in plain  # rigid: the cube moves with the drive, 240 mm/s
    deck = _deck((parse_effect("frame_compliance:frame_stiffness_n_per_mm=10"),), 40.0)
    assert "linear 0 0 -0.24" not in deck
    lines = {line.split()[1]: line for line in deck.splitlines() if line.startswith(("variable frame", "fix frame"))}
    # 10 N/mm = 1e4 N/m; the damper c = k x 2 % of the 0.05 s pull-out = 10 N s/m; the preload is the force the
    # grains put on the cube when the pull-out begins
    assert lines["frame_raw"].endswith("(v_frame_f0+10000*v_frame_s-v_cfz)/10")
    assert lines["frame_f0"].endswith("equal ${cfz}")
    assert "ave running" in lines["frame_sum"] and "v_frame_vz" in deck.split("fix cube_out")[1].splitlines()[0]
    stiffer = _deck((parse_effect("frame_compliance:frame_stiffness_n_per_mm=40"),), 40.0)
    assert "(v_frame_f0+40000*v_frame_s-v_cfz)/40" in stiffer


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
    with pytest.raises(EffectError, match="frame_stiffness_n_per_mm must be > 0"):
        parse_effect("frame_compliance:frame_stiffness_n_per_mm=0")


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
                           "--effect", "load_cell_drift:drift_n_per_s=0.01"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode != 0 and "load_cell_drift has no DEM deck form yet" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "d.h5").exists()


@pytest.fixture(scope="module")
def effect_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, dict[float, CycleData]], Path]:
    """Real ci-scale LIGGGHTS runs of one seed at 0 and 40 kPa: plain, with a sealed area, with a stretched
    membrane, with a compliant frame (run side by side); their cycles by setpoint, and the folder of their jobs."""
    tmp = tmp_path_factory.mktemp("effects")
    (tmp / "c.toml").write_text(dem_campaign("effects", (0.0, 40.0), 1))
    runs = {"plain": [], "suction": ["--effect", "seal_suction:sealed_area_mm2=100"],
            "stretch": ["--effect", "membrane_stretch:onset_kpa=10,loss_at_top=0.6"],
            "frame": ["--effect", f"frame_compliance:frame_stiffness_n_per_mm={FRAME_N_PER_MM:g}"]}
    procs = {name: subprocess.Popen([sys.executable, "-m", "jamrig", "dem", str(tmp / "c.toml"), "--out",
                                     str(tmp / f"{name}.h5"), "--seeds", "1", "--quiet", "--jobs-dir",
                                     str(tmp / f"{name}.jobs"), *args],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for name, args in runs.items()}
    cycles: dict[str, dict[float, CycleData]] = {}
    for name, proc in procs.items():
        out, _ = proc.communicate(timeout=900)
        assert proc.returncode == 0, out
        cycles[name] = {c.setpoint_kpa: c for c in read_recording(tmp / f"{name}.h5").complete()}
    return cycles, tmp


def _peaks(runs: dict[str, dict[float, CycleData]], name: str) -> dict[float, float]:
    return {sp: c.peak_force_n for sp, c in runs[name].items()}


def test_in_liggghts_suction_adds_pressure_times_area_and_stretch_lowers_the_grip(
        effect_runs: tuple[dict[str, dict[float, CycleData]], Path]) -> None:
    runs = effect_runs[0]
    plain, suction, stretch = _peaks(runs, "plain"), _peaks(runs, "suction"), _peaks(runs, "stretch")
    # the grains move exactly as without the seal (same insertion seed), and the seal adds 40 kPa x 100 mm² = 4 N
    assert suction[40.0] - plain[40.0] == pytest.approx(4.0, abs=0.01)
    assert suction[0.0] == plain[0.0] == stretch[0.0]  # vented: neither acts
    # the membrane-cube friction at 40 kPa is 0.4x the plain one: the grip falls, not to zero (the cavity membrane
    # and the grains above the cube still hold it)
    assert 0.25 * plain[40.0] < stretch[40.0] < 0.8 * plain[40.0]


def _thermo(log: Path, column: str) -> list[dict[str, float]]:
    """The thermo rows of the LIGGGHTS log's block that has `column` (the pull-out, with a compliant frame)."""
    rows: list[dict[str, float]] = []
    names: list[str] = []
    for line in log.read_text().splitlines():
        words = line.split()
        if column in words and words[0] == "Step":
            names = words
        elif names and words and words[0] == "Loop":
            break
        elif names and len(words) == len(names):
            rows.append(dict(zip(names, map(float, words), strict=True)))
    return rows


def test_in_liggghts_a_compliant_frame_lets_the_cube_lag_by_the_springs_stretch(
        effect_runs: tuple[dict[str, dict[float, CycleData]], Path]) -> None:
    runs, tmp = effect_runs
    log = tmp / "frame.jobs" / "seed01" / "p0002" / "log.liggghts"  # 40 kPa
    f0 = float(re.search(r"^variable frame_f0 equal (-?[0-9.eE+-]+)$", log.read_text(), re.M).group(1))
    rows = _thermo(log, "frame_s")[1:]  # the set-up row double-counts the mesh force (LIGGGHTS)
    k = FRAME_N_PER_MM * 1000.0
    grains = [r["cube[3]"] for r in rows]
    spring = [f0 + k * r["frame_s"] for r in rows]
    # the spring holds what the grains hold, up to its damper (c x stretch rate, about 1 N here) ...
    assert max(abs(a - b) for a, b in zip(grains, spring, strict=True)) < 2.5
    # ... so the cube lags the drive by (grip - preload) / k at the grip, and by nothing held at the end
    assert max(r["frame_s"] for r in rows) == pytest.approx((max(grains) - f0) / k, rel=0.15)
    assert f0 + k * rows[-1]["frame_s"] == pytest.approx(grains[-1], abs=0.5)
    # the recording keeps the drive's position: the grip is reached after more travel and looks softer
    plain, frame = runs["plain"][40.0], runs["frame"][40.0]
    assert frame.release_displacement_mm > plain.release_displacement_mm
    assert frame.peak_force_n / frame.release_displacement_mm < plain.peak_force_n / plain.release_displacement_mm
    assert frame.peak_force_n == pytest.approx(plain.peak_force_n, rel=0.35)  # the grains' grip stays about the same
    assert runs["frame"][0.0].peak_force_n == pytest.approx(runs["plain"][0.0].peak_force_n, rel=0.35)
