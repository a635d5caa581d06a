"""What a campaign needs from a rig, whatever drives it: the `Rig` interface and the cycle it hands back.

A `Session` is given an opened `Rig` and uses nothing else: `connect` (identity and limits),
`configure` (the device configuration in force), `run_cycle` (one six-phase cycle, its samples as raw
rows with their gaps counted), `status` / `safe_state` / `clear_fault` for the operator,
`link_counters` for the recording's `/link`, and `close`. `jamrig.rigs.protocol.ProtocolRig`
implements it over the jamrig serial protocol (simulated rig, HIL, a real board);
`jamrig.rigs.replay.ReplayRig` plays a recording back without any protocol.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from jamrig.campaign.control import RunControl
from jamrig.device import DeviceInfo
from jamrig.protocol import messages as m


class CycleInterrupted(Exception):
    """The cycle did not finish normally; `status` is aborted, faulted or interrupted. A rig attaches what it
    collected before the end as `raw` (a RawCycle) so the partial cycle can be recorded."""

    def __init__(self, status: str, reason: str, fault: str = "none") -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason
        self.fault = fault
        self.raw: RawCycle | None = None


@dataclass
class RawCycle:
    """One cycle as a rig collected it: raw rows (jamrig.samples.RAW_COLUMNS), events, losses."""

    rows: list[tuple[int, ...]] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    t0_us: int | None = None
    result: m.CycleResult | None = None
    fault: m.Fault | None = None
    samples_lost: int = 0
    samples_repeated: int = 0  # samples whose counter was not after the last one recorded (dropped)
    last_counter: int | None = None
    last_phase: int = 0
    idle_after: int = 0  # phase-0 samples seen after the cycle's samples (the cycle is over)
    last_t_us: int | None = None  # device time of the last sample seen
    result_lost: bool = False  # CYCLE_RESULT never arrived; the end was seen in the telemetry


class Rig(Protocol):
    """An opened rig. `name` is the backend recorded in files; `url` and `baudrate` say how it was reached."""

    name: str
    url: str
    baudrate: int
    sim: Any  # the simulated device behind it (tests read its truth), None for hardware and replays

    def connect(self) -> DeviceInfo:
        """Handshake: who the device is and its limits. Keepalives, where the rig needs them, run from here on."""
        ...

    def configure(self, config: m.DeviceConfig) -> m.DeviceConfig:
        """Puts the configuration in force (clearing a latched fault first) and returns what the device holds."""
        ...

    def run_cycle(self, params: m.CycleParams, control: RunControl, on_phase: Callable[[int], None] | None,
                  on_rows: Callable[[list], None] | None) -> RawCycle:
        """Runs one cycle to its end; raises CycleInterrupted (with `raw`) after leaving the rig safe."""
        ...

    def status(self) -> m.Status:
        """The device's state, phase, fault, flags and readings now."""
        ...

    def safe_state(self) -> None:
        """Motor stopped, vacuum valve closed, vent open."""
        ...

    def clear_fault(self) -> None:
        """The operator acknowledges a latched fault; the rig stays in the safe state."""
        ...

    def link_counters(self) -> dict[str, int]:
        """The transport's counters for the recording's /link (empty for a rig without a link)."""
        ...

    @property
    def alive(self) -> bool: ...

    def close(self) -> None:
        """Leaves the rig safe and releases it (says BYE where the protocol has one)."""
        ...
