"""The ROS 2 nodes on a live graph: separate processes, a private domain, localhost discovery.

Every process is started and ended by its own handle; every wait has a deadline, so a hung
graph fails the test instead of hanging CI."""

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PoseStamped, Twist  # noqa: E402
from nav_msgs.msg import Odometry, Path  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.node import Node  # noqa: E402

from ddmpc.adapters.ros2.messages import array_to_path  # noqa: E402
from ddmpc.metrics import cross_track_errors_m  # noqa: E402
from ddmpc.navigation import NavConfig  # noqa: E402
from tests.adapters.rosgraph import private_domain, ros_graph, spin_until  # noqa: E402

# a hung graph fails in two minutes, not at CI's limit
pytestmark = pytest.mark.timeout(120)


@pytest.fixture
def graph(tmp_path, monkeypatch):
    """Start processes on a private domain; yields (start, probe); ends them all afterwards."""
    with ros_graph(tmp_path, monkeypatch, Probe, salt=7) as g:
        yield g


class Probe(Node):
    """The test's own node: publishes goals and plans, records odometry, commands, status."""

    def __init__(self, context):
        super().__init__("probe", context=context)
        self.executor_ = rclpy.executors.SingleThreadedExecutor(context=context)
        self.executor_.add_node(self)
        self.odom, self.cmds, self.status, self.truth = [], [], [], []
        self.create_subscription(Odometry, "/ddmpc_sim/ground_truth", lambda m: self.truth.append(
            (time.monotonic(), m.pose.pose.position.x, m.pose.pose.position.y,
             2 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w))), 50)
        self.create_subscription(Odometry, "odom", lambda m: self.odom.append(
            (time.monotonic(), m.pose.pose.position.x, m.pose.pose.position.y,
             2 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w))), 50)
        self.create_subscription(Twist, "cmd_vel", lambda m: self.cmds.append(
            (time.monotonic(), m.linear.x, m.angular.z)), 50)
        self.create_subscription(DiagnosticStatus, "/ddmpc_controller/status",
                                 lambda m: self.status.append({kv.key: kv.value for kv in m.values} | {"_": m.message}),
                                 50)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", 10)
        self.plan_pub = self.create_publisher(Path, "plan", 10)

    spin_until = spin_until

    def wait_for_graph(self):
        # up: the sim publishing, the controller listening and past its first pose (a goal before
        # that is aborted after failure_tolerance_s, as Nav2's is: a bring-up waits for it)
        self.spin_until(lambda: len(self.odom) > 5 and self.goal_pub.get_subscription_count() > 0
                        and len(self.status) > 0 and not self.status[-1]["_"].startswith("stale"), 30,
                        "the sim and the controller to come up")


def _send_goal(probe, x, y, yaw):
    g = PoseStamped()
    g.header.frame_id = "odom"
    g.pose.position.x, g.pose.position.y = x, y
    g.pose.orientation.z, g.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    probe.goal_pub.publish(g)


def test_goal_is_reached_and_the_robot_stops(graph, tmp_path):
    start, probe = graph
    start("ddmpc.adapters.ros2.sim_node")
    bag = tmp_path / "controller.mcap"
    controller = start("ddmpc.adapters.ros2.controller_node", f"bag_path:={bag}", "goal_position_tolerance_m:=0.02")
    probe.wait_for_graph()
    goal = (0.6, 0.3, 1.0)
    _send_goal(probe, *goal)
    probe.spin_until(lambda: probe.status and probe.status[-1]["_"] == "goal reached", 60, "goal reached")
    t_reached = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - t_reached > 1.5, 5, "a quiet second")
    _, x, y, th = probe.odom[-1]
    assert math.hypot(x - goal[0], y - goal[1]) < 0.03
    # the goal's heading within its tolerance (3 degrees), and what the robot can still turn after
    # "goal reached": its last turning command for one control period and a half, the stop's tick
    # and its ramp to rest. Before the navigator's stopped-goal check (Navigator._settled) the robot
    # passed through the heading still turning (0.48-0.70 rad/s) and on two loaded cores once
    # ended 5.3 degrees off where a flat 4 was asked; with it the last turn seen was 0.02-0.28
    # rad/s (0.2-0.4 degrees off). The allowance stays for a tick that comes late.
    last_turn = next((abs(w) for t, v, w in reversed(probe.cmds) if t <= t_reached and (v or w)), 0.0)
    coast = last_turn * 1.5 * NavConfig().dt_s         # the node's control period (its default)
    assert abs(math.remainder(th - goal[2], 2 * math.pi)) < math.radians(3) + coast, (th, last_turn)
    # odom is the robot's odometry (a gyro's noise and bias: not the truth, close to it after
    # 0.7 m); the truth is beside it on ~/ground_truth
    _, tx, ty, tth = probe.truth[-1]
    assert 0.0 < abs(math.remainder(th - tth, 2 * math.pi)) < math.radians(1) and math.hypot(x - tx, y - ty) < 0.01
    late = [c for c in probe.cmds if c[0] > t_reached + 0.3]
    assert late and all(v == 0.0 and w == 0.0 for _, v, w in late)
    # the node's own bag, closed on shutdown, holds what it did
    controller.send_signal(signal.SIGINT)
    assert controller.wait(timeout=10) == 0
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/cmd_vel"] > 20 and counts["/odom"] > 10 and counts["/ddmpc/predicted_path"] > 10


