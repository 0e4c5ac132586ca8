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

What moves (``tracking``, on with ``task: dynabarn``): the scans are also tracked
(:class:`~ddmpc.perception.MoverTracker`, each scan at its stamp); movers stay out of the map
and the MPC avoids each where it will be. The tracks go out on ``~/tracks``
(visualization_msgs/MarkerArray, with each scan, stamped with the node's clock, in
``frame_id``: a cylinder per track in namespace ``tracks/moving``, ``tracks/static`` or
``tracks/unconfirmed``, where it is predicted to be at the stamp, and an arrow for a mover's
velocity); ``~/status`` counts ``tracks`` and ``movers``.

Safety: stale odometry -> zero command and a throttled warning; goal reached -> zero
command; a goal that needs planning (``map_file``) but arrives before the first odometry is
kept and planned when the pose is known, never driven blind; solver failure -> the
controller's safe command; shutdown (SIGINT, SIGTERM) publishes a zero command, then exits 0.
Weight parameters may be changed at run time (``ros2 param set``) and take effect at the next
tick, without a rebuild.

Hostile input: every message is checked before it is used (:mod:`ddmpc.adapters.ros2.messages`
names the field); what cannot be what it says is refused with a throttled warning and counted
on ``~/status`` (``refused_<topic>``), never turned into a pose, an obstacle or free space.
Stamps more than ``stamp_tolerance_s`` away from the node's clock are refused (a zero stamp
is taken as "now": unstamped); odometry must not go back in time or jump farther than the
robot can drive (a jump that persists for ``odom_timeout_s`` is taken as an odometry reset:
the goal is dropped). The work a message can cause is bounded, so no topic starves the
control tick: a scan folds at most ``MAX_FOLDED_BEAMS`` beams, each walked only through the
map; a plan is read from its serialized bytes (its pose count first, at most
``MAX_PLAN_POSES``); the scan queue keeps the latest only. An exception in any callback is
logged, the robot stopped and the goal dropped; it never ends the node.

Nav2 (with the interfaces of ``ddmpc-ros2-interfaces``): the pose may come from TF
(``pose_source: tf``: ``frame_id`` <- ``robot_base_frame`` through ``/tf`` and ``/tf_static``,
e.g. ``map`` -> ``odom`` from AMCL and ``odom`` -> ``base_link`` from the driver), so that plans
and goals in ``map`` are followed while odometry drifts; a stale or missing transform stops the
robot as stale odometry does. ``follow_path`` (nav2_msgs/action/FollowPath) is served beside the
topics (:mod:`ddmpc.adapters.ros2.follow_path`), and ``speed_limit`` (nav2_msgs/msg/SpeedLimit)
caps the speed. :class:`LifecycleControllerNode` (``ddmpc-ros2-controller-server``) is the same
controller as a lifecycle node, for Nav2's lifecycle manager.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import traceback

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import LaserScan

from ddmpc.adapters.ros2.messages import (
    MAX_FOLDED_BEAMS,
    MAX_PLAN_POSES,
    array_to_path,
    grid_from_msg,
    make_twist,
    path_from_cdr,
    pose_from_odometry,
    scan_from_msg,
    yaw_from_quaternion,
)
from ddmpc.adapters.ros2.params import declare, declare_robot
from ddmpc.adapters.ros2.runtime import run_node
from ddmpc.control.weights import MAX_WEIGHT, MpcWeights

__all__ = ["ControllerNode", "LifecycleControllerNode", "main", "main_lifecycle", "MAX_PLAN_POSES"]

POSE_SOURCES = ("odom", "tf")
#: the topics whose refused messages ``~/status`` counts
INPUTS = ("odom", "scan", "map", "plan", "goal_pose", "speed_limit")
#: the local costmap published for Nav2's behaviour server: a window this wide, this often
COSTMAP_SIZE_M = 6.0
COSTMAP_RATE_HZ = 2.0
#: the bond with Nav2's lifecycle manager: a heartbeat this often (Nav2's nodes: 0.1 s), and the
#: timeout it announces (Nav2's default bond_timeout)
BOND_PERIOD_S = 0.1
BOND_TIMEOUT_S = 4.0
#: the sensors' queue: the latest scan only (an older one would be folded at a pose it was not taken at)
_LATEST_SCAN = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)

_WEIGHT_SIZES = {"weights.q": 3, "weights.r": 2, "weights.r_delta": 2}
#: run-time parameters that apply from the next goal or plan on, and their NavConfig fields
_FOR_THE_NEXT_GOAL = {"reference_speed_mps": "plan_speed_mps", "goal_position_tolerance_m": "goal_tolerance_m",
                      "goal_heading_tolerance_rad": "goal_heading_tolerance_rad"}


def _weight_problem(name: str, values) -> str:
    """Why ``values`` cannot be the weight parameter ``name``, or '' (start-up and run time)."""
    size = _WEIGHT_SIZES[name]
    try:
        ok = len(values) == size and all(math.isfinite(v) and 0 <= v <= MAX_WEIGHT for v in values)
    except TypeError:
        ok = False
    return "" if ok else f"{name}: must be {size} numbers in [0, {MAX_WEIGHT:g}], got {values!r}"


def _guarded(what: str):
    """A callback that no exception ends: it is logged, the robot stopped, the goal dropped
    (:meth:`ControllerCore._callback_failed`). rclpy would let it out of ``spin``, ending the
    node: on a robot, the controller gone after one click in RViz."""
    def wrap(fn):
        @functools.wraps(fn)
        def run(self, *args):
            try:
                return fn(self, *args)
            except Exception as exc:  # noqa: BLE001 - reported and survived, by design
                self._callback_failed(what, exc)
                return None
        return run
    return wrap


