"""HIL figures for `make bench`: safety timings in emulated time, emulator speed, the smoke campaign's wall time."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from jamrig.bench.figure import Figure, at_least, at_most
from jamrig.hil.build import REPO, ensure_built
from jamrig.hil.device import HilDevice, default_max_speed
from jamrig.hil.safety import abort_to_vent, heartbeat_to_safe, over_vacuum_to_vent
from jamrig.link.probe import Probe
from jamrig.sim import RigParams

SMOKE = REPO / "tests" / "hil" / "smoke-hil.toml"


def safety_figures(heartbeat_timeout_ms: int = 500) -> list[Figure]:
    built = ensure_built()
    # emulated-time figures: real time, so that a 500 ms watchdog is fed by the wall-clock heartbeats as on a board
    with HilDevice(RigParams(contact_depth_mm=3.0, start_position_mm=2.0), seed=5, built=built, max_speed=1.0) as dev:
        probe = Probe(dev.port)
        try:
            probe.info()  # HELLO with this schema's hash opens the firmware's command gate
            timings = [abort_to_vent(dev, probe), heartbeat_to_safe(dev, probe, heartbeat_timeout_ms),
                       over_vacuum_to_vent(dev, probe)]
        finally:
            probe.close()
    out = []
    for t in timings:
        out.append(Figure(f"HIL {t.name}", t.ms, "ms (emulated)", f"target {t.target_ms:g} ms", t.target_ms,
                          f"<= {t.target_ms:g} ms", met=at_most(t.ms, t.target_ms),
                          note="firmware.elf in simavr at 16 MHz; pin edges timed in AVR cycles"))
    return out


def smoke_figures(runs: int = 3) -> list[Figure]:
    """The reduced smoke campaign over the HIL backend, `runs` times: median emulator speed and wall time (the
    emulator shares the machine with the host, so one run reads whatever else the machine did meanwhile)."""
    from jamrig.campaign.runner import run_campaign

    speeds, walls, emulated, ended = [], [], [], []
    for _ in range(runs):
        held: dict[str, object] = {}
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            result = run_campaign(SMOKE, Path(tmp) / "smoke-hil.h5", backend="hil", seed=0,
                                  on_session=lambda s, held=held: held.setdefault("s", s))
            walls.append(time.perf_counter() - t0)
        stats = held["s"].rig.sim.stats()  # type: ignore[attr-defined]
        speeds.append(float(stats["speed"]))
        emulated.append(float(stats["emulated_s"]))
        ended.append(result.ended)
    speed, wall = statistics.median(speeds), statistics.median(walls)
    cap = default_max_speed()
    spread = f"runs {min(speeds):.2f}-{max(speeds):.2f}"
    return [
        Figure("HIL emulator speed (firmware in simavr + plant bridge)", speed, "emulated s / wall s",
               "target 3x real time", 3.0, ">= 3", met=at_least(speed, 3.0),
               note=f"median of {runs} runs ({spread}) of {statistics.median(emulated):.1f} emulated s, the reduced "
                    f"smoke campaign; held to at most {cap:g}x so that the host's wall-clock keepalive feeds the "
                    "default watchdog"),
        Figure("HIL reduced smoke campaign, 2 setpoints x 2 repeats", wall, "s (wall)",
               "its emulated duration", statistics.median(emulated), met=all(e == "complete" for e in ended),
               note=f"median of {runs} runs of tests/hil/smoke-hil.toml via --backend hil incl. build check and "
                    f"connect; ended {', '.join(sorted(set(ended)))}"),
    ]


def figures() -> list[Figure]:
    return [*safety_figures(), *smoke_figures()]