@pytest.mark.parametrize("order", ["odometry first", "goal first"])
def test_goal_is_planned_around_an_obstacle_on_a_map(graph, tmp_path, order):
    """Either message order: a goal that arrives before the first odometry is kept and planned
    from the pose once it is known (it once fell back to a straight line through the wall)."""
    start, probe = graph
    grid = tmp_path / "map.txt"
    # 0.1 m cells, 20 rows (the first line is the top row): a wall at x in [0.5, 0.6] m,
    # y in [0.1, 0.8] m, straight across the line from the start to the goal; 1.2 m above it
    # (the sim's laser sees the map's border too, and the planner keeps clear of it)
    rows = ["." * 20 for _ in range(20)]
    for j in range(12, 19):
        rows[j] = rows[j][:5] + "#" + rows[j][6:]
    grid.write_text("\n".join(rows) + "\n")
    bag = tmp_path / "plan.mcap"
    controller = start("ddmpc.adapters.ros2.controller_node", f"map_file:={grid}", "map_cell_size_m:=0.1",
                       "goal_position_tolerance_m:=0.05", f"bag_path:={bag}")
    # the sim's world is the map (its laser would otherwise show the wall gone, and rightly so)
    sim_args = ("ddmpc.adapters.ros2.sim_node", "initial_pose:=[0.25, 0.75, 0.0]", f"world_file:={grid}",
                "world_cell_size_m:=0.1")
    if order == "goal first":
        probe.spin_until(lambda: probe.goal_pub.get_subscription_count() > 0, 30, "the controller")
        _send_goal(probe, 1.0, 0.75, 0.0)
        probe.spin_until(lambda: probe.status and probe.status[-1]["_"] == "stale odometry", 30, "its status")
        start(*sim_args)
        probe.wait_for_graph()
    else:
        start(*sim_args)
        probe.wait_for_graph()
        _send_goal(probe, 1.0, 0.75, 0.0)
    probe.spin_until(lambda: probe.status and probe.status[-1]["_"] == "goal reached", 90, "goal reached")
    xy = np.array([(x, y) for _, x, y, _ in probe.odom])
    assert np.hypot(xy[-1, 0] - 1.0, xy[-1, 1] - 0.75) < 0.06
    crossing = xy[np.abs(xy[:, 0] - 0.55) < 0.03]
    # it went round an end of the wall with the burger's 0.105 m radius to spare
    assert len(crossing) and np.all((crossing[:, 1] > 0.8 + 0.105) | (crossing[:, 1] < 0.1 - 0.105))
    controller.send_signal(signal.SIGTERM)
    assert controller.wait(timeout=10) == 0
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts.get("/plan", 0) >= 1 and counts["/cmd_vel"] > 20


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_robot_with_a_zero_command_and_exit_0(graph, sig):
    start, probe = graph
    sim = start("ddmpc.adapters.ros2.sim_node")
    controller = start("ddmpc.adapters.ros2.controller_node")
    probe.wait_for_graph()
    _send_goal(probe, 3.0, 0.0, 0.0)                       # far away: the robot keeps driving
    probe.spin_until(lambda: any(v > 0.05 for _, v, _ in probe.cmds), 20, "motion")
    t_signal = time.monotonic()
    controller.send_signal(sig)
    probe.spin_until(lambda: controller.poll() is not None, 30, "the controller to exit")
    assert controller.returncode == 0
    probe.spin_until(lambda: time.monotonic() - t_signal > 0.5, 2, "late messages")
    after = [c for c in probe.cmds if c[0] > t_signal]
    assert after and after[-1][1:] == (0.0, 0.0), after[-3:]   # the last word is a stop
    sim.send_signal(sig)
    assert sim.wait(timeout=10) == 0


