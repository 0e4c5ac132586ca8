"""A Nav2-style facade over any ddmpc controller.

``set_plan(path)`` / ``set_goal(pose)`` choose what to follow; each control tick
``compute_velocity_commands(pose)`` returns the twist to publish and the step record. It
owns the tracking mode and the unit conversion, so a ROS node, a game loop or a real robot
driver needs nothing else, and any controller can be dropped in.
"""

from __future__ import annotations

import numpy as np

from ddmpc.control.base import Controller, StepRecord
from ddmpc.model import wheels_to_twist
from ddmpc.reference import PathTable, PathTracking, PointTracking, TrackingMode

__all__ = ["PathFollower"]


class PathFollower:
    """Follow plans or goals with ``controller``.

    speed_mps : reference speed along plans.
    position_tolerance_m, heading_tolerance_rad : when a goal (or the end of a plan) is reached.
    """

    def __init__(self, controller: Controller, speed_mps: float, position_tolerance_m: float = 0.02,
                 heading_tolerance_rad: float = 0.0524) -> None:
        self.controller = controller
        self.speed_mps = float(speed_mps)
        self.position_tolerance_m = position_tolerance_m
        self.heading_tolerance_rad = heading_tolerance_rad
        self.mode: TrackingMode | None = None
        self.goal_reached = False

    def set_plan(self, path: np.ndarray | PathTable, speed_profile_mps: np.ndarray | None = None,
                 restart: bool = True) -> None:
        """Follow ``path``: points ``(n, 2+)`` (a polyline) or a :class:`PathTable`.
        ``restart=False`` (a re-planned route to the same goal, mid-drive): the controller keeps
        its warm start instead of being reset."""
        if not isinstance(path, PathTable):
            from ddmpc.planning import polyline_path

            pts = np.asarray(path, dtype=float)[:, :2]
            if len(pts) < 2 or not np.all(np.isfinite(pts)):
                raise ValueError("plan: needs at least two finite points")
            try:
                path = polyline_path(pts)
            except ValueError:
                raise ValueError("plan: all points coincide") from None
        self._start(PathTracking(path, self.speed_mps, self.controller.robot.wheel_base_m,
                                 goal_tolerance_m=self.position_tolerance_m, speed_profile_mps=speed_profile_mps),
                    restart)

    def set_goal(self, pose) -> None:
        """Drive to ``pose`` ``(3,)`` ``[x_m, y_m, theta_rad]`` and stop there."""
        self._start(PointTracking.for_robot(pose, self.controller.robot, position_tolerance_m=self.position_tolerance_m,
                                            heading_tolerance_rad=self.heading_tolerance_rad))

    def cancel(self) -> None:
        self.mode = None

    def _start(self, mode: TrackingMode, restart: bool = True) -> None:
        self.mode = mode
        self.goal_reached = False
        if restart:
            self.controller.reset()

    def compute_velocity_commands(self, pose, t_s: float = 0.0) -> tuple[float, float, StepRecord | None, object]:
        """``(v_mps, omega_radps, record, window)`` for the measured ``pose`` ``(3,)``; zero with no
        record when there is nothing to follow or the goal is reached."""
        if self.mode is None:
            return 0.0, 0.0, None, None
        pose = np.asarray(pose, dtype=float)
        if self.goal_reached or self.mode.finished(t_s, pose):
            self.goal_reached = True
            return 0.0, 0.0, None, None
        window = self.mode.window(t_s, pose, self.controller.horizon, self.controller.dt_s)
        u, record = self.controller.step(pose, window)
        v, omega = wheels_to_twist(u, self.controller.robot.wheel_base_m)
        return float(v), float(omega), record, window
