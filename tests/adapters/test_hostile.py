"""The controller node under malformed and hostile messages, in-process: each kind is refused
(counted on ``~/status``, the field named) or used correctly, never turned into a pose, an
obstacle, free space or motion; no exception from a callback ends the node; a valid goal
afterwards is driven. The same on a live graph, with floods: ``test_ros2_hostile.py``."""

import math

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time as TimeMsg  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rclpy.time import Time  # noqa: E402
from sensor_msgs.msg import LaserScan  # noqa: E402

from ddmpc.adapters.ros2.controller_node import MAX_PLAN_POSES, ControllerNode  # noqa: E402
from ddmpc.adapters.ros2.messages import array_to_path, grid_msg, odometry_msg  # noqa: E402
from ddmpc.planning import from_array  # noqa: E402
from tests.adapters.rosgraph import in_process_domain  # noqa: E402

pytestmark = pytest.mark.timeout(120)

START = np.array([1.0, 1.0, 0.0])


class Clock:
    """The node's clock: set by the test."""

    def __init__(self) -> None:
        self.ns = 1_000_000_000_000

    def now(self) -> Time:
        return Time(nanoseconds=self.ns)


class Harness:
    """A controller node (burger, no map: the robot's own map grows round it) whose clock,
    odometry and commands the test drives."""

    def __init__(self, node: ControllerNode) -> None:
        self.node = node
        self.clock = Clock()
        node.get_clock = lambda: self.clock
        self.cmds: list[tuple[float, float]] = []
        node._publish = lambda v, w: self.cmds.append((v, w))
        self.pose = START.copy()

    def stamp(self, dt_s: float = 0.0) -> TimeMsg:
        ns = self.clock.ns + int(dt_s * 1e9)
        return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def odom(self, pose=None):
        return odometry_msg(self.pose if pose is None else pose, 0.0, 0.0, "odom", "base_footprint", self.stamp())

    def ticks(self, n: int = 3) -> list[tuple[float, float]]:
        """``n`` ticks 0.1 s apart, each after a good odometry message; the commands they sent."""
        first = len(self.cmds)
        for _ in range(n):
            self.clock.ns += 100_000_000
            self.node._on_odom(self.odom())
            self.node.tick_at(self.clock.ns)
        return self.cmds[first:]

    def goal(self, x, y, yaw=0.0, frame="odom", stamp=None) -> PoseStamped:
        g = PoseStamped()
        g.header.frame_id = frame
        g.header.stamp = self.stamp() if stamp is None else stamp
        g.pose.position.x, g.pose.position.y = float(x), float(y)
        g.pose.orientation.z, g.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        return g


@pytest.fixture
def harness():
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=in_process_domain("test_hostile"))
    node = ControllerNode(context=context, parameter_overrides=[Parameter("robot", value="burger")])
    h = Harness(node)
    try:
        h.ticks(2)
        yield h
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def _moves(cmds) -> bool:
    return any(abs(v) > 1e-6 or abs(w) > 1e-6 for v, w in cmds)


def _drives_a_valid_goal_afterwards(h: Harness) -> None:
    h.node._on_goal(h.goal(START[0] + 0.5, START[1]))
    assert h.node.navigator.tracking is not None, "a valid goal after the hostile input was not taken"
    assert _moves(h.ticks(3))
    h.node.navigator.cancel()


def _scan(n=360, a0=-math.pi, inc=None, a_max=None, frame="base_scan", r=2.0, stamp=None) -> LaserScan:
    inc = 2 * math.pi / n if inc is None else inc
    m = LaserScan(angle_min=a0, angle_increment=inc, angle_max=a0 + inc * (n - 1) if a_max is None else a_max,
                  range_min=0.12, range_max=3.5, ranges=[float(r)] * n)
    m.header.frame_id = frame
    if stamp is not None:
        m.header.stamp = stamp
    return m


def _odom_with(h: Harness, change):
    msg = h.odom()
    change(h, msg)
    return msg


ODOM_CASES = {
    "a zero quaternion": lambda h, m: setattr(m.pose.pose, "orientation", type(m.pose.pose.orientation)(w=0.0)),
    "a NaN position": lambda h, m: setattr(m.pose.pose.position, "x", math.nan),
    "a jump of 1e6 m": lambda h, m: setattr(m.pose.pose.position, "x", 1e6),
    "a position past 1e6 m": lambda h, m: setattr(m.pose.pose.position, "y", 5e7),
    "a stamp an hour ahead": lambda h, m: setattr(m.header, "stamp", h.stamp(3600.0)),
    "a stamp an hour old": lambda h, m: setattr(m.header, "stamp", h.stamp(-3600.0)),
    "a stamp going backwards": lambda h, m: setattr(m.header, "stamp", h.stamp(-0.5)),
    "another frame": lambda h, m: setattr(m.header, "frame_id", "map"),
}


