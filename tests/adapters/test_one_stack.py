"""One navigation stack: what the simulator's driver feeds the Navigator, fed to the ROS 2
controller node's core, gives the same commands. Fails if either front end changes the stack
(a margin, a hack, the sensed-map planning, the order of the calls)."""

import dataclasses
import math

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.parameter import Parameter  # noqa: E402
from rclpy.time import Time  # noqa: E402

from ddmpc.adapters.ros2.controller_node import ControllerNode  # noqa: E402
from ddmpc.adapters.ros2.messages import (  # noqa: E402
    odometry_msg,
    pose_from_odometry,
    scan_from_msg,
    scan_msg,
)
from ddmpc.model import preset  # noqa: E402
from ddmpc.navigation import NavConfig, Navigator, navigate  # noqa: E402
from ddmpc.navigation.config import parse_hacks  # noqa: E402
from ddmpc.navigation.sensing import SensingConfig  # noqa: E402
from ddmpc.navigation.tasks import barn_run, task_config  # noqa: E402
from ddmpc.perception import LASER_PRESETS  # noqa: E402
from ddmpc.planning import load_barn, load_map  # noqa: E402
from ddmpc.sim.latency import LatencyConfig  # noqa: E402
from tests.adapters.rosgraph import in_process_domain  # noqa: E402
from tests.conftest import BARN_FILE, EXAMPLES  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]


class ReplayClock:
    """The node's clock during a replay: the recorded stamps, not the wall."""

    def __init__(self) -> None:
        self.ns = 0

    def now(self) -> Time:
        return Time(nanoseconds=self.ns)


#: a stated latency, so that the run (and when its re-planned routes are taken: at the next tick)
#: does not depend on this machine's load; the replays then take them at the same ticks
LATENCY = LatencyConfig("fixed", 0.01)


def _world(name):
    if name == "rooms":
        grid = load_map(EXAMPLES / "maps" / "rooms.txt")
        robot = preset("burger")
        cfg = task_config("default", robot, sensing=SensingConfig(mode="lidar", laser=LASER_PRESETS["burger"]),
                          latency=LATENCY)
        start = np.array([*grid.cell_center(grid.start_cell), 0.0])
        return grid, start, grid.cell_center(grid.goal_cell), robot, cfg, [("robot", "burger")]
    w = load_barn(BARN_FILE, 0)
    run = barn_run(w, "lidar", latency=LATENCY)
    return w.grid, w.start_pose, w.goal_xy, run.robot, run.cfg, [("robot", "jackal"), ("task", "barn")]


def _through_messages(inputs, mount_m):
    """The recorded inputs as a robot's driver would send them: poses through Odometry (the
    yaw through a quaternion), ranges through LaserScan's float32."""
    out = []
    for event in inputs:
        odom = odometry_msg(event[2], 0.0, 0.0, "odom", "base_footprint", Time().to_msg())
        if event[0] == "scan":
            msg = scan_msg(event[3], "base_scan", Time().to_msg())
            out.append(("scan", event[1], odom, msg, scan_from_msg(msg, mount_m)))
        else:
            out.append(("tick", event[1], odom))
    return out


@pytest.mark.parametrize("world", ["rooms", pytest.param("barn", marks=pytest.mark.skipif(
    BARN_FILE is None, reason="../shared/datasets/barn not present"))])
