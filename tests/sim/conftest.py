"""Fixtures for the sim tests: a SimDevice on a pty with a connected minimal client."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest
from sim_client import Client

from jamrig.sim import Effects, RigParams, SimDevice


@pytest.fixture
def connect() -> Iterator[Callable[..., tuple[SimDevice, Client]]]:
    """connect(rig=..., effects=..., heartbeat_s=..., hello=True, **SimDevice kwargs) -> (device, client).

    hello: the client says HELLO with this schema's hash first (the device refuses motion, vacuum and
    configuration before it)."""
    opened: list[tuple[SimDevice, Client]] = []

    def make(rig: RigParams | None = None, effects: Effects | None = None, heartbeat_s: float | None = 0.3,
             hello: bool = True, **kw: object) -> tuple[SimDevice, Client]:
        dev = SimDevice(rig or RigParams(), effects or Effects(), **kw)  # type: ignore[arg-type]
        port = dev.start()
        client = Client(port, heartbeat_s=heartbeat_s)
        opened.append((dev, client))
        if hello:
            client.info()
        return dev, client

    yield make
    for dev, client in opened:
        client.close()
        dev.stop()
        assert dev.error is None, f"device thread died: {dev.error!r}"