class ControllerCore:
    """What the plain and the lifecycle controller nodes share (a mixin on a ``Node``):
    :meth:`_declare` reads and checks the parameters, :meth:`_build` makes the controller, its
    solver and the node's interfaces, :meth:`_start_loop` / :meth:`_halt_loop` run and stop
    the control timer, :meth:`_release` frees what :meth:`_build` made."""

    timer = None
    #: goals also come on the ``plan`` and ``goal_pose`` topics (the plain node); Nav2's
    #: controller server takes them only through ``follow_path``
    TOPIC_GOALS = True
    #: command only while something is followed, one zero when it ends, then nothing (Nav2's
    #: controller server): the behaviour server drives the same cmd_vel for Spin and BackUp
    SILENT_WHEN_IDLE = False

    def _declare(self) -> None:
        """Read and check the parameters; the navigation config starts from the ``task``
        preset (:mod:`ddmpc.navigation.tasks`), so the defaults are the benchmarks'. Nav2's
        names for the same things (:mod:`~ddmpc.adapters.ros2.nav2_params`) give the defaults
        where ddmpc's own name is not set."""
        from ddmpc.adapters.ros2.nav2_params import from_nav2
        from ddmpc.navigation import HACKS, HORIZON_BOUNDS, NAV_CONTROLLERS, SENSING_MODES, parse_hacks
        from ddmpc.navigation.config import MAX_COMMAND_DELAY_S
        from ddmpc.navigation.tasks import TASKS, task_config
        from ddmpc.perception import LASER_PRESETS, LaserConfig

        self.nav2 = from_nav2({k: v.value for k, v in getattr(self, "_parameter_overrides", {}).items()})
        nav2 = self.nav2.params
        p = lambda name, default, *a, **k: declare(self, name, nav2.get(name, default), *a, **k)  # noqa: E731
        self.robot = declare_robot(self)
        task = p("task", "default", f"navigation set-up: {', '.join(TASKS)} (barn: the BARN benchmark's; dynabarn: "
                 "DynaBARN's, BARN's with the movers tracked and a longer horizon)", read_only=True)
        if task not in TASKS:
            raise ValueError(f"task: must be one of {', '.join(TASKS)}, got {task!r}")
        base = task_config(task, self.robot)
        kind = p("controller", base.controller, f"controller: {', '.join(NAV_CONTROLLERS)}", read_only=True)
        horizon = p("horizon", base.horizon, "prediction horizon N (steps)", lo=HORIZON_BOUNDS[0],
                    hi=HORIZON_BOUNDS[1], read_only=True)
        self.dt_s = p("dt_s", base.dt_s, "control period (s)", lo=0.01, hi=1.0, read_only=True)
        q = p("weights.q", [float(v) for v in base.weights.q], "state-error weights [x, y, theta] (runtime)")
        r = p("weights.r", [float(v) for v in base.weights.r], "weights on u - u_ref, wheel speeds (runtime)")
        rd = p("weights.r_delta", [float(v) for v in base.weights.r_delta], "weights on input changes (runtime)")
        hacks = p("hacks", ",".join(base.hacks) or "none", f"reference hacks: all, none or a list of {', '.join(HACKS)}",
                  read_only=True)
        sensing = p("sensing", "lidar", f"{', '.join(SENSING_MODES)}: lidar folds scans into the robot's map, none "
                    "takes the map as the truth", read_only=True)
        tracking = p("tracking", base.sensing.tracking, "track what moves from the scans (needs sensing lidar): "
                     "movers stay out of the map, the MPC avoids them where they will be; tracks on ~/tracks",
                     read_only=True)
        map_localisation = p("map_localisation", base.map_localisation, "with a map and sensing lidar, match each "
                             "scan to the map and correct the pose fed (in frame_id) onto it; off where a localiser "
                             "(AMCL) already publishes map -> odom", read_only=True)
        speed = p("reference_speed_mps", base.plan_speed_mps or 0.0, "speed along a plan from outside (m/s); 0: "
                  "half the robot's top speed", lo=0.0, hi=5.0)
        pos_tol = p("goal_position_tolerance_m", base.goal_tolerance_m, "goal reached within this distance (m)",
                    lo=0.001, hi=2.0)
        yaw_tol = p("goal_heading_tolerance_rad", base.goal_heading_tolerance_rad,
                    "goal reached within this heading error (rad)", lo=0.001, hi=math.pi)
        safety = p("safety_margin_m", base.safety_margin_m, "the MPC keeps the footprint this far from obstacles (m)",
                   lo=0.0, hi=5.0, read_only=True)
        inflation = p("inflation_margin_m", base.inflation_margin_m, "the planner's margin beyond the footprint (m)",
                      lo=0.0, hi=5.0, read_only=True)
        delay = p("command_delay_s", -1.0, "plan from where the robot will be this long after the pose (s): the "
                  "tick's computation plus the drive's own delay; negative: the median of the recent ticks' "
                  "computation", lo=-1.0, hi=MAX_COMMAND_DELAY_S, read_only=True)
        turn = p("max_turn_rate_radps", 0.0, "the controller's turn-rate bound, below the robot's own (rad/s; 0: "
                 "the robot's). A skid-steer scrubs and slips more the faster it turns, and its odometry counts "
                 "the wheels: the physics plant holds the Jackal to 2", lo=0.0, hi=100.0, read_only=True)
        if 0.0 < turn < 0.01:
            raise ValueError(f"max_turn_rate_radps: must be 0 (the robot's) or in [0.01, 100] rad/s, got {turn!r}")
        back = p("max_reverse_speed_mps", 0.0, "the controller's bound on driving backwards, below the robot's own "
                 "(m/s; 0: the robot's), where its laser does not see behind it", lo=0.0, hi=50.0, read_only=True)
        if 0.0 < back < 0.01:
            raise ValueError(f"max_reverse_speed_mps: must be 0 (the robot's) or in [0.01, 50] m/s, got {back!r}")
        lookahead = p("mover_lookahead_s", base.mover_lookahead_s, "with tracking: the reference speed is capped "
                      "so that the route stays clear of the tracked movers' predicted paths this far ahead (s); 0: "
                      "no cap", lo=0.0, hi=10.0, read_only=True)
        self.odom_timeout_s = p("odom_timeout_s", 0.5, "odometry older than this stops the robot (s)", lo=0.05, hi=10.0)
        self.stamp_tolerance_s = p("stamp_tolerance_s", 1.0, "messages stamped farther than this from the node's "
                                   "clock are refused (s; a zero stamp is taken as now)", lo=0.01, hi=3600.0,
                                   read_only=True)
        self.frame_id = p("frame_id", "odom", "frame of odometry, plans and goals", read_only=True)
        self.stamped = p("cmd_vel_stamped", False, "publish TwistStamped instead of Twist", read_only=True)
        self.map_file = p("map_file", "", "optional ASCII/PNG/.npy map: goals are then planned with A*", read_only=True)
        self.map_cell_m = p("map_cell_size_m", 0.05, "cell size of map_file (m)", lo=0.001, hi=10.0, read_only=True)
        avoid = p("obstacle_avoidance", base.obstacle_avoidance, "obstacle constraints in the MPC from the map and "
                  "the scan", read_only=True)
        self.scan_frame = p("scan_frame_id", "base_scan", "frame of the scans (others are ignored)", read_only=True)
        own_laser = LASER_PRESETS.get(self.robot.laser) if self.robot.laser else None     # the robot's own
        mount = p("scan_mount_m", list(own_laser.mount_m) if own_laser is not None else [0.0, 0.0],
                  "position [x_m, y_m] of the scan frame in the robot's frame", read_only=True)
        replan_interval = p("replan_interval_s", base.sensing.replan_interval_s, "shortest time between two re-plans "
                            "(s)", lo=0.0, hi=60.0, read_only=True)
        map_margin = p("map_margin_m", base.sensing.map_margin_m, "without a map: the robot's map covers the poses "
                       "and goals this much wider (m)", lo=0.5, hi=100.0, read_only=True)
        self.map_unknown_occupied = p("map_unknown_occupied", True, "unknown cells of a map are obstacles",
                                      read_only=True)
        if len(mount) != 2 or not all(math.isfinite(v) and abs(v) <= 10.0 for v in mount):
            raise ValueError(f"scan_mount_m: must be 2 finite numbers within 10 m, got {list(mount)!r}")
        self.scan_mount_m = (float(mount[0]), float(mount[1]))
        self.bag_path = p("bag_path", "", "if set, record odom, cmd_vel, plan and predictions to this MCAP file",
                          read_only=True)
        self.pose_source = p("pose_source", "odom", "where the pose comes from: odom (the odometry message) or "
                             "tf (frame_id <- robot_base_frame)", read_only=True)
        self.base_frame = p("robot_base_frame", "base_footprint", "the robot's frame in TF", read_only=True)
        self.tf_timeout_s = p("transform_timeout_s", 0.5, "a transform not updated for this long is stale (s)",
                              lo=0.01, hi=10.0, read_only=True)
        self.controller_id = p("controller_id", "FollowPath", "the controller name FollowPath goals may ask for",
                               read_only=True)
        self.progress_radius_m = p("required_movement_radius_m", 0.5, "FollowPath: the robot must move this far ...",
                                   lo=0.0, hi=100.0, read_only=True)
        self.progress_time_s = p("movement_time_allowance_s", 10.0, "... within this time, or the goal is aborted "
                                 "(s)", lo=0.1, hi=3600.0, read_only=True)
        self.pose_wait_s = p("initial_pose_timeout_s", 10.0, "FollowPath: after activation, a goal waits this long "
                             "for the first pose (odometry or transform) before a missing pose counts against it (s; "
                             "Nav2's costmap waits for its first transform, initial_transform_timeout)", lo=0.0,
                             hi=600.0, read_only=True)
        self.failure_tolerance_s = p("failure_tolerance_s", 0.5, "FollowPath: a stale pose or a failing solver "
                                     "for this long aborts the goal (s)", lo=0.0, hi=60.0, read_only=True)
        self.scan_period_s = p("scan_expected_period_s", 0.0, "FollowPath: scans expected this often, or the map is "
                               "not current (s; Nav2's expected_update_rate; 0: never)", lo=0.0, hi=60.0,
                               read_only=True)
        self.map_timeout_s = p("costmap_update_timeout_s", 0.3, "FollowPath: a map not current for this long "
                               "aborts the goal, CONTROLLER_TIMED_OUT (s)", lo=0.0, hi=60.0, read_only=True)
        self.odom_topic = p("odom_topic", "odom", "the odometry topic (Nav2's name)", read_only=True)
        self.speed_limit_topic = p("speed_limit_topic", "speed_limit", "the speed limit topic (Nav2's name)",
                                   read_only=True)
        self.publish_zero_velocity = p("publish_zero_velocity", True, "a zero command when a goal ends (Nav2's "
                                       "name)", read_only=True)
        for name, topic in (("odom_topic", self.odom_topic), ("speed_limit_topic", self.speed_limit_topic)):
            if not topic.strip("/") or " " in topic:
                raise ValueError(f"{name}: must be a topic name, got {topic!r}")
        declared = set(self._parameters)
        for key in self.nav2.unknown:
            if key not in declared:
                self.nav2.notes.append(f"{key}: not a parameter ddmpc (or Nav2's controller server) has (ignored)")
        for note in self.nav2.notes:
            self.get_logger().warning(f"parameter {note}")
        if self.pose_source not in POSE_SOURCES:
            raise ValueError(f"pose_source: must be one of {', '.join(POSE_SOURCES)}, got {self.pose_source!r}")
        for name, frame in (("frame_id", self.frame_id), ("robot_base_frame", self.base_frame)):
            if not frame.strip("/"):
                raise ValueError(f"{name}: must be a frame name, got {frame!r}")
        if kind not in NAV_CONTROLLERS:
            raise ValueError(f"controller: unknown {kind!r}, allowed: {', '.join(NAV_CONTROLLERS)}")
        if sensing not in SENSING_MODES:
            raise ValueError(f"sensing: must be one of {', '.join(SENSING_MODES)}, got {sensing!r}")
        if tracking and sensing != "lidar":
            raise ValueError(f"tracking: needs sensing lidar (the tracker sees the scans), got sensing {sensing!r}")
        for name, values in (("weights.q", q), ("weights.r", r), ("weights.r_delta", rd)):
            problem = _weight_problem(name, values)
            if problem:
                raise ValueError(problem)
        self.weights = MpcWeights(q=tuple(q), r=tuple(r), r_delta=tuple(rd))
        # the node's parameters over the task's config: one NavConfig, as `ddmpc navigate` builds it
        self.nav_cfg = dataclasses.replace(
            base, controller=kind, horizon=horizon, dt_s=self.dt_s, weights=self.weights,
            hacks=parse_hacks(hacks, "hacks"), plan_speed_mps=speed or None, goal_tolerance_m=pos_tol,
            goal_heading_tolerance_rad=yaw_tol, safety_margin_m=safety, inflation_margin_m=inflation,
            obstacle_avoidance=avoid, map_localisation=bool(map_localisation),
            command_delay_s=None if delay < 0 else delay, mover_lookahead_s=lookahead,
            model_max_turn_rate_radps=turn or base.model_max_turn_rate_radps,
            max_reverse_speed_mps=back or base.max_reverse_speed_mps,
            sensing=dataclasses.replace(base.sensing, mode=sensing, replan_interval_s=replan_interval,
                                        map_margin_m=map_margin, tracking=bool(tracking),
                                        laser=own_laser or base.sensing.laser or LaserConfig()))

    def _build(self) -> None:
        """The controller (its solver built once, here), the map, the bag, and the node's
        publishers, subscriptions, action server and TF listener."""
        from ddmpc.navigation import Navigator

        grid = None
        if self.map_file:
            from ddmpc.planning import load_map

            try:
                grid = load_map(self.map_file, cell_size_m=self.map_cell_m)
            except ValueError as exc:     # MapError: name the parameter, not the CLI option
                raise ValueError(f"map_file: {exc}") from None
        self.navigator = Navigator(self.robot, self.nav_cfg, prior=grid)
        self.controller = self.navigator.controller
        self.bag = None
        if self.bag_path:
            from ddmpc.adapters.bag import BagWriter

            self.bag = BagWriter(self.bag_path, self.frame_id)

        self.pub_cmd = self.create_publisher(TwistStamped if self.stamped else Twist, "cmd_vel", 10)
        self.pub_pred = self.create_publisher(Path, "~/predicted_path", 10)
        self.pub_ref = self.create_publisher(Path, "~/reference_path", 10)
        self.pub_status = self.create_publisher(DiagnosticStatus, "~/status", 10)
        self.pub_tracks = self._tracks_publisher()
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.refused = dict.fromkeys(INPUTS, 0)
        self.callback_errors = 0
        self.scans_thinned = 0
        self._warned_s: dict[str, float] = {}
        self._last_odom_stamp_ns = 0
        self._last_scan_s = -math.inf
        self._jump_since_ns: int | None = None
        # the plan arrives as bytes: rclpy's own deserialisation costs 50 us a pose in this thread
        self._subs = [self.create_subscription(Odometry, self.odom_topic, self._on_odom, 10),
                      self.create_subscription(LaserScan, "scan", self._on_scan, _LATEST_SCAN),
                      self.create_subscription(OccupancyGridMsg, "map", self._on_map, latched)]
        if self.TOPIC_GOALS:
            self._subs += [self.create_subscription(Path, "plan", self._on_plan_bytes, 10, raw=True),
                           self.create_subscription(PoseStamped, "goal_pose", self._on_goal, 10)]
        self._zero_sent = True          # idle from the start: nothing to stop yet
        self.pub_local_plan = self.create_publisher(Path, "local_plan", 10)
        self._costmap_pubs = None
        self._costmap_due_ns = 0
        self.add_on_set_parameters_callback(self._on_parameters)
        self.tf = None
        if self.pose_source == "tf":
            self._listen_to_tf()
        self.follow_path = None
        self.speed_limit_mps: float | None = None
        self._nav2_interfaces()
        self.state: np.ndarray | None = None
        self.odom_v_mps = 0.0
        self.last_odom_ns: int | None = None
        self.get_logger().info(f"ddmpc controller: {self.controller.name} on {self.robot.name}, "
                               f"N={self.nav_cfg.horizon}, dt={self.dt_s} s, hacks {'+'.join(self.nav_cfg.hacks) or 'none'}, "
                               f"sensing {self.nav_cfg.sensing.mode}, frame '{self.frame_id}', pose from {self.pose_source}")

    def _tracks_publisher(self):
        """``~/tracks`` where the navigator tracks what moves (needs visualization_msgs), else None
        (the navigator makes its tracker with its map, at the first pose)."""
        sensing = self.nav_cfg.sensing
        if not (sensing.enabled and sensing.tracking):
            return None
        try:
            from visualization_msgs.msg import MarkerArray
        except ImportError:
            self.get_logger().info("visualization_msgs not found: no ~/tracks (pip install 'ddmpc[ros2]')")
            return None
        return self.create_publisher(MarkerArray, "~/tracks", 10)

    def _publish_tracks(self) -> None:
        """The tracker's tracks on ``~/tracks``, each where it is predicted to be at the stamp."""
        from ddmpc.adapters.ros2.messages import TRACK_COLOURS, cylinder_markers

        now = self.get_clock().now()
        t_s = now.nanoseconds * 1e-9
        tracks = self.navigator.perceiver.tracker.tracks
        kinds = ["moving" if tr.confirmed and tr.moving else "static" if tr.confirmed else "unconfirmed"
                 for tr in tracks]
        states = np.zeros((len(tracks), 5))
        for row, tr, kind in zip(states, tracks, kinds):
            v = tr.x[2:] if kind == "moving" else np.zeros(2)      # judged: a mover goes on, the rest stand
            row[:] = [*(tr.x[:2] + v * max(0.0, t_s - tr.time_s)), tr.radius_m, *v]
        self.pub_tracks.publish(cylinder_markers(
            states, self.frame_id, now.to_msg(), [f"tracks/{k}" for k in kinds],
            [TRACK_COLOURS[k] for k in kinds], arrows=[k == "moving" for k in kinds], ids=[tr.id for tr in tracks]))

    def _listen_to_tf(self) -> None:
        """``/tf`` and ``/tf_static`` into a transform graph (needs tf2_msgs)."""
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            raise ValueError("pose_source: tf needs tf2_msgs (run ddmpc-ros2-interfaces)") from None
        from ddmpc.adapters.ros2.tf import TransformGraph

        self.tf = TransformGraph(self.tf_timeout_s)
        static = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                            reliability=ReliabilityPolicy.RELIABLE)
        now = lambda: self.get_clock().now().nanoseconds  # noqa: E731
        self._subs += [self.create_subscription(TFMessage, "/tf", lambda m: self.tf.update(m, now()), 100),
                       self.create_subscription(TFMessage, "/tf_static", lambda m: self.tf.update(m, now(), True),
                                                static)]

    def _nav2_interfaces(self) -> None:
        """``follow_path``, ``speed_limit`` and the local costmap, where nav2_msgs is importable."""
        try:
            from nav2_msgs.msg import Costmap, SpeedLimit
        except ImportError:
            self.get_logger().info("nav2_msgs not found: no follow_path action (run ddmpc-ros2-interfaces)")
            return
        from geometry_msgs.msg import PolygonStamped

        self._costmap_pubs = (self.create_publisher(Costmap, "local_costmap/costmap_raw", 1),
                              self.create_publisher(PolygonStamped, "local_costmap/published_footprint", 1))
        from ddmpc.adapters.ros2.follow_path import FollowPathServer, ProgressChecker

        self.follow_path = FollowPathServer(self, self.controller_id,
                                            ProgressChecker(self.progress_radius_m, self.progress_time_s),
                                            self.failure_tolerance_s, goal_checkers=self.nav2.goal_checker_ids,
                                            progress_checkers=self.nav2.progress_checker_ids,
                                            scan_period_s=self.scan_period_s, map_timeout_s=self.map_timeout_s)
        self._subs.append(self.create_subscription(SpeedLimit, self.speed_limit_topic, self._on_speed_limit, 10))

    def _start_loop(self) -> None:
        if self.timer is None:
            self.timer = self.create_timer(self.dt_s, self._tick)
        # until the first pose after activation, a goal waits for it (Nav2 waits for the
        # transform on activation) rather than failing after failure_tolerance_s
        self._waiting_until_ns = self.get_clock().now().nanoseconds + int(self.pose_wait_s * 1e9)
        if self.follow_path is not None:
            self.follow_path.enabled = True

    def _halt_loop(self) -> None:
        """Stop ticking: end any FollowPath goal, cancel what is followed, send a zero."""
        if self.follow_path is not None:
            self.follow_path.enabled = False
            self.follow_path.finish("abort", 0, "the controller was deactivated")
        if self.timer is not None:
            self.destroy_timer(self.timer)
            self.timer = None
        if getattr(self, "navigator", None) is not None:
            self.navigator.cancel()
        if getattr(self, "pub_cmd", None) is not None:
            self._send_stop()

    def _release(self) -> None:
        """Free what :meth:`_build` made (the lifecycle's cleanup)."""
        if self.follow_path is not None:
            self.follow_path.destroy()
            self.follow_path = None
        for sub in self._subs:
            self.destroy_subscription(sub)
        for pub in (self.pub_cmd, self.pub_pred, self.pub_ref, self.pub_status, self.pub_local_plan,
                    *(self._costmap_pubs or ()), *((self.pub_tracks,) if self.pub_tracks is not None else ())):
            self.destroy_publisher(pub)
        self._costmap_pubs = self.pub_tracks = None
        self.remove_on_set_parameters_callback(self._on_parameters)
        self._subs, self.pub_cmd = [], None
        if self.bag is not None:
            self.bag.close()
            self.bag = None
        self.controller = self.navigator = None

    # --- inputs ------------------------------------------------------------------------
    def _refuse(self, topic: str, why: str) -> None:
        """Count a refused message and say why (at most every 2 s per topic)."""
        self.refused[topic] += 1
        self._warn_throttled(topic, f"ignoring {topic}: {why}")

    def _warn_throttled(self, key: str, text: str, period_s: float = 2.0, level: str = "warning") -> None:
        """Log ``text`` unless ``key`` was logged in the last ``period_s``. (rclpy's own
        ``throttle_duration_sec`` inspects the caller's frame on every call, about 4 ms: at a
        flood's rate that alone would starve the tick.)"""
        now = time.monotonic()
        if now - self._warned_s.get(key, -math.inf) >= period_s:
            self._warned_s[key] = now
            # one call site per severity: rclpy refuses a call site whose severity changes
            if level == "error":
                self.get_logger().error(text)
            else:
                self.get_logger().warning(text)

    def _callback_failed(self, what: str, exc: Exception) -> None:
        """An exception in a callback: report it, stop the robot, drop the goal; the node lives."""
        self.callback_errors += 1
        try:
            self._warn_throttled("error:" + what, f"{what}: {type(exc).__name__}: {exc} (robot stopped, goal "
                                 "dropped)\n" + "".join(traceback.format_exception(exc)[-3:]), level="error")
            if getattr(self, "navigator", None) is not None:
                self.navigator.cancel()
            self._end_action_goal(f"{what} failed: {exc}")
            if getattr(self, "pub_cmd", None) is not None:
                self._publish(0.0, 0.0)
                self._status(DiagnosticStatus.ERROR, f"{what} failed", reason=f"{type(exc).__name__}: {exc}")
        except Exception:  # noqa: BLE001 - the report itself must not end the node
            pass

    def _stamp_problem(self, stamp, topic: str, old_ok: bool = False) -> str:
        """Why ``stamp`` is too far from the node's clock, or ''. A zero stamp is unstamped
        (taken as now); ``old_ok``: only the future counts (a map or a plan does not expire)."""
        ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        if ns == 0:
            return ""
        age_s = (self.get_clock().now().nanoseconds - ns) * 1e-9
        if age_s < -self.stamp_tolerance_s:
            return f"{topic}.header.stamp: {-age_s:.3g} s in the future (stamp_tolerance_s {self.stamp_tolerance_s:g})"
        if age_s > self.stamp_tolerance_s and not old_ok:
            return f"{topic}.header.stamp: {age_s:.3g} s old (stamp_tolerance_s {self.stamp_tolerance_s:g})"
        return ""

    def _frame_ok(self, frame: str, what: str) -> bool:
        if frame and frame.lstrip("/") != self.frame_id.lstrip("/"):
            self._refuse(what, f"frame '{frame}' (expected '{self.frame_id}')")
            return False
        return True

    @_guarded("map")
    def _on_map(self, msg: OccupancyGridMsg) -> None:
        problem = self._stamp_problem(msg.header.stamp, "map", old_ok=True)
        if problem:
            self._refuse("map", problem)
            return
        try:
            grid = grid_from_msg(msg, self.map_unknown_occupied)
        except ValueError as exc:
            self._refuse("map", str(exc))
            return
        if not self._frame_ok(msg.header.frame_id, "map"):
            return
        try:
            self.navigator.observe_map(grid)        # a new map replaces what was seen
        except ValueError as exc:
            self._refuse("map", str(exc))
            return
        self.get_logger().info(f"map: {grid.shape[0]}x{grid.shape[1]} cells of {grid.cell_size_m:g} m")

    @_guarded("scan")
    def _on_scan(self, msg: LaserScan) -> None:
        if self.state is None:
            return                           # a scan is placed at the robot's pose: none yet
        if msg.header.frame_id and msg.header.frame_id != self.scan_frame:
            self._refuse("scan", f"frame '{msg.header.frame_id}' (expected '{self.scan_frame}')")
            return
        problem = self._stamp_problem(msg.header.stamp, "scan")
        if problem:
            self._refuse("scan", problem)
            return
        try:
            scan = scan_from_msg(msg, self.scan_mount_m, max_beams=MAX_FOLDED_BEAMS)
        except ValueError as exc:
            self._refuse("scan", str(exc))
            return
        if len(msg.ranges) > MAX_FOLDED_BEAMS:
            self.scans_thinned += 1
        now_s = self.get_clock().now().nanoseconds * 1e-9
        # taken at its stamp (a zero stamp: now), in time order: the tracker's filters run on it
        stamp_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        scan.time_s = self._last_scan_s = max(stamp_ns * 1e-9 if stamp_ns else now_s, self._last_scan_s)
        try:
            self.navigator.observe_scan(scan, self.state, now_s)
        except ValueError as exc:       # the map cannot grow to where the robot is
            self._refuse("scan", str(exc))
            return
        if self.pub_tracks is not None and self.navigator.perceiver is not None:
            self._publish_tracks()

    @_guarded("odom")
    def _on_odom(self, msg: Odometry) -> None:
        from ddmpc.navigation.navigator import MAX_COORDINATE_M

        problem = self._stamp_problem(msg.header.stamp, "odom")
        stamp_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        if not problem and stamp_ns and stamp_ns < self._last_odom_stamp_ns:
            problem = f"odom.header.stamp: goes back {(self._last_odom_stamp_ns - stamp_ns) * 1e-9:.3g} s"
        if problem:
            self._refuse("odom", problem)
            return
        try:
            state = pose_from_odometry(msg)
        except ValueError as exc:
            self._refuse("odom", str(exc))
            return
        if np.max(np.abs(state[:2])) > MAX_COORDINATE_M:
            self._refuse("odom", f"odom.pose.pose.position: farther than {MAX_COORDINATE_M:g} m from the origin")
            return
        v = float(msg.twist.twist.linear.x)
        self.odom_v_mps = v if math.isfinite(v) and abs(v) <= 10 * self.robot.max_wheel_speed_mps else 0.0
        if self.pose_source != "odom":
            return                           # the pose comes from TF; odometry gives the speed only
        if not self._frame_ok(msg.header.frame_id, "odom"):
            return
        now_ns = self.get_clock().now().nanoseconds
        if self.state is not None and self.last_odom_ns is not None:
            # farther than the robot can drive since the last pose (a metre of slack for jitter)
            reach_m = 1.0 + 2.0 * self.robot.max_wheel_speed_mps * max(0.0, (now_ns - self.last_odom_ns) * 1e-9)
            jump_m = float(np.hypot(*(state[:2] - self.state[:2])))
            if jump_m > reach_m:
                if self._jump_since_ns is None:
                    self._jump_since_ns = now_ns
                if (now_ns - self._jump_since_ns) * 1e-9 < self.odom_timeout_s:
                    self._refuse("odom", f"odom.pose.pose.position: jumps {jump_m:.3g} m (the robot can drive "
                                         f"{reach_m:.3g} m since the last odometry)")
                    return
                # every message for odom_timeout_s says the robot is elsewhere: the odometry was reset
                self.get_logger().warning(f"odometry reset ({jump_m:.3g} m away): goal dropped")
                self.navigator.cancel()
                self._end_action_goal("the odometry was reset")
        self._jump_since_ns = None
        self._last_odom_stamp_ns = max(self._last_odom_stamp_ns, stamp_ns)
        self.state = state
        self.last_odom_ns = now_ns

    _waiting_until_ns: int | None = None

    def _pose(self, now_ns: int) -> tuple[np.ndarray | None, str]:
        """The robot's pose now, or ``(None, why not)``: odometry older than ``odom_timeout_s``,
        or no fresh transform from ``robot_base_frame`` to ``frame_id``."""
        pose, problem = self._fresh_pose(now_ns)
        if pose is not None:
            self._waiting_until_ns = None           # seen once: from now on a stale pose counts
        return pose, problem

    def _fresh_pose(self, now_ns: int) -> tuple[np.ndarray | None, str]:
        if self.pose_source == "tf":
            pose, problem = self.tf.lookup(self.frame_id.lstrip("/"), self.base_frame.lstrip("/"), now_ns)
            if pose is not None:
                self.state = pose
                self.last_odom_ns = now_ns
            return pose, problem
        if self.last_odom_ns is None or (now_ns - self.last_odom_ns) * 1e-9 > self.odom_timeout_s:
            return None, "odometry is stale"
        return self.state, ""

    def follow(self, poses: np.ndarray) -> None:
        """Follow ``poses`` ``(n, 3)`` from outside (a ``plan`` message, a FollowPath goal): a
        path, or a single pose as a goal to drive to. Raises ValueError naming what is wrong."""
        self.navigator.set_plan(np.asarray(poses, dtype=float).reshape(-1, 3))    # raises ValueError, named
        self._record_plan()

    def zero_command(self) -> None:
        self._publish(0.0, 0.0)

    @_guarded("speed_limit")
    def _on_speed_limit(self, msg) -> None:
        """nav2_msgs/SpeedLimit: a percentage of the top speed, or m/s; 0 lifts the limit."""
        limit = float(msg.speed_limit)
        if not math.isfinite(limit) or limit < 0 or (msg.percentage and limit > 100.0):
            self._refuse("speed_limit", f"speed_limit.speed_limit: must be 0 (none), a percentage in (0, 100] or "
                                        f"m/s > 0, got {limit!r}")
            return
        if limit == 0.0:
            self.speed_limit_mps = None
        else:
            self.speed_limit_mps = limit / 100.0 * self.robot.max_linear_speed_mps if msg.percentage else limit
        self.navigator.set_speed_limit(self.speed_limit_mps)
        self.get_logger().info(f"speed limit: {self.speed_limit_mps or 'none'}")

    @_guarded("plan")
    def _on_plan_bytes(self, raw: bytes) -> None:
        """A ``plan`` message as its serialized bytes (the subscription is raw)."""
        try:
            frame, stamp, poses = path_from_cdr(raw, MAX_PLAN_POSES)
        except ValueError as exc:
            self._refuse("plan", str(exc))
            return
        self._take_plan(frame, stamp, poses)

    def _take_plan(self, frame: str, stamp, poses: np.ndarray) -> None:
        if not self._frame_ok(frame, "plan"):
            return
        problem = self._stamp_problem(stamp, "plan", old_ok=True)
        if problem:
            self._refuse("plan", problem)
            return
        if len(poses) < 2:
            self._refuse("plan", f"plan.poses: needs at least two poses, got {len(poses)}")
            return
        poses = poses.copy()
        poses[np.isnan(poses[:, 2]), 2] = 0.0      # a zero quaternion: along a path the heading is unused
        try:
            self.follow(poses)
        except ValueError as exc:
            self._refuse("plan", str(exc))
            return
        self._end_action_goal("replaced by a plan on the plan topic")
        self.get_logger().info(f"new plan: {len(poses)} poses, {self.navigator.tracking.path.length_m:.2f} m")

    @_guarded("goal_pose")
    def _on_goal(self, msg: PoseStamped) -> None:
        if not self._frame_ok(msg.header.frame_id, "goal_pose"):
            return
        problem = self._stamp_problem(msg.header.stamp, "goal_pose", old_ok=True)
        if problem:
            self._refuse("goal_pose", problem)
            return
        p = msg.pose
        try:
            goal = np.array([p.position.x, p.position.y, yaw_from_quaternion(p.orientation, "goal_pose.pose.orientation")])
        except ValueError as exc:
            self._refuse("goal_pose", str(exc))
            return
        if not np.all(np.isfinite(goal)):
            self._refuse("goal_pose", f"goal_pose.pose.position: must be finite, got {goal[:2].tolist()!r}")
            return
        self._accept_goal(goal)

    def _end_action_goal(self, why: str) -> None:
        if self.follow_path is not None:
            self.follow_path.finish("abort", 0, why)

    def _accept_goal(self, goal: np.ndarray) -> None:
        """Plan to ``goal`` (before the first pose the navigator keeps it: the plan starts at the
        robot, and driving straight at the goal could cross a wall)."""
        from ddmpc.planning import PlanningError

        self._end_action_goal("replaced by a goal on the goal_pose topic")
        try:
            self.navigator.set_goal(goal)
        except (PlanningError, ValueError) as exc:
            self.refused["goal_pose"] += 1
            self.navigator.cancel()              # no route: stand still, not on the old one
            self._warn_throttled("goal rejected", f"goal rejected: {exc}", level="error")
            return
        if self.navigator.pending:
            self.get_logger().warning("goal kept until the first odometry: it is planned from the robot's pose")
        self._record_plan()
        self.get_logger().info(f"new goal: ({goal[0]:.2f}, {goal[1]:.2f}, {goal[2]:.2f})")

    def _record_plan(self) -> None:
        """The plan being followed, to the bag's ``/plan``."""
        mode = self.navigator.tracking
        if self.bag is not None and mode is not None and mode.path is not None:
            path = mode.path
            self.bag.path(self.get_clock().now().nanoseconds * 1e-9,
                          np.column_stack([path.xy_m, path.theta_rad]), "/plan")

    def _on_parameters(self, params) -> SetParametersResult:
        try:
            return self._set_parameters(params)
        except Exception as exc:  # noqa: BLE001 - a refused change, not a dead node
            return SetParametersResult(successful=False, reason=f"{type(exc).__name__}: {exc}")

    def _set_parameters(self, params) -> SetParametersResult:
        new = {"weights.q": list(self.weights.q), "weights.r": list(self.weights.r),
               "weights.r_delta": list(self.weights.r_delta)}
        for param in params:
            if param.name in _WEIGHT_SIZES:
                values = list(param.value) if param.value is not None else []
                problem = _weight_problem(param.name, values)
                if problem:
                    return SetParametersResult(successful=False, reason=problem)
                new[param.name] = values
            elif param.name in _FOR_THE_NEXT_GOAL:          # for the next goal or plan
                value = float(param.value)
                self.navigator.cfg = dataclasses.replace(self.navigator.cfg, **{
                    _FOR_THE_NEXT_GOAL[param.name]: (value or None) if param.name == "reference_speed_mps" else value})
            elif param.name == "odom_timeout_s":
                self.odom_timeout_s = float(param.value)
        weights = MpcWeights(q=tuple(new["weights.q"]), r=tuple(new["weights.r"]), r_delta=tuple(new["weights.r_delta"]))
        if weights != self.weights:
            self.navigator.set_weights(weights)      # a runtime parameter: no rebuild
            self.weights = weights
            self.get_logger().info(f"weights now q={weights.q} r={weights.r} r_delta={weights.r_delta}")
        return SetParametersResult(successful=True)

    # --- control loop ------------------------------------------------------------------
    def _publish(self, v: float, omega: float) -> None:
        now = self.get_clock().now()
        stamp = now.to_msg()
        self.pub_cmd.publish(make_twist(v, omega, self.stamped, self.base_frame.lstrip("/"), stamp))
        if getattr(self, "navigator", None) is not None:
            # its own stops too (stale pose, a failed callback, deactivation): the delay
            # compensation rolls the robot forward through what the wheels were really sent
            self.navigator.command_sent(v, omega, now.nanoseconds * 1e-9)
        if self.bag is not None:
            self.bag.twist(self.get_clock().now().nanoseconds * 1e-9, v, omega)

    def _publish_costmap(self, pose, now_ns: int) -> None:
        """The local costmap and footprint, at ``COSTMAP_RATE_HZ`` (Nav2's local costmap publishes at 2 Hz)."""
        if self._costmap_pubs is None or now_ns < self._costmap_due_ns:
            return
        from ddmpc.adapters.ros2.costmap import costmap_msg, costmap_window, footprint_polygon

        self._costmap_due_ns = now_ns + int(1e9 / COSTMAP_RATE_HZ)
        stamp = self.get_clock().now().to_msg()
        footprint = self.navigator.footprint
        grid = self.navigator.occupancy
        if grid is not None:
            costs, origin = costmap_window(grid.occupied, grid.origin_m, grid.cell_size_m, pose[:2], COSTMAP_SIZE_M,
                                           footprint.inscribed_radius_m)
            self._costmap_pubs[0].publish(costmap_msg(costs, origin, grid.cell_size_m, self.frame_id, stamp))
        self._costmap_pubs[1].publish(footprint_polygon(footprint, pose, self.frame_id, stamp))

    def _command(self, v: float, omega: float, following: bool) -> None:
        """The tick's command. With ``SILENT_WHEN_IDLE``, nothing while nothing is followed
        but one zero when following ends (none with ``publish_zero_velocity: false``)."""
        if following or not self.SILENT_WHEN_IDLE:
            self._publish(v, omega)
        elif not self._zero_sent and self.publish_zero_velocity:
            self._publish(0.0, 0.0)
        self._zero_sent = not following

    def _status(self, level: bytes, message: str, **values) -> None:
        msg = DiagnosticStatus(level=level, name="ddmpc_controller", message=message)
        sw = getattr(self.controller, "stage_weights", None)
        if sw is not None:   # what the controller itself will use at its next step
            values.update({"weights.q": sw.q[0].tolist(), "weights.r": sw.r[0].tolist(),
                           "weights.r_delta": sw.r_delta[0].tolist()})
        if hasattr(self.controller, "build_count"):
            values["solver_builds"] = self.controller.build_count
        pc, selector = self.navigator.perceiver, self.navigator.selector
        if pc is not None:
            values.update(replans=pc.replans, replan_failures=pc.replan_failures, scans=pc.scan_count,
                          closest_scan_m=f"{pc.closest_m:.3f}" if math.isfinite(pc.closest_m) else "inf",
                          map_obstacles=len(selector.circles) if selector is not None else 0)
            if pc.tracker is not None:
                values.update(tracks=len(pc.tracker.tracks), movers=len(pc.tracker.movers()))
        values.update({f"refused_{topic}": n for topic, n in self.refused.items()}, callback_errors=self.callback_errors,
                      scans_thinned=self.scans_thinned)
        msg.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        self.pub_status.publish(msg)

    @_guarded("control tick")
    def _tick(self) -> None:
        self.tick_at(self.get_clock().now().nanoseconds)

    def tick_at(self, now_ns: int) -> None:
        """One control tick at ``now_ns``: the pose, the navigator's command, what it published."""
        state, problem = self._pose(now_ns)
        if state is None:
            self._command(0.0, 0.0, self.navigator.tracking is not None)
            if self.navigator.tracking is not None or self.last_odom_ns is not None:
                self._warn_throttled("stale", f"{problem}: stopping")
            self._status(DiagnosticStatus.WARN, "stale odometry" if self.pose_source == "odom" else "stale transform",
                         reason=problem)
            if self.follow_path is not None:
                waiting = self._waiting_until_ns is not None and now_ns < self._waiting_until_ns
                if waiting:
                    self._warn_throttled("pose wait", f"{problem}: waiting for the robot's pose (up to "
                                                      f"{self.pose_wait_s:g} s after activation)")
                self.follow_path.tick(None, 0.0, pose_problem=problem, waiting=waiting)
            return
        # the costmap is in the map's frame: draw it round the pose as the navigator corrects it
        self._publish_costmap(self.navigator.pose_on_map(state), now_ns)
        try:
            command, nav = self.navigator.compute_velocity_commands(state, (self.odom_v_mps, 0.0), now_ns * 1e-9)
        except ValueError as exc:       # a bound of the stack (the map cannot grow that far): stop, say why
            self.navigator.cancel()
            self._command(0.0, 0.0, False)
            self._end_action_goal(str(exc))
            self.get_logger().error(f"goal dropped: {exc}")
            self._status(DiagnosticStatus.ERROR, "goal dropped", reason=str(exc))
            return
        if nav.event:
            log = self.get_logger().error if nav.event.startswith("goal rejected") else self.get_logger().info
            log(nav.event)
        if nav.replanned is not None:
            self._record_plan()
        record = nav.step
        self._command(command.v_mps, command.omega_radps, record is not None)
        if self.follow_path is not None:
            self.follow_path.tick(state, command.v_mps, fallback=record is not None and record.status.is_fallback)
        if record is None:
            self._status(DiagnosticStatus.OK, "goal reached" if nav.state == "arrived" else "idle")
            return
        stamp = self.get_clock().now().to_msg()
        if record.predicted is not None:
            self.pub_pred.publish(array_to_path(record.predicted, self.frame_id, stamp))
        reference = array_to_path(nav.window.states, self.frame_id, stamp)
        self.pub_ref.publish(reference)
        self.pub_local_plan.publish(reference)       # Nav2's name for what the controller tracks
        if self.bag is not None:
            t = now_ns * 1e-9
            self.bag.odometry(t, state, command.v_mps, command.omega_radps)
            self.bag.tf(t, state)
            if record.predicted is not None:
                self.bag.path(t, record.predicted, "/ddmpc/predicted_path")
        level = DiagnosticStatus.OK if not record.status.is_fallback else DiagnosticStatus.WARN
        self._status(level, record.status.name, solve_time_ms=f"{record.solve_time_s * 1e3:.3f}",
                     fallback_reason=record.message)

    def _send_stop(self) -> None:
        """A zero command, a few times over 0.2 s, so that it reaches subscribers on other
        processes before a context closes or the timer stops."""
        import time

        for _ in range(4):
            self._publish(0.0, 0.0)
            time.sleep(0.05)

    def destroy_node(self) -> None:
        """rclpy's ``destroy_node`` frees publishers, subscriptions, timers, clients and services,
        not waitables: the FollowPath action server was left to the garbage collector, which may
        free it after the node and its context are gone (a test process crashed there, in the
        collector, after its node's test had ended). It is destroyed here, before the node."""
        if getattr(self, "follow_path", None) is not None:
            self.follow_path.destroy()
            self.follow_path = None
        super().destroy_node()

    def stop(self) -> bool:
        """Publish a zero command and close the bag (called on shutdown, SIGINT and SIGTERM
        included; a lifecycle node that was never configured has nothing to stop). Returns
        whether a FollowPath goal's result is still to be sent (the executor must run on)."""
        owed = False
        try:
            if self.timer is not None:          # no tick after this one's zero
                self.destroy_timer(self.timer)
                self.timer = None
            if getattr(self, "navigator", None) is not None:
                self.navigator.cancel()
            if getattr(self, "follow_path", None) is not None:      # Nav2 aborts running goals
                self.follow_path.finish("abort", 0, "the controller is shutting down")
                owed = self.follow_path.owes_result()
            if getattr(self, "pub_cmd", None) is not None:
                self._send_stop()
        finally:
            if getattr(self, "bag", None) is not None:
                self.bag.close()
                self.bag = None
        return owed


