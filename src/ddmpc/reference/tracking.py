"""Tracking modes: turn a reference into the window of N+1 reference states a controller sees.

Three modes share one contract, :meth:`window`:

* :class:`TrajectoryTracking` - time-indexed: the reference at ``t, t + dt, ...``.
* :class:`PathTracking` - geometric: project the robot onto the path and take the next
  points ahead of the projection spaced by ``speed * dt``; the robot is never pulled
  back to a point it is late for, nor does it slow at every waypoint.
* :class:`PointTracking` - a goal pose, reached along a smooth docking curve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ddmpc.model import align_angles, twist_to_wheels, wrap_angle
from ddmpc.reference.kernels import path_window, project_forward, projected_arc_length, waypoint_scale
from ddmpc.reference.trajectories import PathTable, Reference

#: an empty speed profile: the kernels then use the constant speed
_NO_PROFILE = np.zeros(0)

__all__ = ["RefWindow", "TrajectoryTracking", "PathTracking", "PointTracking", "TrackingMode"]


@dataclass(frozen=True)
class RefWindow:
    """What a controller tracks over its horizon.

    states : ``(N+1, 3)`` reference ``[x_m, y_m, theta_rad]`` at ``t, t+dt, ..., t+N dt``;
             headings are unwrapped and aligned to the measured heading.
    wheels : ``(N, 2)`` feed-forward wheel speeds ``[v_left_mps, v_right_mps]``.
    is_goal : True when the window is a single pose to stop at (point tracking).
    state_weight_scale : optional factors on the controller's state weights for this window,
        ``(3,)`` for every stage or ``(N, 3)`` one row per stage 1..N (None: the weights as
        they are).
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

    def prepare(self, dt_s: float, steps: int) -> None:
        """Precompute what ``steps`` windows on the grid of ``dt_s`` will need (called by the
        closed loop at reset, so that no tick pays for it)."""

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
        """The reference at ``t_s + k dt_s``. On the control grid (``t_s`` a multiple of
        ``dt_s``, as in a closed loop) the window is a slice of a table sampled once per grid,
        which costs a fraction of sampling the reference each tick (the same numbers to 1e-9)."""
        k0 = round(t_s / dt_s)
        if k0 < 0 or abs(k0 * dt_s - t_s) > 1e-9 * max(1.0, abs(t_s)):
            return self.direct_window(t_s, state, horizon, dt_s)
        states, wheels = self._grid_table(dt_s, k0 + horizon + 1)
        out = states[k0:k0 + horizon + 1].copy()
        first, heading = float(out[0, 2]), float(state[2])
        out[:, 2] += heading + wrap_angle(first - heading) - first
        return RefWindow(out, wheels[k0:k0 + horizon])

    def prepare(self, dt_s, steps):
        self._grid_table(dt_s, steps)

    def direct_window(self, t_s, state, horizon, dt_s):
        """The window sampled from the reference itself (any ``t_s``)."""
        t = t_s + dt_s * np.arange(horizon + 1)
        states, twist = self.reference.sample(t)
        states[:, 2] = align_angles(states[:, 2], float(state[2]))
        return RefWindow(states, twist_to_wheels(twist[:-1], self.wheel_base_m))

    def _grid_table(self, dt_s: float, rows: int):
        """States (unwrapped headings) and wheel feed-forward at ``j dt_s``, at least ``rows``
        of them; grown by doubling, rebuilt for a new ``dt_s``."""
        table = getattr(self, "_table", None)
        if table is None or table[0] != dt_s or len(table[1]) < rows:
            grown = 2 * len(table[1]) if table is not None and table[0] == dt_s else 0
            n = max(rows, grown, 64)
            states, twist = self.reference.sample(dt_s * np.arange(n))
            states[:, 2] = np.unwrap(states[:, 2])
            table = (dt_s, states, twist_to_wheels(twist, self.wheel_base_m))
            self._table = table
        return table[1], table[2]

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

    ``arrival_radius_m``, optional: finished as soon as the robot is this close to the path's
    end, whatever its progress along the path (a benchmark's arrival rule, BARN's 1 m);
    otherwise it must have followed the path to its end and be within ``goal_tolerance_m``.

    A path with :class:`~ddmpc.reference.TrackedWaypoints` (``path.waypoints``) is tracked
    through its waypoints: the window's reference states are the path's, as always, but each
    stage's position weight is scaled by :meth:`TrackedWaypoints.stage_position_weights` at
    that stage's arc length (``state_weight_scale`` ``(N, 3)``, the heading weight kept), so
    the stages that pass a waypoint are pinned to it and those between sparse waypoints are
    left (nearly) free.
    """

    def __init__(self, reference: Reference | PathTable, speed_mps: float, wheel_base_m: float,
                 search_ahead_m: float = 1.0, goal_tolerance_m: float = 0.05,
                 speed_profile_mps: np.ndarray | None = None, arrival_radius_m: float | None = None) -> None:
        if not math.isfinite(speed_mps) or speed_mps <= 0:
            raise ValueError(f"tracking.speed_mps: must be > 0, got {speed_mps!r}")
        self.path = reference if isinstance(reference, PathTable) else reference.to_path()
        self.speed_mps = float(speed_mps)
        self.wheel_base_m = wheel_base_m
        self.search_ahead_m = search_ahead_m
        self.goal_tolerance_m = goal_tolerance_m
        self.arrival_radius_m = arrival_radius_m
        if speed_profile_mps is not None and len(speed_profile_mps) != len(self.path.s_m):
            raise ValueError("tracking.speed_profile_mps: needs one speed per path sample")
        self.speed_profile_mps = (None if speed_profile_mps is None
                                  else np.ascontiguousarray(speed_profile_mps, dtype=float))
        self._index = 0
        # the projection's search reach in samples, once: the path is this tracking's for good
        ds = self.path.s_m[1] - self.path.s_m[0] if len(self.path.s_m) > 1 else 1.0
        self._search_samples = int(search_ahead_m / ds) + 2
        _warm_kernels(self.path)

    def reset(self):
        self._index = 0

    @property
    def progress_m(self) -> float:
        """Arc length (m) of the robot's last projection onto the path."""
        return float(self.path.s_m[self._index])

    def project(self, xy: np.ndarray) -> float:
        """Arc length (m) of the robot's projection on the path, monotone over a run."""
        p = self.path
        hi = min(len(p.s_m), self._index + self._search_samples)
        self._index = int(project_forward(p.xy_m, self._index, hi, float(xy[0]), float(xy[1])))
        return float(p.s_m[self._index])

    def window(self, t_s, state, horizon, dt_s):
        s0 = self.project(state)
        p = self.path
        states, wheels = np.empty((horizon + 1, 3)), np.empty((horizon, 2))
        # Past the end the reference stands still at the final pose (speed 0 there).
        path_window(p.s_m, p.x_m, p.y_m, p.theta_rad, p.curvature_inv_m,
                    _NO_PROFILE if self.speed_profile_mps is None else self.speed_profile_mps,
                    s0, self.speed_mps, 0.0, dt_s, float(state[2]), False, self.wheel_base_m, states, wheels)
        if p.waypoints is None:
            return RefWindow(states, wheels)
        # the stages' arc lengths, from the speeds the kernel advanced by (forward, no
        # deceleration: the wheels' mean is v(s), 0 past the end, where s stays at the end), and
        # their waypoint weights (compiled: waypoint_scale)
        scale = np.empty((horizon, 3))
        wp = p.waypoints
        waypoint_scale(s0, dt_s, wheels, p.length_m, wp.s_m, wp.reach_m, wp.free_weight, scale)
        return RefWindow(states, wheels, state_weight_scale=scale)

    def finished(self, t_s, state):
        end = self.path.xy_m[-1]
        if self.arrival_radius_m is not None:
            # a benchmark's rule (BARN: within 1 m of the goal), whatever the progress along the path
            return math.hypot(state[0] - end[0], state[1] - end[1]) < self.arrival_radius_m
        near_end = self._index >= len(self.path.s_m) - 2 or self.path.length_m - self.path.s_m[self._index] < 0.1
        return near_end and math.hypot(state[0] - end[0], state[1] - end[1]) < self.goal_tolerance_m