@pytest.mark.parametrize("case", list(ODOM_CASES))
def test_bad_odometry_is_refused_and_never_becomes_the_pose(harness, case):
    h = harness
    before = h.node.state.copy()
    h.clock.ns += 20_000_000
    h.node._on_odom(_odom_with(h, ODOM_CASES[case]))
    assert h.node.refused["odom"] == 1, case
    np.testing.assert_array_equal(h.node.state, before)
    assert not _moves(h.ticks(3))
    _drives_a_valid_goal_afterwards(h)


def test_a_non_unit_quaternion_is_normalised(harness):
    h = harness
    msg = h.odom([1.0, 1.0, 0.8])
    q = msg.pose.pose.orientation
    q.z, q.w = q.z * 7.0, q.w * 7.0
    h.clock.ns += 20_000_000
    h.node._on_odom(msg)
    assert h.node.refused["odom"] == 0 and h.node.state[2] == pytest.approx(0.8)


def test_an_odometry_jump_that_persists_is_a_reset_and_drops_the_goal(harness):
    h = harness
    h.node._on_goal(h.goal(START[0] + 2.0, START[1]))
    assert h.node.navigator.tracking is not None
    far = np.array([40.0, -30.0, 0.0])
    for _ in range(10):                              # 0.6 s of the new place, past odom_timeout_s (0.5 s)
        h.clock.ns += 60_000_000
        h.node._on_odom(h.odom(far))
    assert h.node.refused["odom"] >= 5
    np.testing.assert_array_equal(h.node.state, far)
    assert h.node.navigator.tracking is None         # the goal was in the old frame: dropped
    h.pose = far
    assert not _moves(h.ticks(3))


SCAN_CASES = {
    "180 beams where the angles say 360": dict(n=180, inc=2 * math.pi / 360, a_max=math.pi - 2 * math.pi / 360),
    "angle_min above angle_max": dict(a0=1.0, a_max=-1.0, n=100, inc=0.01),
    "a NaN angle_max": dict(a_max=math.nan),
    "a zero increment": dict(inc=0.0, a_max=-math.pi),
    "a stamp an hour ahead": "future",
    "a stamp an hour old": "old",
    "another frame": dict(frame="laser_link"),
}


@pytest.mark.parametrize("case", list(SCAN_CASES))
def test_bad_scans_are_refused_and_never_become_obstacles_or_free_space(harness, case):
    h = harness
    kw = SCAN_CASES[case]
    if kw == "future":
        kw = dict(stamp=h.stamp(3600.0))
    elif kw == "old":
        kw = dict(stamp=h.stamp(-3600.0))
    pc = h.node.navigator.perceiver
    known_before = pc.live.known.sum() if pc is not None else 0
    h.node._on_scan(_scan(**kw))
    assert h.node.refused["scan"] == 1, case
    pc = h.node.navigator.perceiver
    assert (pc.live.known.sum() if pc is not None else 0) == known_before      # the map is untouched
    assert not _moves(h.ticks(2))
    _drives_a_valid_goal_afterwards(h)


