"""Tracking modes: turn a reference into the window of N+1 reference states a controller sees.

Three modes share one contract, :meth:`window`:

* :class:`TrajectoryTracking` - time-indexed: the reference at ``t, t + dt, ...``.
* :class:`PathTracking` - geometric: project the robot onto the path and take the next
  points ahead of the projection spaced by ``speed * dt``; the robot is never pulled
  back to a point it is late for, nor does it slow at every waypoint.
* :class:`PointTracking` - a goal pose, repeated over the horizon, zero feed-forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ddmpc.model import align_angles, twist_to_wheels, wrap_angle
from ddmpc.reference.trajectories import PathTable, Reference

__all__ = ["RefWindow", "TrajectoryTracking", "PathTracking", "PointTracking", "TrackingMode"]


@dataclass(frozen=True)
class RefWindow:
    """What a controller tracks over its horizon.

    states : ``(N+1, 3)`` reference ``[x_m, y_m, theta_rad]`` at ``t, t+dt, ..., t+N dt``;
             headings are unwrapped and aligned to the measured heading.
    wheels : ``(N, 2)`` feed-forward wheel speeds ``[v_left_mps, v_right_mps]``.
    is_goal : True when the window is a single pose to stop at (point tracking).
    state_weight_scale : optional ``(3,)`` factors on the controller's state weights for
        this window (point tracking switches the heading weight off while approaching).
    """

    states: np.ndarray
    wheels: np.ndarray
    is_goal: bool = False
    state_weight_scale: np.ndarray | None = None


class TrackingMode:
    """Interface of a tracking mode."""

    #: geometric path used for cross-track metrics (None for point tracking)
    path: PathTable | None = None

    def reset(self) -> None:
        """Forget any progress along the reference."""

    def window(self, t_s: float, state: np.ndarray, horizon: int, dt_s: float) -> RefWindow:
        raise NotImplementedError

    def at_time(self, t_s: np.ndarray) -> np.ndarray | None:
        """Time-indexed reference states ``(n, 3)``, or None where the mode has none."""
        return None

    def finished(self, t_s: float, state: np.ndarray) -> bool:
        """True once the run's objective is met (used to stop a run early)."""
        return False


class TrajectoryTracking(TrackingMode):
    """Track ``reference`` in time."""

    def __init__(self, reference: Reference, wheel_base_m: float, goal_tolerance_m: float = 0.05) -> None:
        self.reference = reference
        self.wheel_base_m = wheel_base_m
        self.goal_tolerance_m = goal_tolerance_m
        self.path = reference.to_path()

    def window(self, t_s, state, horizon, dt_s):
        t = t_s + dt_s * np.arange(horizon + 1)
        states, twist = self.reference.sample(t)
        states[:, 2] = align_angles(states[:, 2], float(state[2]))
        return RefWindow(states, twist_to_wheels(twist[:-1], self.wheel_base_m))

    def at_time(self, t_s):
        return self.reference.sample(t_s)[0]

    def finished(self, t_s, state):
        """The reference has ended and the robot is within the tolerance of its last point."""
        if t_s < self.reference.duration_s - 1e-9:
            return False
        end = self.path.xy_m[-1]
        return math.hypot(state[0] - end[0], state[1] - end[1]) < self.goal_tolerance_m


