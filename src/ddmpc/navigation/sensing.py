"""Navigation from what the robot senses: the laser, the map it builds, re-planning.

The robot's side, :class:`Perceiver`, takes scans from any source (the ROS 2
node's ``scan`` topic, or the simulated laser of :mod:`ddmpc.navigation.simulate`), folds them into the robot's
:class:`~ddmpc.perception.LogOddsMap` at the measured pose, hands the controller the obstacles
near the horizon *as the map knows them* (returns seen, prior obstacles), and re-plans when
newly seen obstacles block the rest of the route, at most once per ``replan_interval_s``. It is
a part of the :class:`~ddmpc.navigation.Navigator`; the true world is never shown to it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from ddmpc.model import RobotParams
from ddmpc.perception import LASER_PRESETS, LaserConfig, LogOddsMap, MoverTracker, TrackerConfig
from ddmpc.planning.clearance import warm_up

__all__ = ["SENSING_MODES", "MAX_ADDED_OBSTACLES", "SensingConfig", "Perceiver", "added_obstacles"]

SENSING_MODES = ("none", "lidar")
#: the most cylinders a run may add to the true world
MAX_ADDED_OBSTACLES = 1000


def added_obstacles(values, extent_m, keep_free=(), name: str = "added_obstacles") -> np.ndarray:
    """Cylinders ``(k, 3)`` ``[x_m, y_m, r_m]`` to add to the true world, from ``values``
    (``k`` triples, or a flat list of ``3 k`` numbers), checked: at most
    ``MAX_ADDED_OBSTACLES``, radius in (0, 100] m, within 100 m of the map's ``extent_m``
    ``(x0, x1, y0, y1)``, none covering a point of ``keep_free`` (the start, the goal).
    Raises ValueError naming ``name``."""
    flat = np.asarray(values if values is not None else [], dtype=float).reshape(-1)
    if len(flat) % 3:
        raise ValueError(f"{name}: must be x, y, r triples, got {len(flat)} numbers")
    extra = flat.reshape(-1, 3)
    if len(extra) > MAX_ADDED_OBSTACLES:
        raise ValueError(f"{name}: at most {MAX_ADDED_OBSTACLES}, got {len(extra)}")
    x0, x1, y0, y1 = extent_m
    for x, y, r in extra:
        if not 0.0 < r <= 100.0:
            raise ValueError(f"{name}: the radius must be in (0, 100] m, got {r:g}")
        if not (x0 - 100 <= x <= x1 + 100 and y0 - 100 <= y <= y1 + 100):
            raise ValueError(f"{name}: ({x:g}, {y:g}) is more than 100 m outside the map")
        for what, p in keep_free:
            if math.hypot(p[0] - x, p[1] - y) <= r:
                raise ValueError(f"{name}: {x:g},{y:g},{r:g} covers the {what}")
    return extra


@dataclass(frozen=True)
class SensingConfig:
    """How the robot senses. ``mode`` ``'none'``: the known map is the truth (today's
    behaviour); ``'lidar'``: the laser and an online map.

    laser : the laser; None (the default): the robot's own (its preset's ``laser``), see
        :meth:`laser_for`.
    other_laser : allow ``laser`` to be another robot's preset (the Jackal's on the burger):
        a mismatch is a choice to be made explicitly, never a default.

    replan : re-plan on the live map when the route is found blocked (ablation switch).
    constraints : give the MPC the obstacles the map knows near the horizon (ablation switch;
        off, the MPC sees only the prior map's obstacles).
    replan_interval_s : the shortest time between two re-plans.
    map_resolution_m : cell size of the robot's map (a prior map is resampled onto it); at
        most the world map's own cell size.
    check_ahead_m : how far along the route a newly seen obstacle is looked for.
    return_radius_m : each return the MPC avoids is a disc of this radius, not a point: it
        covers the surface between neighbouring returns and the flank of an obstacle that the
        laser has only seen from the front (a robot turning past it meets that flank). At 0
        the Jackal brushed 3 of the 150 BARN worlds by 1-5 mm; at 0.02 m none.
    map_margin_m : without a prior map the robot's map is the box round the poses and goals it
        has been given, this much wider on every side (it grows as they do); with a prior map,
        the prior's extent.
    tracking : track what moves from the scans (:class:`~ddmpc.perception.MoverTracker`): movers
        stay out of the static map and go to the MPC as predicted circles. Off, every return is
        static (the ablation; today's behaviour in a static world).
    tracker : the tracker's settings.
    """

    mode: str = "none"
    laser: LaserConfig | None = None
    other_laser: bool = False
    replan: bool = True
    constraints: bool = True
    replan_interval_s: float = 0.5
    check_ahead_m: float = 4.0
    map_resolution_m: float = 0.05
    return_radius_m: float = 0.01
    map_margin_m: float = 4.0
    tracking: bool = False
    tracker: TrackerConfig = dataclasses.field(default_factory=TrackerConfig)

    def __post_init__(self) -> None:
        if self.mode not in SENSING_MODES:
            raise ValueError(f"sensing.mode: must be one of {', '.join(SENSING_MODES)}, got {self.mode!r}")
        if not (0.01 <= self.map_resolution_m <= 1.0):
            raise ValueError("sensing.map_resolution_m: must be in [0.01, 1] m")
        if not (0.0 <= self.replan_interval_s <= 60.0):
            raise ValueError("sensing.replan_interval_s: must be in [0, 60] s")
        if not (0.0 <= self.return_radius_m <= 1.0):
            raise ValueError("sensing.return_radius_m: must be in [0, 1] m")
        if not (0.5 <= self.map_margin_m <= 100.0):
            raise ValueError(f"sensing.map_margin_m: must be in [0.5, 100] m, got {self.map_margin_m!r}")

    @property
    def enabled(self) -> bool:
        return self.mode != "none"

    def laser_for(self, robot: RobotParams) -> LaserConfig:
        """The laser ``robot`` senses with: ``laser`` when given, else the robot's own. Raises
        ValueError (naming ``sensing.laser``) when the robot has no laser of its own and none
        is given, or when ``laser`` is another robot's preset and ``other_laser`` is not set
        (a laser mounted 12 cm ahead of a 10.5 cm robot sees what its own never would)."""
        own = robot.laser
        if self.laser is None:
            if own is None:
                raise ValueError(f"sensing.laser: the {robot.name} has no laser of its own; give it one "
                                 f"({', '.join(LASER_PRESETS)})")
            return LASER_PRESETS[own]
        name = self.laser.name
        if name in LASER_PRESETS and name != own and not self.other_laser:
            raise ValueError(f"sensing.laser: {name!r} is not the {robot.name}'s own laser "
                             f"({own or 'it has none'}); set sensing.other_laser to mean it")
        return self.laser

    def for_robot(self, robot: RobotParams) -> SensingConfig:
        """This config with the laser ``robot`` senses with made explicit (:meth:`laser_for`);
        unchanged when sensing is off."""
        return dataclasses.replace(self, laser=self.laser_for(robot)) if self.enabled else self


class Perceiver:
    """The robot's side of sensing, for any source of scans (the simulated laser below, or a
    ROS 2 ``scan`` topic): fold scans into ``live`` (a
    :class:`~ddmpc.perception.LogOddsMap`), keep ``selector``'s obstacle circles to what the
    map knows within ``reach_m`` (plus the exact ``prior_circles`` of a prior map, BARN's), and
    say when newly seen obstacles block the route. ``replan(pose) -> route or None``: a
    route from ``pose`` on the live map; ``inflate_m``: the planner's inflation, to test
    whether the route is blocked."""

    #: scans kept for the figure: when full, every other one is dropped and the stride doubles
    KEEP_SCANS = 200
    #: timings kept (the latest): a node that runs for days does not grow with them
    KEEP_TIMINGS = 100_000

    def __init__(self, cfg: SensingConfig, live: LogOddsMap, replan, selector, prior_circles: np.ndarray,
                 inflate_m: float, reach_m: float) -> None:
        self.cfg = cfg
        self.live = live
        self.replan_fn = replan
        self.selector = selector
        self.prior_circles = np.asarray(prior_circles, dtype=float).reshape(-1, 3)
        self.inflate_m = inflate_m
        self.reach_m = reach_m
        self.scans: list = []        # spread over the run, for the figure
        self.map_snapshots: list = []   # (time_s, packed occupied, packed known), as the scans
        self.track_snapshots: list = []   # the tracker's moving circles (k, 6) then, as the scans
        self.scan_times_s: deque[float] = deque(maxlen=self.KEEP_TIMINGS)
        self.map_times_s: deque[float] = deque(maxlen=self.KEEP_TIMINGS)
        self.fold_times_s: deque[float] = deque(maxlen=self.KEEP_TIMINGS)
        self.replan_times_s: deque[float] = deque(maxlen=self.KEEP_TIMINGS)
        self.scan_count = 0
        self.replans = 0
        self.replan_failures = 0
        self.closest_m = math.inf
        self.last_scan = None
        self._keep_every = 1
        self._last_replan_t = -math.inf
        self._blocked_pending = False
        #: what moves, tracked from the scans (None without ``cfg.tracking``)
        self.tracker = MoverTracker(cfg.tracker) if cfg.tracking else None
        if cfg.replan:
            warm_up()        # the re-plan's compiled kernels, loaded now rather than in the first re-plan

    def observe(self, scan, measured_pose, cast_time_s: float = 0.0) -> int:
        """Fold ``scan`` in, placed at ``measured_pose`` (where the robot thinks it is);
        ``cast_time_s``: what producing it cost (the simulated laser's cast). Returns the
        number of newly occupied cells; any makes the next :meth:`step` check the route."""
        scan.pose = np.asarray(measured_pose, dtype=float).copy()
        self.last_scan = scan
        t0 = time.perf_counter()
        # the movers' returns stay out of the static map (their free space still counts)
        keep_out = self.tracker.update(scan, self.live) if self.tracker is not None else None
        t1 = time.perf_counter()
        flipped = self.live.update(scan, keep_out)
        t2 = time.perf_counter()
        self.map_times_s.append(t2 - t0)
        # the fold alone, on the same scan: the sensing tick without the tracker (another run's
        # map updates are those of another drive: a run that ends at the start has short rays)
        self.fold_times_s.append(t2 - t1)
        self.scan_times_s.append(cast_time_s)
        self.scan_count += 1
        self.closest_m = min(self.closest_m, scan.closest_m())
        if (self.scan_count - 1) % self._keep_every == 0:
            self.scans.append(scan)
            # the map as it stood, for the animation: two packed bit planes (a BARN map is 5 kB)
            self.map_snapshots.append((float(scan.time_s), np.packbits(self.live.occupied), np.packbits(self.live.known),
                                       self.live.log_odds.shape))
            if self.tracker is not None:
                self.track_snapshots.append(self.tracker.obstacles())
            if len(self.scans) > self.KEEP_SCANS:
                self.scans = self.scans[::2]
                self.map_snapshots = self.map_snapshots[::2]
                self.track_snapshots = self.track_snapshots[::2]
                self._keep_every *= 2
        if self.selector is not None:
            self.refresh_obstacles(scan.pose[:2])
        if flipped:
            self._blocked_pending = True
        return flipped

    def map_at(self, k: int) -> tuple[float, np.ndarray, np.ndarray]:
        """Snapshot ``k``: ``(time_s, occupied, known)``, the bool planes of the live map then."""
        t, occ, known, shape = self.map_snapshots[k]     # the map may have grown since
        n = int(np.prod(shape))
        unpack = lambda bits: np.unpackbits(bits, count=n).reshape(shape).astype(bool)  # noqa: E731
        return t, unpack(occ), unpack(known)

    def refresh_obstacles(self, xy) -> None:
        """The controller's obstacles: what the map knows within reach. Done after each scan
        only (the map changes nothing in between); the selector measures the reach from the
        robot's pose every tick, and the reach's 0.5 m slack covers the drive between scans."""
        if not self.cfg.constraints:
            self.selector.circles = self.prior_circles
            return
        sensed = self.live.obstacle_points(xy, self.reach_m, prior_cells=not len(self.prior_circles),
                                           point_radius_m=self.cfg.return_radius_m)
        self.selector.circles = np.vstack([self.prior_circles, sensed]) if len(self.prior_circles) else sensed
        if self.tracker is not None:
            self.selector.set_movers(self.tracker.obstacles(), self.tracker.time_s)

    def route_blocked(self, tracking, xy) -> bool:
        """Does the rest of ``tracking``'s route (up to ``check_ahead_m``) come within the
        planner's inflation of an obstacle the live map now holds? Samples within the inflation
        of the robot itself are not counted (the robot is there, so the route from it is not
        what is blocked)."""
        path, s0 = tracking.path, tracking.progress_m
        pts = path.xy_m[(path.s_m >= s0) & (path.s_m <= s0 + self.cfg.check_ahead_m)]
        pts = pts[np.hypot(pts[:, 0] - xy[0], pts[:, 1] - xy[1]) > self.inflate_m + self.live.cell_size_m]
        return self.live.blocks(pts, self.inflate_m)

    def step(self, t_s: float, pose, tracking):
        """A new route (``replan``'s) when newly seen obstacles block ``tracking``'s route and the last
        re-plan is ``replan_interval_s`` old; else None. A failed re-plan is tried again after
        the interval."""
        if not (self.cfg.replan and self._blocked_pending and tracking is not None
                and getattr(tracking, "path", None) is not None
                and t_s - self._last_replan_t >= self.cfg.replan_interval_s):
            return None
        self._blocked_pending = False
        if not self.route_blocked(tracking, pose[:2]):
            return None
        t0 = time.perf_counter()
        new = self.replan_fn(np.asarray(pose, dtype=float))
        self.replan_times_s.append(time.perf_counter() - t0)
        self._last_replan_t = t_s
        if new is None:
            self.replan_failures += 1
            self._blocked_pending = True     # try again after the interval
        else:
            self.replans += 1
        return new
