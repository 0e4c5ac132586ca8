"""The simulator's driver of the navigation stack: a plant, a simulated laser, the
:class:`~ddmpc.navigation.Navigator`, scoring. It computes nothing the robot computes: the
navigator does, exactly as it does under the ROS 2 nodes.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ddmpc.metrics import cross_track_errors_m, jerk, summary_stats_ms
from ddmpc.model import RobotParams, wheels_to_twist
from ddmpc.navigation.config import NavConfig
from ddmpc.navigation.footprint import Footprint
from ddmpc.navigation.navigator import Navigator
from ddmpc.navigation.route import NavPlan, plan_route
from ddmpc.navigation.sensing import Perceiver
from ddmpc.perception import LASER_PRESETS, LaserConfig, LaserWorld, cast_scan
from ddmpc.planning import OccupancyGrid, PlanningError
from ddmpc.sim import ClosedLoop, RunResult

__all__ = ["NavResult", "SimulatedRobot", "CollisionCheck", "navigate", "nav_metrics", "GOAL_JUDGE_MIN_M"]

#: a run ends at its goal when the robot believes it arrived (its own tolerance, on its own
#: localisation); it is judged a success if it truly is within its tolerance or this, if wider
#: (m): about a small robot's size, so that a point goal's 10 cm is the controller's stopping
#: rule, not a test of the odometry
GOAL_JUDGE_MIN_M = 0.25


@dataclass
class NavResult:
    """A navigation run: the closed-loop record, the first plan, the metrics and the stack."""

    run: RunResult
    plan: NavPlan
    metrics: dict
    controller: object = None
    plans: list = field(default_factory=list)     #: every route driven, the first plan first
    perceiver: Perceiver | None = None            #: the sensing pipeline (its map, scans, timings)
    extra_obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    navigator: Navigator | None = None
    #: with ``record_inputs``: what the navigator was fed, in order: ``("scan", stamp_s, pose, scan)``
    #: and ``("tick", stamp_s, pose)`` events (the goal is the run's); the ticks' commands are
    #: ``run.commands``, what the navigator computed, whenever its latency let them act (``run.applied``)
    inputs: list | None = None
    movers: object = None                         #: what moved in the true world (a Movers), if anything


class SimulatedRobot:
    """The robot's side of a simulated tick, a policy of :class:`~ddmpc.sim.ClosedLoop`: the
    laser cast from the plant's true pose into the true ``world`` at its rate (every
    ``round(1 / (rate dt))`` ticks), folded into the navigator at the measured pose, then the
    navigator's command. :meth:`bind` it to the loop before the first tick."""

    def __init__(self, navigator: Navigator, world: LaserWorld, laser: LaserConfig | None, dt_s: float, seed: int,
                 record_inputs: bool = False) -> None:
        self.navigator = navigator
        self.world = world
        self.laser = laser
        self.every = max(1, int(round(1.0 / (laser.rate_hz * dt_s)))) if laser is not None else 0
        self.rng = np.random.default_rng(seed)
        self.inputs: list | None = [] if record_inputs else None
        #: the tracker's errors against the true movers, per confirmed mover track and scan:
        #: ``(position_m, velocity_mps)`` (the simulator knows the truth; the robot never sees it)
        self.track_errors: list[tuple[float, float]] = []
        self.loop = None
        self._k = 0
        #: the part of the last tick's computation that is not on the robot's control path (s): the
        #: simulator's (the laser's cast) and what runs beside the loop (a re-plan), so not part of
        #: a measured latency
        self.simulation_time_s = 0.0

    @property
    def controller(self):
        return self.navigator.controller

    @property
    def tracking(self):
        return self.navigator.tracking

    def finished(self, stamp_s: float, pose) -> bool:
        """The run's end: the navigator arrived (at ``pose``, where it believes it is), or, with a
        referee (``goal_judge_m``), the robot's true pose is within the referee's radius."""
        judge = self.navigator.cfg.goal_judge_m
        if judge is not None and self.loop is not None and self.navigator.goal is not None:
            true_xy = self.loop.plant.state[:2]
            if math.hypot(*(true_xy - self.navigator.goal[:2])) <= judge:
                return True
        return self.navigator.finished(stamp_s, pose)

    def bind(self, loop: ClosedLoop) -> None:
        self.loop = loop

    def look(self, t_s: float, true_pose, measured_pose):
        """One scan: cast by the bound plant (a physics plant from its laser's mounted pose),
        else from ``true_pose``; folded in at ``measured_pose``."""
        t0 = time.perf_counter()
        if self.loop is not None:
            scan = self.loop.plant.scan(self.world, self.laser, t_s, self.rng)
        else:
            scan = cast_scan(self.world, np.asarray(true_pose, dtype=float), self.laser, t_s, self.rng)
        cast_s = time.perf_counter() - t0
        self.simulation_time_s += cast_s
        self.navigator.observe_scan(scan, measured_pose, t_s, cast_time_s=cast_s)
        if self.world.moving and self.navigator.perceiver is not None and self.navigator.perceiver.tracker is not None:
            self._score_tracks(t_s)
        if self.inputs is not None:
            self.inputs.append(("scan", t_s, np.array(measured_pose, dtype=float), scan))
        return scan

    def _score_tracks(self, t_s: float) -> None:
        """Each confirmed mover track against the nearest true mover (within 1.5 m: else it is a
        false track, counted apart)."""
        truth = self.world.movers.state_at(t_s)
        for tr in self.navigator.perceiver.tracker.movers():
            d = np.hypot(truth[:, 0] - tr.x[0], truth[:, 1] - tr.x[1])
            j = int(np.argmin(d))
            if d[j] < 1.5:
                self.track_errors.append((float(d[j]), float(np.hypot(*(truth[j, 3:5] - tr.x[2:])))))
            else:
                self.track_errors.append((math.nan, math.nan))

    def compute_velocity_commands(self, pose, velocity, stamp_s: float):
        k = self._k
        self._k += 1
        self.simulation_time_s = 0.0
        # the scan at t = 0 was taken before planning (see navigate)
        if self.laser is not None and k > 0 and k % self.every == 0:
            self.look(stamp_s, self.loop.plant.state, pose)
        if self.inputs is not None:
            self.inputs.append(("tick", stamp_s, np.array(pose, dtype=float)))
        out = self.navigator.compute_velocity_commands(pose, velocity, stamp_s)
        # a re-plan runs beside the control loop: its time is not the command's latency
        self.simulation_time_s += self.navigator.beside_time_s
        return out