@pytest.mark.parametrize("param, field", [
    ("horizon:=0", "horizon"), ("horizon:=100000", "horizon"), ("horizon:=abc", "horizon"),
    ("dt_s:=0.0", "dt_s"), ("dt_s:=[1.0]", "dt_s"), ("odom_timeout_s:=-1.0", "odom_timeout_s"),
    ("controller:=nmcp-rti", "controller"), ("robot:=roomba", "robot"), ("weights.q:=[1.0]", "weights.q"),
    ("weights.r:=[-1.0, 1.0]", "weights.r"), ("map_file:=/nonexistent/map.txt", "map"),
    ("reference_speed_mps:=1e9", "reference_speed_mps"), ("cmd_vel_stamped:=3", "cmd_vel_stamped"),
    ("scan_mount_m:=[1.0]", "scan_mount_m"), ("scan_mount_m:=[1e9, 0.0]", "scan_mount_m"),
    ("replan_interval_s:=-1.0", "replan_interval_s"), ("map_margin_m:=1e9", "map_margin_m"), ("task:=gazebo", "task"),
    ("hacks:=turbo", "hacks"), ("sensing:=sonar", "sensing"),
    ("pose_source:=gps", "pose_source"), ("frame_id:=/", "frame_id"), ("robot_base_frame:=//", "robot_base_frame"),
    ("transform_timeout_s:=0.0", "transform_timeout_s"), ("movement_time_allowance_s:=-1.0",
                                                           "movement_time_allowance_s"),
    ("required_movement_radius_m:=1e9", "required_movement_radius_m"), ("failure_tolerance_s:=1e9",
                                                                        "failure_tolerance_s"),
    ("controller_id:=[1]", "controller_id"),
    # the parameters of the hostile-input and Nav2 work, Nav2's names included
    ("stamp_tolerance_s:=0.0", "stamp_tolerance_s"), ("odom_topic:='a b'", "odom_topic"),
    ("speed_limit_topic:=/", "speed_limit_topic"), ("publish_zero_velocity:=7", "publish_zero_velocity"),
    ("controller_frequency:=0.0", "controller_frequency"), ("failure_tolerance:=-5.0", "failure_tolerance"),
    ("transform_tolerance:=1e9", "transform_tolerance"), ("goal_checker_plugins:=['']", "goal_checker_plugins"),
    # moving obstacles (test_ros2_movers.py has the combinations)
    ("tracking:=3", "tracking"), ("tracking:=maybe", "tracking"),
    ("map_localisation:=3", "map_localisation"), ("map_localisation:=maybe", "map_localisation"),
    # delay compensation
    ("command_delay_s:=5.0", "command_delay_s"), ("command_delay_s:=soon", "command_delay_s"),
    ("mover_lookahead_s:=11.0", "mover_lookahead_s"), ("mover_lookahead_s:=-1.0", "mover_lookahead_s"),
    ("initial_pose_timeout_s:=1e9", "initial_pose_timeout_s"), ("initial_pose_timeout_s:=-1.0", "initial_pose_timeout_s"),
    ("max_turn_rate_radps:=-1.0", "max_turn_rate_radps"), ("max_turn_rate_radps:=1e9", "max_turn_rate_radps"),
    ("max_turn_rate_radps:=0.005", "max_turn_rate_radps"),
    ("max_reverse_speed_mps:=-1.0", "max_reverse_speed_mps"), ("max_reverse_speed_mps:=0.005", "max_reverse_speed_mps"),
])
def test_bad_parameters_at_start_up_are_one_line_and_exit_2(tmp_path, param, field):
    _assert_refused("controller", param, field)


