"""The navigation stack in one object, with the verbs of Nav2's ``nav2_core::Controller``.

:class:`Navigator` owns everything between what the robot senses and the wheel command: the
route planner (A* and the hacks), the perceiver and its live map, the obstacles handed to the
MPC, the adaptive weights, the tracking of the route and the controller. It knows nothing of
a simulator or of ROS: the simulator's driver (:func:`ddmpc.navigation.simulate.navigate`),
the benchmarks and both ROS 2 nodes only feed it poses, scans, maps, goals and plans and
publish what it returns, so a feature added here reaches all of them at once.

The three hacks of Sood et al. 2022, as ddmpc implements them (each can be switched off):

* ``resolution`` - variable waypoint resolution: waypoints dense through turns and sparse on
  straights, tracked by the MPC (``resolution_form='waypoints'``: a stage's position weight is
  full at a kept waypoint and ``free_waypoint_weight`` between sparse ones, so the turns are
  pinned and the straights left free), and the reference's speed follows: fast on the sparse
  straights, slow in the dense turns (the reference window spans a fixed number of steps, so
  its reach shrinks in the turns and the MPC stops looking round the corner early).
  ``'profile'``: the speed profile alone.
* ``corrective`` - corrective turns: a look-ahead tracker given a sharp grid corner chooses
  its own cut, as deep as its horizon and speed make it, and near a wall that is a collision.
  Instead each corner is replaced by an arc whose depth inside the corner is bounded by the
  clearance there (the arc's midpoint keeps ``footprint + margin`` from every obstacle), the
  arc's curvature becomes angular feed-forward, and the reference speed on the arc is capped
  so the turn rate stays within half the robot's limit. The robot turns on a path known to be
  safe, without stopping or turning in place.
* ``adaptive`` - adaptive weights: from the window ahead, the heading weight goes up on
  straights (the robot holds its course between sparse waypoints) and the position weight up
  in turns; and the reference speed goes down where the clearance is small. The weights reach
  the controller as runtime parameters (``set_weights``), never by a rebuild.

Without any hack the reference runs at a constant cruise speed through uniform waypoints.
Obstacle avoidance in the MPC (soft distance constraints to the nearest obstacle circles) is
a separate switch, ``obstacle_avoidance``.

Maps. With ``sensing.mode`` ``'none'`` the map given (``prior`` or :meth:`observe_map`) is
taken as the truth: planned on, and its obstacles handed to the MPC. With ``'lidar'`` the
robot's map is a :class:`~ddmpc.perception.LogOddsMap` seeded with that map (or empty),
updated by each scan; routes are planned on it and re-planned when newly seen obstacles block
them. Without a map it covers the box round the poses and goals given, ``map_margin_m``
wider, and grows as they move (whole cells, so the order of scans and goals does not change
the cells).

Poses. The poses it is fed are the robot's odometry (or a localiser's). With a known map and
the laser (``cfg.map_localisation``) each scan is matched to that map
(:class:`~ddmpc.perception.localisation.MapLocaliser`, AMCL's job in Nav2), and every pose is
corrected onto the map before it is used: the goal, the map and the route are in the map's
frame. Without a map the robot's own map is built in the odometry's frame and the poses are
used as they come.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from ddmpc.control.base import StepRecord
from ddmpc.control.registry import build_controller
from ddmpc.control.weights import MpcWeights
from ddmpc.model import RobotParams, twist_to_wheels, wheels_to_twist, wrap_angle
from ddmpc.navigation.config import MAX_COMMAND_DELAY_S, NavConfig, controller_spec, footprint_of, sensed_planning
from ddmpc.navigation.route import NavPlan, plan_route
from ddmpc.navigation.sensing import Perceiver
from ddmpc.navigation.shaping import AdaptiveWeights, ObstacleSelector, mover_speed_cap
from ddmpc.perception import LogOddsMap
from ddmpc.perception.localisation import MapLocaliser
from ddmpc.planning import MAX_MAP_CELLS, OccupancyGrid, PlanningError, polyline_path
from ddmpc.reference import PathTracking, PointTracking, RefWindow, TrackingMode

__all__ = ["Command", "NavRecord", "Navigator", "MAX_PLAN_POINTS"]

#: the most points a plan from outside may have
MAX_PLAN_POINTS = 100_000
#: the farthest a goal or a plan's point may be from the frame's origin (m)
MAX_COORDINATE_M = 1e6
#: the routes kept in ``plans`` (the latest)
MAX_KEPT_PLANS = 1000
#: without scans, the MPC's obstacles are refreshed from the map after this much driving (m)
REFRESH_DISTANCE_M = 0.25
#: how many recent ticks' computation times estimate a measured delay (their median: one slow
#: tick, a re-plan's or the collector's, does not swing it)
TICK_TIMES_KEPT = 21
#: the most commands the delay compensation remembers: those of the last MAX_COMMAND_DELAY_S are
#: kept (200 at 5 ms ticks), older ones dropped as they are sent
COMMANDS_KEPT = 256


@dataclass(frozen=True)
class Command:
    """One tick's command: the twist to publish and the wheel speeds it stands for (in the
    controller's model: a skid-steer's effective track)."""

    v_mps: float
    omega_radps: float
    wheels_mps: np.ndarray

    @staticmethod
    def zero() -> Command:
        return Command(0.0, 0.0, np.zeros(2))


@dataclass
class NavRecord:
    """What one :meth:`Navigator.compute_velocity_commands` did.

    state : ``'idle'`` (nothing to follow), ``'arrived'``, or ``'following'``.
    step : the controller's :class:`~ddmpc.control.base.StepRecord` (None unless following).
    window : the reference window the controller tracked.
    replanned : the route planned this tick (a re-plan round a newly seen obstacle, or a
        goal kept until the first pose), else None.
    event : what a front end should log ('' when nothing happened).
    sense_time_s, window_time_s, shape_time_s, control_time_s : the tick's parts (re-plan
        check, reference window, weights and obstacles, controller step).
    """

    state: str
    step: StepRecord | None = None
    window: RefWindow | None = None
    replanned: NavPlan | None = None
    event: str = ""
    sense_time_s: float = 0.0
    window_time_s: float = 0.0
    shape_time_s: float = 0.0
    control_time_s: float = 0.0


class Navigator:
    """The navigation stack for ``robot`` with ``cfg``; ``prior``: a map to start from.

    Drive it as Nav2 drives a controller: :meth:`set_goal` or :meth:`set_plan`, then per tick
    :meth:`observe_scan` for each new scan and :meth:`compute_velocity_commands`. The controller
    and its solver are built here, once.
    """

    def __init__(self, robot: RobotParams, cfg: NavConfig, prior: OccupancyGrid | None = None) -> None:
        self.robot = robot
        self.cfg = cfg
        self.footprint = footprint_of(robot, cfg)
        self.model = dataclasses.replace(
            robot, wheel_base_m=cfg.model_wheel_base_m or robot.wheel_base_m,
            max_wheel_accel_mps2=cfg.model_wheel_accel_mps2 or robot.max_wheel_accel_mps2,
            max_angular_speed_radps=min(robot.max_angular_speed_radps, cfg.model_max_turn_rate_radps or math.inf),
            max_reverse_speed_mps=min(robot.max_reverse_speed_mps, cfg.max_reverse_speed_mps or math.inf))
        self.controller = build_controller(controller_spec(cfg, self.footprint), self.model, cfg.dt_s)
        #: the commands sent, ``(stamp_s, wheels_mps)`` in order: each acts from its stamp + the delay
        self._sent: deque = deque(maxlen=COMMANDS_KEPT)
        self._tick_times_s: deque = deque(maxlen=TICK_TIMES_KEPT)   # recent following ticks' computation (s)
        self.sensing = cfg.sensing.enabled
        self.plan_cfg = sensed_planning(cfg) if self.sensing else cfg
        # the MPC's obstacles: within what the horizon can reach at top speed, and 0.5 m of slack
        # for the drive between two refreshes
        self.reach_m = robot.max_wheel_speed_mps * cfg.horizon * cfg.dt_s + self.footprint.bounding_radius_m + 0.5
        self.adaptive = None
        if "adaptive" in cfg.hacks and hasattr(self.controller, "set_weights"):
            self.adaptive = AdaptiveWeights(cfg.weights, cfg.horizon, cfg.straight_heading_gain, cfg.turn_position_gain)
        self.selector = None
        if cfg.obstacle_avoidance and hasattr(self.controller, "set_obstacles"):
            limit = cfg.n_obstacles if cfg.controller == "nmpc-ms" else None
            self.selector = ObstacleSelector(np.zeros((0, 3)), self.footprint, cfg.safety_margin_m, self.reach_m, limit,
                                            horizon_s=cfg.horizon * cfg.dt_s)
        self.known: OccupancyGrid | None = None      # the map taken as the truth (sensing 'none')
        self.prior: OccupancyGrid | None = None
        self.perceiver: Perceiver | None = None
        #: matches scans to the known map and corrects the odometry (None: poses used as fed)
        self.localiser: MapLocaliser | None = None
        self.plans: deque[NavPlan] = deque(maxlen=MAX_KEPT_PLANS)   # a node runs for days
        self.speed_limit_mps: float | None = None
        #: the last reference speed cap for predicted movers (m/s; None: none)
        self.mover_speed_cap_mps: float | None = None
        self._clear_goal()
        self.pose: np.ndarray | None = None
        self._refreshed_xy: np.ndarray | None = None
        if prior is not None:
            self.observe_map(prior)

    # --- what to follow ------------------------------------------------------------------
    def set_goal(self, goal, pose=None) -> NavPlan | None:
        """Plan to ``goal`` ``(2,)`` or ``(3,)`` from ``pose`` (default: the last pose seen) and
        follow the route (re-planned as the map changes). Without a map and without sensing,
        the goal is driven to directly. Before any pose the goal is kept and planned at the next
        tick. Returns the route (None when
        kept or driven to directly); raises PlanningError when no route exists, ValueError on a
        goal that is not finite."""
        goal = np.asarray(goal, dtype=float).reshape(-1)
        if goal.shape not in ((2,), (3,)) or not np.all(np.isfinite(goal)):
            raise ValueError(f"goal: must be 2 or 3 finite numbers [x_m, y_m(, theta_rad)], got {goal.tolist()!r}")
        if np.max(np.abs(goal[:2])) > MAX_COORDINATE_M:
            raise ValueError(f"goal: must lie within {MAX_COORDINATE_M:g} m of the origin, got {goal[:2].tolist()!r}")
        self._clear_goal()
        self.goal = goal
        if pose is not None:
            self.pose = self.pose_on_map(pose)
        if self.pose is None:
            self.pending = True
            return None
        return self._plan_to_goal()

    def set_plan(self, points) -> None:
        """Follow a route planned elsewhere (Nav2's planner): points ``(n, 2+)``, at
        ``cfg.plan_speed_mps``; a single pose ``(1, 3)`` is driven to directly. Not re-planned.
        Raises ValueError naming what is wrong."""
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] < 2:
            raise ValueError(f"plan: must be points (n, 2) or poses (n, 3), got shape {pts.shape}")
        if len(pts) > MAX_PLAN_POINTS:
            raise ValueError(f"plan: at most {MAX_PLAN_POINTS} poses, got {len(pts)}")
        if len(pts) == 0 or not np.all(np.isfinite(pts)):
            raise ValueError("plan: needs at least one pose, all finite")
        if np.max(np.abs(pts[:, :2])) > MAX_COORDINATE_M:
            raise ValueError(f"plan: every point must lie within {MAX_COORDINATE_M:g} m of the origin")
        if len(pts) == 1:
            if pts.shape[1] >= 3:
                goal = pts[0, :3]
            else:            # a point without a heading: arrive as it is approached
                heading = (math.atan2(pts[0, 1] - self.pose[1], pts[0, 0] - self.pose[0]) if self.pose is not None
                           else 0.0)
                goal = np.array([pts[0, 0], pts[0, 1], heading])
            tracking = self._point_tracking(goal)
        else:
            try:
                path = polyline_path(pts[:, :2])
            except ValueError:
                raise ValueError("plan: all points coincide") from None
            speed = self.cfg.plan_speed_mps or self.cfg.cruise_fraction * self.robot.max_wheel_speed_mps
            tracking = PathTracking(path, speed, self.model.wheel_base_m, goal_tolerance_m=self.cfg.goal_tolerance_m,
                                    arrival_radius_m=self.cfg.arrival_radius_m)
        # only a valid plan replaces what is followed
        self._clear_goal()
        if self.adaptive is not None:
            self.controller.set_weights(self.cfg.weights)      # the hack's weights are for our routes
        self._follow(tracking)

    def cancel(self) -> None:
        """Stop following; the next ticks command zero."""
        self._clear_goal()

    def reset(self) -> None:
        """Forget the goal, what was sensed (back to the prior map) and the controller's warm start."""
        self._clear_goal()
        self.controller.reset()
        self._sent.clear()
        self._tick_times_s.clear()
        self.plans.clear()
        self.perceiver = None
        self.localiser = None
        self.pose = None
        if self.prior is not None:
            self.observe_map(self.prior)

    def set_speed_limit(self, limit_mps: float | None) -> None:
        """Cap the speed (m/s; None lifts it): a faster command is scaled down, its curvature kept."""
        if limit_mps is not None and not (math.isfinite(limit_mps) and limit_mps > 0):
            raise ValueError(f"speed_limit: must be > 0 m/s or none, got {limit_mps!r}")
        self.speed_limit_mps = limit_mps

    def set_safety_margin(self, margin_m: float) -> None:
        """The margin the MPC keeps beyond the footprint from every obstacle (m), from the next
        tick on (no rebuild); raises ValueError naming ``navigation.safety_margin_m``."""
        self.cfg = dataclasses.replace(self.cfg, safety_margin_m=float(margin_m))    # validated there
        if self.selector is not None:
            self.selector.grow = self.footprint.radius_m + self.cfg.safety_margin_m

    def set_weights(self, weights: MpcWeights) -> None:
        """New base weights at run time (no rebuild); the 'adaptive' hack blends from them."""
        self.cfg = dataclasses.replace(self.cfg, weights=weights)
        if self.adaptive is not None:
            changes = self.adaptive.changes
            self.adaptive = AdaptiveWeights(weights, self.cfg.horizon, self.cfg.straight_heading_gain,
                                            self.cfg.turn_position_gain)
            self.adaptive.changes = changes
        self.controller.set_weights(weights)

    @property
    def occupancy(self) -> OccupancyGrid | None:
        """The obstacles the stack believes in now: the live map's (with sensing), else the
        map taken as the truth; None without either."""
        if self.perceiver is not None:
            return self.perceiver.live.planning_grid()
        return self.known

    @property
    def goal_reached(self) -> bool:
        return self._arrived

    def finished(self, stamp_s: float, pose) -> bool:
        """Would the next tick find the goal reached? (A route's end with a heading still to
        dock onto is not the goal.) For a loop that stops a run there."""
        if self._arrived:
            return True
        pose = self.pose_on_map(pose)
        if self.tracking is None or not self.tracking.finished(stamp_s, pose):
            return False
        return not self._docking_due() and self._settled(pose, stamp_s)

    def pose_on_map(self, pose) -> np.ndarray:
        """A fed pose ``(3,)`` in the map's frame: corrected by the localiser, if there is one."""
        pose = np.asarray(pose, dtype=float)
        return self.localiser.to_map(pose) if self.localiser is not None else pose.copy()

    # --- what the robot knows ------------------------------------------------------------
    def observe_map(self, grid: OccupancyGrid) -> None:
        """A map (a ``map`` message, a map file): it replaces what was seen."""
        if not self.sensing:
            self.prior = self.known = grid
            if self.selector is not None:
                self.selector.circles = np.asarray(grid.obstacle_circles(), dtype=float).reshape(-1, 3)
            return
        geometry = _map_geometry(grid, min(grid.cell_size_m, self.cfg.sensing.map_resolution_m))  # may refuse it
        self.prior = grid
        if self.cfg.map_localisation:
            # a new map: localise on it from the correction so far (a map of the same place)
            previous = self.localiser.map_from_odom if self.localiser is not None else np.zeros(3)
            self.localiser = MapLocaliser(grid)
            self.localiser.map_from_odom = previous
        self._start_perceiver(LogOddsMap.like(geometry, _regrid(grid, geometry)),
                              grid.circles if grid.circles is not None else np.zeros((0, 3)))

    def observe_scan(self, scan, pose, stamp_s: float, cast_time_s: float = 0.0) -> None:
        """Fold a :class:`~ddmpc.perception.Scan` taken at ``pose`` (where the robot believes it
        was) into the robot's map; ``cast_time_s``: what producing it cost (a simulated laser).
        Ignored without sensing."""
        if not self.sensing:
            return
        pose = np.asarray(pose, dtype=float)
        pose = self.localiser.correct(scan, pose) if self.localiser is not None else pose.copy()
        self.pose = pose.copy()
        self._cover(pose[:2], slack=self.perceiver is not None)
        self.perceiver.observe(scan, pose, cast_time_s)
        self._refreshed_xy = pose[:2].copy()

    # --- the tick ------------------------------------------------------------------------
    def compute_velocity_commands(self, pose, velocity=None, stamp_s: float = 0.0) -> tuple[Command, NavRecord]:
        """The command for the measured ``pose`` ``(3,)`` at ``stamp_s``: re-plan if the map now
        blocks the route, the reference window, the weights and obstacles, the controller's
        step. ``velocity`` (the measured twist) is accepted for the interface's sake and not
        used. Zero, with no step, when idle or arrived."""
        t0 = time.perf_counter()
        command, record = self._compute(pose, stamp_s)
        self._record_sent(stamp_s, command.wheels_mps)
        if record.step is not None:
            # the whole tick: on a robot a re-plan inside it delays the command too (the simulator
            # charges it beside the loop, and the scan fold, which is not here, in the tick: the
            # median over the ticks hides both)
            self._tick_times_s.append(time.perf_counter() - t0)
        return command, record

    def command_sent(self, v_mps: float, omega_radps: float, stamp_s: float) -> None:
        """What a front end sent at ``stamp_s`` when it is not this tick's command (a stop of its
        own: stale odometry, a failed callback, deactivation): the wheels have it from then on,
        and the delay compensation rolls the robot forward through it."""
        self._record_sent(float(stamp_s), twist_to_wheels([v_mps, omega_radps], self.model.wheel_base_m))

    def _record_sent(self, stamp_s: float, wheels) -> None:
        if self._sent and stamp_s < self._sent[-1][0]:
            self._sent.clear()                   # the clock went back (a new run, a replayed bag)
        # one sent before the longest delay is superseded once a later one is too: whatever the
        # delay, that later one acts by now (so the roll-forward walks a second of commands at most)
        while len(self._sent) >= 2 and self._sent[1][0] <= stamp_s - MAX_COMMAND_DELAY_S:
            self._sent.popleft()
        last = self._sent[-1][1] if self._sent else None
        if last is not None and abs(last[0] - wheels[0]) <= 1e-12 and abs(last[1] - wheels[1]) <= 1e-12:
            return                               # the same command again: it already acts (scalar
                                                 # compares: np.allclose cost 20 us a tick)
        if self._sent and stamp_s == self._sent[-1][0]:
            self._sent.pop()                     # the same instant: the later word counts
        self._sent.append((stamp_s, np.array(wheels, dtype=float)))

    def _where_it_will_be(self, pose: np.ndarray, stamp_s: float, delay_s: float) -> np.ndarray:
        """``pose`` at ``stamp_s`` rolled forward to ``stamp_s + delay_s`` through the commands
        sent before, each acting from its stamp + ``delay_s`` (a delay longer than the control
        period has several on their way); zero before the first."""
        acting, pending = np.zeros(2), []
        for sent_s, wheels in self._sent:
            if sent_s + delay_s <= stamp_s:
                acting = wheels
            elif sent_s < stamp_s:
                pending.append((sent_s + delay_s, wheels))
        t = stamp_s
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
        inv_l = 1.0 / self.model.wheel_base_m
        for starts_s, wheels in pending + [(stamp_s + delay_s, None)]:
            if starts_s > t:
                # one RK4 step of the unicycle (ddmpc.model.rollout's formula) on scalars: numpy's
                # per-call cost was 15 us a segment, every tick
                h, v, w = starts_s - t, 0.5 * (acting[0] + acting[1]), (acting[1] - acting[0]) * inv_l
                th_mid, th_end = th + 0.5 * h * w, th + h * w
                k = h / 6.0 * v
                x += k * (math.cos(th) + 4.0 * math.cos(th_mid) + math.cos(th_end))
                y += k * (math.sin(th) + 4.0 * math.sin(th_mid) + math.sin(th_end))
                th = th_end
                t = starts_s
            if wheels is not None:
                acting = wheels
        return np.array([x, y, (th + math.pi) % (2.0 * math.pi) - math.pi])     # wrap_angle's formula

    def command_delay_s(self) -> float:
        """How long (s) this tick's command is expected to wait before it acts: the configured
        delay, else the simulator's stated latency, else the median of the recent ticks'
        computation (measured latency), else 0."""
        if self.cfg.command_delay_s is not None:
            return float(self.cfg.command_delay_s)
        latency = self.cfg.latency
        if latency.mode == "fixed":
            return float(latency.fixed_s)
        if latency.mode == "measured" and self._tick_times_s:
            return float(statistics.median(self._tick_times_s))     # np.median of 21 floats: 20 us a tick
        return 0.0

    def _compute(self, pose, stamp_s: float) -> tuple[Command, NavRecord]:
        pose = self.pose_on_map(pose)
        self.pose = pose.copy()
        event, replanned = "", None
        if self.pending:
            self.pending = False
            try:
                replanned = self._plan_to_goal()
            except (PlanningError, ValueError) as exc:
                self._clear_goal()
                event = f"goal rejected: {exc}"
        if self.tracking is None:
            return Command.zero(), NavRecord("idle", event=event)
        if self._arrived or (self.tracking.finished(stamp_s, pose) and self._settled(pose, stamp_s)):
            if self._arrived or not self._docking_due():
                news = "" if self._arrived else "goal reached"
                self._arrived = True
                return Command.zero(), NavRecord("arrived", event=event or news)
            # the route's end is reached and the goal has a heading: dock onto the pose
            self._follow(self._point_tracking(self.goal), restart=False)
        t0 = time.perf_counter()
        self.beside_time_s = 0.0
        if self.perceiver is not None:
            self._cover(pose[:2], slack=True)
            if self._next_route is not None and stamp_s >= self._next_route[0]:
                plan = self._next_route[1]           # the planner beside the loop is done: take its route
                self._next_route = None
                self._follow(self._tracking_for(plan), restart=False)
                replanned = plan
                event = f"re-planned round a newly seen obstacle: {plan.path.length_m:.2f} m"
            elif (self._next_route is None and self.goal is not None
                  and isinstance(self.tracking, PathTracking)):   # our route, not one from outside
                plan = self.perceiver.step(stamp_s, pose, self.tracking)
                if plan is not None and self.cfg.latency.mode == "none":
                    self._follow(self._tracking_for(plan), restart=False)      # free computation: at once
                    replanned = plan
                    event = f"re-planned round a newly seen obstacle: {plan.path.length_m:.2f} m"
                elif plan is not None:
                    # the re-plan runs beside the control loop (as Nav2's planner server beside its
                    # controller server): its time is not the tick's, and its route is taken once
                    # ready: after the time it took (measured), or at the next tick (fixed)
                    took_s = self.perceiver.replan_times_s[-1]
                    self.beside_time_s = took_s
                    ready_s = stamp_s + (took_s if self.cfg.latency.mode == "measured" else 0.0)
                    self._next_route = (max(ready_s, stamp_s + 1e-9), plan)
            if self.selector is not None and (self._refreshed_xy is None or
                                              math.hypot(*(pose[:2] - self._refreshed_xy)) > REFRESH_DISTANCE_M):
                self.perceiver.refresh_obstacles(pose[:2])     # a map alone, no scans: keep up with the drive
                self._refreshed_xy = pose[:2].copy()
        t1 = time.perf_counter()
        delay_s = self.command_delay_s()
        if delay_s > 0.0:
            # the wheels keep the commands sent until this one acts: plan from where they take the
            # robot (ClosedLoop's delay_compensation_steps does the same for whole steps of a plant's delay)
            pose = self._where_it_will_be(pose, stamp_s, delay_s)
            stamp_s += delay_s
        window = self.tracking.window(stamp_s, pose, self.controller.horizon, self.controller.dt_s)
        window = self._slowed_for_movers(stamp_s, pose, window)
        t2 = time.perf_counter()
        if self.adaptive is not None and self.goal is not None:
            # our own route only: its sparse straights are what the heading weight is raised for; on
            # a plan from outside (dense, Nav2's) it held the robot's course against a 0.3 m
            # correction of map -> odom until the progress checker aborted the goal
            self.adaptive(stamp_s, pose, window, self.controller)
        if self.selector is not None:
            self.selector(stamp_s, pose, window, self.controller)
        t3 = time.perf_counter()
        u, step = self.controller.step(pose, window)
        t4 = time.perf_counter()
        v, omega = wheels_to_twist(u, self.model.wheel_base_m)
        v, omega, u = float(v), float(omega), np.asarray(u, dtype=float)
        if self.speed_limit_mps is not None and abs(v) > self.speed_limit_mps:
            scale = self.speed_limit_mps / abs(v)
            v, omega, u = v * scale, omega * scale, u * scale
        return Command(v, omega, u), NavRecord("following", step, window, replanned, event,
                                               t1 - t0, t2 - t1, t3 - t2, t4 - t3)

    def _slowed_for_movers(self, stamp_s: float, pose, window: RefWindow) -> RefWindow:
        """``window`` again at a lower reference speed where a tracked mover is predicted to cross
        the route within ``cfg.mover_lookahead_s`` (:func:`~ddmpc.navigation.shaping.mover_speed_cap`);
        unchanged without movers (a static world: tracking off) or on a plan from outside."""
        sel = self.selector
        tracking = self.tracking
        if (self.cfg.mover_lookahead_s <= 0.0 or sel is None or not len(sel.movers)
                or not isinstance(tracking, PathTracking) or self.goal is None):
            return window
        movers = sel.movers[np.hypot(sel.movers[:, 3], sel.movers[:, 4]) > 0.0]     # tracks not yet judged stand
        if not len(movers):
            return window
        movers = movers.copy()
        ahead = max(0.0, stamp_s - sel.movers_time_s)          # from the scan's time to the tick's
        movers[:, :2] += movers[:, 3:5] * ahead
        movers[:, 2] += movers[:, 5] * ahead
        path = tracking.path
        profile = tracking.speed_profile_mps
        v_top = float(np.max(profile)) if profile is not None else tracking.speed_mps
        v_now = float(np.mean(self._sent[-1][1])) if self._sent else 0.0
        cap = mover_speed_cap(path.s_m, path.xy_m, tracking.progress_m, v_now, v_top, self.model.max_wheel_accel_mps2,
                              movers, self.footprint.bounding_radius_m + self.cfg.safety_margin_m,
                              self.cfg.mover_lookahead_s)
        self.mover_speed_cap_mps = cap
        if cap is None:
            return window
        # the same window along the same route, its speed profile capped (the route itself is kept)
        tracking.speed_profile_mps = np.full(len(path.s_m), cap) if profile is None else np.minimum(profile, cap)
        try:
            return tracking.window(stamp_s, pose, self.controller.horizon, self.controller.dt_s)
        finally:
            tracking.speed_profile_mps = profile

    # --- inside --------------------------------------------------------------------------
    def _clear_goal(self) -> None:
        #: a re-planned route being computed beside the loop: (the stamp it is ready at, the route)
        self._next_route: tuple[float, NavPlan] | None = None
        self.beside_time_s = 0.0          # this tick's work done beside the control loop (a re-plan)
        self.goal: np.ndarray | None = None
        self.pending = False
        self.tracking: TrackingMode | None = None
        self._arrived = False

    def _settled(self, pose, stamp_s: float) -> bool:
        """Nav2's stopped-goal check, in the form a goal's heading needs: at a heading goal the
        turn the wheels are still making must not carry the heading out of the goal's tolerance
        before a zero command acts. Where the robot will be when it acts (the commands still on
        their way rolled forward over the command delay), plus the last command's turn for a
        control period more (a late tick), must be within the tolerance. The docking's own check
        (half the tolerance, for the coasting) knows no turn rate: a robot passing through the
        heading at 0.5-0.7 rad/s was judged there on a late tick and came to rest 5.3 degrees off
        a 3-degree goal (a ROS test, a loaded machine). Without a heading, or before any
        command, there is nothing to carry it off."""
        tracking = self.tracking
        if self.goal is None or len(self.goal) != 3 or not self._sent or not isinstance(tracking, PointTracking):
            return True
        delay_s = self.command_delay_s()
        heading = self._where_it_will_be(pose, stamp_s, delay_s)[2] if delay_s > 0.0 else pose[2]
        _, omega = wheels_to_twist(self._sent[-1][1], self.model.wheel_base_m)
        error = abs(float(wrap_angle(heading - self.goal[2])))
        return error + abs(float(omega)) * self.cfg.dt_s <= tracking.heading_tolerance_rad

    def _docking_due(self) -> bool:
        """A goal with a heading is docked onto at the route's end, unless an arrival radius
        (a benchmark's rule) says the run is over there."""
        return (self.goal is not None and len(self.goal) == 3 and isinstance(self.tracking, PathTracking)
                and self.cfg.arrival_radius_m is None)

    def _point_tracking(self, goal) -> PointTracking:
        return PointTracking.for_robot(goal, self.model, position_tolerance_m=self.cfg.goal_tolerance_m,
                                       heading_tolerance_rad=self.cfg.goal_heading_tolerance_rad)

    def _tracking_for(self, plan: NavPlan) -> PathTracking:
        return PathTracking(plan.path, float(np.max(plan.speed_mps)), self.model.wheel_base_m,
                            goal_tolerance_m=self.cfg.goal_tolerance_m, speed_profile_mps=plan.speed_mps,
                            arrival_radius_m=self.cfg.arrival_radius_m)

    def _follow(self, tracking: TrackingMode, restart: bool = True) -> None:
        self.tracking = tracking
        self._arrived = False
        if restart:
            self.controller.reset()

    @property
    def _free_start_m(self) -> float:
        return self.footprint.bounding_radius_m + self.plan_cfg.inflation_margin_m

    def _plan_to_goal(self) -> NavPlan | None:
        goal, pose = self.goal, self.pose
        if math.hypot(goal[0] - pose[0], goal[1] - pose[1]) < self.cfg.goal_tolerance_m:
            # already there: turn onto the goal's heading if it has one (no route to drive)
            heading = goal[2] if len(goal) == 3 else pose[2]
            self._follow(self._point_tracking(np.array([goal[0], goal[1], heading])))
            return None
        if self.sensing:
            self._cover(pose[:2], goal[:2])
            # the robot may stand within the inflation of what it sees (a wall beside it): it may leave
            plan = plan_route(self.perceiver.live.planning_grid(), pose[:2], goal[:2], self.model, self.plan_cfg,
                              free_start_m=self._free_start_m)
        elif self.known is not None:
            plan = plan_route(self.known, pose[:2], goal[:2], self.model, self.cfg)
        else:       # no map, no laser: straight to the goal
            heading = goal[2] if len(goal) == 3 else math.atan2(goal[1] - pose[1], goal[0] - pose[0])
            self._follow(self._point_tracking(np.array([goal[0], goal[1], heading])))
            return None
        if not float(np.max(plan.speed_mps)) > 0.0:      # a route of one cell: nothing to track along
            self._follow(self._point_tracking(np.array([goal[0], goal[1], goal[2] if len(goal) == 3 else pose[2]])))
            return None
        self.plans.append(plan)
        self._follow(self._tracking_for(plan))
        return plan

    def _replan(self, pose) -> NavPlan | None:
        """A route from ``pose`` to the goal on the live map, or None (the perceiver counts it)."""
        try:
            plan = plan_route(self.perceiver.live.planning_grid(), pose[:2], self.goal[:2], self.model, self.plan_cfg,
                              free_start_m=self._free_start_m)
        except PlanningError:
            return None
        if not float(np.max(plan.speed_mps)) > 0.0:
            return None
        self.plans.append(plan)
        return plan

    def _start_perceiver(self, live: LogOddsMap, prior_circles) -> None:
        self.perceiver = Perceiver(self.cfg.sensing, live, self._replan, self.selector, prior_circles,
                                   inflate_m=self.footprint.inscribed_radius_m + self.plan_cfg.inflation_margin_m,
                                   reach_m=self.reach_m)
        self._refreshed_xy = None

    def _cover(self, *points, slack: bool = False) -> None:
        """Without a prior map: make (or grow) the robot's map to cover ``points`` with the margin;
        ``slack``: when it must grow, grow a margin more (the robot driving out of its map would
        otherwise copy the whole map for every cell it gains). Raises ValueError past
        ``MAX_MAP_CELLS``."""
        if self.prior is not None:
            return
        pts = np.array([np.asarray(p, dtype=float)[:2] for p in points])
        margin = self.cfg.sensing.map_margin_m
        c = self.cfg.sensing.map_resolution_m
        lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
        live = self.perceiver.live if self.perceiver is not None else None
        if live is not None:
            end = live.origin_m + np.array(live.log_odds.shape) * c
            if np.all(lo >= live.origin_m) and np.all(hi <= end):
                return
            lo, hi = np.minimum(lo, live.origin_m), np.maximum(hi, end)
            if slack:
                lo, hi = lo - margin, hi + margin
        cells = (hi - lo) / c + 2.0        # in floats first: a far point must not overflow the cast
        if not np.all(np.isfinite(cells)) or cells[0] * cells[1] > MAX_MAP_CELLS:
            raise ValueError(f"map: covering ({lo[0]:g}, {lo[1]:g})-({hi[0]:g}, {hi[1]:g}) m takes more than "
                             f"{MAX_MAP_CELLS} cells of {c:g} m")
        if live is None:
            # on the lattice of whole cells from the origin, so that growing keeps every cell
            lo, hi = np.floor(lo / c) * c, np.ceil(hi / c) * c
            shape = np.round((hi - lo) / c).astype(int)
            self._start_perceiver(LogOddsMap(tuple(shape), c, lo), np.zeros((0, 3)))
        else:
            live.grown(lo, hi, MAX_MAP_CELLS)


def _map_geometry(grid: OccupancyGrid, cell_size_m: float) -> OccupancyGrid:
    """An empty grid over ``grid``'s extent with cells of ``cell_size_m`` (the robot's map)."""
    if abs(cell_size_m - grid.cell_size_m) < 1e-12:
        return OccupancyGrid(np.zeros(grid.shape, dtype=bool), grid.cell_size_m, grid.origin_m.copy())
    x0, x1, y0, y1 = grid.extent_m
    shape = (int(math.ceil((x1 - x0) / cell_size_m - 1e-9)), int(math.ceil((y1 - y0) / cell_size_m - 1e-9)))
    if shape[0] * shape[1] > MAX_MAP_CELLS:
        raise ValueError(f"sensing.map_resolution_m: {cell_size_m:g} m cells over this map are more than "
                         f"{MAX_MAP_CELLS} cells")
    return OccupancyGrid(np.zeros(shape, dtype=bool), cell_size_m, grid.origin_m.copy())


def _regrid(prior: OccupancyGrid, grid: OccupancyGrid) -> OccupancyGrid:
    """``prior`` resampled onto ``grid``'s cells (nearest cell centre; outside it: free), its
    exact circles kept."""
    centres = grid.cell_center(np.indices(grid.shape).transpose(1, 2, 0))
    ij = np.floor((centres - prior.origin_m) / prior.cell_size_m).astype(int)
    inside = (ij[..., 0] >= 0) & (ij[..., 1] >= 0) & (ij[..., 0] < prior.shape[0]) & (ij[..., 1] < prior.shape[1])
    occ = np.zeros(grid.shape, dtype=bool)
    occ[inside] = prior.occupied[ij[inside][:, 0], ij[inside][:, 1]]
    return OccupancyGrid(occ, grid.cell_size_m, grid.origin_m.copy(), circles=prior.circles)
