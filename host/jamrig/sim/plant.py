"""The stepping plant: integrates the rig's physics (physics.py) at a fixed step from actuator inputs."""

from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import dataclass, field

import numpy as np

from jamrig.sim import physics as ph
from jamrig.sim.effects import Effects
from jamrig.sim.params import RigParams

FREE, GRIPPED, HARD = 0, 1, 2  # soft bag / jammed bag stuck to the cube / jammed bag not stuck
HOLD_EVAL_STEPS = 5  # holding force re-evaluated every 5 steps (vacuum moves on >= 0.5 s scales) ...
HOLD_FAR_EVAL_STEPS = 50  # ... or every 50 while the force is below HOLD_FAR of it (no release is near)
HOLD_FAR = 0.7
GAUGE_NOISE_BLOCK = 4096  # the vacuum sensor's noise is drawn this many readings at a time


@dataclass
class PlantFaults:
    """Hardware failures a test can switch on (SimDevice.inject)."""

    pump_failure: bool = False  # the pump pulls nothing: targets are never reached
    over_vacuum: bool = False  # pump relay and vacuum valve stuck on: vacuum climbs past the trip
    limit_switch: bool = False  # top switch stuck closed
    load_cell_dead: bool = False  # HX711 stops converting
    estop: bool = False  # emergency-stop input active


@dataclass
class GripTruth:
    """What really happened in one grip (a jam while the bag touched the cube), for tests."""

    index: int  # grips since power-up, 0-based
    t_formed_s: float
    position_formed_mm: float
    indent_mm: float
    area_mm2: float
    preload_n: float
    scatter_factor: float
    prev_vacuum_kpa: float | None
    peak_force_n: float = 0.0  # largest true force while gripped
    peak_position_mm: float = 0.0
    released: bool = False
    t_release_s: float | None = None
    release_position_mm: float | None = None
    vacuum_at_release_kpa: float | None = None
    max_vacuum_kpa: float = 0.0
    hold_terms: dict[str, float] = field(default_factory=dict)  # HoldTerms at release (or at the end)