@pytest.mark.parametrize("param, field", [("pose_source:=gps", "pose_source"), ("horizon:=0", "horizon")])
def test_the_lifecycle_server_refuses_bad_parameters_too(param, field):
    _assert_refused("controller", param, field, module="controller_server", program="controller-server")


@pytest.mark.parametrize("param, field", [
    ("world_file:=/nonexistent/map.yaml", "world_file"), ("world_index:=-1", "world_index"),
    ("obstacles:=[1.0, 2.0]", "obstacles"), ("obstacles:=[0.0, 0.0, 0.5]", "obstacles"),
    ("obstacles:=[1.0, 2.0, -0.5]", "obstacles"), ("obstacles:=[1, 2, 300]", "obstacles"),
    ("obstacles:=fast", "obstacles"), ("obstacles:=[true, false, true]", "obstacles"),
    ("laser:=velodyne", "laser"), ("laser_range_m:=1e9", "laser_range_m"),
    ("initial_pose:=[0.0, 0.0]", "initial_pose"), ("rate_hz:=0.0", "rate_hz"),
    ("plant:=gazebo", "plant"), ("publish_tf:=3", "publish_tf"),
    ("movers_rate_hz:=0.0", "movers_rate_hz"), ("movers_rate_hz:=fast", "movers_rate_hz"),
    ("localisation:=gps", "localisation"), ("localisation:=3", "localisation"),
])
def test_bad_sim_parameters_at_start_up_are_one_line_and_exit_2(tmp_path, param, field):
    _assert_refused("sim", param, field)


def _assert_refused(node: str, param: str, field: str, module: str | None = None, program: str | None = None):
    env = {**os.environ, "ROS_DOMAIN_ID": str(private_domain(7)), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    proc = subprocess.run([sys.executable, "-m", f"ddmpc.adapters.ros2.{module or node + '_node'}", "--ros-args",
                           "-p", param], capture_output=True, text=True, timeout=60, env=env)
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"ddmpc-ros2-{program or node}: error: {field}"), lines[0]


def test_path_is_tracked(graph):
    start, probe = graph
    start("ddmpc.adapters.ros2.sim_node")
    start("ddmpc.adapters.ros2.controller_node", "reference_speed_mps:=0.15")
    probe.wait_for_graph()
    s = np.linspace(0, 1.5, 60)
    pts = np.column_stack([s, 0.3 * np.sin(2.0 * s), np.zeros_like(s)])
    probe.plan_pub.publish(array_to_path(pts, "odom", probe.get_clock().now().to_msg()))
    t0 = time.monotonic()
    probe.spin_until(lambda: probe.status and probe.status[-1]["_"] == "goal reached", 60, "the end of the path")
    xy = np.array([(x, y) for t, x, y, _ in probe.odom if t > t0 + 3.0])   # after the initial turn
    cte = cross_track_errors_m(xy, pts[:, :2])
    assert cte.max() < 0.05 and np.sqrt(np.mean(cte ** 2)) < 0.02


def test_stale_odometry_stops_the_robot(graph):
    start, probe = graph
    sim = start("ddmpc.adapters.ros2.sim_node")
    start("ddmpc.adapters.ros2.controller_node", "odom_timeout_s:=0.5")
    probe.wait_for_graph()
    _send_goal(probe, 3.0, 0.0, 0.0)                       # far away: the robot keeps driving
    probe.spin_until(lambda: any(v > 0.05 for _, v, _ in probe.cmds), 20, "motion")
    sim.send_signal(signal.SIGINT)                          # odometry stops
    sim.wait(timeout=10)
    t_stop = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - t_stop > 2.0, 5, "two seconds")
    late = [c for c in probe.cmds if c[0] > t_stop + 0.5 + 0.3]
    assert late and all(v == 0.0 and w == 0.0 for _, v, w in late)
    assert probe.status[-1]["_"] == "stale odometry"


