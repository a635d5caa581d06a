"""Campaign TOML: dataclasses plus a validator whose every error names key, value and range."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from jamrig.protocol import contract

DEVICE_MAX_VACUUM_KPA = contract.DEVICE.max_vacuum_pa / 1000.0  # the handshake may report a lower device limit
ROUGHNESS_MIN_UM = 0.002  # below it the paper's mu_s = 2.012 RMS - 0.0026 is negative
HEARTBEAT_MIN_S = 0.5


class CampaignError(ValueError):
    """The campaign file is invalid; `errors` lists every problem found."""

    def __init__(self, source: str, errors: list[str]) -> None:
        super().__init__(f"{source}: {len(errors)} error(s)\n" + "\n".join(f"  - {e}" for e in errors))
        self.errors = errors


@dataclass(frozen=True)
class Rig:
    """What is on the rig: grains, bag, object (physics inputs for the simulated device too)."""

    grain_type: str = "glass, polished"
    grain_diameter_mm: float = 2.5
    roughness_rms_um: float | None = 0.060
    friction: float | None = None
    grain_mass_kg: float = 0.310
    bag_radius_mm: float = 25.0
    cube_edge_mm: float = 20.0
    contact_depth_mm: float = 40.0

    @property
    def friction_mu(self) -> float:
        """Static friction: given, or from roughness by the paper's mu_s = 2.012 RMS_f - 0.0026."""
        if self.friction is not None:
            return self.friction
        assert self.roughness_rms_um is not None
        return 2.012 * self.roughness_rms_um - 0.0026


@dataclass(frozen=True)
class Pressures:
    setpoints_kpa: tuple[float, ...] = (0.0, 20.0, 40.0)
    repeats: int = 9
    order: str = "as_written"  # or "random"
    seed: int | None = None


@dataclass(frozen=True)
class Motion:
    down_speed_mm_s: float = 10.0
    lift_speed_mm_s: float = 2.0
    approach_travel_mm: float = 45.0  # phase 4: travel down from home
    lift_travel_mm: float = 30.0  # phase 6: travel up


@dataclass(frozen=True)
class Vacuum:
    settle_s: float = 5.0
    reapply_count: int = 2
    conditioning_pulses: int = 2
    conditioning_kpa: float = 40.0
    tolerance_kpa: float = 1.0
    timeout_s: float = 10.0
    trip_kpa: float = 90.0


@dataclass(frozen=True)
class Acquisition:
    sample_rate_hz: int = 100
    hx711_rate_hz: int = 80
    heartbeat_timeout_s: float = 2.0


@dataclass(frozen=True)
class Calibration:
    steps_per_mm: int = 400
    load_counts_per_n: int = 20000
    load_rated_n: int = 50
    max_speed_mm_s: float = 20.0
    accel_mm_s2: float = 100.0
    travel_mm: float = 100.0
    home_speed_mm_s: float = 5.0


@dataclass(frozen=True)
class Campaign:
    """A validated campaign."""

    name: str
    rig: Rig = field(default_factory=Rig)
    pressures: Pressures = field(default_factory=Pressures)
    motion: Motion = field(default_factory=Motion)
    vacuum: Vacuum = field(default_factory=Vacuum)
    acquisition: Acquisition = field(default_factory=Acquisition)
    calibration: Calibration = field(default_factory=Calibration)
    operator: str = ""
    notes: str = ""
    source_text: str = ""

    @property
    def n_cycles(self) -> int:
        return len(self.pressures.setpoints_kpa) * self.pressures.repeats


