"""Shared pieces of the conformance suite: backends, the short rig, the Rig handle, default config, a short cycle."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from jamrig.link.probe import Probe
from jamrig.protocol import contract
from jamrig.protocol import messages as m
from jamrig.sim import RigParams

ALL_BACKENDS = ("sim", "hil", "board")
INJECTING = ("sim", "hil")  # backends whose plant failures a test can switch on
# A short rig for both simulated backends: the carriage 2 mm below the switch at power-up, the bag on the cube at 3 mm.
RIG = RigParams(contact_depth_mm=3.0, start_position_mm=2.0)
BOARD_SKIP = ("real board: JAMRIG_PORT is not set (set JAMRIG_PORT=/dev/ttyACM0 to run the conformance suite "
              "on a connected Uno)")


@dataclass
class Rig:
    """One connected backend: its name, the probe on its port and the device object behind it (if any)."""

    backend: str
    probe: Probe
    device: Any  # SimDevice, HilDevice or None (a real board)

    def inject(self, **faults: bool) -> None:
        if self.device is None:
            raise AssertionError("a real board cannot inject plant failures: mark the test @backends(*INJECTING)")
        self.device.inject(**faults)

    @property
    def firmware(self) -> bool:
        """The Uno firmware (emulated or real) rather than the Python re-implementation."""
        return self.backend in ("hil", "board")


def default_config(**changes: int) -> m.DeviceConfig:
    """The device's defaults (the schema's), with changes."""
    return dataclasses.replace(contract.DEFAULT_CONFIG, **changes)


def short_cycle(**changes: int) -> m.CycleParams:
    """A short cycle on RIG: touch at 3 mm, press to 4 mm, one conditioning pulse, lift 2 mm."""
    base = dict(target_vacuum_pa=20000, down_speed_um_s=10000, lift_speed_um_s=1000, approach_travel_um=4000,
                lift_travel_um=2500, settle_ms=200, conditioning_pa=10000, conditioning_pulses=1, reapply_count=0,
                cycle_id=1)
    base.update(changes)
    return m.CycleParams(**base)


@dataclass(frozen=True)
class Difference:
    """A known, named difference between the simulated device and the firmware (both allowed by DEVICE.md)."""

    sim: Any
    firmware: Any
    text: str


DIFFERENCES = {
    "device_kind": Difference(m.DeviceKind.SIMULATED, m.DeviceKind.FIRMWARE,
                              "INFO.device_kind says which implementation answers"),
    "build_flags_estop": Difference(
        0b010, 0,
        "INFO.build_flags bit 1 (e-stop input fitted): the simulated device has it, the default Uno build "
        "(without -DJAMRIG_ESTOP) does not read D2, so an e-stop faults the simulated device only"),
    "heartbeat_clock": Difference(
        "wall clock", "device clock",
        "the simulated device measures the host's silence on the wall clock while its thread runs, the "
        "firmware on its own micros(); equal in real time, different when the emulator runs faster or slower "
        "than real time"),
    "vacuum_resolution": Difference(
        "gauge in Pa (80 Pa noise)", "10-bit ADC of the sensor voltage (~127 Pa per code, 4-sample mean)",
        "the firmware reads the vacuum through the ADC, so its vacuum_pa is quantised"),
}