def _warm_kernels(path: PathTable) -> None:
    """Call the compiled window kernels once with arrays of ``path``'s layout, so the first
    control tick does not pay for loading them (about 10 ms in a fresh process)."""
    states, wheels = np.empty((2, 3)), np.empty((1, 2))
    project_forward(path.xy_m, 0, 1, 0.0, 0.0)
    projected_arc_length(path.s_m, path.xy_m, 0, 0.0, 0.0)
    for profile in (_NO_PROFILE, np.zeros(len(path.s_m))):
        path_window(path.s_m, path.x_m, path.y_m, path.theta_rad, path.curvature_inv_m, profile,
                    0.0, 0.1, 0.0, 0.1, 0.0, False, 0.2, states, wheels)
    if path.waypoints is not None:
        waypoint_scale(0.0, 0.1, wheels, path.length_m, path.waypoints.s_m, path.waypoints.reach_m,
                       path.waypoints.free_weight, np.empty((1, 3)))


def approach_curve(start, goal, reverse: bool, samples: int = 200) -> PathTable:
    """A cubic Bezier from the pose ``start`` to the pose ``goal`` (both ``[x_m, y_m, theta_rad]``)
    leaving and arriving along the headings (against them when ``reverse``), its control
    points a third of the distance out: the smooth docking curve of point tracking."""
    p0, p3 = np.asarray(start[:2], dtype=float), np.asarray(goal[:2], dtype=float)
    sign = -1.0 if reverse else 1.0
    d = max(float(np.hypot(*(p3 - p0))), 1e-6) / 3.0
    t0 = sign * np.array([math.cos(start[2]), math.sin(start[2])])
    t3 = sign * np.array([math.cos(goal[2]), math.sin(goal[2])])
    p1, p2 = p0 + d * t0, p3 - d * t3
    u = np.linspace(0.0, 1.0, samples)[:, None]
    xy = (1 - u) ** 3 * p0 + 3 * (1 - u) ** 2 * u * p1 + 3 * (1 - u) * u ** 2 * p2 + u ** 3 * p3
    d1 = 3 * (1 - u) ** 2 * (p1 - p0) + 6 * (1 - u) * u * (p2 - p1) + 3 * u ** 2 * (p3 - p2)
    d2 = 6 * (1 - u) * (p2 - 2 * p1 + p0) + 6 * u * (p3 - 2 * p2 + p1)
    speed = np.maximum(np.hypot(d1[:, 0], d1[:, 1]), 1e-12)
    theta = np.unwrap(np.arctan2(d1[:, 1], d1[:, 0]))
    kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed ** 3
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    return PathTable(s, xy, theta, kappa)


