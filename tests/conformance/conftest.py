"""Conformance fixtures: one `connect` that opens the simulated device, the firmware in simavr, or a real board."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from conf_helpers import ALL_BACKENDS, BOARD_SKIP, RIG, Rig, default_config

from jamrig.hil import HilDevice, ensure_built
from jamrig.hil.build import Built
from jamrig.link.probe import Probe
from jamrig.protocol import messages as m
from jamrig.sim import Effects, SimDevice


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "backends(*names): the backends a conformance test runs on")


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "backend" in metafunc.fixturenames:
        marker = metafunc.definition.get_closest_marker("backends")
        names = marker.args if marker else ALL_BACKENDS
        metafunc.parametrize("backend", names)


@pytest.fixture(scope="session")
def hil_built() -> Built:
    """`make firmware` and the simavr harness, once per session (the suite builds what it needs)."""
    return ensure_built()


@pytest.fixture
def connect(backend: str, request: pytest.FixtureRequest) -> Iterator[Callable[..., Rig]]:
    """connect(speed=None, heartbeat_s=0.1, effects=None, hello=True) -> Rig.

    hello: say HELLO with this schema's hash first, as every host does (the device refuses motion,
    vacuum and configuration before it; it also arms the watchdog, which the probe's heartbeats feed).
    speed: the device's clock in virtual (emulated) s per wall s at most, busy or idle (None: the simulated
    device as fast as it goes when busy, 5x when idle; the firmware in simavr as fast as the emulator goes,
    up to the speed at which the host's keepalive still feeds the default watchdog).
    """
    if backend == "board" and not os.environ.get("JAMRIG_PORT"):
        print(f"\nconformance: {BOARD_SKIP}")
        pytest.skip(BOARD_SKIP)
    opened: list[tuple[Probe, Any]] = []

    def make(speed: float | None = None, heartbeat_s: float | None = 0.1, effects: Effects | None = None,
             hello: bool = True) -> Rig:
        dev: Any
        if backend == "sim":
            dev = SimDevice(RIG, effects or Effects(), seed=1, max_speed_factor=speed,
                            idle_speed_factor=speed if speed is not None else 5.0)
            port = dev.start()
        elif backend == "hil":
            dev = HilDevice(RIG, effects or Effects(), seed=1, built=request.getfixturevalue("hil_built"),
                            max_speed=speed)
            port = dev.start()
        else:
            dev = None
            port = os.environ["JAMRIG_PORT"]
        probe = Probe(port, heartbeat_s=heartbeat_s)
        opened.append((probe, dev))
        if dev is None:  # a real board keeps its state between tests: back to idle, defaults
            probe.info()
            probe.ack(m.Abort())
            probe.ack(m.ClearFault())
            probe.ack(m.SetConfig(config=default_config()))
            if not hello:
                probe.ack(m.Bye())
        elif hello:
            probe.info()
        return Rig(backend, probe, dev)

    yield make
    for probe, dev in opened:
        probe.close()
        if dev is not None:
            dev.stop()
            if isinstance(dev, SimDevice):
                assert dev.error is None, f"device thread died: {dev.error!r}"
