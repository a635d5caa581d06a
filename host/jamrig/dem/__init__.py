"""DEM simulations of the gripper on LIGGGHTS, from a campaign file into a normal jamrig recording."""

from jamrig.dem.simulate import run_dem

__all__ = ["run_dem"]