def _total_turn_rad(path: PathTable) -> float:
    return float(np.sum(np.abs(np.diff(path.theta_rad))))


class PointTracking(TrackingMode):
    """Reach the pose ``goal`` ``(3,)`` and stop there.

    A quadratic cost on the full pose makes a unicycle MPC stop a few centimetres short of a
    goal it would have to reach sideways, and switching the heading weight off for the
    approach (then turning in place) reverses the turn just before arrival. So the approach
    is a docking curve, planned once from the first pose seen: a cubic Bezier that leaves
    along the robot's heading and arrives along the goal's (driven forward or in reverse,
    whichever turns less), tracked like a path with the full pose weight and a speed that
    ramps down as ``sqrt(2 a d)`` to zero at the goal. Within half the position tolerance a
    remaining heading error is turned out in place (the phase switches back only if the
    robot drifts beyond the tolerance). A robot pushed more than ``replan_distance_m`` off
    the curve gets a new one.
    """

    def __init__(self, goal, position_tolerance_m: float = 0.02,
                 heading_tolerance_rad: float = math.radians(3.0), approach_speed_mps: float = 0.15,
                 approach_decel_mps2: float = 0.1, replan_distance_m: float = 0.3,
                 wheel_base_m: float | None = None) -> None:
        self.goal = np.asarray(goal, dtype=float)
        if self.goal.shape != (3,) or not np.all(np.isfinite(self.goal)):
            raise ValueError(f"tracking.goal: must be three finite numbers [x, y, theta], got {goal!r}")
        for name, value in (("approach_speed_mps", approach_speed_mps), ("approach_decel_mps2", approach_decel_mps2)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"tracking.{name}: must be > 0, got {value!r}")
        self.position_tolerance_m = position_tolerance_m
        self.heading_tolerance_rad = heading_tolerance_rad
        self.approach_speed_mps = float(approach_speed_mps)
        self.approach_decel_mps2 = float(approach_decel_mps2)
        self.replan_distance_m = replan_distance_m
        self.wheel_base_m = wheel_base_m      # None: no feed-forward, the MPC finds the inputs alone
        self.reset()
        _warm_kernels(approach_curve(np.zeros(3), np.array([1.0, 0.0, 0.0]), False, samples=4))

    @classmethod
    def for_robot(cls, goal, robot, **kw) -> PointTracking:
        """Point tracking sized for ``robot`` (a :class:`~ddmpc.model.RobotParams`): approach at
        60 % of its top speed, slowing at a quarter of its wheel acceleration limit."""
        top = min(robot.max_linear_speed_mps, robot.max_wheel_speed_mps)
        return cls(goal, approach_speed_mps=0.6 * top, approach_decel_mps2=0.25 * robot.max_wheel_accel_mps2,
                   wheel_base_m=robot.wheel_base_m, **kw)

    def reset(self):
        self._aligning = False
        self._curve: PathTable | None = None
        self._reverse = False
        self._index = 0

    def _plan(self, state) -> None:
        forward, backward = approach_curve(state, self.goal, False), approach_curve(state, self.goal, True)
        self._reverse = _total_turn_rad(backward) + 0.3 < _total_turn_rad(forward)   # forward unless clearly worse
        self._curve = backward if self._reverse else forward
        self._index = 0

    def _projected_s(self, state) -> float:
        """Arc length of the robot's projection onto the curve's segments beside the nearest
        sample: continuous, so the window does not jump by a sample from one step to the next."""
        return float(projected_arc_length(self._curve.s_m, self._curve.xy_m, self._index,
                                          float(state[0]), float(state[1])))

    def window(self, t_s, state, horizon, dt_s):
        dist = math.hypot(state[0] - self.goal[0], state[1] - self.goal[1])
        if dist < 0.5 * self.position_tolerance_m:
            self._aligning = True
        elif dist > self.position_tolerance_m:
            self._aligning = False
        if self._aligning:
            states = np.tile(self.goal, (horizon + 1, 1))
            states[:, 2] = float(state[2]) + wrap_angle(self.goal[2] - float(state[2]))
            return RefWindow(states, np.zeros((horizon, 2)), is_goal=True)
        if self._curve is None:
            self._plan(state)
        c = self._curve
        i = int(project_forward(c.xy_m, self._index, len(c.s_m), float(state[0]), float(state[1])))
        if math.hypot(c.xy_m[i, 0] - state[0], c.xy_m[i, 1] - state[1]) > self.replan_distance_m:
            self._plan(state)
            c = self._curve
            i = int(project_forward(c.xy_m, 0, len(c.s_m), float(state[0]), float(state[1])))
        self._index = i
        states, wheels = np.empty((horizon + 1, 3)), np.empty((horizon, 2))
        path_window(c.s_m, c.x_m, c.y_m, c.theta_rad, c.curvature_inv_m, _NO_PROFILE,
                    self._projected_s(state), self.approach_speed_mps, self.approach_decel_mps2, dt_s,
                    float(state[2]), self._reverse, self.wheel_base_m or 0.0, states, wheels)
        if self.wheel_base_m is None:
            wheels[:] = 0.0
        return RefWindow(states, wheels, is_goal=True)

    def finished(self, t_s, state):
        # Half the heading tolerance: the wheels still coast a little while they ramp down.
        return (math.hypot(state[0] - self.goal[0], state[1] - self.goal[1]) < self.position_tolerance_m
                and abs(wrap_angle(state[2] - self.goal[2])) < 0.5 * self.heading_tolerance_rad)