# (key, kind, min, max, unit) per table; kind: float, int, str, opt_float, float_list, choice:a|b
_SPEC: dict[str, list[tuple[str, str, float | None, float | None, str]]] = {
    "rig": [
        ("grain_type", "str", None, None, ""),
        ("grain_diameter_mm", "float", 0.1, 20.0, "mm"),
        ("roughness_rms_um", "opt_float", ROUGHNESS_MIN_UM, 10.0, "µm"),  # mu_s = 2.012 RMS - 0.0026 >= 0
        ("friction", "opt_float", 0.0, 5.0, ""),
        ("grain_mass_kg", "float", 0.001, 10.0, "kg"),
        ("bag_radius_mm", "float", 5.0, 200.0, "mm"),
        ("cube_edge_mm", "float", 1.0, 200.0, "mm"),
        ("contact_depth_mm", "float", 0.0, 500.0, "mm"),
    ],
    "pressures": [
        ("setpoints_kpa", "float_list", 0.0, DEVICE_MAX_VACUUM_KPA, "kPa"),
        ("repeats", "int", 1, 1000, ""),
        ("order", "choice:as_written|random", None, None, ""),
        ("seed", "opt_int", 0, 2**31 - 1, ""),
    ],
    "motion": [
        ("down_speed_mm_s", "float", 0.01, 100.0, "mm/s"),
        ("lift_speed_mm_s", "float", 0.01, 100.0, "mm/s"),
        ("approach_travel_mm", "float", 0.0, 500.0, "mm"),
        ("lift_travel_mm", "float", 0.0, 500.0, "mm"),
    ],
    "vacuum": [
        ("settle_s", "float", 0.0, 60.0, "s"),
        ("reapply_count", "int", 0, 10, ""),
        ("conditioning_pulses", "int", 0, 10, ""),
        ("conditioning_kpa", "float", 0.0, DEVICE_MAX_VACUUM_KPA, "kPa"),
        ("tolerance_kpa", "float", 0.01, 20.0, "kPa"),
        ("timeout_s", "float", 0.1, 60.0, "s"),
        ("trip_kpa", "float", 1.0, 100.0, "kPa"),
    ],
    "acquisition": [
        ("sample_rate_hz", "int", 1, 10000, "Hz"),  # the wire limit; the device's INFO maximum is checked at connect
        ("hx711_rate_hz", "choice:10|80", None, None, "Hz"),
        # the device's watchdog: without it a rig whose host died keeps pumping and lifting
        ("heartbeat_timeout_s", "float", HEARTBEAT_MIN_S, 60.0, "s"),
    ],
    "calibration": [
        ("steps_per_mm", "int", 1, 10000, "step/mm"),
        ("load_counts_per_n", "int", -10_000_000, 10_000_000, "count/N"),
        ("load_rated_n", "int", 1, 10000, "N"),
        ("max_speed_mm_s", "float", 0.001, 100.0, "mm/s"),
        ("accel_mm_s2", "float", 0.001, 2000.0, "mm/s²"),
        ("travel_mm", "float", 1.0, 500.0, "mm"),
        ("home_speed_mm_s", "float", 0.001, 100.0, "mm/s"),
    ],
}
_TOP = {"name": "str", "operator": "str", "notes": "str"}
# what a campaign that runs cannot sensibly default (a script that gives each cycle's setpoint needs none)
_REQUIRED = {"pressures": ("setpoints_kpa", "repeats")}
MAX_CAMPAIGN_BYTES = 1_000_000
MAX_CYCLES = 10_000  # a campaign of 9 repeats x 8 setpoints is 72; this is days of rig time
MIN_COUNTS_PER_N = 100  # an HX711 load cell reads at least this many counts per newton
_CLASSES = {"rig": Rig, "pressures": Pressures, "motion": Motion, "vacuum": Vacuum,
            "acquisition": Acquisition, "calibration": Calibration}


def _range_text(lo: float | None, hi: float | None, unit: str) -> str:
    u = f" {unit}" if unit else ""
    return f"{lo:g} to {hi:g}{u}"