def test_a_huge_scan_is_thinned_not_refused_and_its_obstacles_kept(harness):
    h = harness
    n = 20_000
    r = np.full(n, 999.0)
    r[n // 2 - 80:n // 2 + 80] = 1.0                  # a 5 cm post 1 m ahead: 160 of the 20000 beams
    msg = _scan(n=n, r=999.0)
    msg.range_max = 999.5
    msg.ranges = r.astype(np.float32).tolist()
    h.node._on_scan(msg)
    assert h.node.refused["scan"] == 0 and h.node.scans_thinned == 1
    live = h.node.navigator.perceiver.live
    post = np.floor((START[:2] + [1.0, 0.0] - live.origin_m) / live.cell_size_m).astype(int)
    assert live.occupied[post[0] - 2:post[0] + 3, post[1] - 2:post[1] + 3].any()


def _map_msg(h: Harness, change=None) -> OccupancyGridMsg:
    grid = from_array(np.zeros((40, 40), dtype=bool), 0.05, origin_m=(0.0, 0.0))
    msg = grid_msg(grid, "odom", h.stamp())
    if change is not None:
        change(msg)
    return msg


MAP_CASES = {
    "a NaN origin": lambda m: setattr(m.info.origin.position, "x", math.nan),
    "a NaN orientation": lambda m: setattr(m.info.origin.orientation, "w", math.nan),
    "cell values past 100": lambda m: setattr(m, "data", [127] * len(m.data)),
    "cell values below -1": lambda m: setattr(m, "data", [-100] * len(m.data)),
    "a data length that is not width x height": lambda m: setattr(m, "data", [0] * 5),
    "another frame": lambda m: setattr(m.header, "frame_id", "map"),
}


@pytest.mark.parametrize("case", list(MAP_CASES))
def test_bad_maps_are_refused(harness, case):
    h = harness
    live_before = h.node.navigator.perceiver.live if h.node.navigator.perceiver else None
    h.node._on_map(_map_msg(h, MAP_CASES[case]))
    assert h.node.refused["map"] == 1, case
    assert (h.node.navigator.perceiver.live if h.node.navigator.perceiver else None) is live_before
    _drives_a_valid_goal_afterwards(h)


GOAL_CASES = {
    "a NaN position": dict(x=math.nan, y=1.0),
    "1e9 m away": dict(x=1e9, y=1.0),
    "1e5 m away (past what the robot's map can cover)": dict(x=1e5, y=1.0),
    "a zero quaternion": "zero-q",
    "a stamp an hour ahead": "future",
    "another frame": dict(x=2.0, y=1.0, frame="map"),
}


@pytest.mark.parametrize("case", list(GOAL_CASES))
def test_bad_goals_are_refused_and_never_driven_to(harness, case):
    h = harness
    kw = GOAL_CASES[case]
    if kw == "zero-q":
        g = h.goal(2.0, 1.0)
        g.pose.orientation.z = g.pose.orientation.w = 0.0
    elif kw == "future":
        g = h.goal(2.0, 1.0, stamp=h.stamp(3600.0))
    else:
        g = h.goal(**kw)
    h.node._on_goal(g)
    assert h.node.refused["goal_pose"] == 1, case
    assert h.node.navigator.tracking is None
    assert not _moves(h.ticks(3))
    _drives_a_valid_goal_afterwards(h)


def test_a_goal_at_the_robots_own_pose_or_in_its_cell_is_reached_not_fatal(harness):
    h = harness
    for dx in (0.0, 0.022):
        h.node._on_goal(h.goal(START[0] + dx, START[1]))
        cmds = h.ticks(3)
        assert h.node.navigator.goal_reached or h.node.navigator.tracking is None
        assert max(abs(v) for v, _ in cmds) < 0.05
    assert h.node.callback_errors == 0
    _drives_a_valid_goal_afterwards(h)


def _plan_bytes(h: Harness, pts, frame="odom", stamp=None) -> bytes:
    return serialize_message(array_to_path(np.asarray(pts, dtype=float), frame, h.stamp() if stamp is None else stamp))


PLAN_CASES = {
    f"{MAX_PLAN_POSES + 1} poses": lambda h: _plan_bytes(h, np.column_stack([np.linspace(1, 3, MAX_PLAN_POSES + 1),
                                                                              np.ones(MAX_PLAN_POSES + 1),
                                                                              np.zeros(MAX_PLAN_POSES + 1)])),
    "a NaN pose": lambda h: _plan_bytes(h, [[1, 1, 0], [math.nan, 1, 0], [3, 1, 0]]),
    "one pose": lambda h: _plan_bytes(h, [[2, 1, 0]]),
    "no poses": lambda h: _plan_bytes(h, np.zeros((0, 3))),
    "a stamp an hour ahead": lambda h: _plan_bytes(h, [[1, 1, 0], [3, 1, 0]], stamp=h.stamp(3600.0)),
    "another frame": lambda h: _plan_bytes(h, [[1, 1, 0], [3, 1, 0]], frame="map"),
    "cut short": lambda h: _plan_bytes(h, [[1, 1, 0], [3, 1, 0]])[:-9],
}


@pytest.mark.parametrize("case", list(PLAN_CASES))
def test_bad_plans_are_refused_and_never_driven(harness, case):
    h = harness
    h.node._on_plan_bytes(PLAN_CASES[case](h))
    assert h.node.refused["plan"] == 1, case
    assert h.node.navigator.tracking is None
    assert not _moves(h.ticks(3))
    _drives_a_valid_goal_afterwards(h)


@pytest.mark.slow
def test_a_plan_from_its_bytes_is_followed(harness):
    h = harness
    n = MAX_PLAN_POSES
    h.node._on_plan_bytes(_plan_bytes(h, np.column_stack([np.linspace(1, 3, n), np.ones(n), np.zeros(n)])))
    assert h.node.refused["plan"] == 0
    assert h.node.navigator.tracking.path.length_m == pytest.approx(2.0)
    assert _moves(h.ticks(3))


def test_weights_past_what_the_solver_handles_are_refused(harness):
    h = harness
    result = h.node._on_parameters([Parameter("weights.q", value=[1e300, 1e300, 1e300])])
    assert not result.successful and "weights.q" in result.reason
    _drives_a_valid_goal_afterwards(h)


def test_an_exception_in_any_callback_is_reported_and_stops_the_robot(harness, monkeypatch):
    h = harness
    h.node._on_goal(h.goal(START[0] + 1.0, START[1]))
    assert _moves(h.ticks(2))

    def boom(*_a, **_k):
        raise RuntimeError("a bug")

    monkeypatch.setattr(h.node.navigator, "observe_scan", boom)
    h.node._on_scan(_scan())                         # does not raise
    assert h.node.callback_errors == 1 and h.cmds[-1] == (0.0, 0.0)
    assert h.node.navigator.tracking is None         # the goal was dropped
    monkeypatch.setattr(h.node.navigator, "compute_velocity_commands", boom)
    h.node._tick()
    assert h.node.callback_errors == 2 and h.cmds[-1] == (0.0, 0.0)
    monkeypatch.undo()
    _drives_a_valid_goal_afterwards(h)