class ControllerNode(ControllerCore, Node):
    """The controller as a plain node: built and ticking from start-up."""

    def __init__(self, **kwargs) -> None:
        Node.__init__(self, "ddmpc_controller", **kwargs)
        self._declare()
        self._build()
        self._start_loop()


class LifecycleControllerNode(ControllerCore, LifecycleNode):
    """The controller as a lifecycle node (named ``controller_server``, as Nav2's): parameters
    at construction; ``configure`` builds the controller and its solver and the interfaces;
    ``activate`` starts the control timer and accepts FollowPath goals; ``deactivate`` ends any
    goal, publishes a zero command and stops the timer; ``cleanup`` releases what configure
    made. Inactive, it publishes no command."""

    TOPIC_GOALS = False
    SILENT_WHEN_IDLE = True

    def __init__(self, **kwargs) -> None:
        LifecycleNode.__init__(self, "controller_server", **kwargs)
        self._declare()
        self._configured = False
        self._bond = None
        self._bond_pub = None

    def _start_bond(self) -> None:
        """Heartbeats on ``bond`` (bond/msg/Status, id: the node's name), as each Nav2 server
        sends from activation on: the lifecycle manager waits for them, then watches them."""
        try:
            from bond.msg import Status
        except ImportError:
            self.get_logger().info("bond not found: no heartbeat for Nav2's lifecycle manager (run "
                                   "ddmpc-ros2-interfaces)")
            return
        import uuid

        # one publisher for the node's life: destroyed right after the breaking beats, a loaded
        # machine's DDS dropped them undelivered and the lifecycle manager never saw the bond break
        if self._bond_pub is None:
            self._bond_pub = self.create_publisher(Status, "bond", 10)
        pub = self._bond_pub
        instance = str(uuid.uuid4())

        def beat(active: bool = True) -> None:
            msg = Status(id=self.get_name(), instance_id=instance, active=active,
                         heartbeat_timeout=BOND_TIMEOUT_S, heartbeat_period=BOND_PERIOD_S)
            msg.header.stamp = self.get_clock().now().to_msg()
            pub.publish(msg)

        self._bond = (pub, self.create_timer(BOND_PERIOD_S, beat), beat)
        beat()

    def _end_bond(self) -> None:
        """Break the bond (``active: false``), as a Nav2 server does when it deactivates."""
        if self._bond is None:
            return
        _, timer, beat = self._bond
        self.destroy_timer(timer)
        for _ in range(3):
            beat(False)
        self._bond = None

    def on_configure(self, state) -> TransitionCallbackReturn:
        try:
            self._build()
        except ValueError as exc:       # e.g. an unreadable map: the transition fails, named
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        if self.follow_path is not None:
            self.follow_path.enabled = False        # until activated
        self._configured = True
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        self._start_loop()
        self._start_bond()
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._halt_loop()
        self._end_bond()
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._release()
        self._configured = False
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self._end_bond()
        if self._configured:
            self._halt_loop()
            self._release()
            self._configured = False
        return TransitionCallbackReturn.SUCCESS


def main(argv=None) -> int:
    return run_node(ControllerNode, "ddmpc-ros2-controller", argv)


def main_lifecycle(argv=None) -> int:
    return run_node(LifecycleControllerNode, "ddmpc-ros2-controller-server", argv)


if __name__ == "__main__":
    raise SystemExit(main())