def _check_number(where: str, value: Any, kind: str, lo: float | None, hi: float | None, unit: str,
                  errors: list[str]) -> float | int | None:
    is_int = kind in ("int", "opt_int")
    ok_type = isinstance(value, int) if is_int else isinstance(value, int | float)
    if isinstance(value, bool) or not ok_type:
        want = "an integer" if is_int else "a number"
        errors.append(f"{where} = {value!r}: must be {want} ({_range_text(lo, hi, unit)})")
        return None
    if isinstance(value, float) and not math.isfinite(value):
        errors.append(f"{where} = {value!r}: must be finite ({_range_text(lo, hi, unit)})")
        return None
    if lo is not None and hi is not None and not lo <= value <= hi:
        errors.append(f"{where} = {value!r}: out of range, allowed {_range_text(lo, hi, unit)}")
        return None
    return value if is_int else float(value)


def _check_value(where: str, value: Any, kind: str, lo: float | None, hi: float | None, unit: str,
                 errors: list[str]) -> Any:
    if kind == "str":
        if not isinstance(value, str):
            errors.append(f"{where} = {value!r}: must be a string")
            return None
        return value
    if kind.startswith("choice:"):
        choices = kind.split(":", 1)[1].split("|")
        text = str(value)
        if text not in choices or isinstance(value, bool):
            errors.append(f"{where} = {value!r}: must be one of {', '.join(choices)}")
            return None
        return int(value) if choices[0].isdigit() else text
    if kind == "float_list":
        if not isinstance(value, list) or not value:
            errors.append(f"{where} = {value!r}: must be a non-empty list of numbers "
                          f"({_range_text(lo, hi, unit)})")
            return None
        out = [_check_number(f"{where}[{i}]", v, "float", lo, hi, unit, errors) for i, v in enumerate(value)]
        if any(v is None for v in out):
            return None
        if len(set(out)) != len(out):
            errors.append(f"{where} = {value!r}: setpoints must be distinct")
            return None
        return tuple(out)
    return _check_number(where, value, kind, lo, hi, unit, errors)


def parse_campaign(text: str, source: str = "<campaign>", device_max_vacuum_kpa: float | None = None,
                   require_plan: bool = True) -> Campaign:
    """Parses and validates campaign TOML text; raises CampaignError listing every problem.

    require_plan: the campaign must say its setpoints and repeats (False for a script that gives each cycle's
    setpoint itself)."""
    if len(text) > MAX_CAMPAIGN_BYTES:
        raise CampaignError(source, [f"{len(text)} characters: a campaign file is at most {MAX_CAMPAIGN_BYTES} "
                                     "(is this the right file?)"])
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(source, [f"not valid TOML: {exc}"]) from None
    errors: list[str] = []
    top: dict[str, Any] = {}
    for key, value in raw.items():
        if key in _SPEC:
            continue
        if key not in _TOP:
            errors.append(f"{key}: unknown key; allowed top-level keys: "
                          f"{', '.join([*_TOP, *(f'[{t}]' for t in _SPEC)])}")
            continue
        top[key] = _check_value(key, value, _TOP[key], None, None, "", errors)
    if "name" not in raw:
        errors.append("name: missing (a short campaign name is required)")
    if require_plan:
        for table, keys in _REQUIRED.items():
            given = raw.get(table, {}) if isinstance(raw.get(table, {}), dict) else {}
            errors += [f"{table}.{k}: missing (a campaign must say it; see examples/smoke.toml)" for k in keys
                       if k not in given]
    tables: dict[str, Any] = {}
    for table, spec in _SPEC.items():
        given = raw.get(table, {})
        if not isinstance(given, dict):
            errors.append(f"[{table}]: must be a table")
            continue
        known = {k for k, *_ in spec}
        for key in given:
            if key not in known:
                errors.append(f"{table}.{key}: unknown key; allowed: {', '.join(sorted(known))}")
        values = {}
        for key, kind, lo, hi, unit in spec:
            if key in given:
                v = _check_value(f"{table}.{key}", given[key], kind, lo, hi, unit, errors)
                if v is not None:
                    values[key] = v
        try:
            tables[table] = _CLASSES[table](**values)
        except TypeError as exc:  # pragma: no cover - spec and dataclasses are kept in step
            errors.append(f"[{table}]: {exc}")
    errors += _cross_checks(tables, device_max_vacuum_kpa)
    if errors:
        raise CampaignError(source, errors)
    return Campaign(name=top.get("name") or "", operator=top.get("operator") or "",
                    notes=top.get("notes") or "", source_text=text, **tables)