def test_weight_parameter_changes_at_run_time_without_rebuild(graph):
    start, probe = graph
    start("ddmpc.adapters.ros2.sim_node")
    # without the hacks the weights in use are the parameter's (the 'adaptive' hack blends from them)
    start("ddmpc.adapters.ros2.controller_node", "controller:=nmpc-ms", "hacks:=none")
    probe.wait_for_graph()
    _send_goal(probe, 1.0, 0.0, 0.0)
    probe.spin_until(lambda: probe.status and probe.status[-1].get("solver_builds") == "1", 20, "a solve")
    client = probe.create_client(SetParameters, "/ddmpc_controller/set_parameters")
    assert client.wait_for_service(timeout_sec=30)
    param = Parameter(name="weights.q", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                                             double_array_value=[50.0, 50.0, 0.5]))
    future = client.call_async(SetParameters.Request(parameters=[param]))
    probe.spin_until(future.done, 30, "the parameter service")
    assert future.result().results[0].successful
    probe.spin_until(lambda: probe.status[-1].get("weights.q") == "[50.0, 50.0, 0.5]", 30, "the new weights in use")
    assert probe.status[-1]["solver_builds"] == "1"
    bad = Parameter(name="weights.q", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                                           double_array_value=[1.0, -1.0]))
    future = client.call_async(SetParameters.Request(parameters=[bad]))
    probe.spin_until(future.done, 30, "the parameter service")
    assert not future.result().results[0].successful
    assert "weights.q" in future.result().results[0].reason
    # the other runtime parameters: out of range or of the wrong type, each rejected
    for name, value in (("reference_speed_mps", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1e9)),
                        ("odom_timeout_s", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.0)),
                        ("goal_position_tolerance_m", ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                     double_value=float("nan"))),
                        ("weights.r", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="fast")),
                        ("weights.q", ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,   # past what DAQP handles
                                                     double_array_value=[1e300, 1e300, 1e300])),
                        ("horizon", ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=50))):
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=value)]))
        probe.spin_until(future.done, 30, "the parameter service")
        assert not future.result().results[0].successful, name
    assert probe.status[-1]["weights.q"] == "[50.0, 50.0, 0.5]"     # still running, unchanged


