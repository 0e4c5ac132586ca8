"""Navigation in grid worlds: route planning with the hacks, obstacle-aware MPC, collision checks."""

from ddmpc.navigation.footprint import Footprint
from ddmpc.navigation.sensing import SENSING_MODES, Perceiver, SensingConfig
from ddmpc.navigation.navigator import (HACKS, NAV_CONTROLLERS, NavConfig, NavPlan, NavResult, ObstacleSelector,
                                       PHYSICS_MARGIN_M, controller_spec, for_physics, navigate, parse_hacks,
                                       plan_route)

__all__ = ["Footprint", "HACKS", "NAV_CONTROLLERS", "NavConfig", "NavPlan", "NavResult", "ObstacleSelector",
           "Perceiver", "PHYSICS_MARGIN_M", "controller_spec", "for_physics", "navigate", "parse_hacks", "plan_route", "SENSING_MODES", "SensingConfig"]
