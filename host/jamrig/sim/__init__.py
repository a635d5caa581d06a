"""The simulated rig: physical plant, switchable hidden effects, simulated firmware and a fast generator."""

from jamrig.sim.effects import (
    Effects,
    FrameCompliance,
    JammingThreshold,
    LoadCellDrift,
    MembraneFatigue,
    MembraneStretch,
    PackingHistory,
    PressureLeak,
    PressureOffset,
    RateDependence,
    SealSuction,
)
from jamrig.sim.params import RigParams, friction_from_roughness

__all__ = [
    "Effects",
    "FrameCompliance",
    "JammingThreshold",
    "LoadCellDrift",
    "MembraneFatigue",
    "MembraneStretch",
    "PackingHistory",
    "PressureLeak",
    "PressureOffset",
    "RateDependence",
    "RigParams",
    "SealSuction",
    "SimDevice",
    "friction_from_roughness",
]


def __getattr__(name: str) -> object:
    """SimDevice is imported lazily so that synth users do not load the device and serial stack."""
    if name == "SimDevice":
        from jamrig.sim.device import SimDevice

        return SimDevice
    raise AttributeError(name)
