"""Navigation: one stack (:class:`Navigator`) that every front end drives.

config (what to do) -> route (A* and the hacks) -> sensing (the perceiver, the live map) ->
shaping (obstacles and weights for the MPC) -> navigator (all of it, with Nav2's verbs) ->
simulate (the simulator's driver) and tasks (the BARN and Sood set-ups).
"""

from ddmpc.navigation.config import (
                                     HACKS,
                                     HORIZON_BOUNDS,
                                     NAV_CONTROLLERS,
                                     PHYSICS_MARGIN_M,
                                     NavConfig,
                                     controller_spec,
                                     for_physics,
                                     parse_hacks,
                                     sensed_planning,
)
from ddmpc.navigation.footprint import Footprint
from ddmpc.navigation.navigator import Command, Navigator, NavRecord
from ddmpc.navigation.route import NavPlan, plan_route
from ddmpc.navigation.sensing import SENSING_MODES, Perceiver, SensingConfig
from ddmpc.navigation.shaping import AdaptiveWeights, ObstacleSelector
from ddmpc.navigation.simulate import NavResult, SimulatedRobot, nav_metrics, navigate

__all__ = ["AdaptiveWeights", "Command", "Footprint", "HACKS", "HORIZON_BOUNDS", "NAV_CONTROLLERS", "NavConfig",
           "NavPlan", "NavRecord", "NavResult", "Navigator", "ObstacleSelector", "Perceiver", "PHYSICS_MARGIN_M",
           "SENSING_MODES", "SensingConfig", "SimulatedRobot", "controller_spec", "for_physics", "nav_metrics",
           "navigate", "parse_hacks", "plan_route", "sensed_planning"]