def _room(cells_x: int, cells_y: int, cell_m: float):
    """An empty room with a one-cell wall round it."""
    from ddmpc.planning import from_array

    occ = np.zeros((cells_x, cells_y), dtype=bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    return from_array(occ, cell_m)


def test_an_obstacle_the_map_lacks_is_seen_by_the_laser_and_driven_round(graph, tmp_path):
    """The sim's world has a post that the controller's map (map_server YAML) lacks, beyond
    the laser's 1 m at the start and on the straight route to the goal: the scan shows it,
    the controller re-plans and reaches the goal without contact, as the sim's own check of
    its world says; its status shows the re-plan and the closest return."""
    from ddmpc.planning.mapfile import save_map_yaml

    start, probe = graph
    map_yaml = save_map_yaml(_room(32, 20, 0.1), tmp_path / "room.yaml")     # 3.2 x 2.0 m
    post = (1.9, 1.0, 0.15)
    sim_status = []
    probe.create_subscription(DiagnosticStatus, "/ddmpc_sim/status",
                              lambda m: sim_status.append({kv.key: kv.value for kv in m.values}), 50)
    start("ddmpc.adapters.ros2.sim_node", f"world_file:={map_yaml}", f"obstacles:=[{post[0]}, {post[1]}, {post[2]}]",
          "laser_range_m:=1.0", "initial_pose:=[0.4, 1.0, 0.0]")
    start("ddmpc.adapters.ros2.controller_node", f"map_file:={map_yaml}", "goal_position_tolerance_m:=0.05")
    probe.wait_for_graph()
    probe.spin_until(lambda: probe.status and int(probe.status[-1].get("scans", "0")) > 0, 20, "the first scan")
    _send_goal(probe, 2.8, 1.0, 0.0)
    probe.spin_until(lambda: probe.status and probe.status[-1]["_"] == "goal reached", 90, "goal reached")
    xy = np.array([(x, y) for _, x, y, _ in probe.odom])
    assert np.hypot(xy[-1, 0] - 2.8, xy[-1, 1] - 1.0) < 0.06
    assert np.min(np.hypot(xy[:, 0] - post[0], xy[:, 1] - post[1])) > post[2] + 0.105    # the burger's radius
    probe.spin_until(lambda: len(sim_status) > 0, 30, "the sim's status")
    assert sim_status[-1]["contact_steps"] == "0" and float(sim_status[-1]["min_clearance_m"]) > 0.0
    status = probe.status[-1]
    assert int(status["replans"]) >= 1, status
    assert float(status["closest_scan_m"]) < 1.0


def test_a_map_on_the_map_topic_is_planned_on(graph):
    """No map_file: the map comes on ``map`` (transient local, published before the controller
    starts, as map_server does); a goal behind a wall is planned round it."""
    from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from ddmpc.adapters.ros2.messages import grid_msg
    from ddmpc.planning import from_array

    start, probe = graph
    occ = np.zeros((20, 14), dtype=bool)
    occ[5, 1:9] = True                    # a wall at x in [0.5, 0.6] m, y in [0.1, 0.9] m
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
    pub = probe.create_publisher(OccupancyGridMsg, "map", latched)
    pub.publish(grid_msg(from_array(occ, 0.1), "odom", probe.get_clock().now().to_msg()))
    start("ddmpc.adapters.ros2.sim_node", "initial_pose:=[0.25, 0.5, 0.0]", "laser:=none")
    start("ddmpc.adapters.ros2.controller_node", "goal_position_tolerance_m:=0.05")
    probe.wait_for_graph()
    probe.spin_until(lambda: probe.status and "map_obstacles" in probe.status[-1], 20, "the map to arrive")
    _send_goal(probe, 1.0, 0.5, 0.0)
    probe.spin_until(lambda: probe.status and probe.status[-1]["_"] == "goal reached", 90, "goal reached")
    xy = np.array([(x, y) for _, x, y, _ in probe.odom])
    crossing = xy[np.abs(xy[:, 0] - 0.55) < 0.03]
    assert len(crossing) and np.all(crossing[:, 1] > 0.9 + 0.105)     # over the wall's open end


def test_the_physics_sim_publishes_its_scene_scan_and_stops_at_a_post(graph):
    """``plant:=mujoco``: the scan is cast in the physics scene (the post straight ahead at its
    distance from the burger's laser, mounted 3.2 cm behind the centre), and a robot driven
    at the post stops against it, touching (the kinematic plant would drive through): its true
    pose (``~/ground_truth``) held by the post."""
    pytest.importorskip("mujoco")
    from sensor_msgs.msg import LaserScan

    from ddmpc.adapters.ros2.messages import scan_from_msg

    start, probe = graph
    scans, sim_status = [], []
    probe.create_subscription(LaserScan, "scan", scans.append, rclpy.qos.qos_profile_sensor_data)
    probe.create_subscription(DiagnosticStatus, "/ddmpc_sim/status",
                              lambda m: sim_status.append({kv.key: kv.value for kv in m.values} | {"_": m.message}), 50)
    cmd = probe.create_publisher(Twist, "cmd_vel", 10)
    start("ddmpc.adapters.ros2.sim_node", "plant:=mujoco", "obstacles:=[1.0, 0.0, 0.15]", "initial_pose:=[0.0, 0.0, 0.0]")
    probe.spin_until(lambda: len(scans) > 0 and len(probe.odom) > 5, 30, "the physics sim's scan")
    scan = scan_from_msg(scans[-1])
    ahead = scan.ranges_m[np.argmin(np.abs(scan.angles_rad))]
    assert ahead == pytest.approx(1.0 - 0.15 + 0.032, abs=0.03)     # 1 cm noise, 1 degree beams
    forward = Twist()
    forward.linear.x = 0.2
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and not (sim_status and int(sim_status[-1]["contact_steps"]) > 0):
        cmd.publish(forward)
        probe.executor_.spin_once(timeout_sec=0.05)
    assert sim_status and int(sim_status[-1]["contact_steps"]) > 0, sim_status[-1:]
    for _ in range(20):                                   # keep pushing: the post holds it
        cmd.publish(forward)
        probe.executor_.spin_once(timeout_sec=0.05)
    x = probe.truth[-1][1]
    # the chassis (a 0.148 m square) is truly against the post's face at 0.85 m; its odometry, the
    # wheels spinning against the post, believes it went on (odom is what a robot's encoders say)
    assert 0.85 - 0.074 - 0.03 < x < 0.85 - 0.074 + 0.01, x
    assert probe.odom[-1][1] >= x - 0.005
