"""SimDevice: the simulated firmware on a thread behind a real pty, on an accelerated or real-time virtual clock.

Clocks: the control loop and the plant run on a virtual clock in 1 ms ticks. With realtime=False the
virtual clock runs as fast as the CPU allows while a cycle, a move or a vacuum target is active
(capped at max_speed_factor when given) and at idle_speed_factor x real time when the device is idle,
so that an idle device does not burn a core: a tick costs a few us of Python, and the host's own work
between cycles (writing the recording, starting the next one) shares the interpreter with it.
With realtime=True it follows the wall clock.
The heartbeat watchdog always measures the host's silence on the wall clock, because the host lives
there: a host that sends a HEARTBEAT every 0.5 s wall time stays connected however fast the device runs.
It counts the wall time during which the device's own thread ran (AwakeClock): a stall of the whole
process (a loaded machine, the interpreter held by one call) stalls the host's keepalive and the device
alike, and is not the host's silence.
Back-pressure: when the host does not read the pty, the virtual clock waits (bytes are never lost
between the virtual UART and the pty); drops happen only where the virtual UART (baud/10 bytes per
virtual second) cannot carry the telemetry, exactly as on the real link.
"""

from __future__ import annotations

import collections
import contextlib
import os
import select
import threading
import time
import tty

from jamrig.sim.cycle import CycleTruth
from jamrig.sim.effects import Effects
from jamrig.sim.firmware import SimFirmware
from jamrig.sim.params import RigParams
from jamrig.sim.plant import PlantFaults

BATCH_TICKS = 5  # ticks between two looks at the bytes received while the clock is paced ...
FREE_BATCH_TICKS = 25  # ... and while it runs as fast as it can (80 us of wall time or so)
RX_POLL_S = 0.05  # the receiving thread's wait for host bytes before it checks for stop (stop also wakes it)
WIRE_BACKLOG = 16384  # bytes waiting for the host before the virtual clock pauses
WRITE_CHUNK = 2048  # bytes gathered before a write to the pty ...
WRITE_LATENCY_S = 0.001  # ... or this long on the wall clock since the last write
MAX_UNSEEN_S = 0.1  # the most wall time one pass of the device loop adds to the watchdog's clock


class AwakeClock:
    """Wall time as the device's thread saw it pass: each pass of its loop adds the wall time since the last
    pass, but at most MAX_UNSEEN_S (the loop itself never waits longer than a few milliseconds)."""

    def __init__(self) -> None:
        self._last = time.monotonic()
        self._t = self._last

    def advance(self, now: float) -> None:
        self._t += min(now - self._last, MAX_UNSEEN_S)
        self._last = now

    def __call__(self) -> float:
        return self._t + min(time.monotonic() - self._last, MAX_UNSEEN_S)


