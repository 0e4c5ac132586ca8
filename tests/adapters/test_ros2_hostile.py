"""The controller node on a live graph under floods of malformed and extreme messages, at the
sensors' own rates: it stays alive, no bad input moves the robot, the control tick keeps its
rate, memory stays flat, and a valid goal afterwards is reached. The same for the lifecycle
(Nav2) node's ``follow_path`` goals. (Each kind, one at a time and in-process:
``test_hostile.py``.)"""

import array
import math
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg  # noqa: E402
from nav_msgs.msg import Odometry, Path  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import LaserScan  # noqa: E402

from ddmpc.adapters.ros2.controller_node import MAX_PLAN_POSES  # noqa: E402
from ddmpc.adapters.ros2.messages import array_to_path  # noqa: E402
from tests.adapters.test_ros2 import _send_goal, graph  # noqa: E402,F401 - the fixture

pytestmark = pytest.mark.timeout(180)

SIM, CONTROLLER = "ddmpc.adapters.ros2.sim_node", "ddmpc.adapters.ros2.controller_node"


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024.0


def _rate_hz(stamps, t0, t1) -> tuple[float, float]:
    """Commands per second in ``[t0, t1)`` and the longest gap between two (s)."""
    ts = np.array([t for t in stamps if t0 <= t < t1])
    return len(ts) / (t1 - t0), float(np.max(np.diff(ts))) if len(ts) > 1 else math.inf


class Flood:
    """What the probe publishes, each at its rate: the sensors' own (scans 20 Hz, odometry
    50 Hz), the planner's (1 Hz) and a person's clicks (10 Hz)."""

    def __init__(self, probe) -> None:
        self.probe = probe
        self.scan_pub = probe.create_publisher(LaserScan, "scan", 10)
        self.odom_pub = probe.create_publisher(Odometry, "odom", 10)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
        self.map_pub = probe.create_publisher(OccupancyGridMsg, "map", latched)      # as map_server's
        self.scan = LaserScan(angle_min=-math.pi, angle_increment=2 * math.pi / 20_000, range_min=0.1,
                              range_max=999.5)
        self.scan.angle_max = -math.pi + self.scan.angle_increment * 19_999
        self.scan.header.frame_id = "base_scan"
        self.scan.ranges = array.array("f", [999.0] * 20_000)     # 20000 beams of 999 m: valid, and heavy
        n = MAX_PLAN_POSES
        line = np.column_stack([np.linspace(0, 5, n), np.zeros(n), np.zeros(n)])
        # serialized once: the probe's own conversion would pause it, not the controller
        self.long_plan = serialize_message(array_to_path(np.vstack([line, [[6.0, 0.0, 0.0]]]), "odom",
                                                         probe.get_clock().now().to_msg()))
        nan_plan = line.copy()
        nan_plan[-1, 0] = math.nan                              # read to its last pose, then refused
        self.nan_plan = serialize_message(array_to_path(nan_plan, "odom", probe.get_clock().now().to_msg()))
        self.bad_map = OccupancyGridMsg()
        self.bad_map.header.frame_id = "odom"
        self.bad_map.info.resolution, self.bad_map.info.width, self.bad_map.info.height = 0.05, 1000, 1000
        self.bad_map.info.origin.position.x = math.nan
        self.bad_map.data = array.array("b", bytes(1_000_000))
        self.bad_map = serialize_message(self.bad_map)
        self.k = 0

    def _odometry(self) -> Odometry:
        m = Odometry()
        m.header.frame_id = "odom"
        m.header.stamp = self.probe.get_clock().now().to_msg()
        kind = self.k % 4
        if kind == 0:
            m.pose.pose.orientation.w = 0.0                      # a zero quaternion
        elif kind == 1:
            m.pose.pose.position.x, m.pose.pose.orientation.w = 1e6, 1.0   # a jump of 1e6 m
        elif kind == 2:
            m.header.stamp.sec += 3600                           # an hour ahead
            m.pose.pose.orientation.w = 1.0
        else:
            m.pose.pose.position.y = math.nan
        return m

    def run(self, duration_s: float) -> None:
        t0 = time.monotonic()
        due = {"scan": t0, "odom": t0, "goal": t0, "slow": t0}
        periods = {"scan": 0.05, "odom": 0.02, "goal": 0.1, "slow": 1.0}
        while time.monotonic() - t0 < duration_s:
            now = time.monotonic()
            for name, at in due.items():
                if now < at:
                    continue
                due[name] = at + periods[name]
                self.k += 1
                if name == "scan":
                    self.scan.header.stamp = self.probe.get_clock().now().to_msg()
                    self.scan_pub.publish(self.scan)
                elif name == "odom":
                    self.odom_pub.publish(self._odometry())
                elif name == "goal":
                    g = PoseStamped()
                    g.header.frame_id = "odom"
                    g.pose.position.x = math.nan if self.k % 2 else 1e9
                    g.pose.orientation.w = 1.0
                    self.probe.goal_pub.publish(g)
                else:
                    self.probe.plan_pub.publish(self.long_plan)
                    self.probe.plan_pub.publish(self.nan_plan)
                    self.map_pub.publish(self.bad_map)
            self.probe.executor_.spin_once(timeout_sec=0.002)


