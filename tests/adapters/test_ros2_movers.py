"""Moving obstacles on a live ROS 2 graph: the sim node with a DynaBARN world whose one mover
crosses ahead of the robot at constant velocity, the controller tracking it from the scans.

Separate processes on a private domain with localhost discovery; every process is started and
ended by its own handle; every wait is on messages, with a deadline (and a 120 s limit on the
test), so a hung graph fails the test instead of hanging CI."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("visualization_msgs")

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.node import Node  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from tests.adapters.rosgraph import private_domain, ros_graph, spin_until  # noqa: E402

pytestmark = pytest.mark.timeout(120)

#: the mover: radius 0.25 m, from (1.5, -2.5) along +y at 0.5 m/s (across the robot's way to
#: (3, 0) 1.5 m ahead of its start, 5 s after the sim starts), for 30 s
MOVER_START = (1.5, -2.5)
MOVER_VELOCITY = (0.0, 0.5)
MOVER_RADIUS_M = 0.25


def _world(path) -> str:
    """A DynaBARN-format file with world 300: no walls near the robot (two posts 6 m away fix the
    map's extent, out of the burger's 3.5 m laser), the one mover."""
    x0, y0 = MOVER_START
    vx, vy = MOVER_VELOCITY
    world = {"index": 300, "start": [0.0, 0.0, 0.0], "goal": [3.0, 0.0],
             "walls": [{"center": [-3.0, -5.5], "size": [0.2, 0.2]}, {"center": [7.0, 5.5], "size": [0.2, 0.2]}],
             "movers": [{"radius_m": MOVER_RADIUS_M, "period_s": 30.0,
                         "keyframes": [[0.0, x0, y0], [30.0, x0 + 30 * vx, y0 + 30 * vy]]}]}
    path.write_text(json.dumps({"worlds": [world]}))
    return str(path)


@pytest.fixture
def graph(tmp_path, monkeypatch):
    """Start processes on a private domain; yields (start, probe); ends them all afterwards."""
    with ros_graph(tmp_path, monkeypatch, Probe, salt=11) as g:
        yield g


def _stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _cylinders(msg: MarkerArray):
    """``(stamp_s, frame, [(ns, x, y, r), ...])`` of a marker array's cylinders."""
    cyl = [m for m in msg.markers if m.type == Marker.CYLINDER and m.action == Marker.ADD]
    stamp = _stamp_s(msg.markers[0].header) if msg.markers else math.nan
    frame = msg.markers[0].header.frame_id if msg.markers else ""
    return stamp, frame, [(m.ns, m.pose.position.x, m.pose.position.y, 0.5 * m.scale.x) for m in cyl]


class Probe(Node):
    """The test's own node: sends the goal; records odometry, the true movers, the tracks, the status."""

    def __init__(self, context):
        super().__init__("probe", context=context)
        self.executor_ = rclpy.executors.SingleThreadedExecutor(context=context)
        self.executor_.add_node(self)
        self.odom, self.movers, self.tracks, self.status, self.sim_status = [], [], [], [], []
        self.create_subscription(Odometry, "odom", lambda m: self.odom.append(m.pose.pose.position.x), 50)
        self.create_subscription(MarkerArray, "/ddmpc_sim/movers", lambda m: self.movers.append(_cylinders(m)), 50)
        self.create_subscription(MarkerArray, "/ddmpc_controller/tracks", lambda m: self.tracks.append(_cylinders(m)),
                                 50)
        self.create_subscription(DiagnosticStatus, "/ddmpc_controller/status",
                                 lambda m: self.status.append({kv.key: kv.value for kv in m.values} | {"_": m.message}),
                                 50)
        self.create_subscription(DiagnosticStatus, "/ddmpc_sim/status",
                                 lambda m: self.sim_status.append({kv.key: kv.value for kv in m.values}), 50)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", 10)

    spin_until = spin_until


def _truth_at(movers, t_s: float):
    """The true mover's position at ``t_s``, linear between the two ``~/movers`` messages round
    it (None unless both are within 0.2 s)."""
    before = [(t, c) for t, _, c in movers if t <= t_s and c]
    after = [(t, c) for t, _, c in movers if t >= t_s and c]
    if not before or not after or t_s - before[-1][0] > 0.2 or after[0][0] - t_s > 0.2:
        return None
    (ta, ca), (tb, cb) = before[-1], after[0]
    a, b = np.array(ca[0][1:3]), np.array(cb[0][1:3])
    w = 0.0 if tb == ta else (t_s - ta) / (tb - ta)
    return a + w * (b - a)


