"""Every bounded field of :class:`~ddmpc.navigation.NavConfig` refuses a value out of its bounds
with one line naming the field (the CLI, the scenario files and the ROS parameters all build one)."""

import math

import pytest

from ddmpc.navigation import NavConfig

REFUSED = [
    ("localisation", "gps"), ("map_localisation", "yes"), ("map_localisation", 1),
    ("goal_judge_m", 0.0), ("goal_judge_m", math.nan), ("goal_judge_m", 1e9), ("goal_judge_m", "1"),
    ("goal_judge_m", True), ("controller", "magic"), ("hacks", ("turbo",)), ("resolution_form", "dense"),
    ("free_waypoint_weight", 1.5), ("free_waypoint_weight", math.nan), ("horizon", 0), ("horizon", 10**6),
    ("horizon", 20.0), ("dt_s", 0.0), ("dt_s", 5.0), ("safety_margin_m", -0.1), ("inflation_margin_m", math.inf),
    ("goal_tolerance_m", 0.0), ("goal_tolerance_m", math.nan), ("arrival_radius_m", 1e3),
    ("plan_speed_mps", 0.0), ("plan_speed_mps", 1e3), ("model_wheel_base_m", 0.0), ("model_wheel_base_m", 100.0),
    ("model_wheel_accel_mps2", 0.0), ("model_wheel_accel_mps2", math.nan), ("model_wheel_accel_mps2", 1e3),
    ("command_delay_s", -0.01), ("command_delay_s", 2.0), ("command_delay_s", math.nan), ("command_delay_s", True),
    ("mover_lookahead_s", -1.0), ("mover_lookahead_s", 11.0), ("mover_lookahead_s", math.nan), ("mover_lookahead_s", True),
    ("model_max_turn_rate_radps", 0.0), ("model_max_turn_rate_radps", math.nan), ("model_max_turn_rate_radps", 1e3),
    ("model_max_turn_rate_radps", True),
    ("max_reverse_speed_mps", 0.0), ("max_reverse_speed_mps", math.nan), ("max_reverse_speed_mps", 1e3),
    ("max_reverse_speed_mps", True),
]


@pytest.mark.parametrize("field, value", REFUSED, ids=[f"{f}={v!r}" for f, v in REFUSED])
def test_a_value_out_of_bounds_is_refused_naming_its_field(field, value):
    with pytest.raises(ValueError, match=f"^navigation.{field}: ") as info:
        NavConfig(**{field: value})
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("field, value", [("goal_judge_m", 1.0), ("map_localisation", False), ("localisation", "truth"),
                                          ("goal_judge_m", None), ("horizon", 40), ("arrival_radius_m", 0.5)])
def test_a_value_within_bounds_is_kept(field, value):
    assert getattr(NavConfig(**{field: value}), field) == value
