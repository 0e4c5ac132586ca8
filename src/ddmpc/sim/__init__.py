"""Closed-loop simulation."""

from ddmpc.sim.closed_loop import ClosedLoop, RunResult
from ddmpc.sim.latency import LATENCY_MODES, LatencyConfig
from ddmpc.sim.plant import PLANT_MODELS, KinematicPlant, Plant, PlantConfig
from ddmpc.sim.plants import make_plant

__all__ = ["ClosedLoop", "RunResult", "PLANT_MODELS", "KinematicPlant", "Plant", "PlantConfig", "make_plant", "LatencyConfig",
           "LATENCY_MODES"]
