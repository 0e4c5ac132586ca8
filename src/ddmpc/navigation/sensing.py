"""Navigation from what the robot senses: the laser, the map it builds, re-planning.

A :class:`Perceiver` runs in the control loop (a supervisor, before the controller): at the
laser's rate it casts a scan from the true pose into the true world (the simulator's side),
folds it into the robot's :class:`~ddmpc.perception.LogOddsMap` (the robot's side, from its
measured pose), hands the controller the obstacles near the horizon *as the map knows them*
(returns seen, prior obstacles), and re-plans when newly seen obstacles block the rest of the
route, at most once per ``replan_interval_s``. The true world is never shown to the
controller or the planner; the simulator still checks collisions against it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ddmpc.perception import LASER_PRESETS, LaserConfig, LaserWorld, LogOddsMap, cast_scan

__all__ = ["SENSING_MODES", "SensingConfig", "Perceiver"]

SENSING_MODES = ("none", "lidar")


@dataclass(frozen=True)
class SensingConfig:
    """How the robot senses. ``mode`` ``'none'``: the known map is the truth (today's
    behaviour); ``'lidar'``: the laser and an online map.

    replan : re-plan on the live map when the route is found blocked (ablation switch).
    constraints : give the MPC the obstacles the map knows near the horizon (ablation switch;
        off, the MPC sees only the prior map's obstacles).
    replan_interval_s : the shortest time between two re-plans.
    map_resolution_m : cell size of the robot's map (a prior map is resampled onto it); at
        most the world map's own cell size.
    check_ahead_m : how far along the route a newly seen obstacle is looked for.
    """

    mode: str = "none"
    laser: LaserConfig = field(default_factory=lambda: LASER_PRESETS["jackal"])
    replan: bool = True
    constraints: bool = True
    replan_interval_s: float = 0.5
    check_ahead_m: float = 4.0
    map_resolution_m: float = 0.05

    def __post_init__(self) -> None:
        if self.mode not in SENSING_MODES:
            raise ValueError(f"--sensing: must be one of {', '.join(SENSING_MODES)}, got {self.mode!r}")
        if not (0.01 <= self.map_resolution_m <= 1.0):
            raise ValueError("sensing.map_resolution_m: must be in [0.01, 1] m")
        if not (0.0 <= self.replan_interval_s <= 60.0):
            raise ValueError("sensing.replan_interval_s: must be in [0, 60] s")

    @property
    def enabled(self) -> bool:
        return self.mode != "none"


class Perceiver:
    """The sensing supervisor. ``world``: the true world (for the cast); ``live``: the robot's
    map; ``prior_circles``: exact obstacles of the prior map (BARN), given to the MPC as they
    are; ``replan(xy) -> tracking or None``: builds a route from ``xy`` on the live map;
    ``selector``: the obstacle selector whose circles this keeps up to date; ``inflate_m``:
    the planner's inflation, to test whether the route is blocked."""

    def __init__(self, cfg: SensingConfig, world: LaserWorld, live: LogOddsMap, dt_s: float, seed: int,
                 truth, replan, selector, prior_circles: np.ndarray, inflate_m: float, reach_m: float) -> None:
        self.cfg = cfg
        self.world = world
        self.live = live
        self.truth = truth
        self.replan_fn = replan
        self.selector = selector
        self.prior_circles = np.asarray(prior_circles, dtype=float).reshape(-1, 3)
        self.inflate_m = inflate_m
        self.reach_m = reach_m
        self.every = max(1, int(round(1.0 / (cfg.laser.rate_hz * dt_s))))
        self.rng = np.random.default_rng(seed)
        self.tracking = None         # the route being followed (set by the navigator)
        self.scans: list = []        # a few kept for the figure
        self.scan_times_s: list[float] = []
        self.map_times_s: list[float] = []
        self.replan_times_s: list[float] = []
        self.replans = 0
        self.replan_failures = 0
        self.closest_m = math.inf
        self._k = 0
        self._last_replan_t = -math.inf
        self._blocked_pending = False
        self.snapshots: list[np.ndarray] = []     # the map's occupied cells, for --animate

    def sense(self, t_s: float, measured_pose) -> int:
        """One scan: cast, fold into the map; returns the number of newly occupied cells."""
        t0 = time.perf_counter()
        scan = cast_scan(self.world, self.truth(), self.cfg.laser, t_s, self.rng)
        scan.pose = np.asarray(measured_pose, dtype=float).copy()   # the robot maps from where it thinks it is
        t1 = time.perf_counter()
        flipped = self.live.update(scan)
        t2 = time.perf_counter()
        self.scan_times_s.append(t1 - t0)
        self.map_times_s.append(t2 - t1)
        self.closest_m = min(self.closest_m, scan.closest_m())
        self.last_scan = scan
        if len(self.scans) < 200:
            self.scans.append(scan)
        return flipped

    def refresh_obstacles(self, xy) -> None:
        """The controller's obstacles: what the map knows within reach."""
        if self.selector is None:
            return
        if not self.cfg.constraints:
            self.selector.circles = self.prior_circles
            return
        sensed = self.live.obstacle_points(xy, self.reach_m, prior_cells=not len(self.prior_circles))
        self.selector.circles = np.vstack([self.prior_circles, sensed]) if len(self.prior_circles) else sensed

    def route_blocked(self, xy) -> bool:
        """Does the rest of the route (up to ``check_ahead_m``) pass through a cell the live
        map now blocks? Samples within the inflation of the robot itself are not counted (the
        robot is there, so the route from it is not what is blocked)."""
        path = self.tracking.path
        i0 = int(getattr(self.tracking, "_index", 0))
        s = path.s_m
        sel = (s >= s[i0]) & (s <= s[i0] + self.cfg.check_ahead_m)
        pts = path.xy_m[sel]
        pts = pts[np.hypot(pts[:, 0] - xy[0], pts[:, 1] - xy[1]) > self.inflate_m + self.live.cell_size_m]
        if not len(pts):
            return False
        # only the obstacle cells in the route's bounding box (grown by the inflation) matter
        live, cell = self.live, self.live.cell_size_m
        occ = live.occupied
        lo = np.floor((pts.min(axis=0) - self.inflate_m - live.origin_m) / cell).astype(int).clip(0, np.array(occ.shape) - 1)
        hi = np.ceil((pts.max(axis=0) + self.inflate_m - live.origin_m) / cell).astype(int).clip(0, np.array(occ.shape) - 1) + 1
        cells = np.argwhere(occ[lo[0]:hi[0], lo[1]:hi[1]]) + lo
        if not len(cells):
            return False
        lower = live.origin_m + cells * cell                 # each occupied square's lower corner
        gap = np.maximum(np.maximum(lower[None] - pts[:, None], pts[:, None] - (lower[None] + cell)), 0.0)
        return bool(np.any(np.hypot(gap[..., 0], gap[..., 1]) < self.inflate_m))

    def __call__(self, t_s, obs, window, controller) -> None:
        k = self._k
        self._k += 1
        if k % self.every == 0:
            if self.sense(t_s, obs):
                self._blocked_pending = True
            if len(self.snapshots) < 400 and k % (4 * self.every) == 0:
                self.snapshots.append(np.argwhere(self.live.occupied))
        self.refresh_obstacles(obs[:2])
        if (self.cfg.replan and self._blocked_pending and self.tracking is not None
                and t_s - self._last_replan_t >= self.cfg.replan_interval_s):
            self._blocked_pending = False
            if self.route_blocked(obs[:2]):
                t0 = time.perf_counter()
                new = self.replan_fn(np.asarray(obs, dtype=float))
                self.replan_times_s.append(time.perf_counter() - t0)
                self._last_replan_t = t_s
                if new is None:
                    self.replan_failures += 1
                    self._blocked_pending = True     # try again after the interval
                else:
                    self.replans += 1
                    self.tracking = new
