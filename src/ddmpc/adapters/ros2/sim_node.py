"""``ddmpc-ros2-sim``: the ddmpc plant as a ROS 2 node, so the whole loop runs on a ROS 2
graph without hardware or Gazebo.

Subscribes ``cmd_vel`` (Twist, or TwistStamped with ``cmd_vel_stamped``), advances the
plant (``plant``: ``kinematic``, RK4 with wheel limits, or ``mujoco``, rigid-body physics with
the world as solid geometry and the Jackal as a skid-steer; optional noise and delay) and
publishes ``odom`` (nav_msgs/Odometry) at ``rate_hz``: with ``localisation`` ``odometry``
(the default) the robot's own dead reckoning, wheel encoders and a gyro that drift as a real
robot's do (:mod:`ddmpc.sim.odometry`); ``truth`` for the simulator's pose. The truth is always on
``~/ground_truth`` (same frame, to measure the drift). A command older than ``cmd_timeout_s``
counts as zero.

The world: ``world_file`` (any map ddmpc reads: ASCII, PNG, npy, map_server YAML, a BARN
or DynaBARN file with ``world_index``) plus ``obstacles`` (``[x, y, r, ...]`` cylinders that
no map shows). The laser (``laser``: a preset, by default the robot's own, or ``none``) is
cast from the *true* pose into that world and published on ``scan`` (sensor_msgs/LaserScan,
sensor-data QoS, frame ``scan_frame_id``) at the laser's rate; on the physics plant it is cast
in the physics scene from the laser's mounted, tilting pose.

A DynaBARN world's movers move with the node's clock (their time 0 is the node's start): the
laser casts them where they are at each scan's stamp, the contact check takes them where they
are at each step, and ``~/movers`` (visualization_msgs/MarkerArray) shows them, the truth, at
``movers_rate_hz`` in ``frame_id``: a cylinder each and an arrow for its velocity (1 s of
travel); on the physics plant they are mocap bodies on the plant's own clock (its steps),
which then times the scans and ``~/movers`` too. ``~/status`` reports the
footprint's clearance to the world (movers included; ``movers`` counts them), and the
contacts as the evaluation counts them (on the physics plant: physics steps in which the body
touched an obstacle).

TF (``publish_tf``, needs tf2_msgs from ``ddmpc-ros2-interfaces``): ``/tf`` carries
``frame_id`` -> ``child_frame_id`` (the odometry's pose) with every odometry message, and
``/tf_static`` ``child_frame_id`` -> ``scan_frame_id`` (the laser's mount), as a robot's driver
and its URDF do.
"""

from __future__ import annotations

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from ddmpc.adapters.ros2.messages import odometry_msg, scan_msg
from ddmpc.adapters.ros2.params import declare, declare_robot
from ddmpc.adapters.ros2.runtime import run_node
from ddmpc.adapters.ros2.tf import transforms_msg  # tf2_msgs is imported only when it is called
from ddmpc.model import twist_to_wheels, wheels_to_twist
from ddmpc.perception import LASER_PRESETS, LaserWorld, laser_from_options
from ddmpc.sim import PLANT_MODELS, PlantConfig, make_plant
from ddmpc.sim.odometry import LOCALISATIONS

__all__ = ["SimNode", "main"]

#: ``~/status`` goes out every this many integration steps
_STATUS_EVERY = 10


class SimNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("ddmpc_sim", **kwargs)
        p = lambda *a, **k: declare(self, *a, **k)  # noqa: E731
        self.robot = declare_robot(self)
        rate = p("rate_hz", 50.0, "odometry rate and integration step (Hz)", lo=1.0, hi=1000.0, read_only=True)
        pose = p("initial_pose", [0.0, 0.0, 0.0], "start pose [x_m, y_m, theta_rad]", read_only=True)
        noise = p("odom_noise_std", [0.0, 0.0, 0.0], "pose noise std [m, m, rad]", read_only=True)
        delay = p("delay_steps", 0, "command delay in integration steps", lo=0, hi=100, read_only=True)
        seed = p("seed", 0, "noise seed", lo=0, hi=2**31 - 1, read_only=True)
        self.cmd_timeout_s = p("cmd_timeout_s", 0.5, "commands older than this count as zero (s)", lo=0.01, hi=10.0)
        self.frame_id = p("frame_id", "odom", "odometry frame", read_only=True)
        self.child_frame_id = p("child_frame_id", "base_footprint", "robot frame", read_only=True)
        stamped = p("cmd_vel_stamped", False, "subscribe TwistStamped instead of Twist", read_only=True)
        world_file = p("world_file", "", "the true world: any map ddmpc reads (empty: open space)", read_only=True)
        world_cell = p("world_cell_size_m", 0.05, "cell size of an ASCII/PNG/npy world_file (m)", lo=0.001, hi=100.0,
                       read_only=True)
        world_index = p("world_index", 0, "the world of a BARN world_file", lo=0, hi=100_000, read_only=True)
        plant_model = p("plant", "kinematic", f"the simulated robot: {', '.join(PLANT_MODELS)}", read_only=True)
        laser_name = p("laser", self.robot.laser or "none",          # the robot's own laser by default
                       f"laser preset ({', '.join(LASER_PRESETS)}) or none", read_only=True)
        laser_range = p("laser_range_m", 0.0, "the laser's maximum range (m); 0: the preset's", lo=0.0, hi=1000.0,
                        read_only=True)
        self.scan_frame = p("scan_frame_id", "base_scan", "frame of the published scans", read_only=True)
        publish_tf = p("publish_tf", True, "publish /tf (odometry) and /tf_static (the laser's mount)", read_only=True)
        movers_rate = p("movers_rate_hz", 10.0, "a DynaBARN world's movers on ~/movers this often (Hz)", lo=0.1,
                        hi=100.0, read_only=True)
        localisation = p("localisation", "odometry", "what odom carries: the robot's odometry (wheel encoders and a "
                         "gyro, drifting, as a real robot's) or the truth; the truth is always on ~/ground_truth",
                         read_only=True)
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise ValueError(f"initial_pose: must be 3 finite numbers [x_m, y_m, theta_rad], got {list(pose)!r}")
        if plant_model not in PLANT_MODELS:
            raise ValueError(f"plant: must be one of {', '.join(PLANT_MODELS)}, got {plant_model!r}")
        self._load_world(world_file, world_cell, world_index, pose)
        if localisation not in LOCALISATIONS:
            raise ValueError(f"localisation: must be one of {', '.join(LOCALISATIONS)}, got {localisation!r}")
        self.laser_world = (LaserWorld.from_grid(self.world, self.obstacles, self.movers) if self.world is not None
                            else LaserWorld(self.obstacles))
        #: the movers' time 0 (ns of the node's clock)
        self.t0_ns = self.get_clock().now().nanoseconds
        self.laser = None
        if laser_name != "none":
            if laser_name not in LASER_PRESETS:
                raise ValueError(f"laser: unknown {laser_name!r}, allowed: {', '.join(LASER_PRESETS)}, none")
            try:
                self.laser = laser_from_options(laser_name, laser_range or None)
            except ValueError as exc:                  # named after the CLI option
                raise ValueError(f"laser_range_m: {str(exc).split(': ', 1)[-1]}") from None
            self.scan_rng = np.random.default_rng(int(seed) + 1)
        config = PlantConfig(substeps=2, measurement_noise_std=tuple(noise), delay_steps=int(delay), model=plant_model)
        if plant_model == "mujoco":
            try:
                import mujoco  # noqa: F401
            except ImportError:
                raise ValueError("plant: mujoco needs the 'mujoco' extra (pip install 'ddmpc[mujoco]')") from None
        self.physics = plant_model == "mujoco"
        self.plant = make_plant(self.robot, config, 1.0 / rate, world=self.laser_world,
                                laser_mount_m=self.laser.mount_m if self.laser is not None else (0.0, 0.0),
                                localisation=localisation)
        self.plant.reset(np.array(pose, dtype=float), seed=int(seed))
        from ddmpc.navigation import Footprint

        self.footprint = Footprint.for_robot(self.robot)
        self.min_clearance_m = math.inf
        self.contacts = 0
        self._k = 0
        self.command = np.zeros(2)
        self.last_cmd_ns: int | None = None
        self.pub = self.create_publisher(Odometry, "odom", 10)
        self.pub_truth = self.create_publisher(Odometry, "~/ground_truth", 10)
        self.pub_scan = self.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        self.pub_status = self.create_publisher(DiagnosticStatus, "~/status", 10)
        self.create_subscription(TwistStamped if stamped else Twist, "cmd_vel", self._on_cmd, 10)
        self.pub_tf = None
        if publish_tf:
            self._start_tf()
        self.timer = self.create_timer(1.0 / rate, self._tick)
        if self.laser is not None:
            self.scan_timer = self.create_timer(1.0 / self.laser.rate_hz, self._scan)
        self.pub_movers = None
        if self.movers is not None:
            self._start_movers(movers_rate)

    def _start_movers(self, rate_hz: float) -> None:
        try:
            from visualization_msgs.msg import MarkerArray
        except ImportError:
            self.get_logger().info("visualization_msgs not found: no ~/movers (pip install 'ddmpc[ros2]')")
            return
        self.pub_movers = self.create_publisher(MarkerArray, "~/movers", 10)
        self.movers_timer = self.create_timer(1.0 / rate_hz, self._publish_movers)

    def movers_time_s(self, now_ns: int) -> float:
        """The movers' time (s) at ``now_ns`` of the node's clock: the node's time since its start;
        in physics the plant's own clock, which moves its mocap bodies (one clock for the
        contacts, the scans and ~/movers, whatever the node's load)."""
        if self.physics:
            return self.plant.time_s
        return (now_ns - self.t0_ns) * 1e-9

    def _publish_movers(self) -> None:
        from ddmpc.adapters.ros2.messages import MOVER_COLOUR, cylinder_markers

        now = self.get_clock().now()
        states = self.movers.state_at(self.movers_time_s(now.nanoseconds))
        self.pub_movers.publish(cylinder_markers(states, self.frame_id, now.to_msg(), "movers", MOVER_COLOUR,
                                                 arrows=np.ones(len(states), dtype=bool)))

    def _start_tf(self) -> None:
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.get_logger().info("tf2_msgs not found: no /tf (run ddmpc-ros2-interfaces)")
            return
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        self.pub_tf = self.create_publisher(TFMessage, "/tf", 100)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_tf_static = self.create_publisher(TFMessage, "/tf_static", latched)
        mount = self.laser.mount_m if self.laser is not None else (0.0, 0.0)
        self.pub_tf_static.publish(transforms_msg([(self.child_frame_id, self.scan_frame, (mount[0], mount[1], 0.0))],
                                                  self.get_clock().now().to_msg()))

    def _load_world(self, world_file: str, cell_m: float, index: int, pose) -> None:
        """The true world (``self.world`` grid or None) and the added cylinders."""
        from ddmpc.navigation.sensing import added_obstacles
        from ddmpc.planning import BarnWorld, load_map

        self.world = None
        self.movers = None           # a DynaBARN world's (a Movers), None when nothing moves
        if world_file:
            loaded = load_map(world_file, cell_size_m=cell_m, world=index, option="world_file")
            self.world = loaded.grid if isinstance(loaded, BarnWorld) else loaded
            movers = getattr(loaded, "movers", None)
            if movers is not None and len(movers):
                self.movers = movers
        extent = self.world.extent_m if self.world is not None else (pose[0], pose[0], pose[1], pose[1])
        from rcl_interfaces.msg import ParameterDescriptor

        # dynamically typed: [1, 2, 0.5] arrives as integers or doubles, and anything else is
        # refused below with the parameter's name, not by rclpy with a traceback
        raw = self.declare_parameter("obstacles", None, ParameterDescriptor(
            description="cylinders no map shows [x_m, y_m, r_m, ...]", read_only=True, dynamic_typing=True)).value
        raw = [] if raw is None else raw
        if isinstance(raw, (str, bytes, bool, int, float)) or any(isinstance(v, (bool, str, bytes)) for v in raw):
            raise ValueError(f"obstacles: must be a list of numbers [x_m, y_m, r_m, ...], got {raw!r}")
        values = [float(v) for v in raw]
        self.obstacles = added_obstacles(values, extent, (("initial_pose", pose),), name="obstacles")

    def clearance_m(self, state, now_ns: int | None = None) -> float:
        """The footprint's clearance to the true world (negative: in contact), the movers where
        they are at ``now_ns`` of the node's clock (default: now)."""
        c = self.footprint.clearance_to_circles(state, self.obstacles) if len(self.obstacles) else math.inf
        if self.movers is not None:
            now_ns = self.get_clock().now().nanoseconds if now_ns is None else now_ns
            c = min(c, self.footprint.clearance_to_circles(state, self.movers.circles_at(self.movers_time_s(now_ns))))
        if self.world is not None:
            c = min(c, self.footprint.clearance(state, self.world))
        return c

    def _on_cmd(self, msg) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        v, w = twist.linear.x, twist.angular.z
        if not (np.isfinite(v) and np.isfinite(w)):
            # throttled here: rclpy's throttle_duration_sec costs a frame inspection per call
            now = time.monotonic()
            if now - getattr(self, "_warned_s", -math.inf) >= 2.0:
                self._warned_s = now
                self.get_logger().warning("ignoring cmd_vel with NaN/inf")
            return
        self.command = twist_to_wheels([v, w], self.robot.wheel_base_m)
        self.last_cmd_ns = self.get_clock().now().nanoseconds

    def _scan(self) -> None:
        now = self.get_clock().now()
        # the movers where they are at the scan's stamp
        scan = self.plant.scan(self.laser_world, self.laser, self.movers_time_s(now.nanoseconds), self.scan_rng)
        self.pub_scan.publish(scan_msg(scan, self.scan_frame, now.to_msg()))

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        fresh = self.last_cmd_ns is not None and (now - self.last_cmd_ns) * 1e-9 <= self.cmd_timeout_s
        wheels = self.plant.apply(self.command if fresh else np.zeros(2))
        v, w = wheels_to_twist(wheels, self.robot.wheel_base_m)
        stamp = self.get_clock().now().to_msg()
        measured = self.plant.measure()
        self.pub.publish(odometry_msg(measured, v, w, self.frame_id, self.child_frame_id, stamp))
        # the simulator's truth in the same frame (the odom frame starts where the truth does)
        self.pub_truth.publish(odometry_msg(self.plant.state, v, w, self.frame_id, self.child_frame_id, stamp))
        if self.pub_tf is not None:
            self.pub_tf.publish(transforms_msg([(self.frame_id, self.child_frame_id, measured)], stamp))
        if self.world is None and not len(self.obstacles):
            return
        clearance = self.clearance_m(self.plant.state, self.get_clock().now().nanoseconds)
        self.min_clearance_m = min(self.min_clearance_m, clearance)
        # in physics a contact is the body touching an obstacle; else the footprint overlapping one
        self.contacts += self.plant.pop_contacts() if self.physics else clearance < 0.0
        self._k += 1
        if self._k % _STATUS_EVERY == 0:
            level = DiagnosticStatus.OK if self.contacts == 0 else DiagnosticStatus.WARN
            touching = bool(self.plant.touching()) if self.physics else clearance < 0
            msg = DiagnosticStatus(level=level, name="ddmpc_sim", message="contact" if touching else "clear")
            msg.values = [KeyValue(key="clearance_m", value=f"{clearance:.4f}"),
                          KeyValue(key="min_clearance_m", value=f"{self.min_clearance_m:.4f}"),
                          KeyValue(key="contact_steps", value=str(self.contacts)),
                          KeyValue(key="movers", value=str(len(self.movers) if self.movers is not None else 0))]
            self.pub_status.publish(msg)


def main(argv=None) -> int:
    return run_node(SimNode, "ddmpc-ros2-sim", argv)


if __name__ == "__main__":
    raise SystemExit(main())