def _cross_checks(t: dict[str, Any], device_max_vacuum_kpa: float | None) -> list[str]:
    errors = []
    rig, pr, mo, va, cal = (t.get(k) for k in ("rig", "pressures", "motion", "vacuum", "calibration"))
    limit = DEVICE_MAX_VACUUM_KPA if device_max_vacuum_kpa is None else device_max_vacuum_kpa
    if pr is not None:
        for i, sp in enumerate(pr.setpoints_kpa):
            if sp > limit:
                errors.append(f"pressures.setpoints_kpa[{i}] = {sp:g}: above the device maximum of "
                              f"{limit:g} kPa vacuum, allowed 0 to {limit:g} kPa")
        if va is not None and max(pr.setpoints_kpa) + va.tolerance_kpa >= va.trip_kpa:
            errors.append(f"vacuum.trip_kpa = {va.trip_kpa:g}: must exceed the largest setpoint "
                          f"({max(pr.setpoints_kpa):g} kPa) plus vacuum.tolerance_kpa")
    if mo is not None and cal is not None:
        if mo.approach_travel_mm > cal.travel_mm:
            errors.append(f"motion.approach_travel_mm = {mo.approach_travel_mm:g}: beyond "
                          f"calibration.travel_mm = {cal.travel_mm:g}, allowed 0 to {cal.travel_mm:g} mm")
        for key in ("down_speed_mm_s", "lift_speed_mm_s"):
            v = getattr(mo, key)
            if v > cal.max_speed_mm_s:
                errors.append(f"motion.{key} = {v:g}: above calibration.max_speed_mm_s, allowed "
                              f"0.01 to {cal.max_speed_mm_s:g} mm/s")
        if mo.lift_speed_mm_s > mo.down_speed_mm_s:
            errors.append(f"motion.lift_speed_mm_s = {mo.lift_speed_mm_s:g}: the lift must be slower than "
                          f"the approach, allowed 0.01 to {mo.down_speed_mm_s:g} mm/s")
    if pr is not None and len(pr.setpoints_kpa) * pr.repeats > MAX_CYCLES:
        errors.append(f"pressures: {len(pr.setpoints_kpa)} setpoints x {pr.repeats} repeats = "
                      f"{len(pr.setpoints_kpa) * pr.repeats} cycles, allowed at most {MAX_CYCLES}")
    if cal is not None and abs(cal.load_counts_per_n) < MIN_COUNTS_PER_N:
        errors.append(f"calibration.load_counts_per_n = {cal.load_counts_per_n}: converts counts to newtons, "
                      f"allowed -10000000 to -{MIN_COUNTS_PER_N} or {MIN_COUNTS_PER_N} to 10000000 count/N")
    if rig is not None and mo is not None and rig.contact_depth_mm > mo.approach_travel_mm:
        errors.append(f"rig.contact_depth_mm = {rig.contact_depth_mm:g}: the bag never reaches the cube, "
                      f"allowed 0 to motion.approach_travel_mm = {mo.approach_travel_mm:g} mm")
    return errors


def load_campaign(path: str | Path, device_max_vacuum_kpa: float | None = None) -> Campaign:
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_CAMPAIGN_BYTES:
            raise CampaignError(str(p), [f"{size} bytes: a campaign file is at most {MAX_CAMPAIGN_BYTES} "
                                         "(is this the right file?)"])
        text = p.read_bytes().decode("utf-8")
    except OSError as exc:
        raise CampaignError(str(p), [f"cannot read: {exc.strerror}"]) from None
    except UnicodeDecodeError as exc:
        raise CampaignError(str(p), [f"not a text (UTF-8) file: byte {exc.start} is 0x{exc.object[exc.start]:02X}; "
                                     "a campaign is TOML text (see examples/smoke.toml)"]) from None
    return parse_campaign(text, str(p), device_max_vacuum_kpa)
