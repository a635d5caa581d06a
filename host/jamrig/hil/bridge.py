"""The plant bridge process: runs the simavr harness and steps jamrig.sim.plant once per emulated millisecond.

Started by HilDevice as `python -m jamrig.hil.bridge`. Its stdin carries one JSON line of setup
(harness, elf, rig, effects, seed), then JSON commands (inject, grips, safety, stats, quit); each
command gets one JSON line on stdout. The first stdout line is {"port": PTY} once the harness runs.

The sensor record for a tick is sent SENSOR_LEAD_TICKS ahead of it: the harness runs tick k + 1 on readings taken
after tick k - 1 while the plant steps on tick k's report, so the emulator and the plant run at the same time
instead of in turn. The firmware reads its sensors up to 2 ms after the pins moved, one tick more than in strict
alternation (its own sensors lag more: the HX711 converts for 12.5 ms); a reading is logged under the tick it was
applied in (vacuum_log), which is what the safety timings count from.
"""

from __future__ import annotations

import base64
import contextlib
import dataclasses
import json
import os
import pickle
import select
import socket
import struct
import subprocess
import sys
import time
import tty
from collections import deque
from typing import Any

from jamrig.link.link import DEFAULT_TIMING
from jamrig.sim.params import RigParams
from jamrig.sim.plant import Plant, PlantFaults

TICK_CYCLES = 16000  # 1 ms at 16 MHz
REPORT = struct.Struct("<IiBBHHHQQQ")  # harness.c report_t
SENSORS = struct.Struct("<HBBi")  # harness.c sensors_t
OUT_PUMP, OUT_VALVE, OUT_VENT_OPEN, OUT_MOTOR, OUT_FAST, OUT_LED = 1, 2, 4, 8, 16, 32
IN_LIMIT, IN_ESTOP, IN_CONVERSION, IN_QUIT = 1, 2, 4, 128
EV_VENT_OPENED, EV_HX711_READ, EV_SAFE = 1, 2, 4
SENSOR_LEAD_TICKS = 1  # sensor records in flight ahead of the tick the harness runs
CONTROL_EVERY = 16  # ticks between two looks at the command pipe
PACE_EVERY = 8  # ticks between two looks at the wall clock
# Wall time the emulation may make up after it fell behind (a loaded machine): at most this much is run faster
# than max_speed, so that no stretch of emulated time outruns the host's wall-clock keepalive.
CATCH_UP_S = 0.02
# Once the host has spoken, a silence longer than two of its keepalives (it is stalled: a loaded machine, or it
# stopped on purpose) slows the emulation to SILENT_SPEED until it speaks again. The firmware sees the same
# emulated time either way; the host gets more wall time before its watchdog runs out, and a deliberate
# silence (a heartbeat-loss test) still ends in the fault, later on the wall clock.
HOST_SILENT_S = 2 * DEFAULT_TIMING.keepalive_s
SILENT_SPEED = 0.5
VACUUM_LOG_TICKS = 120_000  # two emulated minutes of applied sensor readings

# NXP MPXV6115V on the Uno's A0 (hardware/pins.toml): 4600 mV at 0 Pa vacuum, 200 mV at 115 kPa.
MV_AT_ZERO, MV_AT_FULL, FULL_SCALE_PA = 4600.0, 200.0, 115000.0


def sensor_mv(gauge_kpa: float) -> int:
    """The sensor's output in mV for a gauge reading (the inverse of the firmware's conversion)."""
    mv = MV_AT_ZERO - gauge_kpa * 1000.0 * (MV_AT_ZERO - MV_AT_FULL) / FULL_SCALE_PA
    return int(min(max(round(mv), 0), 5000))


