"""Closed-loop simulation."""

from ddmpc.sim.closed_loop import ClosedLoop, RunResult
from ddmpc.sim.plant import KinematicPlant, PlantConfig

__all__ = ["ClosedLoop", "RunResult", "KinematicPlant", "PlantConfig"]
