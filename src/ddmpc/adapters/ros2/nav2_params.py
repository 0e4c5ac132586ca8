"""Nav2's controller-server parameter names, read for what ddmpc does.

A Nav2 bring-up hands the controller server its ``nav2_params.yaml`` section, written with
Nav2's names (``controller_frequency``, the progress and goal checkers' plugin parameters,
``enable_stamped_cmd_vel``, ...). :func:`from_nav2` turns those into ddmpc's own parameters
(which stay the names ddmpc documents; an explicit ddmpc name wins), and names each Nav2
parameter ddmpc does not implement, so that a server never runs silently on its own defaults.
Pure functions over a dict of values: no ROS needed to test them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["Nav2Setup", "from_nav2", "NAV2_IGNORED"]

#: Nav2 parameters that do not apply to ddmpc: accepted, with one line saying why
NAV2_IGNORED = {
    "min_x_velocity_threshold": "ddmpc uses the odometry's speed as it is",
    "min_y_velocity_threshold": "a differential drive has no lateral speed",
    "min_theta_velocity_threshold": "ddmpc uses the odometry's speed as it is",
    "use_realtime_priority": "not implemented (the node runs at normal priority)",
    "odom_duration": "ddmpc uses the latest odometry",
    "search_window": "ddmpc's follower finds the robot on the whole path",
}


@dataclass
class Nav2Setup:
    """What a Nav2 parameter set means for ddmpc: ``params`` (ddmpc's names -> values, as
    defaults), the plugin names that FollowPath goals may ask for, ``notes`` (one line per
    Nav2 parameter that ddmpc does not implement) and ``unknown`` (names that are not Nav2's
    either: the node's own parameters, or typos, for the node to tell apart)."""

    params: dict = field(default_factory=dict)
    controller_ids: tuple = ("FollowPath",)
    goal_checker_ids: tuple = ("goal_checker",)
    progress_checker_ids: tuple = ("progress_checker",)
    notes: list = field(default_factory=list)
    unknown: list = field(default_factory=list)


def _number(name: str, value, lo: float, hi: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number in [{lo:g}, {hi:g}], got {value!r}") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{name}: must be a number in [{lo:g}, {hi:g}], got {value!r}")
    return v


def _names(name: str, value, default: tuple) -> tuple:
    if value is None:
        return default
    names = tuple(value) if isinstance(value, (list, tuple)) else (value,)
    if not names or not all(isinstance(n, str) and n.strip() for n in names) or len(names) > 16:
        raise ValueError(f"{name}: must be 1 to 16 plugin names, got {value!r}")
    return names


def from_nav2(overrides: dict) -> Nav2Setup:
    """Read Nav2's names among ``overrides`` (parameter name -> value, as the node was given
    them). Raises ValueError naming the Nav2 parameter for a value out of range."""
    setup = Nav2Setup()
    given = dict(overrides)
    p = setup.params
    if "controller_frequency" in given:
        p["dt_s"] = 1.0 / _number("controller_frequency", given.pop("controller_frequency"), 1.0, 100.0)
    if "failure_tolerance" in given:           # -1: never abort for it (ddmpc: the longest tolerance)
        v = _number("failure_tolerance", given.pop("failure_tolerance"), -1.0, 60.0)
        # Nav2 tolerates failures only for -1 or a positive value: any other aborts at once
        p["failure_tolerance_s"] = 60.0 if v == -1.0 else max(v, 0.0)
    if "costmap_update_timeout" in given:      # how long a goal waits for a current map (CONTROLLER_TIMED_OUT)
        p["costmap_update_timeout_s"] = _number("costmap_update_timeout", given.pop("costmap_update_timeout"),
                                                0.0, 60.0)
    if "enable_stamped_cmd_vel" in given:
        p["cmd_vel_stamped"] = bool(given.pop("enable_stamped_cmd_vel"))
    if "transform_tolerance" in given:
        p["transform_timeout_s"] = _number("transform_tolerance", given.pop("transform_tolerance"), 0.01, 10.0)
    setup.controller_ids = _names("controller_plugins", given.pop("controller_plugins", None), setup.controller_ids)
    setup.goal_checker_ids = _names("goal_checker_plugins", given.pop("goal_checker_plugins", None),
                                    setup.goal_checker_ids)
    setup.progress_checker_ids = _names("progress_checker_plugins",
                                        given.pop("progress_checker_plugins",
                                                  given.pop("progress_checker_plugin", None)),
                                        setup.progress_checker_ids)
    p["controller_id"] = setup.controller_ids[0]
    if len(setup.controller_ids) > 1:
        setup.notes.append(f"controller_plugins: ddmpc is one controller; goals may ask for "
                           f"'{setup.controller_ids[0]}' only")
    first_progress, first_goal = setup.progress_checker_ids[0], setup.goal_checker_ids[0]
    for key in list(given):
        plugin, _, leaf = key.partition(".")
        value = given[key]
        if plugin == first_progress and leaf == "required_movement_radius":
            p["required_movement_radius_m"] = _number(key, value, 0.0, 100.0)
        elif plugin == first_progress and leaf == "movement_time_allowance":
            p["movement_time_allowance_s"] = _number(key, value, 0.1, 3600.0)
        elif plugin == first_goal and leaf == "xy_goal_tolerance":
            p["goal_position_tolerance_m"] = _number(key, value, 0.001, 2.0)
        elif plugin == first_goal and leaf == "yaw_goal_tolerance":
            p["goal_heading_tolerance_rad"] = _number(key, value, 0.001, math.pi)
        elif leaf == "plugin" and plugin in setup.controller_ids + setup.goal_checker_ids + setup.progress_checker_ids:
            pass                               # which C++ class Nav2 would load: ddmpc is that class
        elif plugin == first_goal and leaf == "stateful":
            if value is False:
                setup.notes.append(f"{key}: false is not implemented (ddmpc checks the heading once the "
                                   "position is within tolerance)")
        elif key in NAV2_IGNORED:
            setup.notes.append(f"{key}: ignored ({NAV2_IGNORED[key]})")
        elif plugin in setup.controller_ids and leaf:
            setup.notes.append(f"{key}: a parameter of Nav2's controller plugin, not ddmpc's (ignored; ddmpc's "
                               "own names are in the docs: reference, ROS 2 parameters)")
        else:
            setup.unknown.append(key)
        del given[key]
    return setup
