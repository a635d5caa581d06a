"""Backends: what implements the device (simulated rig, a serial port) and how to reach it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from jamrig.campaign.config import Campaign

BACKENDS = ("sim", "serial", "hil")


class BackendError(RuntimeError):
    """The backend cannot be opened."""


@dataclass
class Backend:
    """An opened backend: the pyserial URL to connect to and how to shut it down."""

    name: str
    url: str
    baudrate: int = 115200
    sim: Any = None  # the SimDevice for name == "sim", the HilDevice for name == "hil"
    _close: Callable[[], None] = field(default=lambda: None, repr=False)

    def close(self) -> None:
        self._close()


def open_backend(name: str, campaign: Campaign | None = None, *, port: str | None = None,
                 baudrate: int = 115200, effects: Any = None, seed: int = 0, realtime: bool = False) -> Backend:
    if name == "sim":
        from jamrig.campaign.config import Rig
        from jamrig.sim import Effects, RigParams, SimDevice

        rig = campaign.rig if campaign is not None else Rig()
        dev = SimDevice(RigParams(**asdict(rig)), effects if effects is not None else Effects(), seed=seed,
                        realtime=realtime, baud=baudrate)
        url = dev.start()
        return Backend("sim", url, baudrate, dev, dev.stop)
    if name == "hil":
        from jamrig.campaign.config import Rig
        from jamrig.hil import BuildError, HilDevice, HilError
        from jamrig.sim import Effects, RigParams

        rig = campaign.rig if campaign is not None else Rig()
        hil = HilDevice(RigParams(**asdict(rig)), effects if effects is not None else Effects(), seed=seed)
        try:
            url = hil.start()  # builds the firmware (make firmware) and the harness when stale
        except (BuildError, HilError) as exc:
            hil.stop()
            raise BackendError(f"--backend hil: {exc}") from exc
        return Backend("hil", url, baudrate, hil, hil.stop)
    if name == "serial":
        if not port:
            raise BackendError("--backend serial needs --port PORT (see `jamrig ports`)")
        return Backend("serial", port, baudrate)
    raise BackendError(f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)}")
