"""Backends by name: what serves the device (simulated rig, the firmware in simavr, a serial port, a recording),
opened as a `jamrig.rigs.Rig` for a Session."""

from __future__ import annotations

import sys
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the CLI reads BACKENDS before parsing its arguments: nothing heavy at import
    from jamrig.campaign.config import Campaign
    from jamrig.link.faults import FaultSpec
    from jamrig.rigs.base import Rig

BACKENDS = ("sim", "serial", "hil", "replay")


class BackendError(RuntimeError):
    """The backend cannot be opened."""


def open_backend(name: str, campaign: Campaign | None = None, *, port: str | None = None,
                 baudrate: int = 115200, effects: Any = None, seed: int = 0, realtime: bool = False,
                 link_faults: FaultSpec | None = None) -> Rig:
    """The rig `name` names: `port` is the serial port for serial and the recording for replay."""
    from jamrig.rigs.protocol import ProtocolRig

    if name == "sim":
        from jamrig.campaign.config import Rig as RigSetup
        from jamrig.sim import Effects, RigParams, SimDevice

        rig = campaign.rig if campaign is not None else RigSetup()
        dev = SimDevice(RigParams(**asdict(rig)), effects if effects is not None else Effects(), seed=seed,
                        realtime=realtime, baud=baudrate)
        url = dev.start()
        return ProtocolRig("sim", url, baudrate, sim=dev, close_backend=dev.stop, link_faults=link_faults)
    if name == "hil":
        from jamrig.campaign.config import Rig as RigSetup
        from jamrig.hil import BuildError, HilDevice, HilError
        from jamrig.sim import Effects, RigParams

        rig = campaign.rig if campaign is not None else RigSetup()
        from jamrig.hil.build import ensure_built

        try:
            built = ensure_built(say=lambda what: print(what, file=sys.stderr, flush=True))
        except BuildError as exc:
            raise BackendError(f"--backend hil: {exc}") from exc
        hil = HilDevice(RigParams(**asdict(rig)), effects if effects is not None else Effects(), seed=seed,
                        built=built)
        try:
            url = hil.start()
        except (BuildError, HilError) as exc:
            hil.stop()
            raise BackendError(f"--backend hil: {exc}") from exc
        return ProtocolRig("hil", url, baudrate, sim=hil, close_backend=hil.stop, link_faults=link_faults)
    if name == "serial":
        from jamrig.boards import BoardError, pick_port

        try:
            port = pick_port(port)  # the only board connected when none is named
        except BoardError as exc:
            raise BackendError(f"--backend serial: {exc}") from None
        return ProtocolRig("serial", port, baudrate, link_faults=link_faults)
    if name == "replay":
        if not port:
            raise BackendError("--backend replay needs --port FILE.h5: the recording to play back")
        from jamrig.rigs.replay import ReplayRig

        return ReplayRig(port)
    raise BackendError(f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)}")
