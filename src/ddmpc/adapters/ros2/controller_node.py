"""``ddmpc-ros2-controller``: a ddmpc MPC as a ROS 2 node for TurtleBot3-class robots.

Subscribes ``odom`` (nav_msgs/Odometry), ``plan`` (nav_msgs/Path: path tracking),
``goal_pose`` (geometry_msgs/PoseStamped: point tracking, or planning with A* when there is a
map), ``scan`` (sensor_msgs/LaserScan, sensor-data QoS) and ``map`` (nav_msgs/OccupancyGrid,
transient-local QoS, as map_server latches it); publishes ``cmd_vel`` (geometry_msgs/Twist,
or TwistStamped with ``cmd_vel_stamped``), ``~/predicted_path`` and ``~/reference_path``
(nav_msgs/Path) and ``~/status`` (diagnostic_msgs/DiagnosticStatus). The controller (and its
solver) is built once at start-up; the control loop runs on a timer at ``1 / dt_s``.

Sensing (the same :class:`~ddmpc.navigation.Perceiver` as ``ddmpc navigate --sensing
lidar``): each scan is folded into the robot's log-odds map at the latest odometry pose; the
MPC's obstacle constraints are what that map knows near the robot (the map's obstacles and
the scan's returns); a planned route that newly seen obstacles block is re-planned on the
live map, at most every ``replan_interval_s``. The map is ``map_file`` (ASCII, PNG, npy or
map_server YAML) or the last ``map`` message (which replaces what was seen); with neither, a
``local_map_size_m`` square round the first pose (goals are then driven to directly, the scan
keeping the robot clear). ``~/status`` reports ``replans``, ``scans`` and
``closest_scan_m``.

Safety: stale odometry -> zero command and a throttled warning; goal reached -> zero
command; a goal that needs planning (``map_file``) but arrives before the first odometry is
kept and planned when the pose is known, never driven blind; solver failure -> the
controller's safe command; NaN or wrong-frame messages are ignored with a warning; shutdown
(SIGINT, SIGTERM) publishes a zero command, then exits 0. Weight parameters may be changed
at run time (``ros2 param set``) and take effect at the next tick, without a rebuild.
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from ddmpc.adapters.ros2.messages import (
    array_to_path,
    grid_from_msg,
    make_twist,
    path_to_array,
    pose_from_odometry,
    scan_from_msg,
    yaw_from_quaternion,
)
from ddmpc.adapters.ros2.params import declare, declare_robot
from ddmpc.adapters.ros2.runtime import run_node
from ddmpc.control.follower import PathFollower
from ddmpc.control.registry import CONTROLLERS, build_controller
from ddmpc.control.weights import MpcWeights

__all__ = ["ControllerNode", "main"]

_WEIGHT_SIZES = {"weights.q": 3, "weights.r": 2, "weights.r_delta": 2}


def _weight_problem(name: str, values) -> str:
    """Why ``values`` cannot be the weight parameter ``name``, or '' (start-up and run time)."""
    size = _WEIGHT_SIZES[name]
    try:
        ok = len(values) == size and all(math.isfinite(v) and v >= 0 for v in values)
    except TypeError:
        ok = False
    return "" if ok else f"{name}: must be {size} finite numbers >= 0, got {values!r}"


class ControllerNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("ddmpc_controller", **kwargs)
        p = lambda *a, **k: declare(self, *a, **k)  # noqa: E731
        self.robot = declare_robot(self)
        kind = p("controller", "nmpc-rti", f"controller: {', '.join(CONTROLLERS)}", read_only=True)
        horizon = p("horizon", 20, "prediction horizon N (steps)", lo=1, hi=200, read_only=True)
        self.dt_s = p("dt_s", 0.1, "control period (s)", lo=0.01, hi=1.0, read_only=True)
        q = p("weights.q", [10.0, 10.0, 1.0], "state-error weights [x, y, theta] (runtime)")
        r = p("weights.r", [0.1, 0.1], "weights on u - u_ref, wheel speeds (runtime)")
        rd = p("weights.r_delta", [0.05, 0.05], "weights on input changes (runtime)")
        speed = p("reference_speed_mps", 0.15, "path-tracking reference speed (m/s)", lo=0.01, hi=5.0)
        pos_tol = p("goal_position_tolerance_m", 0.02, "goal reached within this distance (m)", lo=0.001, hi=2.0)
        yaw_tol = p("goal_heading_tolerance_rad", 0.0524, "goal reached within this heading error (rad)",
                         lo=0.001, hi=math.pi)
        self.odom_timeout_s = p("odom_timeout_s", 0.5, "odometry older than this stops the robot (s)", lo=0.05, hi=10.0)
        self.frame_id = p("frame_id", "odom", "frame of odometry, plans and goals", read_only=True)
        self.stamped = p("cmd_vel_stamped", False, "publish TwistStamped instead of Twist", read_only=True)
        self.map_file = p("map_file", "", "optional ASCII/PNG/.npy map: goals are then planned with A*", read_only=True)
        self.map_cell_m = p("map_cell_size_m", 0.05, "cell size of map_file (m)", lo=0.001, hi=10.0, read_only=True)
        self.avoid = p("obstacle_avoidance", True, "obstacle constraints in the MPC from the map and the scan",
                       read_only=True)
        self.scan_frame = p("scan_frame_id", "base_scan", "frame of the scans (others are ignored)", read_only=True)
        from ddmpc.perception import LASER_PRESETS

        mount = p("scan_mount_m", list(LASER_PRESETS[self.robot.name].mount_m) if self.robot.name in LASER_PRESETS
                  else [0.0, 0.0], "position [x_m, y_m] of the scan frame in the robot's frame", read_only=True)
        self.replan_interval_s = p("replan_interval_s", 0.5, "shortest time between two re-plans (s)", lo=0.0,
                                   hi=60.0, read_only=True)
        self.local_map_m = p("local_map_size_m", 20.0, "side of the map round the first pose when no map is "
                             "given (m)", lo=1.0, hi=200.0, read_only=True)
        self.map_unknown_occupied = p("map_unknown_occupied", True, "unknown cells of a map are obstacles",
                                      read_only=True)
        if len(mount) != 2 or not all(math.isfinite(v) and abs(v) <= 10.0 for v in mount):
            raise ValueError(f"scan_mount_m: must be 2 finite numbers within 10 m, got {list(mount)!r}")
        self.scan_mount_m = (float(mount[0]), float(mount[1]))
        self.bag_path = p("bag_path", "", "if set, record odom, cmd_vel, plan and predictions to this MCAP file",
                          read_only=True)
        if kind not in CONTROLLERS:
            raise ValueError(f"controller: unknown {kind!r}, allowed: {', '.join(CONTROLLERS)}")
        for name, values in (("weights.q", q), ("weights.r", r), ("weights.r_delta", rd)):
            problem = _weight_problem(name, values)
            if problem:
                raise ValueError(problem)
        weights = MpcWeights(q=tuple(q), r=tuple(r), r_delta=tuple(rd))
        from ddmpc.navigation import NAV_CONTROLLERS, Footprint, NavConfig, controller_spec

        self.footprint = Footprint.for_robot(self.robot)
        self.nav_cfg = NavConfig(controller=kind if kind in NAV_CONTROLLERS else "nmpc-rti", horizon=horizon,
                                 dt_s=self.dt_s, hacks=(), weights=weights, footprint=self.footprint)
        if self.avoid and kind in NAV_CONTROLLERS:
            spec = controller_spec(self.nav_cfg, self.footprint)    # navigation's obstacle-aware spec
        else:
            spec = {"type": kind, "horizon": horizon,
                    "weights": {"q": list(weights.q), "r": list(weights.r), "r_delta": list(weights.r_delta)}}
        self.controller = build_controller(spec, self.robot, self.dt_s)
        self.weights = weights
        self.follower = PathFollower(self.controller, speed, pos_tol, yaw_tol)
        self.grid = None
        if self.map_file:
            from ddmpc.planning import load_map

            try:
                self.grid = load_map(self.map_file, cell_size_m=self.map_cell_m)
            except ValueError as exc:     # MapError: name the parameter, not the CLI option
                raise ValueError(f"map_file: {exc}") from None
        self.bag = None
        if self.bag_path:
            from ddmpc.adapters.bag import BagWriter

            self.bag = BagWriter(self.bag_path, self.frame_id)

        self.pub_cmd = self.create_publisher(TwistStamped if self.stamped else Twist, "cmd_vel", 10)
        self.pub_pred = self.create_publisher(Path, "~/predicted_path", 10)
        self.pub_ref = self.create_publisher(Path, "~/reference_path", 10)
        self.pub_status = self.create_publisher(DiagnosticStatus, "~/status", 10)
        self.create_subscription(Odometry, "odom", self._on_odom, 10)
        self.create_subscription(Path, "plan", self._on_plan, 10)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, 10)
        self.create_subscription(LaserScan, "scan", self._on_scan, qos_profile_sensor_data)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(OccupancyGridMsg, "map", self._on_map, latched)
        self.add_on_set_parameters_callback(self._on_parameters)
        self.state: np.ndarray | None = None
        self.pending_goal: np.ndarray | None = None
        self.last_odom_ns: int | None = None
        self.goal: np.ndarray | None = None          # the planned goal (for re-planning)
        self.perceiver = None
        self.selector = None
        self._refreshed_xy: np.ndarray | None = None
        if self.grid is not None:
            self._start_sensing(self.grid, self.grid)
        self.timer = self.create_timer(self.dt_s, self._tick)
        self.get_logger().info(f"ddmpc controller: {self.controller.name} on {self.robot.name}, N={horizon}, "
                               f"dt={self.dt_s} s, frame '{self.frame_id}'")

    # --- inputs ------------------------------------------------------------------------
    def _frame_ok(self, frame: str, what: str) -> bool:
        if frame and frame != self.frame_id:
            self.get_logger().warning(f"ignoring {what} in frame '{frame}' (expected '{self.frame_id}')",
                                      throttle_duration_sec=2.0)
            return False
        return True

    # --- sensing -------------------------------------------------------------------------
    def _start_sensing(self, geometry, prior) -> None:
        """A live map on ``geometry``'s cells seeded with ``prior`` (or empty), the perceiver
        that keeps it, and the selector that hands its obstacles to the controller."""
        from ddmpc.navigation import ObstacleSelector, Perceiver, SensingConfig
        from ddmpc.perception import LogOddsMap

        cfg = self.nav_cfg
        live = LogOddsMap.like(geometry, prior)
        reach = self.robot.max_wheel_speed_mps * cfg.horizon * cfg.dt_s + self.footprint.bounding_radius_m + 0.5
        if self.avoid and hasattr(self.controller, "set_obstacles"):
            limit = cfg.n_obstacles if cfg.controller == "nmpc-ms" else None
            self.selector = ObstacleSelector(np.zeros((0, 3)), self.footprint, cfg.safety_margin_m, reach, limit)
        self.perceiver = Perceiver(SensingConfig(mode="lidar", replan_interval_s=self.replan_interval_s), live,
                                   self._replan, self.selector, np.zeros((0, 3)),
                                   inflate_m=self.footprint.inscribed_radius_m + cfg.inflation_margin_m,
                                   reach_m=reach)
        self._refreshed_xy = None

    @property
    def _free_start_m(self) -> float:
        return self.footprint.bounding_radius_m + self.nav_cfg.inflation_margin_m

    def _planning_grid(self):
        return self.perceiver.live.planning_grid() if self.perceiver is not None else self.grid

    def _replan(self, pose):
        """A route from ``pose`` to the goal on the live map, or None (the perceiver counts it)."""
        from ddmpc.navigation import plan_route
        from ddmpc.planning import PlanningError

        if self.goal is None or self.grid is None:
            return None
        try:
            return plan_route(self._planning_grid(), pose[:2], self.goal[:2], self.robot, self.nav_cfg,
                              free_start_m=self._free_start_m)
        except PlanningError as exc:
            self.get_logger().warning(f"re-plan failed: {exc}", throttle_duration_sec=2.0)
            return None

    def _on_map(self, msg: OccupancyGridMsg) -> None:
        try:
            grid = grid_from_msg(msg, self.map_unknown_occupied)
        except ValueError as exc:
            self.get_logger().warning(f"ignoring {exc}", throttle_duration_sec=2.0)
            return
        if not self._frame_ok(msg.header.frame_id, "map"):
            return
        self.grid = grid
        self._start_sensing(grid, grid)        # a new map replaces what was seen
        self.get_logger().info(f"map: {grid.shape[0]}x{grid.shape[1]} cells of {grid.cell_size_m:g} m")

    def _on_scan(self, msg: LaserScan) -> None:
        if self.state is None:
            return                           # a scan is placed at the robot's pose: none yet
        if msg.header.frame_id and msg.header.frame_id != self.scan_frame:
            self.get_logger().warning(f"ignoring scan in frame '{msg.header.frame_id}' (expected "
                                      f"'{self.scan_frame}')", throttle_duration_sec=2.0)
            return
        try:
            scan = scan_from_msg(msg, self.scan_mount_m)
        except ValueError as exc:
            self.get_logger().warning(f"ignoring {exc}", throttle_duration_sec=2.0)
            return
        if self.perceiver is None:
            # no map: a square round the first pose (the robot stays clear of what it sees)
            from ddmpc.planning import OccupancyGrid

            cell = self.nav_cfg.sensing.map_resolution_m
            n = int(math.ceil(self.local_map_m / cell))
            self._start_sensing(OccupancyGrid(np.zeros((n, n), dtype=bool), cell,
                                              self.state[:2] - 0.5 * n * cell), None)
        self.perceiver.observe(scan, self.state)
        self._refreshed_xy = self.state[:2].copy()

    def _on_odom(self, msg: Odometry) -> None:
        state = pose_from_odometry(msg)
        if not np.all(np.isfinite(state)):
            self.get_logger().warning("ignoring odometry with NaN/inf", throttle_duration_sec=2.0)
            return
        if not self._frame_ok(msg.header.frame_id, "odometry"):
            return
        self.state = state
        self.last_odom_ns = self.get_clock().now().nanoseconds
        if self.pending_goal is not None:
            self._accept_goal(self.pending_goal)

    def _on_plan(self, msg: Path) -> None:
        if not self._frame_ok(msg.header.frame_id, "plan"):
            return
        try:
            self.follower.set_plan(path_to_array(msg))
        except ValueError as exc:
            self.get_logger().warning(f"ignoring {exc}")
            return
        self.pending_goal = None
        self.goal = None                     # a plan from outside is not re-planned here
        self._record_plan()
        self.get_logger().info(f"new plan: {len(msg.poses)} poses, {self.follower.mode.path.length_m:.2f} m")

    def _on_goal(self, msg: PoseStamped) -> None:
        if not self._frame_ok(msg.header.frame_id, "goal"):
            return
        p = msg.pose
        goal = np.array([p.position.x, p.position.y, yaw_from_quaternion(p.orientation)])
        if not np.all(np.isfinite(goal)):
            self.get_logger().warning("ignoring goal with NaN/inf")
            return
        if self.grid is not None and self.state is None:
            # The plan starts at the robot: without a pose it cannot be made, and driving
            # straight at the goal could cross a wall. Keep the goal until odometry arrives.
            self.pending_goal = goal
            self.follower.cancel()
            self.get_logger().warning("goal kept until the first odometry: it is planned from the robot's pose")
            return
        self._accept_goal(goal)

    def _accept_goal(self, goal: np.ndarray) -> None:
        self.pending_goal = None
        self.goal = None
        if self.grid is not None:
            from ddmpc.navigation import plan_route
            from ddmpc.planning import PlanningError

            try:
                # the robot may stand within the inflation of what it sees (a wall beside it): it may leave
                plan = plan_route(self._planning_grid(), self.state[:2], goal[:2], self.robot, self.nav_cfg,
                                  free_start_m=self._free_start_m)
            except PlanningError as exc:
                self.get_logger().error(f"goal rejected: {exc}")
                return
            self.goal = goal
            self.follower.set_plan(plan.path, plan.speed_mps)
            self._record_plan()
        else:
            self.follower.set_goal(goal)
        self.get_logger().info(f"new goal: ({goal[0]:.2f}, {goal[1]:.2f}, {goal[2]:.2f})")

    def _record_plan(self) -> None:
        """The plan being followed, to the bag's ``/plan``."""
        if self.bag is not None and self.follower.mode is not None and self.follower.mode.path is not None:
            path = self.follower.mode.path
            self.bag.path(self.get_clock().now().nanoseconds * 1e-9,
                          np.column_stack([path.xy_m, path.theta_rad]), "/plan")

    def _on_parameters(self, params) -> SetParametersResult:
        new = {"weights.q": list(self.weights.q), "weights.r": list(self.weights.r),
               "weights.r_delta": list(self.weights.r_delta)}
        for param in params:
            if param.name in _WEIGHT_SIZES:
                values = list(param.value) if param.value is not None else []
                problem = _weight_problem(param.name, values)
                if problem:
                    return SetParametersResult(successful=False, reason=problem)
                new[param.name] = values
            elif param.name == "reference_speed_mps":
                self.follower.speed_mps = float(param.value)        # for the next plan
            elif param.name == "goal_position_tolerance_m":
                self.follower.position_tolerance_m = float(param.value)
            elif param.name == "goal_heading_tolerance_rad":
                self.follower.heading_tolerance_rad = float(param.value)
            elif param.name == "odom_timeout_s":
                self.odom_timeout_s = float(param.value)
        weights = MpcWeights(q=tuple(new["weights.q"]), r=tuple(new["weights.r"]), r_delta=tuple(new["weights.r_delta"]))
        if weights != self.weights:
            self.controller.set_weights(weights)     # a runtime parameter: no rebuild
            self.weights = weights
            self.get_logger().info(f"weights now q={weights.q} r={weights.r} r_delta={weights.r_delta}")
        return SetParametersResult(successful=True)

    # --- control loop ------------------------------------------------------------------
    def _publish(self, v: float, omega: float) -> None:
        stamp = self.get_clock().now().to_msg()
        self.pub_cmd.publish(make_twist(v, omega, self.stamped, "base_footprint", stamp))
        if self.bag is not None:
            self.bag.twist(self.get_clock().now().nanoseconds * 1e-9, v, omega)

    def _status(self, level: bytes, message: str, **values) -> None:
        msg = DiagnosticStatus(level=level, name="ddmpc_controller", message=message)
        sw = getattr(self.controller, "stage_weights", None)
        if sw is not None:   # what the controller itself will use at its next step
            values.update({"weights.q": sw.q[0].tolist(), "weights.r": sw.r[0].tolist(),
                           "weights.r_delta": sw.r_delta[0].tolist()})
        if hasattr(self.controller, "build_count"):
            values["solver_builds"] = self.controller.build_count
        if self.perceiver is not None:
            pc = self.perceiver
            values.update(replans=pc.replans, replan_failures=pc.replan_failures, scans=len(pc.scan_times_s),
                          closest_scan_m=f"{pc.closest_m:.3f}" if math.isfinite(pc.closest_m) else "inf",
                          map_obstacles=len(self.selector.circles) if self.selector is not None else 0)
        msg.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        self.pub_status.publish(msg)

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.last_odom_ns is None or (now - self.last_odom_ns) * 1e-9 > self.odom_timeout_s:
            self._publish(0.0, 0.0)
            if self.follower.mode is not None or self.last_odom_ns is not None:
                self.get_logger().warning("odometry is stale: stopping", throttle_duration_sec=2.0)
            self._status(DiagnosticStatus.WARN, "stale odometry")
            return
        state = self.state
        if self.perceiver is not None:
            self._sense_tick(now * 1e-9, state)
        was_reached = self.follower.goal_reached
        v, omega, record, window = self.follower.compute_velocity_commands(state)
        self._publish(v, omega)
        if record is None:
            if self.follower.goal_reached and not was_reached:
                self.get_logger().info("goal reached")
            self._status(DiagnosticStatus.OK, "goal reached" if self.follower.goal_reached else "idle")
            return
        stamp = self.get_clock().now().to_msg()
        if record.predicted is not None:
            self.pub_pred.publish(array_to_path(record.predicted, self.frame_id, stamp))
        self.pub_ref.publish(array_to_path(window.states, self.frame_id, stamp))
        if self.bag is not None:
            t = now * 1e-9
            self.bag.odometry(t, state, v, omega)
            self.bag.tf(t, state)
            if record.predicted is not None:
                self.bag.path(t, record.predicted, "/ddmpc/predicted_path")
        level = DiagnosticStatus.OK if not record.status.is_fallback else DiagnosticStatus.WARN
        self._status(level, record.status.name, solve_time_ms=f"{record.solve_time_s * 1e3:.3f}",
                     fallback_reason=record.message)

    def _sense_tick(self, t_s: float, state: np.ndarray) -> None:
        """Before the controller: re-plan a blocked route, and keep the obstacles near the
        robot (after each scan, or every 0.25 m driven when no scans come: a map alone)."""
        if self.follower.mode is not None and self.goal is not None and not self.follower.goal_reached:
            plan = self.perceiver.step(t_s, state, self.follower.mode)
            if plan is not None:
                self.follower.set_plan(plan.path, plan.speed_mps, restart=False)
                self._record_plan()
                self.get_logger().info(f"re-planned round a newly seen obstacle: {plan.path.length_m:.2f} m")
        if self.selector is None:
            return
        if self._refreshed_xy is None or np.hypot(*(state[:2] - self._refreshed_xy)) > 0.25:
            self.perceiver.refresh_obstacles(state[:2])
            self._refreshed_xy = state[:2].copy()
        self.selector(t_s, state, None, self.controller)

    def stop(self) -> None:
        """Publish a zero command and close the bag (called on shutdown, SIGINT and SIGTERM
        included). The zero goes out a few times over 0.2 s so that it reaches subscribers
        on other processes before the context closes."""
        import time

        try:
            for _ in range(4):
                self._publish(0.0, 0.0)
                time.sleep(0.05)
        finally:
            if self.bag is not None:
                self.bag.close()


def main(argv=None) -> int:
    return run_node(ControllerNode, "ddmpc-ros2-controller", argv)


if __name__ == "__main__":
    raise SystemExit(main())
