"""Hardware-in-the-loop backend: the Uno firmware in simavr against the simulated rig's plant."""

from jamrig.hil.build import BuildError, ensure_built
from jamrig.hil.device import TICK_CYCLES, HilDevice, HilError

__all__ = ["TICK_CYCLES", "BuildError", "HilDevice", "HilError", "ensure_built"]