def navigate(grid: OccupancyGrid, start_pose, goal_xy, robot: RobotParams, cfg: NavConfig, seed: int = 0,
             optimal_path_m: float | None = None, prior: OccupancyGrid | None = None, extra_obstacles=None,
             observer=None, record_inputs: bool = False, movers=None) -> NavResult:
    """Plan and drive from ``start_pose`` ``(3,)`` to ``goal_xy`` ``(2,)`` on the plant of
    ``cfg.plant``; returns the run, the plan and the navigation metrics (``barn_score`` when
    ``optimal_path_m`` is given).

    ``grid`` is the true world, and ``extra_obstacles`` ``(k, 3)`` circles in it that no map
    shows. With ``cfg.sensing`` off the navigator knows ``grid`` (not the extras); with the
    laser it knows only ``prior`` (default: nothing) and what the laser shows; the laser is
    the robot's own unless ``cfg.sensing`` names another (:meth:`SensingConfig.laser_for`).
    ``movers`` (a :class:`~ddmpc.planning.Movers`): what moves in the true world; the laser
    sees them where they are at each scan, and a collision is checked at every substep
    against where they are then (the kinematic plant); the physics plant moves them as
    kinematic bodies before every physics step, and a contact with one is a collision.
    ``observer``: an object with ``start(context)`` (called before the run with the plan, the
    perceiver, the added obstacles, the footprint, the loop and the movers) and ``step(t_s, info)`` (after
    each step): a live view. ``record_inputs``: keep what the navigator was fed each tick
    (``NavResult.inputs``), to replay it elsewhere."""
    start_pose = np.asarray(start_pose, dtype=float)
    goal_xy = np.asarray(goal_xy, dtype=float)
    extra = np.zeros((0, 3)) if extra_obstacles is None else np.asarray(extra_obstacles, dtype=float).reshape(-1, 3)
    sensing = cfg.sensing.enabled
    physics = cfg.plant.model == "mujoco"
    moving = movers is not None and len(movers) > 0
    # the laser it senses with: its own unless another was chosen (raises on a mismatch not chosen)
    cfg = dataclasses.replace(cfg, sensing=cfg.sensing.for_robot(robot))
    t_plan = time.perf_counter()
    nav = Navigator(robot, cfg, prior=prior if sensing else grid)
    fp = nav.footprint
    world = LaserWorld.from_grid(grid, extra, movers if moving else None)
    collided = CollisionCheck(grid, fp, extra, movers if moving else None, physics)
    robot_side = SimulatedRobot(nav, world, cfg.sensing.laser if sensing else None, cfg.dt_s, seed, record_inputs)
    if sensing:
        robot_side.look(0.0, start_pose, start_pose)        # look before planning
    plan = nav.set_goal(goal_xy, pose=start_pose)
    plan_time = time.perf_counter() - t_plan

    fp.clearance(start_pose, grid)     # loads the compiled check now, not in the first tick
    limit = cfg.time_limit_s or _default_time_limit_s(grid, start_pose, goal_xy, robot, cfg, plan)
    loop = ClosedLoop(robot, nav.controller, nav.tracking, start_pose, limit, cfg.plant, collision=collided,
                      world=world if physics else None, laser_mount_m=_laser_mount_m(robot, cfg), policy=robot_side,
                      latency=cfg.latency, localisation=cfg.localisation)
    robot_side.bind(loop)
    collided.bind(loop)
    if observer is not None:
        observer.start({"plan": plan, "perceiver": nav.perceiver, "extra_obstacles": extra, "footprint": fp,
                        "loop": loop, "movers": movers if moving else None})
    run = loop.run(seed=seed, on_step=observer.step if observer is not None else None)
    metrics = nav_metrics(run, plan, grid, fp, cfg, optimal_path_m, extra, movers if moving else None)
    metrics["added_obstacles"] = int(len(extra))
    metrics["command_delay_ms"] = 1e3 * nav.command_delay_s()     # what the next tick would plan ahead by
    if moving:
        metrics["movers"] = _mover_metrics(nav, robot_side, movers)
        metrics["movers"]["contact"] = collided.mover_contact
    metrics.update(_stack_metrics(nav, cfg, prior is not None), plan_time_ms=plan_time * 1e3, **_sim_metrics(run, loop, nav))
    return NavResult(run, plan, metrics, nav.controller, list(nav.plans), nav.perceiver, extra, nav, robot_side.inputs,
                     movers if moving else None)