class SimDevice:
    """A simulated rig that speaks the real protocol on a pty: `start()` returns the port path."""

    def __init__(self, rig: RigParams, effects: Effects | None = None, seed: int = 0, realtime: bool = False,
                 baud: int = 115200, *, max_speed_factor: float | None = None, idle_speed_factor: float = 10.0):
        self.rig = rig
        self.effects = effects if effects is not None else Effects()
        self.seed = seed
        self.realtime = realtime
        self.baud = baud
        self.max_speed_factor = max_speed_factor
        self.idle_speed_factor = idle_speed_factor
        self.clock = AwakeClock()
        self.firmware = SimFirmware(rig, self.effects, seed, baud, wall_clock=self.clock)
        self.lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._rx_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._inbox: collections.deque[bytes] = collections.deque()  # host bytes, from the receiving thread
        self._rx_event = threading.Event()  # set when the inbox has bytes: wakes an idle device loop
        self._master = -1
        self._slave = -1
        self._wake_r = self._wake_w = -1  # a pipe that wakes the receiving thread when the device stops
        self.port = ""
        self.error: BaseException | None = None
        self.wall_s = 0.0  # wall time the device thread has run
        self.ticks = 0

    # -------------------------------------------------------------------------------------------
    def start(self) -> str:
        """Open the pty pair, start the device thread, return the slave path for pyserial."""
        if self._thread is not None:
            return self.port
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self._wake_r, self._wake_w = os.pipe()
        self.port = os.ttyname(self._slave)
        self._thread = threading.Thread(target=self._run, name=f"SimDevice {self.port}", daemon=True)
        self._rx_thread = threading.Thread(target=self._receive, name=f"SimDevice rx {self.port}", daemon=True)
        self._rx_thread.start()
        self._thread.start()
        return self.port

    def stop(self) -> None:
        """Stop the thread and close the pty."""
        self._stop.set()
        if self._wake_w >= 0:
            with contextlib.suppress(OSError):
                os.write(self._wake_w, b"x")
        for th in (self._thread, self._rx_thread):
            if th is not None:
                th.join(timeout=5.0)
        self._thread = self._rx_thread = None
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = self._wake_r = self._wake_w = -1

    def __enter__(self) -> SimDevice:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -------------------------------------------------------------------------------------------
    def inject(self, **faults: bool) -> None:
        """Switch hardware failures on or off: pump_failure, over_vacuum, limit_switch, load_cell_dead, estop."""
        unknown = set(faults) - set(PlantFaults.__dataclass_fields__)
        if unknown:
            raise ValueError(f"SimDevice.inject: unknown fault(s) {sorted(unknown)}; "
                             f"known: {sorted(PlantFaults.__dataclass_fields__)}")
        with self.lock:
            for name, on in faults.items():
                setattr(self.firmware.plant.faults, name, bool(on))

    @property
    def truth(self) -> list[CycleTruth]:
        """One entry per RUN_CYCLE accepted: true peak force, true vacuum, the grip and the effects."""
        with self.lock:
            return list(self.firmware.cycle_truths)

    @property
    def virtual_s(self) -> float:
        return self.firmware.t_us * 1e-6

    @property
    def speed_factor(self) -> float:
        """Virtual seconds per wall second so far."""
        return self.virtual_s / self.wall_s if self.wall_s > 0 else 0.0

    # -------------------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # surfaced to tests via .error; the port goes silent
            self.error = exc
            raise

    def _receive(self) -> None:
        """Waits on the pty for the host's bytes and queues them for the device loop, which so polls no file
        descriptor (a read of an empty pty costs as much as several ticks)."""
        master = self._master
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([master, self._wake_r], [], [], RX_POLL_S)
                data = os.read(master, 4096) if master in ready else b""
            except (BlockingIOError, InterruptedError):
                continue
            except (OSError, ValueError):  # the pty closing under us: wait for stop rather than spin
                self._stop.wait(RX_POLL_S)
                continue
            if data:
                self._inbox.append(data)
                self._rx_event.set()

    def _loop(self) -> None:
        fw = self.firmware
        master = self._master
        t_start = time.monotonic()
        anchor_wall, anchor_virt = t_start, fw.t_us
        anchor_speed: float | None = -1.0
        last_write = t_start
        while not self._stop.is_set():
            now = time.monotonic()
            self.clock.advance(now)
            self.wall_s = now - t_start
            if self._inbox:
                self._rx_event.clear()
                with self.lock:
                    while self._inbox:
                        fw.feed(self._inbox.popleft())
            if fw.wire and (len(fw.wire) >= WRITE_CHUNK or now - last_write >= WRITE_LATENCY_S):
                last_write = now
                try:
                    n = os.write(master, fw.wire)
                    del fw.wire[:n]
                except (BlockingIOError, InterruptedError):
                    pass
                except OSError:
                    fw.wire.clear()
            if len(fw.wire) > WIRE_BACKLOG:
                select.select([], [master], [], 0.005)
                anchor_speed = -1.0
                continue
            busy = fw.task is not None or fw.target_pa is not None or fw.motion.active
            speed = 1.0 if self.realtime else (self.max_speed_factor if busy else self.idle_speed_factor)
            if speed != anchor_speed:
                anchor_wall, anchor_virt, anchor_speed = now, fw.t_us, speed
            if speed is not None:
                allowed_us = anchor_virt + (now - anchor_wall) * speed * 1e6
                ahead_us = fw.t_us - allowed_us
                if ahead_us >= 1000:
                    self._rx_event.wait(min(ahead_us / speed * 1e-6, 0.002))
                    continue
            batch = BATCH_TICKS if speed is not None else FREE_BATCH_TICKS
            with self.lock:
                for _ in range(batch):
                    fw.tick()
            self.ticks += batch