class Plant:
    """Physical state of the rig, advanced by `step(steps, pump_on, valve_open, vent_open)`.

    Inputs are what the controller drives (step pulses, pump relay, two valves); outputs are what it
    can sense: `limit_closed`, `read_gauge_kpa()`, `take_conversion()` (HX711), `faults.estop`.
    Positions are travel down from the switch (mm); forces are pull-positive (N).
    """

    def __init__(self, rig: RigParams, effects: Effects | None = None, seed: int = 0, dt_s: float = 0.001):
        self.rig = rig
        self.effects = effects if effects is not None else Effects()
        self.dt_s = dt_s
        self.seed = seed
        self.rng = random.Random(seed)
        self._gauge_error: list[float] = []
        self._gauge_i = 0
        self.faults = PlantFaults()
        self.t_s = 0.0
        self._t_us = 0  # the plant's clock in whole microseconds: schedules compare integers, never rounding
        self._dt_us = round(dt_s * 1e6)
        self._mm_per_step = 1.0 / rig.steps_per_mm
        self.position_steps = round(rig.start_position_mm * rig.steps_per_mm)
        self._hard_stop_steps = math.floor(rig.hard_stop_mm * rig.steps_per_mm)
        self._hyst_steps = rig.limit_hysteresis_mm * rig.steps_per_mm
        self._switch = self.position_steps <= 0
        self.lift_speed_mm_s = 0.0
        self._v_alpha = min(1.0, dt_s / 0.05)
        self.vacuum_kpa = 0.0
        self._pkey: tuple[bool, bool, bool] | None = None
        self._p_eq = 0.0
        self._p_decay = 1.0
        self.force_n = 0.0
        self._mode = FREE
        self._x_jam = 0.0
        self._preload = 0.0
        self._x_ref = 0.0
        self._k_grip = ph.effective_stiffness_n_per_mm(rig.grip_stiffness_n_per_mm, self.effects)
        self._release_f = 0.0
        self._release_decay = math.exp(-dt_s / rig.release_tau_s)
        self._hold_n = 0.0
        self._hold_countdown = 0
        self.grips: list[GripTruth] = []
        self._last_grip_vacuum: float | None = None
        self.hx711_rate_hz = 80.0
        self._conv_us = self._conv_period_us()
        self._load_noise_n = rig.load_noise_n(self.hx711_rate_hz)
        self._next_conv_us = self._conv_us
        self._conversion: int | None = None
        self.conversions = 0

    # -------------------------------------------------------------------------------------------
    @property
    def position_mm(self) -> float:
        return self.position_steps * self._mm_per_step

    @property
    def limit_closed(self) -> bool:
        return self._switch or self.faults.limit_switch

    @property
    def gripped(self) -> bool:
        return self._mode == GRIPPED

    def read_gauge_kpa(self) -> float:
        """One reading of the vacuum sensor (noisy; pressure_offset applies)."""
        i = self._gauge_i
        if i >= len(self._gauge_error):
            self._draw_gauge_errors()
            i = 0
        self._gauge_i = i + 1
        return self.vacuum_kpa + self._gauge_error[i]

    def _draw_gauge_errors(self) -> None:
        """The errors of the vacuum sensor's next GAUGE_NOISE_BLOCK readings (its offset and noise, as gauge_kpa reads
        zero vacuum: the error adds to the true vacuum), from a stream seeded off the plant's draws. The control loop
        reads the gauge every tick, and one numpy draw per block costs less than a draw per reading."""
        gen = np.random.default_rng(self.rng.getrandbits(64))
        noise = gen.standard_normal(GAUGE_NOISE_BLOCK) * self.rig.gauge_noise_kpa
        self._gauge_error = np.asarray(ph.gauge_kpa(0.0, self.effects, noise), dtype=float).tolist()
        self._gauge_i = 0

    def take_conversion(self) -> int | None:
        """The HX711 conversion finished since the last call (raw counts), or None."""
        c = self._conversion
        self._conversion = None
        return c

    def _conv_period_us(self) -> int:
        return round(1e6 / self.hx711_rate_hz)

    def start_cycle(self, n: int) -> None:
        """The n-th cycle begins: its random draws and the HX711's conversion phase restart from (seed, n), and
        what the pause before it settles (venting, a released grip's decay) is settled, so a campaign's cycles do
        not depend on how long the host took between them."""
        self.rng = random.Random(f"{self.seed}:{n}")
        self._gauge_error, self._gauge_i = [], 0
        if self._pkey is not None and not self._pkey[0] and self._pkey[1]:
            self.vacuum_kpa = self._p_eq  # vented and not pumping: the pause between cycles let the bag vent fully
        self._release_f = 0.0
        self._next_conv_us = self._t_us + self._dt_us  # a conversion on its first tick: no idle reading carries over

    def set_hx711_rate(self, rate_hz: float) -> None:
        self.hx711_rate_hz = float(rate_hz)
        self._conv_us = self._conv_period_us()
        self._load_noise_n = self.rig.load_noise_n(self.hx711_rate_hz)
        self._next_conv_us = self._t_us + self._conv_us

    # -------------------------------------------------------------------------------------------
    def step(self, steps: int, pump_on: bool, valve_open: bool, vent_open: bool) -> None:
        """Advance one dt_s with `steps` step pulses (positive = down) and the given actuator states."""
        rig = self.rig
        t_us = self._t_us = self._t_us + self._dt_us
        self.t_s = t_us * 1e-6
        if steps:
            pos = self.position_steps + steps
            if pos < self._hard_stop_steps:
                pos = self._hard_stop_steps
            self.position_steps = pos
            self.lift_speed_mm_s += (-steps * self._mm_per_step / self.dt_s - self.lift_speed_mm_s) * self._v_alpha
            if self._switch:
                if pos > self._hyst_steps:
                    self._switch = False
            elif pos <= 0:
                self._switch = True
        elif self.lift_speed_mm_s != 0.0:
            self.lift_speed_mm_s -= self.lift_speed_mm_s * self._v_alpha
            if abs(self.lift_speed_mm_s) < 1e-6:
                self.lift_speed_mm_s = 0.0
        x = self.position_steps * self._mm_per_step

        # vacuum: exact first-order step, coefficients cached per actuator state
        faults = self.faults
        pump = (pump_on and valve_open and not faults.pump_failure) or faults.over_vacuum
        mode = self._mode
        leak = mode == GRIPPED and x < self._x_jam and self.effects.pressure_leak is not None
        key = (pump, vent_open, leak)
        if key != self._pkey:
            drive, rate = ph.pressure_coeffs(rig, self.effects, float(pump), float(vent_open), float(leak))
            self._p_eq = drive / rate
            self._p_decay = math.exp(-rate * self.dt_s)
            self._pkey = key
        p_eq = self._p_eq
        p = self.vacuum_kpa = p_eq + (self.vacuum_kpa - p_eq) * self._p_decay

        # bag and cube
        if self._release_f != 0.0:
            self._release_f *= self._release_decay
            if abs(self._release_f) < 1e-6:
                self._release_f = 0.0
        if mode == FREE:
            if p >= rig.jam_onset_kpa:
                if x > rig.contact_depth_mm:
                    self._form_grip(x)
                else:
                    self._mode = HARD
                    self._x_ref = rig.contact_depth_mm
                mode = self._mode
            force = ph.pressed_force_n(rig, self.effects, x) if x > rig.contact_depth_mm else 0.0
        if mode == GRIPPED:
            force = self._preload + self._k_grip * (self._x_jam - x)
            g = self.grips[-1]
            if p > g.max_vacuum_kpa:
                g.max_vacuum_kpa = p
            if force > g.peak_force_n:
                g.peak_force_n = force
                g.peak_position_mm = x
            self._hold_countdown -= 1
            if self._hold_countdown <= 0:
                hold = self._hold_n = self._hold(p).force_n
                self._hold_countdown = HOLD_EVAL_STEPS if force >= HOLD_FAR * hold else HOLD_FAR_EVAL_STEPS
            if force >= self._hold_n and force > 0.0:
                self._release(x, p, force)
                force = 0.0
            elif p < rig.jam_onset_kpa:
                self._end_grip(p)
                force = ph.pressed_force_n(rig, self.effects, x) if x > rig.contact_depth_mm else 0.0
        elif mode == HARD:
            if p < rig.jam_onset_kpa:
                self._mode = FREE
            force = -self._k_grip * (x - self._x_ref) if x > self._x_ref else 0.0
        self.force_n = force + self._release_f

        # HX711
        if t_us >= self._next_conv_us:
            self._next_conv_us += self._conv_us
            if not faults.load_cell_dead:
                noise = self.rng.gauss(0.0, self._load_noise_n)
                self._conversion = ph.hx711_counts(rig, self.force_n, ph.load_offset_n(rig, self.effects, self.t_s),
                                                   noise)
                self.conversions += 1

    # -------------------------------------------------------------------------------------------
    def _hold(self, p: float) -> ph.HoldTerms:
        g = self.grips[-1]
        return ph.holding_force(self.rig, self.effects, p, g.area_mm2, lift_speed_mm_s=self.lift_speed_mm_s,
                                prev_vacuum_kpa=g.prev_vacuum_kpa, grips_before=float(g.index),
                                scatter_factor=g.scatter_factor)

    def _form_grip(self, x: float) -> None:
        rig = self.rig
        indent = x - rig.contact_depth_mm
        scatter = math.exp(self.rng.gauss(0.0, rig.scatter_rel)) if rig.scatter_rel > 0 else 1.0
        preload = ph.pressed_force_n(rig, self.effects, x)
        g = GripTruth(index=len(self.grips), t_formed_s=self.t_s, position_formed_mm=x, indent_mm=indent,
                      area_mm2=ph.contact_area_mm2(rig, indent), preload_n=preload, scatter_factor=scatter,
                      prev_vacuum_kpa=self._last_grip_vacuum, peak_force_n=preload, peak_position_mm=x)
        self.grips.append(g)
        self._mode = GRIPPED
        self._x_jam = x
        self._preload = preload
        self._hold_countdown = 0

    def _finish(self, p: float) -> GripTruth:
        g = self.grips[-1]
        terms = self._hold(p)
        g.hold_terms = {k: float(v) for k, v in dataclasses.asdict(terms).items()}
        self._last_grip_vacuum = g.max_vacuum_kpa
        return g

    def _release(self, x: float, p: float, force: float) -> None:
        g = self._finish(p)
        g.released = True
        g.t_release_s = self.t_s
        g.release_position_mm = x
        g.vacuum_at_release_kpa = p
        self._release_f = force
        self._mode = HARD
        self._x_ref = max(self.rig.contact_depth_mm, x)

    def _end_grip(self, p: float) -> None:
        self._finish(p)
        self._mode = FREE
