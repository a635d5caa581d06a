"""Draw the shape of a blind case's two campaigns: setpoints, repeats, rates, speeds, order, law, grain, detail."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

SETPOINT_FAMILIES: tuple[str, ...] = ("regular", "irregular", "fewer", "wide")
DETAILS: tuple[str, ...] = ("traces", "real_summary", "sim_summary", "summary")
MAX_VACUUM_KPA = 85.0


@dataclass(frozen=True)
class Shape:
    """Campaign shape of one case (both sides)."""

    family: str
    setpoints_kpa: tuple[float, ...]
    real_repeats: int
    sim_seeds: int
    real_sample_rate_hz: float
    sim_sample_rate_hz: float
    real_lift_speed_mm_s: float
    sim_lift_speed_mm_s: float
    speed_mode: str  # "equal" | "different" | "fast3x"
    order: str  # "as_written" | "random"
    sim_law: str  # "linear" | "saturating" | "convex"
    grain: str  # "polished" | "matte"
    detail: str  # one of DETAILS
    scatter_rel: float
    sim_scatter_rel: float
    adc_rate_hz: float

    @property
    def real_has_traces(self) -> bool:
        """True when the real campaign comes with traces."""
        return self.detail in ("traces", "sim_summary")

    @property
    def sim_has_traces(self) -> bool:
        """True when the simulation campaign comes with traces."""
        return self.detail in ("traces", "real_summary")

    @property
    def speeds_differ(self) -> bool:
        """True when the real and simulated lift speeds differ by at least 30 %."""
        ratio = self.real_lift_speed_mm_s / self.sim_lift_speed_mm_s
        return abs(np.log(ratio)) >= np.log(1.3) - 1e-9

    @property
    def label(self) -> str:
        """Short name of the campaign shape, e.g. 'regular-9rep-50Hz-random'."""
        parts = [self.family, f"{self.real_repeats}rep", f"{self.real_sample_rate_hz:g}Hz"]
        if self.order == "random":
            parts.append("random")
        if self.speed_mode == "fast3x":
            parts.append("fast3x")
        if self.detail != "traces":
            parts.append(self.detail)
        return "-".join(parts)

    def as_dict(self) -> dict[str, object]:
        """The shape as the BlindCase.shape dictionary (with its label)."""
        out: dict[str, object] = asdict(self)
        out["setpoints_kpa"] = list(self.setpoints_kpa)
        out["label"] = self.label
        return out


def _choice(rng: np.random.Generator, options: tuple, shares: tuple[float, ...]) -> object:
    return options[int(rng.choice(len(options), p=np.asarray(shares) / np.sum(shares)))]


def _irregular(rng: np.random.Generator) -> tuple[float, ...]:
    if rng.random() < 0.3:
        return (0.0, 5.0, 12.0, 25.0, 40.0, 55.0, 80.0)
    while True:
        vals = np.sort(np.round(rng.uniform(3.0, MAX_VACUUM_KPA, size=6)))
        if np.all(np.diff(np.concatenate([[0.0], vals])) >= 4.0):
            return (0.0, *(float(v) for v in vals))


def draw_setpoints(rng: np.random.Generator, family: str) -> tuple[float, ...]:
    """Setpoints in kPa (ascending) of one setpoint family."""
    if family == "regular":
        return tuple(float(v) for v in range(0, 80, 10))
    if family == "irregular":
        return _irregular(rng)
    if family == "fewer":
        lo = float(_choice(rng, (0.0, 5.0, 10.0), (0.5, 0.2, 0.3)))
        hi = float(_choice(rng, (60.0, 70.0, 80.0, 85.0), (0.25, 0.25, 0.3, 0.2)))
        return tuple(float(v) for v in np.round(np.linspace(lo, hi, 5)))
    return (0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 85.0)


def draw_shape(rng: np.random.Generator) -> Shape:
    """Draw one campaign shape with the shares of the brief."""
    family = str(_choice(rng, SETPOINT_FAMILIES, (0.35, 0.25, 0.2, 0.2)))
    setpoints = draw_setpoints(rng, family)
    real_repeats = int(_choice(rng, (5, 9, 3, 2), (0.40, 0.35, 0.17, 0.08)))
    sim_seeds = int(_choice(rng, (3, 5), (0.5, 0.5)))
    real_rate = float(_choice(rng, (20.0, 50.0, 200.0), (0.3, 0.4, 0.3)))
    sim_rate = float(_choice(rng, (50.0, 20.0, 100.0, 200.0), (0.6, 0.1, 0.2, 0.1)))
    speed_mode = str(_choice(rng, ("equal", "different", "fast3x"), (0.45, 0.30, 0.25)))
    real_speed, sim_speed = draw_speeds(rng, speed_mode)
    order = str(_choice(rng, ("as_written", "random"), (0.55, 0.45)))
    sim_law = str(_choice(rng, ("linear", "saturating", "convex"), (0.5, 0.35, 0.15)))
    grain = str(_choice(rng, ("polished", "matte"), (0.5, 0.5)))
    detail = str(_choice(rng, DETAILS, (0.55, 0.15, 0.15, 0.15)))
    adc = float(_choice(rng, (80.0, 10.0), (0.75, 0.25)))
    return Shape(
        family=family,
        setpoints_kpa=setpoints,
        real_repeats=real_repeats,
        sim_seeds=sim_seeds,
        real_sample_rate_hz=real_rate,
        sim_sample_rate_hz=sim_rate,
        real_lift_speed_mm_s=real_speed,
        sim_lift_speed_mm_s=sim_speed,
        speed_mode=speed_mode,
        order=order,
        sim_law=sim_law,
        grain=grain,
        detail=detail,
        scatter_rel=float(rng.uniform(0.10, 0.30)),
        sim_scatter_rel=float(rng.uniform(0.03, 0.08)),
        adc_rate_hz=adc,
    )


def draw_speeds(rng: np.random.Generator, mode: str) -> tuple[float, float]:
    """(real, sim) lift speeds in mm/s for a speed mode."""
    if mode == "fast3x":
        sim = float(rng.uniform(0.5, 1.0))
        return 3.0 * sim, sim
    real = float(np.exp(rng.uniform(np.log(0.5), np.log(3.0))))
    if mode == "equal":
        return real, real
    log_ratio = rng.uniform(np.log(1.3), np.log(3.0)) * (1.0 if rng.random() < 0.5 else -1.0)
    return real, float(np.clip(real / np.exp(log_ratio), 0.2, 6.0))


def make_traces_visible(shape: Shape) -> Shape:
    """The shape with traces on both sides: an effect seen only in the traces, against the simulation's, needs them
    (frame compliance leaves the holding force unchanged)."""
    return shape if shape.detail == "traces" else replace(shape, detail="traces")


def make_rate_visible(shape: Shape, rng: np.random.Generator) -> Shape:
    """The shape changed (if needed) so that rate dependence can be seen: speeds differ and both sides have traces
    (a summary carries no lift speed, so without traces on both sides the speed ratio is unknown)."""
    out = shape
    if not out.speeds_differ:
        mode = "fast3x" if rng.random() < 0.5 else "different"
        real, sim = draw_speeds(rng, mode)
        out = replace(out, speed_mode=mode, real_lift_speed_mm_s=real, sim_lift_speed_mm_s=sim)
    return make_traces_visible(out)
