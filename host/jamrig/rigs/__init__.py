"""Rigs: what a Session drives. `base` is the interface, `protocol` the jamrig serial protocol (with its cycle
`collector`), `replay` a recording played back."""

from jamrig.rigs.base import CycleInterrupted, RawCycle, Rig

__all__ = ["CycleInterrupted", "RawCycle", "Rig"]
