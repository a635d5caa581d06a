"""SimFirmware: DEVICE.md implemented in Python on a virtual 1 ms control loop, bytes in and bytes out, no I/O.

Laid out as firmware/src/core: this module is the device (state, control loop, safe state, faults), with
`commands.py` (device.cpp), `cycle.py` (cycle.cpp, homing.cpp), `link.py` and `telemetry.py`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Generator

from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.sim.commands import Commands
from jamrig.sim.cycle import CycleTasks, CycleTruth, Trip
from jamrig.sim.effects import Effects
from jamrig.sim.link import SimLink
from jamrig.sim.motion import Motion
from jamrig.sim.params import RigParams
from jamrig.sim.plant import Plant
from jamrig.sim.telemetry import SimTelemetry

TICK_US = 1000
TICK_S = TICK_US * 1e-6
TX_ROOM = 64  # a SAMPLES frame is queued only when at most this many bytes wait in the UART buffer
HEARTBEAT_CHECK_US = 10_000  # the host's silence is read off the wall clock every 10 ms of the control loop
D = contract.DEVICE  # the limits and timings every device shares (messages.toml [device])
CONVERSION_TIMEOUT_US = D.conversion_timeout_ms * 1000

F = m.FaultCode
FAULTED = int(m.State.FAULTED)  # the states and phase the control loop compares with every tick, as plain ints
LIFT = int(m.Phase.LIFT)


class SimFirmware(Commands, CycleTasks):
    """The device: `feed(bytes)` for what the host sends, `tick()` per virtual ms, `wire` for what it sends.

    The virtual UART carries baud/10 bytes per virtual second from `tx` into `wire`. `wall_clock` is
    the clock the heartbeat watchdog measures the host's silence on (the host's clock).
    """

    def __init__(self, rig: RigParams, effects: Effects | None = None, seed: int = 0, baud: int = 115200,
                 wall_clock: Callable[[], float] = time.monotonic) -> None:
        self.plant = Plant(rig, effects, seed, dt_s=TICK_S)
        self.effects = self.plant.effects
        self.wall_clock = wall_clock
        self.config = contract.DEFAULT_CONFIG
        self.t_us = 0
        self.state = m.State.IDLE
        self.phase = m.Phase.IDLE
        self.fault = F.NONE
        self.homed = False
        self.tared = False
        self.tare_offset = 0
        self.position_steps = 0
        self.motor_enabled = False
        self.homing = False
        self.motion = Motion()
        self.pump = False
        self.valve = False
        self.vent = True
        self.target_pa: int | None = None
        self._reach: tuple[int, int] | None = None  # standalone SET_VACUUM: (target, deadline_us)
        self.vacuum_pa = 0
        self.limit = False
        self.load_raw = 0
        self.load_counts = 0
        self._new_conv = False
        self._last_conv_us = 0
        self.task: Generator[None, None, None] | None = None
        self.cycle: m.CycleParams | None = None
        self.cycle_truths: list[CycleTruth] = []
        self._peak_counts: int | None = None
        self._peak_pos = 0
        self.linked = False  # a HELLO with this schema's hash and no BYE since: commands open, watchdog armed
        self.last_command_wall = wall_clock()
        self.baud = baud
        self.link = SimLink(baud, TICK_S, self._command_seen)
        self.telemetry = SimTelemetry()
        self._grips_before = 0
        self._apply_config(self.config)

    # ===========================================================================================
    # host -> device bytes (sim/link.py), device -> host bytes
    def feed(self, data: bytes) -> None:
        """Bytes from the host."""
        self.link.feed(data, self._execute)

    @property
    def wire(self) -> bytearray:
        """What the UART has put on the line (the caller takes it away)."""
        return self.link.wire

    @property
    def frames_bad(self) -> int:
        return self.link.frames_bad

    @property
    def dropped(self) -> int:
        return self.telemetry.dropped

    def _command_seen(self) -> None:
        self.last_command_wall = self.wall_clock()

    def _emit(self, event: m.Message) -> None:
        self.link.event(event)

    def _apply_config(self, c: m.DeviceConfig) -> None:
        self.config = c
        self.plant.set_hx711_rate(c.hx711_rate_hz)
        self.telemetry.configure(c.sample_rate_hz, self.t_us)
        # what the control loop compares with every tick, worked out once per configuration
        self._half_band_pa = c.pressure_tolerance_pa // 2
        self._allowance_steps = D.limit_allowance_um * 1e-3 * c.steps_per_mm
        self._travel_steps_now = self._travel_steps()
        self._overload_counts = c.load_rated_n * abs(c.load_counts_per_n)

    def _um_to_steps(self, um: int) -> int:
        return round(um * self.config.steps_per_mm / 1000)

    def _travel_steps(self) -> int:
        return self._um_to_steps(self.config.travel_um)

    def _start_task(self, gen: Generator[None, None, None], state: int) -> None:
        self.task = gen
        self.state = state

    def status(self) -> m.Status:
        return m.Status(state=self.state, phase=self.phase, fault=self.fault, flags=self.flags(),
                        position_steps=self.position_steps, vacuum_pa=self.vacuum_pa, load_counts=self.load_counts,
                        uptime_ms=(self.t_us // 1000) & 0xFFFFFFFF, commands_executed=self.link.commands_executed,
                        samples_dropped=self.dropped, frames_bad=self.frames_bad & 0xFFFF)

    def flags(self) -> int:
        return ((1 if self.limit else 0) | (2 if self.pump else 0) | (4 if self.valve else 0)
                | (8 if self.vent else 0) | (16 if self.motor_enabled else 0) | (32 if self.motion.active else 0)
                | (64 if self.homed else 0) | (128 if self.tared else 0))

    # ===========================================================================================
    # actuators, safe state, faults
    def _set_target(self, target_pa: int) -> None:
        if target_pa <= 0:
            self.target_pa = None
            self.pump = self.valve = False
            self.vent = True
        else:
            self.target_pa = target_pa
            self.vent = False

    def _safe_state(self) -> None:
        self.motion.stop()
        self.motor_enabled = False
        self.homing = False
        self.task = None
        self._set_target(0)
        self._reach = None

    def _fault(self, code: int, value_a: int = 0, value_b: int = 0) -> None:
        running = self.phase
        self._safe_state()
        self.state = m.State.FAULTED
        self.fault = code
        self._emit(m.Fault(code=code, phase=running, value_a=_i32(value_a), value_b=_i32(value_b),
                           t_us=self.t_us & 0xFFFFFFFF))
        if self.cycle is not None:
            self._end_cycle(m.CycleStatus.FAULTED, code, running)
        self.phase = m.Phase.IDLE

    def _end_cycle(self, status: int, fault: int, running_phase: int) -> None:
        p = self.cycle
        assert p is not None
        if running_phase:
            self._emit(m.PhaseEvent(cycle_id=p.cycle_id, phase=running_phase, entered=0, t_us=self.t_us & 0xFFFFFFFF))
        peak = self._peak_counts if self._peak_counts is not None else 0
        self._emit(m.CycleResult(cycle_id=p.cycle_id, status=status, fault=fault, peak_counts=_i32(peak),
                                 peak_position_steps=_i32(self._peak_pos), t_us=self.t_us & 0xFFFFFFFF))
        tr = self.cycle_truths[-1]
        tr.status, tr.fault, tr.peak_counts, tr.peak_position_steps = status, fault, peak, self._peak_pos
        if len(self.plant.grips) > self._grips_before:
            tr.grip = self.plant.grips[-1]
        self.cycle = None

    def _check_faults(self) -> None:
        cfg = self.config
        faults = self.plant.faults
        moving = self.motion.active and not self.homing
        if faults.estop:
            self._fault(F.ESTOP)
        elif self.vacuum_pa > cfg.max_vacuum_pa:
            self._fault(F.OVER_VACUUM, self.vacuum_pa, cfg.max_vacuum_pa)
        elif moving and self.limit and self.position_steps > self._allowance_steps:
            self._fault(F.LIMIT_SWITCH, self.position_steps)
        elif moving and not -self._allowance_steps <= self.position_steps <= self._travel_steps_now:
            # the step counter outside the travel during a move (a bug, a lost count, a shrunk travel)
            self._fault(F.TRAVEL_LIMIT, self.position_steps, self._travel_steps_now)
        elif self._new_conv and abs(self.load_counts) > self._overload_counts:
            self._fault(F.OVERLOAD, self.load_counts)
        elif self.t_us - self._last_conv_us > CONVERSION_TIMEOUT_US:
            self._fault(F.LOAD_CELL_TIMEOUT, (self.t_us - self._last_conv_us) // 1000)
        elif self._reach is not None and self.t_us >= self._reach[1]:
            self._fault(F.PRESSURE_TIMEOUT, self.vacuum_pa, self._reach[0])
        elif self.linked and self.t_us % HEARTBEAT_CHECK_US == 0:
            silent_ms = (self.wall_clock() - self.last_command_wall) * 1000.0
            if silent_ms > cfg.heartbeat_timeout_ms:
                self._fault(F.HEARTBEAT_LOST, int(silent_ms))

    # ===========================================================================================
    # the control loop
    def tick(self) -> None:
        """One virtual millisecond: sensors, regulator, task, motion, plant, faults, telemetry, UART."""
        t_us = self.t_us = self.t_us + TICK_US
        pl = self.plant
        conv = pl.take_conversion()
        if conv is not None:
            self.load_raw = conv
            self._last_conv_us = t_us
            self._new_conv = True
            c = conv - self.tare_offset
            self.load_counts = c if self.config.load_counts_per_n >= 0 else -c
        else:
            self._new_conv = False
        vacuum_pa = self.vacuum_pa = round(pl.read_gauge_kpa() * 1000.0)
        self.limit = pl.limit_closed
        target = self.target_pa
        if target is not None:
            half = self._half_band_pa
            if vacuum_pa < target - half:
                self.pump = self.valve = True
            elif vacuum_pa > target + half:
                self.pump = self.valve = False
            if self._reach is not None and abs(vacuum_pa - self._reach[0]) <= self.config.pressure_tolerance_pa:
                self._reach = None
        if self.task is not None:
            try:
                next(self.task)
            except StopIteration:
                self.task = None
                if self.state in (m.State.BUSY, m.State.CYCLE):
                    self.state = m.State.IDLE
                self.phase = m.Phase.IDLE
            except Trip as trip:
                self.task = None
                self._fault(trip.code, trip.value_a, trip.value_b)
        motion = self.motion
        steps = motion.tick(TICK_S) if motion.active else 0
        if steps:
            self.position_steps += steps
        pl.step(steps, self.pump, self.valve, self.vent)
        if self.state != FAULTED:
            self._check_faults()
        if self.phase == LIFT and self.cycle is not None:
            self._track_peak()
        tel = self.telemetry
        if tel.due(t_us):
            tel.push(m.Sample(
                t_us=t_us & 0xFFFFFFFF, position_steps=_i32(self.position_steps), vacuum_pa=_i32(self.vacuum_pa),
                load_counts=_i32(self.load_counts), phase=self.phase, flags=self.flags()), t_us)
        link = self.link
        if len(link.tx) <= TX_ROOM and tel.ready(t_us):
            link.stream(tel.batch(t_us))
        link.uart_tick()

    def _track_peak(self) -> None:
        if self._peak_counts is None or self.load_counts > self._peak_counts:
            self._peak_counts = self.load_counts
            self._peak_pos = self.position_steps
        tr = self.cycle_truths[-1]
        f = self.plant.force_n
        if f > tr.peak_force_n:
            tr.peak_force_n = f
            tr.vacuum_at_peak_kpa = self.plant.vacuum_kpa
        if self._new_conv and f > tr.peak_force_sampled_n:
            tr.peak_force_sampled_n = f

def _i32(v: int) -> int:
    """Clamp to the wire's i32 range."""
    return max(-(1 << 31), min((1 << 31) - 1, int(v)))
