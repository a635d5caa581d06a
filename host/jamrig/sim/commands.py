"""The simulated firmware's command handlers (firmware/src/core/device.cpp): the generated gates first
(HELLO, faulted, idle), then each command's own checks and action."""

from __future__ import annotations

from typing import TYPE_CHECKING

from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.sim.cycle import CycleTruth

if TYPE_CHECKING:
    from jamrig.sim.firmware import SimFirmware

FW_VERSION = (0, 1, 0)
INFO_MAX_SAMPLE_RATE_HZ = 520  # the firmware's INFO at 115200 baud (core/config.h; conformance checks both)
BUILD_FLAGS = 0b010  # bit 1: e-stop input
D = contract.DEVICE
F = m.FaultCode


class Commands:
    """Mixed into SimFirmware: `_execute` answers one decoded command (None: not answered)."""

    def _nak(self: SimFirmware, msg: m.Message, code: int) -> m.Nak:
        return m.Nak(command_id=msg.ID, error=code)

    def _execute(self: SimFirmware, msg: m.Message) -> m.Message | None:
        mid = msg.ID
        if isinstance(msg, m.Hello):
            self.linked = msg.schema_hash == m.SCHEMA_HASH
        elif isinstance(msg, m.Heartbeat):
            return None  # not answered; receiving it restarted the watchdog
        if not self.linked and mid in contract.NEED_HELLO:
            return self._nak(msg, m.NakCode.NO_HELLO)
        if self.state == m.State.FAULTED and mid not in contract.WHEN_FAULTED:
            return self._nak(msg, m.NakCode.FAULTED)
        if mid in contract.NEED_IDLE and self.state != m.State.IDLE:
            return self._nak(msg, m.NakCode.BUSY)
        cfg = self.config
        ack = m.Ack(command_id=mid)
        if isinstance(msg, m.Hello):
            return m.Info(protocol_version=m.PROTOCOL_VERSION, schema_hash=m.SCHEMA_HASH, fw_major=FW_VERSION[0],
                          fw_minor=FW_VERSION[1], fw_patch=FW_VERSION[2], device_kind=m.DeviceKind.SIMULATED,
                          build_flags=BUILD_FLAGS, max_vacuum_pa=D.max_vacuum_pa, travel_um=cfg.travel_um,
                          max_sample_rate_hz=INFO_MAX_SAMPLE_RATE_HZ, samples_per_frame=D.samples_per_frame)
        if isinstance(msg, m.GetConfig):
            return m.Config(config=cfg)
        if isinstance(msg, m.GetStatus):
            return self.status()
        if isinstance(msg, m.SetConfig):
            c = msg.config
            if c.out_of_range() or c.hx711_rate_hz not in (10, 80) or c.sample_rate_hz > INFO_MAX_SAMPLE_RATE_HZ:
                return self._nak(msg, m.NakCode.BAD_VALUE)
            self._apply_config(c)
            return ack
        if isinstance(msg, m.Home):
            self._start_task(self._home(), m.State.BUSY)
            return ack
        if isinstance(msg, m.Tare):
            self._start_task(self._tare(), m.State.BUSY)
            return ack
        if isinstance(msg, m.Move):
            if not (0 <= msg.target_um <= cfg.travel_um and 0 < msg.speed_um_s <= cfg.max_speed_um_s):
                return self._nak(msg, m.NakCode.BAD_VALUE)
            if not self.homed:
                return self._nak(msg, m.NakCode.NOT_HOMED)
            self._start_task(self._move(self._um_to_steps(msg.target_um), msg.speed_um_s), m.State.BUSY)
            return ack
        if isinstance(msg, m.SetVacuum):
            if msg.target_pa > D.max_vacuum_pa:
                return self._nak(msg, m.NakCode.BAD_VALUE)
            self._set_target(msg.target_pa)
            self._reach = None
            if msg.target_pa > 0 and self.state != m.State.CYCLE:
                self._reach = (msg.target_pa, self.t_us + cfg.pressure_timeout_ms * 1000)
            return ack
        if isinstance(msg, m.Vent):
            self._set_target(0)
            self._reach = None
            return ack
        if isinstance(msg, m.RunCycle):
            p = msg.params
            if (p.out_of_range() or p.target_vacuum_pa > D.max_vacuum_pa
                    or p.conditioning_pa > D.max_vacuum_pa or p.approach_travel_um > cfg.travel_um):
                return self._nak(msg, m.NakCode.BAD_VALUE)
            self.cycle = p
            self.cycle_truths.append(CycleTruth(cycle_id=p.cycle_id, target_vacuum_kpa=p.target_vacuum_pa / 1000.0,
                                                effects={k: dict(vars(v)) for k, v in self.effects.active().items()}))
            self.plant.start_cycle(p.cycle_id)  # the planned cycle: a resumed campaign draws the same
            self.telemetry.configure(cfg.sample_rate_hz, self.t_us)  # samples from the cycle's first tick
            self._start_task(self._cycle(p), m.State.CYCLE)
            return ack
        if isinstance(msg, m.Abort | m.Bye):
            if isinstance(msg, m.Bye):
                self.linked = False
            running = self.phase
            self._safe_state()
            if self.state != m.State.FAULTED:
                self.state = m.State.IDLE
            if self.cycle is not None:
                self.link.after_reply.append(lambda: self._end_cycle(m.CycleStatus.ABORTED, F.ABORTED, running))
            self.phase = m.Phase.IDLE
            return ack
        if isinstance(msg, m.ClearFault):
            if self.state == m.State.FAULTED:
                if self.fault in (F.LIMIT_SWITCH, F.HOMING_FAILED):
                    self.homed = False
                self.state = m.State.IDLE
                self.fault = F.NONE
            return ack
        return self._nak(msg, m.NakCode.UNKNOWN_COMMAND)