def _mover_metrics(nav: Navigator, robot_side: SimulatedRobot, movers) -> dict:
    """What moved, and how well the robot tracked it: the tracker's errors against the truth
    (median and p95 over confirmed mover tracks and scans), its false tracks, its cost."""
    m = {"count": len(movers), "mean_speed_mps": movers.mean_speed_mps()}
    tracker = nav.perceiver.tracker if nav.perceiver is not None else None
    m["tracking"] = tracker is not None
    if tracker is None:
        return m
    err = np.array(robot_side.track_errors, dtype=float).reshape(-1, 2)
    matched = err[np.isfinite(err[:, 0])]
    pct = lambda a, q: float(np.percentile(a, q)) if len(a) else None  # noqa: E731
    m.update(tracks_born=tracker.born, mover_track_samples=int(len(err)), false_track_samples=int(len(err) - len(matched)),
             position_error_m={"median": pct(matched[:, 0], 50), "p95": pct(matched[:, 0], 95)},
             velocity_error_mps={"median": pct(matched[:, 1], 50), "p95": pct(matched[:, 1], 95)},
             tracker_time_ms=summary_stats_ms(np.array(tracker.update_times_s)))
    return m


class CollisionCheck:
    """The simulator's judge of contact, a ``collision`` of :class:`~ddmpc.sim.ClosedLoop`: the
    footprint ``fp`` against the true world (``grid``, the ``extra`` circles, the ``movers``
    where they are at each substep's time), or in physics a contact of the body. :meth:`bind`
    it to the loop it judges (its clock, its plant) before the first tick."""

    def __init__(self, grid: OccupancyGrid, fp: Footprint, extra=None, movers=None, physics: bool = False) -> None:
        self.grid, self.fp, self.physics = grid, fp, physics
        self.extra = np.zeros((0, 3)) if extra is None else np.asarray(extra, dtype=float).reshape(-1, 3)
        self.movers = movers if movers is not None and len(movers) else None
        self.loop: ClosedLoop | None = None
        self.collided = False           #: any contact so far
        #: the first contact with a mover: its time, the mover, and whether the robot drove into it
        #: (its velocity towards the mover above :data:`AT_FAULT_SPEED_MPS`) or was walked into
        self.mover_contact: dict | None = None
        self._last = None

    def bind(self, loop: ClosedLoop) -> None:
        self.loop = loop
        self.collided = False
        self.mover_contact = None
        self._last = None           # the last substep of the step before (the robot's velocity)

    def __call__(self, states) -> bool:
        hit = self._hit(states)
        self.collided = self.collided or hit
        self._last = np.asarray(states[-1], dtype=float).copy()
        return hit

    def _hit(self, states) -> bool:
        if self.physics:      # in physics a collision is a contact of the body with an obstacle
            return self.loop.plant.pop_contacts() > 0
        fp = self.fp
        dt = self.loop.dt_s if self.loop is not None else 0.0
        t_end, n = self.loop.steps_done * dt if self.loop is not None else 0.0, len(states)
        for i, s in enumerate(states):       # substep by substep: the first thing touched is the contact
            if fp.clearance(s, self.grid) < 0.0 or fp.clearance_to_circles(s, self.extra) < 0.0:
                return True
            if self.movers is not None:      # where the movers are at this substep's time (they span one period)
                t = t_end - dt * (n - 1 - i) / n
                circles = self.movers.circles_at(t)
                if fp.clearance_to_circles(s, circles) < 0.0:
                    self._note_mover_contact(t, states, i, circles)
                    return True
        return False


    def _note_mover_contact(self, t_s: float, states, i: int, circles) -> None:
        """Who moved into whom at the first contact with a mover: the robot's velocity (over its
        last substep) towards the mover nearest its footprint."""
        if self.mover_contact is not None:
            return
        dt = self.loop.dt_s / len(states)
        prev = states[i - 1] if i > 0 else (self._last if self._last is not None else states[i])
        v = (np.asarray(states[i][:2]) - np.asarray(prev[:2])) / dt
        j = int(np.argmin([self.fp.clearance_to_circles(states[i], circles[k:k + 1]) for k in range(len(circles))]))
        to_mover = circles[j, :2] - np.asarray(states[i][:2])
        towards = float(np.dot(v, to_mover) / max(np.hypot(*to_mover), 1e-9))
        self.mover_contact = {"time_s": float(t_s), "obstacle": f"mover_{j}", "robot_towards_mps": towards,
                              "robot_at_fault": towards > AT_FAULT_SPEED_MPS}


