"""Campaign validation: every bad key gives a message naming key, value and allowed range."""

from __future__ import annotations

from pathlib import Path

import pytest

from jamrig.campaign import CampaignError, load_campaign, make_plan, parse_campaign

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def errors_of(text: str, **kw: float) -> list[str]:
    with pytest.raises(CampaignError) as info:
        parse_campaign(text, **kw)
    return info.value.errors


@pytest.mark.parametrize("name", ["smoke.toml", "paper-2.5mm-polished.toml", "paper-2.5mm-matte.toml"])
def test_examples_are_valid(name: str) -> None:
    c = load_campaign(EXAMPLES / name)
    assert c.n_cycles == len(c.pressures.setpoints_kpa) * c.pressures.repeats


def test_paper_campaigns_span_0_to_85_kpa_with_9_repeats() -> None:
    for kind, mu in (("polished", 0.12), ("matte", 0.92)):
        c = load_campaign(EXAMPLES / f"paper-2.5mm-{kind}.toml")
        assert min(c.pressures.setpoints_kpa) == 0 and max(c.pressures.setpoints_kpa) == 85
        assert c.pressures.repeats == 9
        assert c.rig.friction_mu == pytest.approx(mu, abs=0.005)
        assert c.vacuum.conditioning_pulses == 2 and c.vacuum.conditioning_kpa == 40


def test_defaults_follow_the_paper() -> None:
    c = parse_campaign('name = "x"\n', require_plan=False)
    assert c.pressures.repeats == 9
    assert (c.vacuum.conditioning_pulses, c.vacuum.conditioning_kpa) == (2, 40.0)


@pytest.mark.parametrize(
    ("table", "key", "value", "needle"),
    [
        ("pressures", "setpoints_kpa", "[10, 90]", "setpoints_kpa[1] = 90: out of range, allowed 0 to 85 kPa"),
        ("pressures", "setpoints_kpa", "[-1]", "setpoints_kpa[0] = -1: out of range, allowed 0 to 85 kPa"),
        ("pressures", "setpoints_kpa", "[]", "pressures.setpoints_kpa = []: must be a non-empty list"),
        ("pressures", "setpoints_kpa", "[10, 10]", "setpoints must be distinct"),
        ("pressures", "repeats", "0", "pressures.repeats = 0: out of range, allowed 1 to 1000"),
        ("pressures", "repeats", "2.5", "pressures.repeats = 2.5: must be an integer"),
        ("pressures", "order", '"sorted"', "pressures.order = 'sorted': must be one of as_written, random"),
        ("motion", "lift_speed_mm_s", '"fast"', "motion.lift_speed_mm_s = 'fast': must be a number"),
        ("motion", "down_speed_mm_s", "0", "motion.down_speed_mm_s = 0: out of range, allowed 0.01 to 100 mm/s"),
        ("vacuum", "conditioning_kpa", "100", "vacuum.conditioning_kpa = 100: out of range, allowed 0 to 85 kPa"),
        ("vacuum", "settle_s", "nan", "vacuum.settle_s = nan: must be finite"),
        ("acquisition", "hx711_rate_hz", "20", "acquisition.hx711_rate_hz = 20: must be one of 10, 80"),
        ("acquisition", "sample_rate_hz", "20000", "acquisition.sample_rate_hz = 20000: out of range"),
        ("rig", "grain_diameter_mm", "0", "rig.grain_diameter_mm = 0: out of range, allowed 0.1 to 20 mm"),
        ("rig", "colour", '"red"', "rig.colour: unknown key"),
    ],
)
def test_each_bad_value_names_key_value_and_range(table: str, key: str, value: str, needle: str) -> None:
    errs = errors_of(f'name = "x"\n[{table}]\n{key} = {value}\n')
    assert any(needle in e for e in errs), errs


def test_all_errors_are_reported_at_once() -> None:
    errs = errors_of('name = "x"\nbogus = 1\n[pressures]\nrepeats = 0\n[motion]\nlift_speed_mm_s = -1\n')
    assert len(errs) == 4, errs
    assert [e.split(":")[0].split(" ")[0] for e in errs] == ["bogus", "pressures.setpoints_kpa", "pressures.repeats",
                                                             "motion.lift_speed_mm_s"]


def test_over_limit_vacuum_refused_against_the_device_limit() -> None:
    text = 'name = "x"\n[pressures]\nsetpoints_kpa = [60]\nrepeats = 1\n'
    assert parse_campaign(text).pressures.setpoints_kpa == (60.0,)
    errs = errors_of(text, device_max_vacuum_kpa=50.0)
    assert any("above the device maximum of 50 kPa" in e for e in errs)


