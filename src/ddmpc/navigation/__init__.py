"""Navigation in grid worlds: route planning with the hacks, obstacle-aware MPC, collision checks."""

from ddmpc.navigation.footprint import Footprint
from ddmpc.navigation.sensing import SENSING_MODES, SensingConfig
from ddmpc.navigation.navigator import HACKS, NavConfig, NavPlan, NavResult, navigate, parse_hacks, plan_route

__all__ = ["Footprint", "HACKS", "NavConfig", "NavPlan", "NavResult", "navigate", "parse_hacks", "plan_route",
           "SENSING_MODES", "SensingConfig"]
