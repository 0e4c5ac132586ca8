"""Regulated pure pursuit: the non-MPC baseline, in the style of Nav2's RPP controller.

Each step: pick the carrot, the first point of the reference window at least the
lookahead distance away (the lookahead grows with speed); steer on the arc through it,
``kappa = 2 y / d^2`` in the robot frame; regulate the speed down on tight curvature and
on the approach to a goal; rotate in place first when the carrot is far behind.
The regulation heuristics are small pure functions, as in Nav2's
``regulation_functions.hpp``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ddmpc.control.base import Controller, Solution
from ddmpc.model import RobotParams, rollout, twist_to_wheels, wrap_angle
from ddmpc.reference import RefWindow

__all__ = ["PurePursuitConfig", "RegulatedPurePursuit", "curvature_scaled_speed", "approach_scaled_speed"]


@dataclass(frozen=True)
class PurePursuitConfig:
    """Parameters of :class:`RegulatedPurePursuit` (Nav2 names in brackets).

    horizon : length of the reference window it reads (steps).
    dt_s : control period (s).
    lookahead_time_s : lookahead = speed x this [lookahead_time].
    min_lookahead_m, max_lookahead_m : lookahead clamp [min/max_lookahead_dist].
    min_radius_m : below this turning radius the speed is scaled down [regulated_linear_scaling_min_radius].
    min_speed_mps : regulated speed floor [regulated_linear_scaling_min_speed].
    approach_distance_m : start slowing this far from a goal [approach_velocity_scaling_dist].
    rotate_to_heading_rad : rotate in place when the carrot is further off than this [rotate_to_heading_min_angle].
    goal_speed_mps : cruise speed for point goals, which carry no feed-forward.
    time_budget_s : a step slower than this falls back (as for every controller).
    """

    horizon: int
    dt_s: float
    lookahead_time_s: float = 1.5
    min_lookahead_m: float = 0.15
    max_lookahead_m: float = 1.0
    min_radius_m: float = 0.5
    min_speed_mps: float = 0.03
    approach_distance_m: float = 0.4
    rotate_to_heading_rad: float = 0.785
    goal_speed_mps: float = 0.2
    time_budget_s: float = math.inf

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int) and 1 <= self.horizon <= 1000):
            raise ValueError(f"controller.horizon: must be an integer in [1, 1000], got {self.horizon!r}")
        for name in ("lookahead_time_s", "min_lookahead_m", "max_lookahead_m", "min_radius_m",
                     "approach_distance_m", "goal_speed_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"controller.{name}: must be a finite number > 0, got {value!r}")
        if self.min_lookahead_m > self.max_lookahead_m:
            raise ValueError("controller.min_lookahead_m: must be <= max_lookahead_m")


def curvature_scaled_speed(speed_mps: float, curvature_inv_m: float, min_radius_m: float,
                           min_speed_mps: float) -> float:
    """Scale the speed by ``radius / min_radius`` on arcs tighter than ``min_radius_m``."""
    radius = 1.0 / max(abs(curvature_inv_m), 1e-9)
    if radius < min_radius_m:
        return max(speed_mps * radius / min_radius_m, min(min_speed_mps, speed_mps))
    return speed_mps


def approach_scaled_speed(speed_mps: float, distance_m: float, approach_distance_m: float,
                          min_speed_mps: float) -> float:
    """Slow down linearly over the last ``approach_distance_m`` before a goal."""
    if distance_m < approach_distance_m:
        return max(speed_mps * distance_m / approach_distance_m, min(min_speed_mps, distance_m))
    return speed_mps


class RegulatedPurePursuit(Controller):
    """Regulated pure pursuit (name ``pure-pursuit``)."""

    def __init__(self, robot: RobotParams, config: PurePursuitConfig) -> None:
        super().__init__(robot, config.dt_s, config.horizon, config.time_budget_s)
        self.config = config
        self.name = "pure-pursuit"

    def _solve(self, state, ref: RefWindow):
        cfg, robot = self.config, self.robot
        pts = ref.states[:, :2]
        rel = pts - state[:2]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        ff_speed = float(np.mean(ref.wheels[0]))
        speed = cfg.goal_speed_mps if ref.is_goal else max(ff_speed, 0.0)
        lookahead = min(max(speed * cfg.lookahead_time_s, cfg.min_lookahead_m), cfg.max_lookahead_m)
        beyond = np.nonzero(dist >= lookahead)[0]
        carrot = beyond[0] if len(beyond) else len(pts) - 1
        c, s = math.cos(state[2]), math.sin(state[2])
        x_r = c * rel[carrot, 0] + s * rel[carrot, 1]
        y_r = -s * rel[carrot, 0] + c * rel[carrot, 1]
        d2 = x_r * x_r + y_r * y_r
        goal_dist = float(dist[-1])
        if ref.is_goal and goal_dist < 0.01:
            # at the goal position: turn to the goal heading
            err = float(wrap_angle(ref.states[-1, 2] - state[2]))
            v, omega = 0.0, float(np.clip(2.0 * err, -robot.max_angular_speed_radps, robot.max_angular_speed_radps))
        elif d2 < 1e-12:
            v, omega = 0.0, 0.0
        elif math.atan2(y_r, x_r) > cfg.rotate_to_heading_rad or math.atan2(y_r, x_r) < -cfg.rotate_to_heading_rad:
            v = 0.0
            omega = math.copysign(0.5 * min(robot.max_angular_speed_radps, 2 * robot.max_wheel_speed_mps
                                            / robot.wheel_base_m), y_r)
        else:
            kappa = 2.0 * y_r / d2
            v = curvature_scaled_speed(speed, kappa, cfg.min_radius_m, cfg.min_speed_mps)
            if ref.is_goal or float(np.mean(ref.wheels[-1])) == 0.0:
                v = approach_scaled_speed(v, goal_dist, cfg.approach_distance_m, cfg.min_speed_mps)
            omega = v * kappa
        wheels = twist_to_wheels([v, omega], robot.wheel_base_m)
        peak = float(np.max(np.abs(wheels)))
        if peak > robot.max_wheel_speed_mps:
            wheels *= robot.max_wheel_speed_mps / peak      # keep the curvature, lower the speed
        # Respect the wheel acceleration limit like the MPCs do.
        max_change = robot.max_wheel_accel_mps2 * self.dt_s
        wheels = self.last_command + np.clip(wheels - self.last_command, -max_change, max_change)
        plan = np.tile(wheels, (self.horizon, 1))
        return Solution(plan, rollout(state, plan, self.dt_s, robot.wheel_base_m))
