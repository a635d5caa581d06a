"""jamrig: control, acquisition and analysis for granular (jamming) gripper test rigs."""

__version__ = "0.1.0"
