"""HilDevice: the firmware in simavr behind a pty, its rig physics stepped by the plant bridge process."""

from __future__ import annotations

import base64
import contextlib
import dataclasses
import json
import os
import pickle
import select
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from jamrig.hil.build import BUILD_DIR, Built, ensure_built
from jamrig.sim.effects import Effects
from jamrig.sim.params import RigParams
from jamrig.sim.plant import PlantFaults

TICK_CYCLES = 16000  # emulated cycles per millisecond (16 MHz)


def default_max_speed() -> float:
    """The fastest the emulated clock may run against the wall: the host keeps the link alive on the wall clock
    (a HEARTBEAT every `keepalive_s`), the firmware's watchdog counts emulated time, so at this speed the default
    watchdog still receives the five keepalives the link's timing promises it."""
    from jamrig.link.link import DEFAULT_TIMING

    return DEFAULT_TIMING.watchdog_s / 5.0 / DEFAULT_TIMING.keepalive_s


class HilError(RuntimeError):
    """The harness or the plant bridge failed; the message carries the tail of their log."""


class HilDevice:
    """The Uno firmware on an emulated ATmega328P wired to jamrig.sim.plant: `start()` returns the pty path.

    Same hooks as SimDevice where the hardware allows: `inject(...)` switches plant failures, `grips`
    gives the plant's true grips; `safety()` and `first_above()` give emulated-time edge timings.
    """

    def __init__(self, rig: RigParams | None = None, effects: Effects | None = None, seed: int = 0,
                 built: Built | None = None, max_speed: float | None = None) -> None:
        """max_speed: emulated s per wall s at most (None: `default_max_speed()`); the firmware idles between
        interrupts, so the emulator would otherwise outrun the host's wall-clock keepalive."""
        if max_speed is not None and not max_speed > 0:
            raise ValueError(f"max_speed {max_speed!r}: must be > 0")
        self.max_speed = default_max_speed() if max_speed is None else float(max_speed)
        self.rig = rig if rig is not None else RigParams()
        self.effects = effects if effects is not None else Effects()
        self.seed = seed
        self.built = built
        self.port = ""
        self._proc: subprocess.Popen[bytes] | None = None
        self._out = b""
        self._log_path: Path | None = None
        self._final: dict[str, Any] | None = None  # grips and stats read just before stop()

    # ------------------------------------------------------------------------------------------
    def start(self) -> str:
        if self._proc is not None:
            return self.port
        built = self.built or ensure_built()
        (BUILD_DIR / "logs").mkdir(parents=True, exist_ok=True)
        fd, log = tempfile.mkstemp(prefix="bridge-", suffix=".log", dir=BUILD_DIR / "logs")
        self._log_path = Path(log)
        setup = {"harness": str(built.harness), "elf": str(built.elf), "rig": dataclasses.asdict(self.rig),
                 "effects": base64.b64encode(pickle.dumps(self.effects)).decode(), "seed": self.seed,
                 "max_speed": self.max_speed}
        env = dict(os.environ)
        self._proc = subprocess.Popen([sys.executable, "-m", "jamrig.hil.bridge"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=fd, env=env)
        os.close(fd)
        assert self._proc.stdin is not None
        self._proc.stdin.write((json.dumps(setup) + "\n").encode())
        self._proc.stdin.flush()
        first = self._read_line(20.0)
        self.port = str(first["port"])
        return self.port

    def stop(self) -> None:
        proc = self._proc
        if proc is None:
            return
        with contextlib.suppress(OSError, HilError, ValueError):
            self._final = {"grips": self._call("grips", 5.0)["grips"], "stats": self._call("stats", 5.0)}
        self._proc = None
        with contextlib.suppress(OSError, HilError, ValueError):
            assert proc.stdin is not None
            proc.stdin.write(b'{"op": "quit"}\n')
            proc.stdin.flush()
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        for f in (proc.stdin, proc.stdout):
            with contextlib.suppress(OSError):
                if f is not None:
                    f.close()
        if self._log_path is not None and proc.returncode == 0:
            with contextlib.suppress(OSError):
                self._log_path.unlink()

    def __enter__(self) -> HilDevice:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------------------------------
    def _log_tail(self) -> str:
        if self._log_path is None:
            return ""
        with contextlib.suppress(OSError):
            return self._log_path.read_text(errors="replace")[-3000:]
        return ""

    def _read_line(self, timeout_s: float) -> dict[str, Any]:
        proc = self._proc
        if proc is None or proc.stdout is None:
            raise HilError("HIL device not started")
        fd = proc.stdout.fileno()
        end = time.monotonic() + timeout_s
        while b"\n" not in self._out:
            left = end - time.monotonic()
            if left <= 0:
                raise HilError(f"plant bridge did not answer within {timeout_s:g} s\n{self._log_tail()}")
            if select.select([fd], [], [], left)[0]:
                chunk = os.read(fd, 65536)
                if not chunk:
                    raise HilError(f"plant bridge exited (rc {proc.poll()})\n{self._log_tail()}")
                self._out += chunk
        line, _, self._out = self._out.partition(b"\n")
        reply = json.loads(line)
        if "error" in reply:
            raise HilError(str(reply["error"]))
        return reply  # type: ignore[no-any-return]

    def _call(self, op: str, timeout_s: float = 10.0, **args: Any) -> dict[str, Any]:
        proc = self._proc
        if proc is None or proc.stdin is None:
            raise HilError("HIL device not started")
        proc.stdin.write((json.dumps({"op": op, **args}) + "\n").encode())
        proc.stdin.flush()
        return self._read_line(timeout_s)

    # ------------------------------------------------------------------------------------------
    def inject(self, **faults: bool) -> None:
        """Switch hardware failures on or off: pump_failure, over_vacuum, limit_switch, load_cell_dead, estop."""
        unknown = set(faults) - set(PlantFaults.__dataclass_fields__)
        if unknown:
            raise ValueError(f"HilDevice.inject: unknown fault(s) {sorted(unknown)}; "
                             f"known: {sorted(PlantFaults.__dataclass_fields__)}")
        self._call("inject", faults={k: bool(v) for k, v in faults.items()})

    @property
    def grips(self) -> list[dict[str, Any]]:
        """The plant's true grips since power-up (GripTruth fields plus peak_force_sampled_n, the
        largest true force at an HX711 conversion); after stop(), as they were at the end."""
        if self._proc is None and self._final is not None:
            return list(self._final["grips"])
        return list(self._call("grips")["grips"])

    def stats(self) -> dict[str, Any]:
        """Emulated ticks and time, wall time, speed (emulated s per wall s), bytes, plant state;
        after stop(), as they were at the end."""
        if self._proc is None and self._final is not None:
            return dict(self._final["stats"])
        return self._call("stats")

    def safety(self) -> dict[str, list[dict[str, int]]]:
        """Recent vent-open edges and safe-state entries, each with the cycle at which the host's
        last frame delimiter had arrived before it (emulated cycles, 16 per microsecond)."""
        return self._call("safety")  # type: ignore[return-value]

    def first_above(self, pa: int, before_cycle: int) -> int | None:
        """Cycle of the first applied vacuum reading above pa since the readings were last clearly below it,
        looking back from before_cycle."""
        c = self._call("first_above", pa=pa, before_cycle=before_cycle)["cycle"]
        return None if c is None else int(c)

    @property
    def speed_factor(self) -> float:
        return float(self.stats()["speed"])