def test_floods_of_bad_input_move_nothing_starve_no_tick_and_a_goal_is_reached_after(graph):  # noqa: F811
    start, probe = graph
    start(SIM, "robot:=burger")
    controller = start(CONTROLLER, "robot:=burger", "goal_position_tolerance_m:=0.05")
    flood = Flood(probe)                         # built before: the probe then spins without pause
    probe.wait_for_graph()
    t_up = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - t_up > 1.0, 2, "the queues drained")
    t0 = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - t0 > 3.0, 5, "a quiet baseline")
    base_hz, _ = _rate_hz([c[0] for c in probe.cmds], t0, time.monotonic())
    assert base_hz > 8.0                         # 1 / dt_s = 10 Hz, idle commands included

    flood.run(1.5)                               # warm-up: the first heavy scan, the first refusals
    rss_start, t_flood = _rss_mb(controller.pid), time.monotonic()
    flood.run(8.0)
    t_end = time.monotonic()
    rss_end = _rss_mb(controller.pid)
    assert controller.poll() is None, "the controller died under the flood"
    flood_hz, gap_s = _rate_hz([c[0] for c in probe.cmds], t_flood, t_end)
    print(f"idle {base_hz:.2f} Hz; flood {flood_hz:.2f} Hz, longest gap {gap_s:.3f} s, "
          f"memory {rss_start:.1f} -> {rss_end:.1f} MB")
    assert flood_hz >= 0.8 * base_hz, f"the tick fell from {base_hz:.1f} Hz to {flood_hz:.1f} Hz"
    assert gap_s < 0.35, f"a {gap_s:.2f} s gap between commands"
    assert not [c for c in probe.cmds if c[0] > t0 and (c[1] != 0.0 or c[2] != 0.0)], "bad input moved the robot"
    assert rss_end - rss_start < 25.0, f"memory grew {rss_end - rss_start:.1f} MB in 8 s"
    probe.spin_until(lambda: probe.status and int(probe.status[-1].get("refused_plan", 0)) > 0, 30, "a status")
    last = probe.status[-1]
    for topic in ("odom", "goal_pose", "plan", "map"):
        assert int(last[f"refused_{topic}"]) > 0, topic
    assert int(last["scans_thinned"]) > 50 and last["callback_errors"] == "0"

    _send_goal(probe, 0.5, 0.0, 0.0)             # a valid goal afterwards is reached
    probe.spin_until(lambda: probe.status and probe.status[-1]["_"] == "goal reached", 60, "goal reached")
    _, x, y, _ = probe.odom[-1]
    assert math.hypot(x - 0.5, y) < 0.06


def test_follow_path_goals_that_cannot_be_followed_abort_and_stop_the_robot(graph):  # noqa: F811
    """Through the lifecycle (Nav2) node: paths of 0 and 100000 poses, a NaN pose, a frame it
    does not have, a stamp an hour ahead: each aborted with INVALID_PATH, nothing driven, the
    node alive. One that preempts a running goal stops the robot. A one-pose path is a goal
    to drive to. A valid goal afterwards succeeds."""
    pytest.importorskip("nav2_msgs.action", reason="run ddmpc-ros2-interfaces (make test does)")
    from lifecycle_msgs.msg import Transition
    from nav2_msgs.action import FollowPath

    from tests.adapters.test_nav2 import STATUS_ABORTED, STATUS_OK, Nav2Client, _transition, straight

    start, probe = graph
    start(SIM, "robot:=burger")
    server = start("ddmpc.adapters.ros2.controller_server", "robot:=burger", "goal_position_tolerance_m:=0.03")
    probe.spin_until(lambda: len(probe.odom) > 5, 30, "the sim")
    for t in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        assert _transition(probe, "controller_server", t)
    nav2 = Nav2Client(probe)
    nav2.wait_for_server()
    t_start = time.monotonic()

    def moved_since(t):
        return [c for c in probe.cmds if c[0] > t and (c[1] != 0.0 or c[2] != 0.0)]

    n = 100_000
    huge = array_to_path(np.column_stack([np.linspace(0, 5, n), np.zeros(n), np.zeros(n)]), "odom",
                         rclpy.time.Time().to_msg())
    nan_path = straight(0.0, 1.0)
    nan_path.poses[5].pose.position.y = math.nan
    future = straight(0.0, 1.0)
    future.header.stamp.sec = int(time.time()) + 3600
    for name, path in (("empty", Path(header=straight(0.0, 1.0).header)), ("100000 poses", huge),
                       ("a NaN pose", nan_path), ("another frame", straight(0.0, 1.0, frame="map")),
                       ("an hour ahead", future)):
        # rclpy deserialises a 100000-pose goal at ~50 us a pose before the server sees it
        status, result = nav2.result(nav2.send(path, timeout_s=60), 30)
        assert status == STATUS_ABORTED and result.error_code == FollowPath.Result.INVALID_PATH, name
    assert server.poll() is None and not moved_since(t_start)

    # an invalid goal preempting a running one: both end, the robot stops
    running = nav2.send(straight(0.0, 3.0, n=60))
    probe.spin_until(lambda: moved_since(t_start), 20, "motion")
    bad = nav2.send(nan_path)
    assert nav2.result(running, 10)[0] == STATUS_ABORTED and nav2.result(bad, 10)[0] == STATUS_ABORTED
    t_bad = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - t_bad > 1.5, 3, "")
    assert not moved_since(t_bad + 0.3), "the robot drove on with no goal active"

    x0 = probe.odom[-1][1]
    one = array_to_path(np.array([[x0 + 0.3, 0.0, 0.0]]), "odom", rclpy.time.Time().to_msg())
    assert nav2.result(nav2.send(one), 60)[0] == STATUS_OK
    assert abs(probe.odom[-1][1] - (x0 + 0.3)) < 0.05
    assert nav2.result(nav2.send(straight(x0 + 0.3, x0 + 0.8)), 60)[0] == STATUS_OK