def test_the_ros_node_and_the_simulator_drive_the_same_stack(world):
    grid, start, goal, robot, cfg, params = _world(world)
    sim = navigate(grid, start, goal, robot, cfg, record_inputs=True)
    assert sim.metrics["success"] and sim.metrics["replans"] + sim.metrics["scans"] > 0
    ticks = [e for e in sim.inputs if e[0] == "tick"]
    assert len(ticks) == sim.run.steps

    # 1. the navigator alone, fed the recorded inputs, gives the run's commands: the simulator's
    #    driver adds nothing of its own to the stack
    nav = Navigator(robot, cfg)
    replayed = []
    for event in sim.inputs:
        if event[0] == "scan":
            nav.observe_scan(event[3], event[2], event[1])
            if len(replayed) == 0 and nav.goal is None:
                nav.set_goal(goal, pose=event[2])
        else:
            replayed.append(nav.compute_velocity_commands(event[2], None, event[1])[0].wheels_mps)
    np.testing.assert_allclose(np.array(replayed), sim.run.commands, rtol=0, atol=1e-9)

    # 2. the same inputs as ROS messages: the simulator's navigator and the node's core
    mount = cfg.sensing.laser.mount_m
    inputs = _through_messages(sim.inputs, mount)
    nav = Navigator(robot, cfg)
    expected = []
    for event in inputs:
        pose = pose_from_odometry(event[2])
        if event[0] == "scan":
            nav.observe_scan(event[4], pose, event[1])
            if not expected and nav.goal is None:
                nav.set_goal([goal[0], goal[1], 0.0], pose=pose)     # a goal_pose has a heading
        else:
            c = nav.compute_velocity_commands(pose, None, event[1])[0]
            expected.append((c.v_mps, c.omega_radps))

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=in_process_domain("test_one_stack"))
    overrides = [Parameter(k, value=v) for k, v in params] + [
        Parameter("scan_mount_m", value=list(map(float, mount))), Parameter("odom_timeout_s", value=10.0),
        Parameter("dt_s", value=float(cfg.dt_s))]
    node = ControllerNode(context=context, parameter_overrides=overrides)
    try:
        # the node's parameters give the simulator's NavConfig; the latency is the simulator's
        # (the node's own is measured: a re-planned route is taken when it is ready)
        assert node.nav_cfg == dataclasses.replace(cfg, latency=node.nav_cfg.latency), \
            "the node's parameters do not give the simulator's NavConfig"
        node.navigator.cfg = dataclasses.replace(node.navigator.cfg, latency=cfg.latency)
        clock = ReplayClock()
        node.get_clock = lambda: clock
        published = []
        node._publish = lambda v, w: published.append((v, w))
        goal_sent = False
        for event in inputs:
            clock.ns = int(round(event[1] * 1e9))
            node._on_odom(event[2])
            if event[0] == "scan":
                node._on_scan(event[3])
                if not goal_sent:
                    from geometry_msgs.msg import PoseStamped

                    g = PoseStamped()
                    g.header.frame_id = "odom"
                    g.pose.position.x, g.pose.position.y = float(goal[0]), float(goal[1])
                    g.pose.orientation.w = 1.0
                    node._on_goal(g)
                    goal_sent = True
            else:
                node.tick_at(clock.ns)
        assert len(published) == len(expected)
        np.testing.assert_allclose(np.array(published), np.array(expected), rtol=0, atol=1e-9)
        moving = [p for p in published if abs(p[0]) > 1e-3]
        assert len(moving) > 0.5 * len(published)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_the_node_takes_the_task_presets_defaults():
    """With ``task:=barn`` the node's NavConfig is the BARN bench's (hacks, margins, sensed
    planning), field for field; its parameters name their own errors."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=in_process_domain("test_one_stack_task"))
    try:
        node = ControllerNode(context=context, parameter_overrides=[
            Parameter("robot", value="jackal"), Parameter("task", value="barn")])
        bench = barn_run(load_barn(BARN_FILE, 0), "lidar").cfg if BARN_FILE else None
        assert node.nav_cfg.hacks == parse_hacks("all")
        assert node.nav_cfg.safety_margin_m == 0.02 and node.nav_cfg.arrival_radius_m == pytest.approx(0.5)  # inside the 1 m
        assert node.navigator.plan_cfg.inflation_margin_m == pytest.approx(0.02 + node.nav_cfg.sensing.return_radius_m)
        if bench is not None:
            assert node.nav_cfg == bench
        assert math.isclose(node.nav_cfg.dt_s, 0.05)
        assert node.nav_cfg.command_delay_s is None          # the default: the delay the stack measures
        node.destroy_node()
        assert node.nav_cfg.mover_lookahead_s == NavConfig().mover_lookahead_s
        node.destroy_node()
        node = ControllerNode(context=context, parameter_overrides=[Parameter("command_delay_s", value=0.04),
                                                                    Parameter("mover_lookahead_s", value=1.5),
                                                                    Parameter("max_turn_rate_radps", value=1.5),
                                                                    Parameter("max_reverse_speed_mps", value=0.1)])
        assert node.navigator.command_delay_s() == 0.04      # a drive's delay, stated
        assert node.navigator.model.max_angular_speed_radps == 1.5     # the controller's turn-rate bound
        assert node.navigator.model.linear_speed_range_mps == (-0.1, 0.22)   # and its bound backwards
        assert node.navigator.cfg.mover_lookahead_s == 1.5   # the stack's speed cap for movers, set
        node._publish(0.5, 0.0)                              # a command the node sends is what the wheels have
        np.testing.assert_allclose(node.navigator._sent[-1][1], [0.5, 0.5])
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
