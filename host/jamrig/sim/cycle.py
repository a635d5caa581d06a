"""The simulated firmware's tasks (firmware/src/core/cycle.cpp, homing.cpp): homing, tare, moves and the
six-phase cycle as generators with one `yield` per control tick, and the truth each cycle leaves for tests."""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.sim.plant import GripTruth

if TYPE_CHECKING:
    from jamrig.sim.firmware import SimFirmware

D = contract.DEVICE
F = m.FaultCode


class Trip(Exception):
    """Raised inside a task generator to latch a fault from the control loop."""

    def __init__(self: SimFirmware, code: int, value_a: int = 0, value_b: int = 0) -> None:
        super().__init__(code)
        self.code, self.value_a, self.value_b = code, value_a, value_b


@dataclass
class CycleTruth:
    """What really happened in one RUN_CYCLE (for tests): the plant's true peak and vacuum."""

    cycle_id: int
    target_vacuum_kpa: float
    status: int = m.CycleStatus.COMPLETE
    fault: int = F.NONE
    peak_force_n: float = float("-inf")  # largest true force in phase 6
    peak_force_sampled_n: float = float("-inf")  # largest true force at an HX711 conversion in phase 6
    peak_counts: int = 0  # what CYCLE_RESULT reported
    peak_position_steps: int = 0
    vacuum_at_peak_kpa: float = 0.0  # true vacuum when the true peak occurred
    grip: GripTruth | None = None
    effects: dict[str, dict[str, float]] = field(default_factory=dict)


class CycleTasks:
    """Mixed into SimFirmware: the tasks it runs from its control loop."""

    def _home(self: SimFirmware) -> Generator[None, None, None]:
        cfg = self.config
        self.motor_enabled = True
        if self.limit:
            self.motion.reset(0)
            self.position_steps = 0
            self.homed = True
            return
        self.homed = False
        max_steps = round((cfg.travel_um + D.homing_extra_um) * cfg.steps_per_mm / 1000)
        start = self.position_steps
        self.motion.start(start - max_steps, cfg.home_speed_um_s * cfg.steps_per_mm / 1000,
                          cfg.accel_um_s2 * cfg.steps_per_mm / 1000)
        self.homing = True
        while True:
            yield
            if self.limit:
                self.motion.reset(0)
                self.position_steps = 0
                self.homing = False
                self.homed = True
                return
            if not self.motion.active:
                self.homing = False
                raise Trip(F.HOMING_FAILED, start - self.position_steps)

    def _tare(self: SimFirmware) -> Generator[None, None, None]:
        got: list[int] = []
        waited_from = self.t_us
        while len(got) < D.tare_conversions:
            yield
            if self._new_conv:
                got.append(self.load_raw)
                waited_from = self.t_us
            elif self.t_us - waited_from > D.conversion_timeout_ms * 1000:
                raise Trip(F.LOAD_CELL_TIMEOUT, (self.t_us - waited_from) // 1000)
        self.tare_offset = round(sum(got) / len(got))
        c = self.load_raw - self.tare_offset
        self.load_counts = c if self.config.load_counts_per_n >= 0 else -c
        self.tared = True

    def _move(self: SimFirmware, target_steps: int, speed_um_s: int) -> Generator[None, None, None]:
        cfg = self.config
        self.motor_enabled = True
        self.motion.start(target_steps, speed_um_s * cfg.steps_per_mm / 1000, cfg.accel_um_s2 * cfg.steps_per_mm / 1000)
        while self.motion.active:
            yield

    def _wait_us(self: SimFirmware, us: int) -> Generator[None, None, None]:
        end = self.t_us + us
        while self.t_us < end:
            yield

    def _wait_within(self: SimFirmware, target_pa: int) -> Generator[None, None, None]:
        cfg = self.config
        deadline = self.t_us + cfg.pressure_timeout_ms * 1000
        while abs(self.vacuum_pa - target_pa) > cfg.pressure_tolerance_pa:
            if self.t_us >= deadline:
                raise Trip(F.PRESSURE_TIMEOUT, self.vacuum_pa, target_pa)
            yield

    def _wait_vented(self: SimFirmware) -> Generator[None, None, None]:
        cfg = self.config
        deadline = self.t_us + cfg.pressure_timeout_ms * 1000
        while self.vacuum_pa >= cfg.pressure_tolerance_pa:
            if self.t_us >= deadline:
                raise Trip(F.PRESSURE_TIMEOUT, self.vacuum_pa, 0)
            yield

    def _phase(self: SimFirmware, phase: int, body: Generator[None, None, None]) -> Generator[None, None, None]:
        assert self.cycle is not None
        cid = self.cycle.cycle_id
        self.phase = phase
        self._emit(m.PhaseEvent(cycle_id=cid, phase=phase, entered=1, t_us=self.t_us & 0xFFFFFFFF))
        yield from body
        self._emit(m.PhaseEvent(cycle_id=cid, phase=phase, entered=0, t_us=self.t_us & 0xFFFFFFFF))

    def _cycle(self: SimFirmware, p: m.CycleParams) -> Generator[None, None, None]:
        self._peak_counts = None
        self._peak_pos = 0
        self._grips_before = len(self.plant.grips)
        yield from self._phase(m.Phase.HOME, self._home())
        yield from self._phase(m.Phase.TARE, self._tare())
        yield from self._phase(m.Phase.CONDITION, self._condition(p))
        yield from self._phase(m.Phase.APPROACH, self._approach(p))
        yield from self._phase(m.Phase.JAM, self._jam(p))
        yield from self._phase(m.Phase.LIFT, self._lift(p))
        self._end_cycle(m.CycleStatus.COMPLETE, F.NONE, 0)

    def _condition(self: SimFirmware, p: m.CycleParams) -> Generator[None, None, None]:
        for _ in range(p.conditioning_pulses):
            self._set_target(p.conditioning_pa)
            yield from self._wait_within(p.conditioning_pa)
            yield from self._wait_us(D.condition_hold_ms * 1000)
            self._set_target(0)
            yield from self._wait_vented()

    def _approach(self: SimFirmware, p: m.CycleParams) -> Generator[None, None, None]:
        target = self._um_to_steps(p.approach_travel_um)
        if p.approach_travel_um > self.config.travel_um:
            raise Trip(F.TRAVEL_LIMIT, target)
        yield from self._move(target, p.down_speed_um_s)

    def _jam(self: SimFirmware, p: m.CycleParams) -> Generator[None, None, None]:
        if p.target_vacuum_pa == 0:
            self._set_target(0)
            yield from self._wait_us(p.settle_ms * 1000)
            return
        self._set_target(p.target_vacuum_pa)
        yield from self._wait_within(p.target_vacuum_pa)
        yield from self._wait_us(p.settle_ms * 1000)
        for _ in range(p.reapply_count):
            yield from self._wait_within(p.target_vacuum_pa)
            yield from self._wait_us(p.settle_ms * 1000)

    def _lift(self: SimFirmware, p: m.CycleParams) -> Generator[None, None, None]:
        target = max(0, self.position_steps - self._um_to_steps(p.lift_travel_um))
        self._track_peak()
        yield from self._move(target, p.lift_speed_um_s)
        self._set_target(0)
        yield from self._wait_vented()