def test_cross_checks() -> None:
    errs = errors_of('name = "x"\n[motion]\nlift_speed_mm_s = 20\ndown_speed_mm_s = 5\n')
    assert any("lift must be slower" in e for e in errs)
    errs = errors_of('name = "x"\n[motion]\napproach_travel_mm = 200\n')
    assert any("beyond calibration.travel_mm" in e for e in errs)


def test_not_toml_and_missing_name() -> None:
    assert "not valid TOML" in errors_of("name = [")[0]
    assert any("name: missing" in e for e in errors_of("[pressures]\nrepeats = 2\n"))


def test_plan_as_written_and_random_with_recorded_seed() -> None:
    c = parse_campaign('name = "x"\n[pressures]\nsetpoints_kpa = [10, 20, 30]\nrepeats = 3\n')
    plan, seed = make_plan(c)
    assert seed == -1
    assert [(p.setpoint_kpa, p.repeat) for p in plan[:4]] == [(10, 1), (10, 2), (10, 3), (20, 1)]
    cr = parse_campaign('name = "x"\n[pressures]\nsetpoints_kpa = [10, 20, 30]\nrepeats = 3\norder = "random"\n')
    p1, s1 = make_plan(cr)
    p2, _ = make_plan(cr, seed=s1)
    assert s1 >= 0 and p1 == p2
    assert sorted((p.setpoint_kpa, p.repeat) for p in p1) == sorted((p.setpoint_kpa, p.repeat) for p in plan)
    assert [p.index for p in p1] == list(range(1, 10))


PLAN = 'name = "x"\n[pressures]\nsetpoints_kpa = [20]\nrepeats = 2\n'


def test_a_campaign_must_say_its_setpoints_and_repeats() -> None:
    errs = errors_of('name = "x"\n[pressures]\nsetpoints_kpa = [20]\n')
    assert errs == ["pressures.repeats: missing (a campaign must say it; see examples/smoke.toml)"]
    errs = errors_of('name = "x"\n')
    assert {e.split(":")[0] for e in errs} == {"pressures.setpoints_kpa", "pressures.repeats"}
    assert parse_campaign(PLAN).n_cycles == 2


@pytest.mark.parametrize(
    ("snippet", "needle"),
    [
        ("[rig]\nroughness_rms_um = 0.001\n", "rig.roughness_rms_um = 0.001: out of range, allowed 0.002 to 10"),
        ("[rig]\nroughness_rms_um = 0.0\n", "rig.roughness_rms_um = 0.0: out of range"),
        ("[acquisition]\nheartbeat_timeout_s = 0\n", "acquisition.heartbeat_timeout_s = 0: out of range, allowed 0.5"),
        ("[calibration]\nload_counts_per_n = 0\n", "calibration.load_counts_per_n = 0: converts counts to newtons"),
        ("[calibration]\nload_counts_per_n = -12\n", "calibration.load_counts_per_n = -12: converts counts"),
    ],
)
def test_values_that_would_run_but_make_nonsense_are_refused(snippet: str, needle: str) -> None:
    errs = errors_of(PLAN + snippet)
    assert any(needle in e for e in errs), errs


def test_a_negative_calibration_is_allowed() -> None:
    c = parse_campaign(PLAN + "[calibration]\nload_counts_per_n = -2000\n")
    assert c.calibration.load_counts_per_n == -2000


def test_a_campaign_of_more_cycles_than_the_rig_could_run_is_refused() -> None:
    setpoints = ", ".join(str(x) for x in range(0, 84))
    errs = errors_of(f'name = "x"\n[pressures]\nsetpoints_kpa = [{setpoints}]\nrepeats = 200\n')
    assert any("84 setpoints x 200 repeats = 16800 cycles, allowed at most 10000" in e for e in errs), errs


def test_a_binary_or_huge_file_is_refused_with_a_clear_message(tmp_path: Path) -> None:
    binary = tmp_path / "recording.h5"
    binary.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(CampaignError) as info:
        load_campaign(binary)
    assert "not a text (UTF-8) file: byte 0 is 0x89" in info.value.errors[0]
    huge = tmp_path / "huge.toml"
    huge.write_text(PLAN + "# " + "x" * 2_000_000 + "\n")
    with pytest.raises(CampaignError) as info:
        load_campaign(huge)
    assert "a campaign file is at most 1000000" in info.value.errors[0]
    with pytest.raises(CampaignError) as info:
        load_campaign(tmp_path / "absent.toml")
    assert "cannot read" in info.value.errors[0]