#: a robot that closes on a mover faster than this (m/s) at the contact drove into it; slower, it
#: was walked into (a person who does not give way meets a robot that stands or backs off)
AT_FAULT_SPEED_MPS = 0.05


def _laser_mount_m(robot: RobotParams, cfg: NavConfig) -> tuple[float, float]:
    """Where the physics plant's laser site sits ``(x, y)`` (m): the sensing laser's mount, else
    the robot's own laser's, else the centre."""
    laser = cfg.sensing.laser or (LASER_PRESETS[robot.laser] if robot.laser in LASER_PRESETS else None)
    return laser.mount_m if laser is not None else (0.0, 0.0)


def _default_time_limit_s(grid, start_pose, goal_xy, robot: RobotParams, cfg: NavConfig, plan: NavPlan) -> float:
    """Three times the route at cruise speed, and 20 s. The run's clock is the evaluation's, not
    the robot's knowledge: with the laser it is sized by the route on the true map (a straight
    line through an unknown world would give too little time)."""
    if cfg.sensing.enabled:
        try:
            plan = plan_route(grid, start_pose[:2], goal_xy, robot, cfg)
        except PlanningError:
            pass
    return 3.0 * plan.path.length_m / (cfg.cruise_fraction * robot.max_wheel_speed_mps) + 20.0


def _sim_metrics(run: RunResult, loop: ClosedLoop, nav: Navigator) -> dict:
    """What the simulation itself cost and saw: its plant, its laser, the first physics contact,
    how far the robot's odometry drifted from the truth by the run's end."""
    drift_m, drift_rad = loop.plant.odometry_drift
    # where the stack believed the robot was at its last tick (the localiser's correction
    # applied), against where it truly was then
    believed = nav.pose if nav.pose is not None else run.states[-1]
    truth_then = run.states[-2] if run.steps else run.states[-1]
    loc = nav.localiser
    m = {"plant": nav.cfg.plant.model, "simulated_s": run.steps * run.dt_s,
         "localisation": nav.cfg.localisation, "odometry_drift_m": drift_m, "odometry_heading_drift_rad": drift_rad,
         "odometry_distance_m": loop.plant.odometry.distance_m,
         "pose_error_m": float(np.hypot(*(believed[:2] - truth_then[:2]))),
         "map_localisation": None if loc is None else {"matches": loc.matches, "refused": loc.refused},
         "plant_time_total_s": float(np.sum(run.plant_time_s)),
         "scan_time_total_s": float(np.sum(nav.perceiver.scan_times_s)) if nav.perceiver is not None else 0.0}
    if nav.cfg.plant.model == "mujoco":
        first = loop.plant.contacts[0] if loop.plant.contacts else None
        m["contact"] = None if first is None else {"time_s": first.time_s, "x_m": first.x_m, "y_m": first.y_m,
                                                   "obstacle": first.obstacle}
    return m