def mv_to_pa(mv: int) -> int:
    """What the firmware computes from a sensor voltage: the 10-bit ADC code (AVcc = 5 V), then
    core/vacuum.cpp's conversion (C integer division)."""
    code = min(1023, mv * 1024 // 5000)
    mv_q = code * 5000 // 1024
    num = (int(MV_AT_ZERO) - mv_q) * int(FULL_SCALE_PA)
    den = int(MV_AT_ZERO - MV_AT_FULL)
    return num // den if num >= 0 else -((-num) // den)


class Bridge:
    """One harness process and one plant, lock-stepped over a socketpair."""

    def __init__(self, setup: dict[str, Any]) -> None:
        rig = RigParams(**setup["rig"])
        effects = pickle.loads(base64.b64decode(setup["effects"]))
        self.plant = Plant(rig, effects, int(setup["seed"]), dt_s=0.001)
        self.max_speed = float(setup["max_speed"])  # emulated s per wall s at most
        master, slave = os.openpty()
        tty.setraw(slave)
        self.port = os.ttyname(slave)
        os.close(slave)  # the harness sees the host open the port when the slave side is opened again
        self.chan, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self.proc = subprocess.Popen([setup["harness"], setup["elf"], str(master), str(child.fileno())],
                                     pass_fds=(master, child.fileno()), stdin=subprocess.DEVNULL,
                                     stdout=sys.stderr.fileno(), stderr=sys.stderr.fileno())
        os.close(master)
        child.close()
        self.tick = 0
        self.fast = True
        self.outputs = OUT_VENT_OPEN
        self.started_wall: float | None = None
        self._pace_from = (0.0, 0)  # (wall s, tick) that the pace counts from
        self._pace_speed = self.max_speed  # max_speed, or SILENT_SPEED while the host is silent
        self._host_heard: float | None = None  # wall time of the last tick that took a byte from the host
        self.rx_total = 0
        self.tx_total = 0
        self.hx711_reads = 0
        self.vent_edges: list[dict[str, int]] = []
        self.safe_entries: list[dict[str, int]] = []
        self.vacuum_log: deque[tuple[int, int]] = deque(maxlen=VACUUM_LOG_TICKS)  # (tick, reading Pa)
        self._last_vent_cycle = 0
        self._last_safe_cycle = 0
        self._buf = bytearray()
        self.sampled_peak: dict[int, float] = {}  # grip -> largest true force at an HX711 conversion since it formed

    # ------------------------------------------------------------------------------------------
    def sensors(self, tick: int) -> bytes:
        """The sensor record the harness applies in `tick` (the plant as it stands now)."""
        pl = self.plant
        gauge = pl.read_gauge_kpa()
        mv = sensor_mv(gauge)
        self.vacuum_log.append((tick, mv_to_pa(mv)))
        inputs = (IN_LIMIT if pl.limit_closed else 0) | (IN_ESTOP if pl.faults.estop else 0)
        conv = pl.take_conversion()
        if conv is not None:
            inputs |= IN_CONVERSION
            if pl.grips:  # from the grip's forming to the next one, its release step included
                i = len(pl.grips) - 1
                self.sampled_peak[i] = max(self.sampled_peak.get(i, float("-inf")), pl.force_n)
        return SENSORS.pack(mv, inputs, 0, conv if conv is not None else 0)

    def on_report(self, data: bytes) -> None:
        tick, steps, outputs, events, rx, tx, _pad, vent_cycle, safe_cycle, delim_cycle = REPORT.unpack(data)
        if self.started_wall is None:
            self.started_wall = time.monotonic()
            self._pace_from = (self.started_wall, tick)
        fast = bool(outputs & OUT_FAST)
        if fast != self.fast:
            self.fast = fast
            self.plant.set_hx711_rate(80.0 if fast else 10.0)
        self.outputs = outputs
        self.plant.step(steps, bool(outputs & OUT_PUMP), bool(outputs & OUT_VALVE), bool(outputs & OUT_VENT_OPEN))
        self.rx_total += rx
        if rx:
            self._host_heard = time.monotonic()
        self.tx_total += tx
        if events & EV_HX711_READ:
            self.hx711_reads += 1
        if events & EV_VENT_OPENED and vent_cycle != self._last_vent_cycle:
            self._last_vent_cycle = vent_cycle
            self.vent_edges.append({"cycle": vent_cycle, "delim_cycle": delim_cycle, "tick": tick})
        if events & EV_SAFE and safe_cycle != self._last_safe_cycle:
            self._last_safe_cycle = safe_cycle
            self.safe_entries.append({"cycle": safe_cycle, "delim_cycle": delim_cycle, "tick": tick})
        self.tick = tick + 1
        if self.tick % PACE_EVERY == 0:
            self._pace()

    def _pace(self) -> None:
        """Hold the emulation back to max_speed x the wall clock (the firmware sleeps between interrupts, which
        the emulator skips at once), or to SILENT_SPEED while the host is silent. Time lost while the machine was
        busy is not made up beyond CATCH_UP_S: a burst at full emulator speed would let the firmware's watchdog
        run out between two of the host's keepalives, which it sends on the wall clock."""
        now = time.monotonic()
        speed = self.max_speed
        if self._host_heard is not None and now - self._host_heard > HOST_SILENT_S:
            speed = min(speed, SILENT_SPEED)
        if speed != self._pace_speed:
            self._pace_speed = speed
            self._pace_from = (now, self.tick)
        wall0, tick0 = self._pace_from
        ahead_s = wall0 + (self.tick - tick0) / 1000.0 / speed - now
        if ahead_s > 0.0:
            time.sleep(ahead_s)
        elif ahead_s < -CATCH_UP_S:
            self._pace_from = (now - CATCH_UP_S, self.tick)

    def first_above(self, pa: int, before_cycle: int) -> int | None:
        """Start cycle of the first reading above pa since the readings were last clearly below it (by three
        sigmas of the gauge's noise), looking back from before_cycle (None: no reading above pa). A reading
        crossing the level dips back below it by noise: the earliest of the crossing readings counts."""
        before_tick = before_cycle // TICK_CYCLES
        clearly_below = pa - 3.0 * self.plant.rig.gauge_noise_kpa * 1000.0
        first: int | None = None
        for tick, reading in reversed(self.vacuum_log):
            if tick > before_tick:
                continue
            if reading <= clearly_below:
                break
            if reading > pa:
                first = tick
        return None if first is None else first * TICK_CYCLES

    # ------------------------------------------------------------------------------------------
    def command(self, line: str) -> tuple[dict[str, Any], bool]:
        req = json.loads(line)
        op = req.get("op")
        if op == "inject":
            faults = req["faults"]
            unknown = set(faults) - set(PlantFaults.__dataclass_fields__)
            if unknown:
                return {"error": f"unknown fault(s) {sorted(unknown)}; known: "
                                 f"{sorted(PlantFaults.__dataclass_fields__)}"}, False
            for k, v in faults.items():
                setattr(self.plant.faults, k, bool(v))
            return {"ok": True, "tick": self.tick}, False
        if op == "grips":
            grips = [{**dataclasses.asdict(g), "peak_force_sampled_n": self.sampled_peak.get(i)}
                     for i, g in enumerate(self.plant.grips)]
            return {"grips": grips}, False
        if op == "safety":
            return {"vent_edges": self.vent_edges[-64:], "safe_entries": self.safe_entries[-64:]}, False
        if op == "first_above":
            return {"cycle": self.first_above(int(req["pa"]), int(req["before_cycle"]))}, False
        if op == "stats":
            wall = time.monotonic() - self.started_wall if self.started_wall is not None else 0.0
            pl = self.plant
            return {"ticks": self.tick, "emulated_s": self.tick / 1000.0, "wall_s": wall,
                    "speed": (self.tick / 1000.0) / wall if wall > 0 else 0.0, "pace_speed": self._pace_speed,
                    "rx_bytes": self.rx_total,
                    "tx_bytes": self.tx_total, "hx711_reads": self.hx711_reads, "conversions": pl.conversions,
                    "position_steps": pl.position_steps, "vacuum_kpa": pl.vacuum_kpa, "force_n": pl.force_n,
                    "outputs": self.outputs, "running": self.proc.poll() is None}, False
        if op == "quit":
            return {"ok": True}, True
        return {"error": f"unknown op {op!r}"}, False

    def run(self, control: LineReader) -> None:
        out = sys.stdout
        out.write(json.dumps({"port": self.port, "pid": self.proc.pid}) + "\n")
        out.flush()
        chan = self.chan
        chan.sendall(b"".join(self.sensors(t) for t in range(SENSOR_LEAD_TICKS + 1)))
        chan.settimeout(0.05)
        ctl_fd = control.fd
        since_ctl = 0
        quit_ = False
        while not quit_:
            since_ctl += 1
            if since_ctl >= CONTROL_EVERY:
                since_ctl = 0
                while not quit_ and (control.pending() or select.select([ctl_fd], [], [], 0)[0]):
                    line = control.readline()
                    if line is None:
                        quit_ = True
                        break
                    if not line:
                        continue
                    reply, quit_ = self.command(line)
                    out.write(json.dumps(reply) + "\n")
                    out.flush()
                if quit_:
                    break
            try:
                chunk = chan.recv(REPORT.size - len(self._buf))
            except TimeoutError:
                since_ctl = CONTROL_EVERY  # the harness waits (for the host to open the port): serve commands
                if self.proc.poll() is not None:
                    break
                continue
            if not chunk:
                break
            self._buf += chunk
            if len(self._buf) < REPORT.size:
                continue
            self.on_report(bytes(self._buf))
            self._buf.clear()
            chan.sendall(self.sensors(self.tick + SENSOR_LEAD_TICKS))
        self.stop()

    def stop(self) -> None:
        with contextlib.suppress(OSError):
            self.chan.sendall(SENSORS.pack(0, IN_QUIT, 0, 0))
        try:
            self.proc.wait(timeout=2.0 if self.started_wall is not None else 0.1)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.chan.close()


class LineReader:
    """Lines from a pipe without Python's buffering hiding them from select()."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self._buf = bytearray()

    def pending(self) -> bool:
        return b"\n" in self._buf

    def readline(self) -> str | None:
        """The next line ('' when only part of one has arrived); None at end of input."""
        while b"\n" not in self._buf:
            chunk = os.read(self.fd, 65536)
            if not chunk:
                return None
            self._buf += chunk
            if b"\n" not in self._buf and not select.select([self.fd], [], [], 0)[0]:
                return ""
        line, _, rest = self._buf.partition(b"\n")
        self._buf = bytearray(rest)
        return line.decode()


def main() -> int:
    control = LineReader(sys.stdin.fileno())
    first = None
    while not first:
        first = control.readline()
        if first is None:
            return 1
    setup = json.loads(first)
    bridge = Bridge(setup)
    try:
        bridge.run(control)
    finally:
        if bridge.proc.poll() is None:
            bridge.proc.kill()
    return 0


if __name__ == "__main__":
    sys.exit(main())