def _matched(probe):
    """``[(stamp_s, error_m)]``: each ``~/tracks`` message with a moving track, the distance of
    its nearest moving track to the truth at the message's stamp."""
    out = []
    for t, _, cylinders in probe.tracks:
        moving = [(x, y) for ns, x, y, _ in cylinders if ns == "tracks/moving"]
        truth = _truth_at(probe.movers, t) if moving else None
        if truth is not None:
            out.append((t, min(math.hypot(x - truth[0], y - truth[1]) for x, y in moving)))
    return out


def test_a_crossing_mover_is_tracked_where_it_truly_is(graph, tmp_path):
    start, probe = graph
    world = _world(tmp_path / "crossing.json")
    # the controller first (its solver takes a while), then the sim, whose movers start with it
    start("ddmpc.adapters.ros2.controller_node", "sensing:=lidar", "tracking:=true")
    probe.spin_until(lambda: probe.status and probe.status[-1]["_"] == "stale odometry", 60, "the controller")
    start("ddmpc.adapters.ros2.sim_node", f"world_file:={world}", "world_index:=300", "movers_rate_hz:=20.0")
    probe.spin_until(lambda: len(probe.odom) > 5 and probe.goal_pub.get_subscription_count() > 0
                     and not probe.status[-1]["_"].startswith("stale"), 30, "the sim and the controller")
    goal = PoseStamped()
    goal.header.frame_id = "odom"
    goal.pose.position.x, goal.pose.orientation.w = 3.0, 1.0
    probe.goal_pub.publish(goal)
    # the truth: one cylinder of the mover's radius, in the sim's frame, moving as the file says
    probe.spin_until(lambda: len(probe.movers) >= 3, 30, "the true movers on ~/movers")
    t, frame, cylinders = probe.movers[-1]
    assert frame == "odom" and len(cylinders) == 1 and abs(cylinders[0][3] - MOVER_RADIUS_M) < 1e-6
    # ten scans' tracks with a mover matched to the truth at their stamps
    probe.spin_until(lambda: len(_matched(probe)) >= 10, 40, "a moving track on ~/tracks")
    matched = _matched(probe)
    errors = np.array([e for _, e in matched])
    assert probe.tracks[-1][1] == "odom"
    # once judged a mover (from its third scan), the track stays within 0.3 m of the truth
    assert np.all(errors[-5:] < 0.3), errors
    assert np.median(errors) < 0.3, errors
    # the truth's own velocity is as the file says (the sim's clock moves the movers)
    (ta, _, ca), (tb, _, cb) = probe.movers[0], probe.movers[-1]
    v = (np.array(cb[0][1:3]) - np.array(ca[0][1:3])) / (tb - ta)
    assert np.allclose(v, MOVER_VELOCITY, atol=0.05), v
    probe.spin_until(lambda: any(int(s.get("movers", 0)) >= 1 for s in probe.status), 30, "movers on ~/status")
    assert any(int(s.get("tracks", 0)) >= 1 for s in probe.status)
    assert probe.sim_status and probe.sim_status[-1]["movers"] == "1"


@pytest.mark.parametrize("node, params, field", [
    ("controller", ["sensing:=none", "tracking:=true"], "tracking"),
    ("controller", ["task:=dynabarn", "sensing:=none"], "tracking"),       # DynaBARN's set-up tracks
    ("sim", ["world_index:=7"], "world_file"),                             # not one of the file's worlds
    ("sim", ["world_index:=300", "localisation:=gps"], "localisation"),
])
def test_bad_combinations_at_start_up_are_one_line_and_exit_2(tmp_path, node, params, field):
    world = _world(tmp_path / "crossing.json")
    if node == "sim":
        params = [f"world_file:={world}", *params]
    env = {**os.environ, "ROS_DOMAIN_ID": str(private_domain(11)), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    proc = subprocess.run([sys.executable, "-m", f"ddmpc.adapters.ros2.{node}_node", "--ros-args",
                           *[a for kv in params for a in ("-p", kv)]], capture_output=True, text=True, timeout=60,
                          env=env)
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"ddmpc-ros2-{node}: error: {field}"), lines[0]