def _stack_metrics(nav: Navigator, cfg: NavConfig, prior_map: bool) -> dict:
    """What the stack did: weight changes, and with the laser its scans, re-plans and timings."""
    m = {"weight_changes": nav.adaptive.changes if nav.adaptive else 0, "sensing": {"mode": cfg.sensing.mode},
         "replans": 0}
    pc = nav.perceiver
    if pc is None or not cfg.sensing.enabled:
        return m
    laser = cfg.sensing.laser
    m["sensing"] = {"mode": cfg.sensing.mode, "laser": laser.name, "beams": laser.beams,
                    "range_max_m": laser.range_max_m, "rate_hz": laser.rate_hz, "prior_map": prior_map,
                    "replan": cfg.sensing.replan, "constraints": cfg.sensing.constraints}
    m["replans"] = pc.replans
    m["replan_failures"] = pc.replan_failures
    m["scans"] = pc.scan_count
    m["closest_scan_m"] = pc.closest_m if math.isfinite(pc.closest_m) else None
    m["scan_time_ms"] = summary_stats_ms(np.array(pc.scan_times_s))
    m["map_update_time_ms"] = summary_stats_ms(np.array(pc.map_times_s))
    m["map_fold_time_ms"] = summary_stats_ms(np.array(pc.fold_times_s))    # the same scans, the tracker's time out
    m["replan_time_ms"] = summary_stats_ms(np.array(list(pc.replan_times_s) or [0.0]))
    return m


def nav_metrics(run: RunResult, plan: NavPlan, grid: OccupancyGrid, fp: Footprint, cfg: NavConfig,
                optimal_path_m: float | None = None, extra_obstacles=None, movers=None) -> dict:
    """The navigation metrics of a run (keys carry units); clearance is to the true world,
    ``grid``, the ``extra_obstacles`` circles and the ``movers`` where they were then."""
    xy = run.states[:, :2]
    steps = run.steps
    duration = steps * run.dt_s
    # the judge looks at where the robot truly is: one that localises on odometry may believe
    # it arrived where it has not (within GOAL_JUDGE_MIN_M, or the run's own tolerance if wider)
    goal_error = float(np.hypot(*(xy[-1] - plan.vertices[-1])))
    judge_m = cfg.goal_judge_m or max(cfg.arrival_radius_m or cfg.goal_tolerance_m, GOAL_JUDGE_MIN_M)
    off_goal = bool(run.finished and not run.collided and goal_error > judge_m)
    success = bool(run.finished and not run.collided and not off_goal)
    timed_out = bool(not run.finished and not run.collided)
    driven = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
    extra = np.zeros((0, 3)) if extra_obstacles is None else extra_obstacles
    clear = np.array([min(fp.clearance(s, grid), fp.clearance_to_circles(s, extra)) for s in run.states])
    if movers is not None:          # state k is the pose at k dt
        clear = np.minimum(clear, [fp.clearance_to_circles(s, movers.circles_at(k * run.dt_s))
                                   for k, s in enumerate(run.states)])
    twist = wheels_to_twist(run.commands, run.robot.wheel_base_m)
    cte = cross_track_errors_m(xy[1:], plan.vertices)          # to the planned grid path
    ref_err = cross_track_errors_m(xy[1:], plan.path.xy_m)     # to the (possibly rounded) reference
    m = {
        "success": success, "collided": bool(run.collided), "timed_out": timed_out,
        "off_goal": off_goal, "goal_error_m": goal_error,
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
        # how long after its tick each command took effect (the cost of computing it, where it costs)
        "latency": cfg.latency.mode if cfg.latency.mode != "fixed" else f"fixed {cfg.latency.fixed_s:g} s",
        "latency_ms": summary_stats_ms(run.latency_s if run.latency_s is not None else np.zeros(0)),
        "control_frequency_hz": float(1.0 / np.mean(run.step_time_s)) if steps else 0.0,
        "solver_failures": int(sum(1 for s in run.status if s >= 2)),
        "steps": steps, "waypoints": int(len(plan.waypoints)), "rounded_corners": int(np.count_nonzero(plan.corner_radii_m)),
        "controller": run.controller, "hacks": list(cfg.hacks),
    }
    if optimal_path_m is not None:
        optimal = optimal_path_m / 2.0
        m["barn_score"] = float(success * optimal / np.clip(duration, 2 * optimal, 8 * optimal))
    return m
