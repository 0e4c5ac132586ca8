"""Navigation in a grid world: plan with A*, shape the reference (the "hacks"), drive it
with an MPC that avoids the obstacles, check the footprint against the map.

The three hacks of Sood et al. 2022, as ddmpc implements them (each can be switched off):

* ``resolution`` - variable waypoint resolution: waypoints dense through turns and sparse on
  straights, and the reference's speed follows: fast on the sparse straights, slow in the
  dense turns (the reference window spans a fixed number of steps, so its reach shrinks in
  the turns and the MPC stops looking round the corner early).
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
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ddmpc.control.registry import build_controller
from ddmpc.control.weights import MpcWeights, StageWeights
from ddmpc.metrics import cross_track_errors_m, jerk, summary_stats_ms
from ddmpc.model import RobotParams, wheels_to_twist
from ddmpc.navigation.footprint import Footprint
from ddmpc.navigation.sensing import Perceiver, SensingConfig, SimulatedLaser
from ddmpc.perception import LaserWorld, LogOddsMap
from ddmpc.planning import (
    MAX_MAP_CELLS,
    OccupancyGrid,
    PlanningError,
    astar,
    corners,
    polyline_path,
    rounded_path,
    shortcut,
    speed_profile,
    turn_angles,
    uniform_resolution,
    variable_resolution,
)
from ddmpc.reference import PathTracking
from ddmpc.sim import ClosedLoop, PlantConfig, RunResult

__all__ = ["HACKS", "NAV_CONTROLLERS", "NavConfig", "NavPlan", "NavResult", "ObstacleSelector", "controller_spec",
           "plan_route", "navigate", "parse_hacks", "for_physics", "PHYSICS_MARGIN_M"]

HACKS = ("resolution", "corrective", "adaptive")
NAV_CONTROLLERS = ("nmpc-rti", "nmpc-ms", "lmpc", "pure-pursuit")


def parse_hacks(text: str) -> tuple[str, ...]:
    """``'all'``, ``'none'`` or a comma list of :data:`HACKS`."""
    text = text.strip().lower()
    if text == "all":
        return HACKS
    if text in ("none", ""):
        return ()
    names = tuple(h.strip() for h in text.split(","))
    for h in names:
        if h not in HACKS:
            raise ValueError(f"--hacks: unknown hack {h!r}; allowed: {', '.join(HACKS)}, all, none")
    return names


@dataclass(frozen=True)
class NavConfig:
    """How to navigate. Speeds default to fractions of the robot's top speed."""

    controller: str = "nmpc-rti"
    horizon: int = 20
    dt_s: float = 0.1
    hacks: tuple[str, ...] = HACKS
    cruise_fraction: float = 0.5          #: constant reference speed without 'resolution' (x v_max)
    straight_fraction: float = 0.9        #: speed on straights with 'resolution'
    corner_fraction: float = 0.3          #: speed at corners with 'resolution'
    accel_fraction: float = 0.25          #: reference acceleration (x the wheel acceleration limit)
    uniform_spacing_m: float = 0.25
    dense_spacing_m: float = 0.1
    sparse_spacing_m: float = 0.5
    turn_zone_m: float = 0.6
    corner_depth_m: float = 0.124         #: deepest cut of a corrective arc inside its corner (0.3 m radius at 90 deg)
    corner_radius_m: float = 2.0          #: largest arc radius of a corrective turn
    turn_rate_fraction: float = 0.5       #: speed cap on arcs: omega <= this x the robot's limit
    slow_clearance_m: float = 0.2         #: 'adaptive' slows down below this clearance
    slow_in_turns_only: bool = True       #: 'adaptive' slows for clearance only within turn_zone_m of a turn
    weights: MpcWeights = field(default_factory=lambda: MpcWeights(q=(10, 10, 1), r=(0.1, 0.1),
                                                                   r_delta=(0.05, 0.05)))
    straight_heading_gain: float = 8.0    #: 'adaptive': heading weight x this on straights
    turn_position_gain: float = 3.0       #: 'adaptive': position weight x this in turns
    obstacle_avoidance: bool = True
    safety_margin_m: float = 0.05
    inflation_margin_m: float = 0.05
    connectivity: int = 8
    shortcut: bool = False
    goal_tolerance_m: float = 0.1
    time_limit_s: float = 0.0             #: 0: three times the planned length at cruise speed, + 20 s
    n_obstacles: int = 6                  #: obstacle circles passed to the NLP (nmpc-ms)
    footprint: Footprint | None = None    #: default: a circle of the robot's footprint radius
    plant: PlantConfig = field(default_factory=PlantConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    #: the wheel separation of the controller's unicycle model (m); None: the robot's. A
    #: skid-steer turns less than its track says: its drivers calibrate an effective one
    #: (Clearpath's Jackal: 1.5 x the track), see :func:`~ddmpc.sim.mujoco_plant.effective_track_m`
    model_wheel_base_m: float | None = None

    def __post_init__(self) -> None:
        if self.controller not in NAV_CONTROLLERS:
            raise ValueError(f"--controller: must be one of {', '.join(NAV_CONTROLLERS)} for navigation, "
                             f"got {self.controller!r}")
        for h in self.hacks:
            if h not in HACKS:
                raise ValueError(f"--hacks: unknown hack {h!r}; allowed: {', '.join(HACKS)}")
        if self.model_wheel_base_m is not None and not (0.01 <= self.model_wheel_base_m <= 10.0):
            raise ValueError(f"navigation.model_wheel_base_m: must be in [0.01, 10] m, got {self.model_wheel_base_m!r}")


@dataclass
class NavPlan:
    """The planned route: ``cells`` from A*, ``vertices`` (corners), ``waypoints`` kept,
    ``path`` the reference, ``speed_mps`` along it, ``corner_radii_m`` of the corrective turns."""

    cells: list
    vertices: np.ndarray
    waypoints: np.ndarray
    path: object
    speed_mps: np.ndarray
    corner_radii_m: np.ndarray


@dataclass
class NavResult:
    """A navigation run: the closed-loop record, the plan, the metrics and the controller."""

    run: RunResult
    plan: NavPlan
    metrics: dict
    controller: object = None
    plans: list = field(default_factory=list)     #: every route driven, the first plan first
    perceiver: Perceiver | None = None            #: the sensing pipeline (its map, scans, timings)
    extra_obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


def _footprint(robot: RobotParams, cfg: NavConfig) -> Footprint:
    return cfg.footprint or Footprint.circle(robot.footprint_radius_m)


def plan_route(grid: OccupancyGrid, start_xy, goal_xy, robot: RobotParams, cfg: NavConfig,
               free_start_m: float = 0.0) -> NavPlan:
    """A* on the grid inflated by the footprint's inscribed radius and the margin (the MPC keeps
    the whole footprint clear, so a long robot may still plan through a gap it fits through
    lengthwise), then the reference. ``free_start_m``: inflated (not occupied) cells this
    close to the start are passable, so a re-plan from beside an obstacle can leave it."""
    fp = _footprint(robot, cfg)
    blocked = grid.inflated(fp.inscribed_radius_m + cfg.inflation_margin_m)
    start_cell, goal_cell = grid.cell_of(start_xy), grid.cell_of(goal_xy)
    for name, c in (("start", start_cell), ("goal", goal_cell)):
        if not grid.inside(c):
            x, y = (start_xy if name == "start" else goal_xy)[:2]
            raise PlanningError(f"{name}: ({x:g}, {y:g}) is outside the map")
        if grid.occupied[c]:
            raise PlanningError(f"{name}: cell {c} is an obstacle")
    blocked = blocked.copy()
    blocked[start_cell] = blocked[goal_cell] = False   # the robot is there already / must get there
    if free_start_m > 0:
        ij = np.indices(grid.shape).transpose(1, 2, 0)
        near = np.hypot(*(grid.cell_center(ij) - np.asarray(start_xy[:2])).transpose(2, 0, 1)) <= free_start_m
        near &= ~grid.occupied
        # leave, never approach: of the inflated cells near the start only those at least as clear
        # as the robot's own (within half a cell) are passable. Freeing them all let a route run
        # along a wall within the MPC's margin, which the MPC would not follow: a stall. Where no
        # route leaves that way (boxed in), every free cell near the start is passable, as before.
        clear = grid.clearance_grid()
        try:
            blocked_leaving = blocked & ~(near & (clear >= clear[start_cell] - 0.5 * grid.cell_size_m))
            cells = astar(blocked_leaving, start_cell, goal_cell, connectivity=cfg.connectivity)
            blocked = blocked_leaving
        except PlanningError:
            blocked = blocked & ~near
            cells = astar(blocked, start_cell, goal_cell, connectivity=cfg.connectivity)
    else:
        cells = astar(blocked, start_cell, goal_cell, connectivity=cfg.connectivity)
    if cfg.shortcut:
        cells = shortcut(blocked, cells)
    pts = grid.cell_center(np.array(cells, dtype=float))
    pts[0], pts[-1] = start_xy, goal_xy
    vertices = corners(pts)
    if "resolution" in cfg.hacks:
        waypoints, _ = variable_resolution(vertices, cfg.dense_spacing_m, cfg.sparse_spacing_m, cfg.turn_zone_m)
    else:
        waypoints = uniform_resolution(vertices, cfg.uniform_spacing_m)
    angles = turn_angles(vertices)
    radii = np.zeros(len(vertices))
    if "corrective" in cfg.hacks:
        radii = corner_radii(grid, vertices, angles, fp.bounding_radius_m + cfg.safety_margin_m,
                             cfg.corner_radius_m, cfg.corner_depth_m)
        path = rounded_path(vertices, radii)
    else:
        path = polyline_path(waypoints)
    vmax = robot.max_wheel_speed_mps
    accel = cfg.accel_fraction * robot.max_wheel_accel_mps2
    clearance = None
    if "adaptive" in cfg.hacks:
        clearance = grid.clearance_at(path.xy_m) - fp.bounding_radius_m
    slow = cfg.slow_clearance_m if clearance is not None else 0.0
    turning = angles > math.radians(10)
    corner_s = _arc_length_of(path, vertices[turning])
    if clearance is not None and cfg.slow_in_turns_only:
        # on a straight the MPC holds the line at speed; tight places cost time only in turns
        near_turn = np.zeros(len(path.s_m), dtype=bool)
        for sc in corner_s:
            near_turn |= np.abs(path.s_m - sc) <= cfg.turn_zone_m
        clearance = np.where(near_turn, clearance, np.inf)
    corner_v = np.full(len(corner_s), np.inf)
    omega = None
    if "resolution" in cfg.hacks:
        # dense waypoints mark the turns: the reference slows there and runs on the straights
        top = cfg.straight_fraction * vmax
        corner_v[:] = cfg.corner_fraction * vmax
    else:
        top = cfg.cruise_fraction * vmax
    if "corrective" in cfg.hacks:
        # Slow into each corner so that the turn rate stays within the cap on its arc. Where no
        # arc fits, the turn is sized as half the nominal arc for its angle (a slight jog still
        # needs no slowing, a right angle does); the MPC's obstacle constraints keep the cut safe.
        omega = cfg.turn_rate_fraction * robot.max_angular_speed_radps
        phi = angles[turning]
        nominal = np.minimum(cfg.corner_radius_m, cfg.corner_depth_m / (1.0 / np.cos(0.5 * phi) - 1.0))
        corner_v = np.minimum(corner_v, omega * np.maximum(radii[turning], np.maximum(0.5 * nominal, 0.1)))
    speed = speed_profile(path, top, accel, corner_s_m=corner_s, corner_speed_mps=corner_v,
                          clearance_m=clearance, slow_clearance_m=slow, max_omega_radps=omega)
    return NavPlan(cells, vertices, waypoints, path, speed, radii)


def _arc_length_of(path, points: np.ndarray) -> np.ndarray:
    """Arc length of the path sample nearest to each point (the arcs' midpoints for rounded corners)."""
    if not len(points):
        return np.zeros(0)
    d = np.hypot(path.xy_m[None, :, 0] - points[:, None, 0], path.xy_m[None, :, 1] - points[:, None, 1])
    return path.s_m[np.argmin(d, axis=1)]


def corner_radii(grid: OccupancyGrid, vertices: np.ndarray, angles: np.ndarray, keep_clear_m: float,
                 max_radius_m: float, max_depth_m: float) -> np.ndarray:
    """Arc radius at each vertex: the largest whose midpoint, ``R (1/cos(phi/2) - 1)`` inside
    the vertex, is at most ``max_depth_m`` deep (so a slight jog gets a wide, fast arc and a
    right angle a tight one), at most ``max_radius_m``, and whose whole arc keeps
    ``keep_clear_m`` from every obstacle (checked against the map, halving R until it fits)."""
    radii = np.zeros(len(vertices))
    for i in range(1, len(vertices) - 1):
        if angles[i] < 1e-3:
            continue
        r = min(max_radius_m, max_depth_m / (1.0 / math.cos(0.5 * angles[i]) - 1.0))
        while r > 0.02:
            arc = rounded_path(vertices[i - 1:i + 2], [0.0, r, 0.0], spacing_m=0.02)
            if np.min(grid.clearance_at(arc.xy_m)) >= keep_clear_m:
                break
            r *= 0.5
        radii[i] = r if r > 0.02 else 0.0
    return radii


def controller_spec(cfg: NavConfig, fp: Footprint) -> dict:
    """The registry spec of the navigation controller: the footprint's circles and the
    obstacle constraints (rows in the dense QP, or circles in the NLP) on top of the weights."""
    w = cfg.weights
    spec = {"type": cfg.controller, "horizon": cfg.horizon,
            "weights": {"q": list(w.q), "r": list(w.r), "r_delta": list(w.r_delta), "q_e": list(w.q_e)},
            "footprint_offsets_m": [list(o) for o in fp.offsets_m]}
    if cfg.controller == "nmpc-ms":
        spec.update(max_iter=50, n_obstacles=cfg.n_obstacles if cfg.obstacle_avoidance else 0)
    elif cfg.controller in ("nmpc-rti", "lmpc"):
        spec.update(qp_solver="daqp", obstacle_rows=cfg.obstacle_avoidance)
    return spec


class AdaptiveWeights:
    """The 'adaptive' hack: weights from the window ahead, passed at run time.

    The turn in the window (the spread of its reference headings) blends two weight sets:
    on a straight the heading weight is raised (the robot holds its course between sparse
    waypoints); through a turn the position weight and the input-change weight are raised
    (stay on the path, turn smoothly). Blending, rather than switching, keeps the weights
    from jumping, which would show up as jerk.
    """

    def __init__(self, base: MpcWeights, horizon: int, heading_gain: float, position_gain: float,
                 full_turn_rad: float = 1.0, smooth_gain: float = 4.0) -> None:
        q, r, rd = np.array(base.q), np.array(base.r), np.array(base.r_delta)
        # both sets tiled over the horizon once: a step then costs three blends, no tiling
        tile = lambda x: np.tile(x, (horizon, 1))  # noqa: E731
        self._straight = tuple(map(tile, (q * [1.0, 1.0, heading_gain], r, rd)))
        self._turn = tuple(map(tile, (q * [position_gain, position_gain, 1.0], r, rd * smooth_gain + 1e-3)))
        self.horizon = horizon
        self.full_turn_rad = full_turn_rad
        self.changes = 0

    def weights_for(self, turn_rad: float) -> StageWeights:
        a = min(1.0, turn_rad / self.full_turn_rad)
        return StageWeights(*(s + a * (t - s) for s, t in zip(self._straight, self._turn)))

    def __call__(self, t_s, obs, window, controller) -> None:
        controller.set_weights(self.weights_for(float(np.ptp(window.states[:, 2]))))
        self.changes += 1


class ObstacleSelector:
    """Pass the obstacle circles within reach of the horizon to the controller, nearest first."""

    def __init__(self, circles: np.ndarray, fp: Footprint, margin_m: float, reach_m: float, limit: int | None):
        self.circles = np.asarray(circles, dtype=float).reshape(-1, 3)
        self.grow = fp.radius_m + margin_m
        self.reach = reach_m
        self.limit = limit

    def __call__(self, t_s, obs, window, controller) -> None:
        if not len(self.circles):
            return
        d = np.hypot(self.circles[:, 0] - obs[0], self.circles[:, 1] - obs[1]) - self.circles[:, 2]
        near = np.flatnonzero(d < self.reach)          # sort only what is within reach
        order = near[np.argsort(d[near], kind="stable")]
        if self.limit is not None:
            order = order[: self.limit]
        chosen = self.circles[order].copy()
        chosen[:, 2] += self.grow
        controller.set_obstacles(chosen)


def navigate(grid: OccupancyGrid, start_pose, goal_xy, robot: RobotParams, cfg: NavConfig,
             seed: int = 0, optimal_path_m: float | None = None, goal_tolerance_m: float | None = None,
             arrival_radius_m: float | None = None, prior: OccupancyGrid | None = None,
             extra_obstacles=None, observer=None) -> NavResult:
    """Plan and drive from ``start_pose`` ``(3,)`` to ``goal_xy`` ``(2,)``; returns the run, the
    plan and the navigation metrics (``barn_score`` when ``optimal_path_m`` is given).

    ``grid`` is the true world, and ``extra_obstacles`` ``(k, 3)`` circles in it that no map
    shows. With ``cfg.sensing`` off the planner and the MPC know ``grid`` (not the extras);
    with the laser they know only ``prior`` (default: nothing) and what the laser shows.
    ``arrival_radius_m``: a benchmark's arrival rule (BARN: within 1 m of the goal).
    ``observer``: an object with ``start(context)`` (called before the run with the plan, the
    perceiver, the added obstacles, the footprint and the loop) and ``step(t_s, info)`` (after each step): a live view."""
    start_pose = np.asarray(start_pose, dtype=float)
    goal_xy = np.asarray(goal_xy, dtype=float)
    extra = np.zeros((0, 3)) if extra_obstacles is None else np.asarray(extra_obstacles, dtype=float).reshape(-1, 3)
    fp = _footprint(robot, cfg)
    tol = cfg.goal_tolerance_m if goal_tolerance_m is None else goal_tolerance_m
    sensing = cfg.sensing.enabled
    if sensing:
        geometry = _map_geometry(grid, min(grid.cell_size_m, cfg.sensing.map_resolution_m))
        if prior is not None:
            prior = _regrid(prior, geometry)
        live = LogOddsMap.like(geometry, prior)

    def tracking_for(plan: NavPlan) -> PathTracking:
        return PathTracking(plan.path, float(np.max(plan.speed_mps)), model.wheel_base_m, goal_tolerance_m=tol,
                            speed_profile_mps=plan.speed_mps, arrival_radius_m=arrival_radius_m)

    model = robot if cfg.model_wheel_base_m is None else dataclasses.replace(robot, wheel_base_m=cfg.model_wheel_base_m)
    controller = build_controller(controller_spec(cfg, fp), model, cfg.dt_s)
    supervisors = []
    adaptive = None
    if "adaptive" in cfg.hacks and hasattr(controller, "set_weights"):
        adaptive = AdaptiveWeights(cfg.weights, cfg.horizon, cfg.straight_heading_gain, cfg.turn_position_gain)
        supervisors.append(adaptive)
    selector = None
    reach = robot.max_wheel_speed_mps * cfg.horizon * cfg.dt_s + fp.bounding_radius_m + 0.5
    if cfg.obstacle_avoidance and hasattr(controller, "set_obstacles"):
        limit = cfg.n_obstacles if cfg.controller == "nmpc-ms" else None
        # with the laser the circles come from the robot's map (the perceiver sets them)
        selector = ObstacleSelector(np.zeros((0, 3)) if sensing else grid.obstacle_circles(), fp,
                                    cfg.safety_margin_m, reach, limit)
    plans: list[NavPlan] = []
    perceiver = None
    t_plan = time.perf_counter()
    if sensing:
        # the MPC keeps each return's disc clear, so the route keeps that much more room too
        # (a route nearer than the MPC may go stalls the robot at the corners)
        plan_cfg = sensed_planning(cfg)

        def replan(pose):
            try:
                p = plan_route(live.planning_grid(), pose[:2], goal_xy, robot, plan_cfg,
                               free_start_m=fp.bounding_radius_m + plan_cfg.inflation_margin_m)
            except PlanningError:
                return None
            plans.append(p)
            return tracking_for(p)

        prior_circles = prior.circles if prior is not None and prior.circles is not None else np.zeros((0, 3))
        perceiver = Perceiver(cfg.sensing, live, replan, selector, prior_circles,
                              inflate_m=fp.inscribed_radius_m + plan_cfg.inflation_margin_m, reach_m=reach)
        laser = SimulatedLaser(perceiver, LaserWorld.from_grid(grid, extra), cfg.sensing.laser, cfg.dt_s, seed)
        laser.sense(0.0, start_pose, start_pose)           # look before planning
        plan = plan_route(live.planning_grid(), start_pose[:2], goal_xy, robot, plan_cfg,
                          free_start_m=fp.bounding_radius_m + plan_cfg.inflation_margin_m)
    else:
        plan = plan_route(grid, start_pose[:2], goal_xy, robot, cfg)
    plan_time = time.perf_counter() - t_plan
    plans.append(plan)
    if perceiver is not None:
        supervisors.append(laser)            # before the selector: it sees this tick's map
    if selector is not None:
        supervisors.append(selector)

    physics = cfg.plant.model == "mujoco"

    def collided(states) -> bool:
        if physics:      # in physics a collision is a contact of the body with an obstacle
            return loop.plant.pop_contacts() > 0
        return any(fp.clearance(s, grid) < 0.0 or fp.clearance_to_circles(s, extra) < 0.0 for s in states)

    fp.clearance(start_pose, grid)     # loads the compiled check now, not in the first tick
    clock_plan = plan
    if not cfg.time_limit_s and sensing:
        # the run's clock is the evaluation's, not the robot's knowledge: size it by the route on
        # the true map (a straight line through an unknown world would give too little time)
        try:
            clock_plan = plan_route(grid, start_pose[:2], goal_xy, robot, cfg)
        except PlanningError:
            pass
    limit = cfg.time_limit_s or (3.0 * clock_plan.path.length_m / (cfg.cruise_fraction * robot.max_wheel_speed_mps)
                                 + 20.0)
    loop = ClosedLoop(robot, controller, tracking_for(plan), start_pose, limit, cfg.plant,
                      supervisors=supervisors, collision=collided,
                      world=LaserWorld.from_grid(grid, extra) if physics else None,
                      laser_mount_m=cfg.sensing.laser.mount_m)
    if perceiver is not None:
        laser.bind(loop)
    if observer is not None:
        observer.start({"plan": plan, "perceiver": perceiver, "extra_obstacles": extra, "footprint": fp, "loop": loop})
    run = loop.run(seed=seed, on_step=observer.step if observer is not None else None)
    metrics = nav_metrics(run, plan, grid, fp, cfg, optimal_path_m, extra)
    metrics["plan_time_ms"] = plan_time * 1e3
    metrics["weight_changes"] = adaptive.changes if adaptive else 0
    metrics["sensing"] = {"mode": cfg.sensing.mode}
    if perceiver is not None:
        metrics["sensing"] = {"mode": cfg.sensing.mode, "laser": cfg.sensing.laser.name,
                              "beams": cfg.sensing.laser.beams, "range_max_m": cfg.sensing.laser.range_max_m,
                              "rate_hz": cfg.sensing.laser.rate_hz, "prior_map": prior is not None,
                              "replan": cfg.sensing.replan, "constraints": cfg.sensing.constraints}
        metrics["replans"] = perceiver.replans
        metrics["replan_failures"] = perceiver.replan_failures
        metrics["scans"] = len(perceiver.scan_times_s)
        metrics["closest_scan_m"] = perceiver.closest_m if math.isfinite(perceiver.closest_m) else None
        metrics["scan_time_ms"] = summary_stats_ms(np.array(perceiver.scan_times_s))
        metrics["map_update_time_ms"] = summary_stats_ms(np.array(perceiver.map_times_s))
        metrics["replan_time_ms"] = summary_stats_ms(np.array(perceiver.replan_times_s or [0.0]))
    else:
        metrics["replans"] = 0
    metrics["added_obstacles"] = int(len(extra))
    metrics["plant"] = cfg.plant.model
    metrics["simulated_s"] = run.steps * run.dt_s
    metrics["plant_time_total_s"] = float(np.sum(run.plant_time_s))
    metrics["scan_time_total_s"] = float(np.sum(perceiver.scan_times_s)) if perceiver is not None else 0.0
    if physics:
        first = loop.plant.contacts[0] if loop.plant.contacts else None
        metrics["contact"] = None if first is None else {"time_s": first.time_s, "x_m": first.x_m, "y_m": first.y_m,
                                                         "obstacle": first.obstacle}
    return NavResult(run, plan, metrics, controller, plans, perceiver, extra)


#: the MPC's safety margin on the physics plant, at least (m): the skid-steer lags its unicycle
#: model in turns; with BARN's 2 cm it brushed 15 of the 150 worlds, with 4 cm 3
PHYSICS_MARGIN_M = 0.04


def for_physics(cfg: NavConfig, robot: RobotParams) -> NavConfig:
    """``cfg`` as a robot's driver sets it up on the physics plant: the controller's unicycle gets
    the effective track measured on the physics robot (a skid-steer turns less than its track
    says; a two-wheeler gets its own track back) and the safety margin is at least
    :data:`PHYSICS_MARGIN_M`. Unchanged for the kinematic plant."""
    if cfg.plant.model != "mujoco":
        return cfg
    import importlib.util

    if importlib.util.find_spec("mujoco") is None:
        raise ValueError("plant.model: mujoco needs the 'mujoco' extra (pip install 'ddmpc[mujoco]')")
    from ddmpc.sim.mujoco_plant import effective_track_m

    return dataclasses.replace(cfg, model_wheel_base_m=effective_track_m(robot, cfg.plant),
                               safety_margin_m=max(cfg.safety_margin_m, PHYSICS_MARGIN_M))


def sensed_planning(cfg: NavConfig) -> NavConfig:
    """The configuration to plan on a sensed map with: the inflation grown by the radius of the
    returns' discs that the MPC keeps clear."""
    return dataclasses.replace(cfg, inflation_margin_m=cfg.inflation_margin_m + cfg.sensing.return_radius_m)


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


def nav_metrics(run: RunResult, plan: NavPlan, grid: OccupancyGrid, fp: Footprint, cfg: NavConfig,
                optimal_path_m: float | None = None, extra_obstacles=None) -> dict:
    """The navigation metrics of a run (keys carry units); clearance is to the true world,
    ``grid`` and the ``extra_obstacles`` circles."""
    xy = run.states[:, :2]
    steps = run.steps
    duration = steps * run.dt_s
    success = bool(run.finished and not run.collided)
    timed_out = bool(not run.finished and not run.collided)
    driven = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
    extra = np.zeros((0, 3)) if extra_obstacles is None else extra_obstacles
    clear = np.array([min(fp.clearance(s, grid), fp.clearance_to_circles(s, extra)) for s in run.states])
    twist = wheels_to_twist(run.commands, run.robot.wheel_base_m)
    cte = cross_track_errors_m(xy[1:], plan.vertices)          # to the planned grid path
    ref_err = cross_track_errors_m(xy[1:], plan.path.xy_m)     # to the (possibly rounded) reference
    m = {
        "success": success, "collided": bool(run.collided), "timed_out": timed_out,
        "time_to_goal_s": duration if success else None,
        "path_length_m": driven, "planned_length_m": float(plan.path.length_m),
        "rms_cross_track_error_m": float(np.sqrt(np.mean(cte ** 2))) if len(cte) else 0.0,
        "max_cross_track_error_m": float(cte.max()) if len(cte) else 0.0,
        "rms_reference_error_m": float(np.sqrt(np.mean(ref_err ** 2))) if len(ref_err) else 0.0,
        "min_clearance_m": float(clear.min()),
        "rms_linear_jerk": float(np.sqrt(np.mean(jerk(twist[:, 0], run.dt_s) ** 2))) if steps > 2 else 0.0,
        "rms_angular_jerk": float(np.sqrt(np.mean(jerk(twist[:, 1], run.dt_s) ** 2))) if steps > 2 else 0.0,
        "mean_speed_mps": driven / duration if duration > 0 else 0.0,
        "step_time_ms": summary_stats_ms(run.step_time_s),
        "control_frequency_hz": float(1.0 / np.mean(run.step_time_s)) if steps else 0.0,
        "solver_failures": int(sum(1 for s in run.status if s >= 2)),
        "steps": steps, "waypoints": int(len(plan.waypoints)), "rounded_corners": int(np.count_nonzero(plan.corner_radii_m)),
        "controller": run.controller, "hacks": list(cfg.hacks),
    }
    if optimal_path_m is not None:
        optimal = optimal_path_m / 2.0
        m["barn_score"] = float(success * optimal / np.clip(duration, 2 * optimal, 8 * optimal))
    return m