def test_task_dynabarn_tracks_with_the_longer_horizon():
    """``task:=dynabarn`` is DynaBARN's set-up: tracking on, its horizon (the parameters' defaults)."""
    from ddmpc.adapters.ros2.controller_node import ControllerCore
    from ddmpc.navigation.tasks import DYNABARN_HORIZON

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[2] / "docs" / "hooks"))
    from gen_ros_params import _Recorder

    class Node(_Recorder, ControllerCore):
        """The docs' stand-in for a node (no graph), with ``task:=dynabarn`` given."""

        def declare_parameter(self, name, default, descriptor):
            value = super().declare_parameter(name, default, descriptor)
            return type(value)("dynabarn") if name == "task" else value

    node = Node()
    node._declare()
    assert node.nav_cfg.sensing.tracking and node.nav_cfg.sensing.mode == "lidar"
    assert node.nav_cfg.horizon == DYNABARN_HORIZON


def test_the_sims_contact_check_and_laser_take_the_movers_where_they_are(tmp_path):
    """In process, no graph: a robot parked on the mover's line, facing it, is clear at the
    start and touched 5 s later (the contact check at that time); 3 s in, the laser sees the
    mover 1 m ahead."""
    from rclpy.parameter import Parameter

    from ddmpc.adapters.ros2.sim_node import SimNode

    world = _world(tmp_path / "crossing.json")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=private_domain(11))
    try:
        node = SimNode(context=context, parameter_overrides=[
            Parameter("world_file", value=world), Parameter("world_index", value=300),
            Parameter("initial_pose", value=[1.5, 0.0, -math.pi / 2]), Parameter("publish_tf", value=False)])
        try:
            state = np.array([1.5, 0.0, -math.pi / 2])
            crossing_ns = node.t0_ns + int(5e9)        # the mover's centre on the robot's
            assert node.clearance_m(state, node.t0_ns) > 2.0
            assert node.clearance_m(state, crossing_ns) < 0.0
            angles = node.laser.angles_rad()          # the beam straight ahead, towards the mover
            beam = int(np.argmin(np.abs(np.remainder(angles + math.pi, 2 * math.pi) - math.pi)))
            scan = node.plant.scan(node.laser_world, node.laser, node.movers_time_s(node.t0_ns + int(3e9)))
            # 3 s in, the mover's centre is 1 m ahead (its near side 0.75 m, the laser mounted 3 cm back)
            assert abs(scan.ranges_m[beam] - (1.0 - MOVER_RADIUS_M + 0.032)) < 0.02, scan.ranges_m[beam]
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.slow
def test_the_physics_sim_moves_the_movers_on_its_own_clock_into_a_parked_robot(tmp_path):
    """In process, no graph, ``plant:=mujoco``: the movers are mocap bodies on the plant's clock
    (its steps, whatever the node's load): a robot parked on the mover's line is untouched
    for the first 3 s of steps and touched by 6 s; the laser, on the same clock, sees the
    mover 1 m ahead at 3 s; the odometry of a robot standing still stays at its start."""
    pytest.importorskip("mujoco")
    from rclpy.parameter import Parameter

    from ddmpc.adapters.ros2.sim_node import SimNode

    world = _world(tmp_path / "crossing.json")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=private_domain(11))
    try:
        node = SimNode(context=context, parameter_overrides=[
            Parameter("world_file", value=world), Parameter("world_index", value=300), Parameter("plant", value="mujoco"),
            Parameter("robot", value="burger"), Parameter("laser", value="burger"),
            Parameter("initial_pose", value=[1.5, 0.0, -math.pi / 2]), Parameter("publish_tf", value=False)])
        try:
            steps_per_s = int(round(1.0 / node.plant.dt_s))
            for _ in range(3 * steps_per_s):
                node.plant.apply(np.zeros(2))
            assert node.plant.pop_contacts() == 0 and node.movers_time_s(0) == pytest.approx(3.0)
            angles = node.laser.angles_rad()
            beam = int(np.argmin(np.abs(np.remainder(angles + math.pi, 2 * math.pi) - math.pi)))
            scan = node.plant.scan(node.laser_world, node.laser, node.movers_time_s(0))
            assert abs(scan.ranges_m[beam] - (1.0 - MOVER_RADIUS_M - node.laser.mount_m[0])) < 0.05, scan.ranges_m[beam]
            for _ in range(3 * steps_per_s):
                node.plant.apply(np.zeros(2))
            assert node.plant.contact_steps > 0 and node.plant.contacts[0].obstacle.startswith("mover_")
            assert node.plant.contacts[0].time_s > 3.0
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