class PathTracking(TrackingMode):
    """Follow the geometric path of ``reference`` (a :class:`Reference` or a
    :class:`PathTable`) at ``speed_mps``.

    The projection is searched forward from the last one, within ``search_ahead_m``,
    so a path that crosses itself (a figure eight) is followed in order.

    Optional, for navigation:

    ``speed_profile_mps`` ``(n,)``, optional: the reference speed at each sample of the path
    (replaces the constant ``speed_mps``); the window's points then advance by ``v(s) dt``.
    """

    def __init__(self, reference: Reference | PathTable, speed_mps: float, wheel_base_m: float,
                 search_ahead_m: float = 1.0, goal_tolerance_m: float = 0.05,
                 speed_profile_mps: np.ndarray | None = None) -> None:
        if not math.isfinite(speed_mps) or speed_mps <= 0:
            raise ValueError(f"tracking.speed_mps: must be > 0, got {speed_mps!r}")
        self.path = reference if isinstance(reference, PathTable) else reference.to_path()
        self.speed_mps = float(speed_mps)
        self.wheel_base_m = wheel_base_m
        self.search_ahead_m = search_ahead_m
        self.goal_tolerance_m = goal_tolerance_m
        if speed_profile_mps is not None and len(speed_profile_mps) != len(self.path.s_m):
            raise ValueError("tracking.speed_profile_mps: needs one speed per path sample")
        self.speed_profile_mps = speed_profile_mps
        self._index = 0

    def reset(self):
        self._index = 0

    def project(self, xy: np.ndarray) -> float:
        """Arc length (m) of the robot's projection on the path, monotone over a run."""
        p = self.path
        ds = p.s_m[1] - p.s_m[0] if len(p.s_m) > 1 else 1.0
        hi = min(len(p.s_m), self._index + int(self.search_ahead_m / ds) + 2)
        seg = p.xy_m[self._index:hi]
        d2 = np.sum((seg - xy) ** 2, axis=1)
        self._index += int(np.argmin(d2))
        return float(p.s_m[self._index])

    def _arc_lengths(self, s0: float, horizon: int, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Arc lengths ``(N+1,)`` of the window and the feed-forward speed ``(N,)``."""
        length = self.path.length_m
        if self.speed_profile_mps is None:
            s = s0 + self.speed_mps * dt_s * np.arange(horizon + 1)
            speed = np.full(horizon, self.speed_mps)
        else:
            s = np.empty(horizon + 1)
            speed = np.empty(horizon)
            s[0] = s0
            for k in range(horizon):
                speed[k] = float(np.interp(s[k], self.path.s_m, self.speed_profile_mps))
                s[k + 1] = s[k] + speed[k] * dt_s
        speed = np.where(s[:-1] < length, speed, 0.0)
        return s, speed

    def window(self, t_s, state, horizon, dt_s):
        s0 = self.project(np.asarray(state[:2], dtype=float))
        s, speed = self._arc_lengths(s0, horizon, dt_s)
        xy, theta, kappa = self.path.at(s)
        # Past the end the reference stands still at the final pose.
        twist = np.column_stack([speed, speed * kappa[:-1]])
        theta = align_angles(theta, float(state[2]))
        return RefWindow(np.column_stack([xy, theta]), twist_to_wheels(twist, self.wheel_base_m))

    def finished(self, t_s, state):
        end = self.path.xy_m[-1]
        near_end = self._index >= len(self.path.s_m) - 2 or self.path.length_m - self.path.s_m[self._index] < 0.1
        return near_end and math.hypot(state[0] - end[0], state[1] - end[1]) < self.goal_tolerance_m


class PointTracking(TrackingMode):
    """Reach the pose ``goal`` ``(3,)`` and stop there.

    A quadratic cost on the full pose makes a unicycle MPC stop a few centimetres short
    of a goal it would have to reach sideways: the manoeuvre costs more than the error.
    So the approach runs in two phases, switched through the window's weight scale:
    drive to the position with the heading weight off, then, within half the position
    tolerance, turn in place to the goal heading (turning in place does not move the
    centre). The phase switches back only if the robot drifts beyond the tolerance.
    """

    _APPROACH = np.array([1.0, 1.0, 0.0])
    _ALIGN = np.array([1.0, 1.0, 1.0])

    def __init__(self, goal, position_tolerance_m: float = 0.02,
                 heading_tolerance_rad: float = math.radians(3.0)) -> None:
        self.goal = np.asarray(goal, dtype=float)
        if self.goal.shape != (3,) or not np.all(np.isfinite(self.goal)):
            raise ValueError(f"tracking.goal: must be three finite numbers [x, y, theta], got {goal!r}")
        self.position_tolerance_m = position_tolerance_m
        self.heading_tolerance_rad = heading_tolerance_rad
        self._aligning = False

    def reset(self):
        self._aligning = False

    def window(self, t_s, state, horizon, dt_s):
        dist = math.hypot(state[0] - self.goal[0], state[1] - self.goal[1])
        if dist < 0.5 * self.position_tolerance_m:
            self._aligning = True
        elif dist > self.position_tolerance_m:
            self._aligning = False
        states = np.tile(self.goal, (horizon + 1, 1))
        states[:, 2] = float(state[2]) + wrap_angle(self.goal[2] - float(state[2]))
        scale = self._ALIGN if self._aligning else self._APPROACH
        return RefWindow(states, np.zeros((horizon, 2)), is_goal=True, state_weight_scale=scale)

    def finished(self, t_s, state):
        # Half the heading tolerance: the wheels still coast a little while they ramp down.
        return (math.hypot(state[0] - self.goal[0], state[1] - self.goal[1]) < self.position_tolerance_m
                and abs(wrap_angle(state[2] - self.goal[2])) < 0.5 * self.heading_tolerance_rad)
