"""ddmpc in place of Nav2's controller server, on a live graph of separate processes: the
generated interfaces, FollowPath goals from another process's action client (feedback,
success, preemption, cancel, no progress), lifecycle transitions through lifecycle_msgs
services, and a goal in ``map`` reached while ``map`` -> ``odom`` shifts.

The graph fixture (private domain, localhost discovery, every process ended by its handle)
is test_ros2's."""

import math
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("nav2_msgs.action", reason="run ddmpc-ros2-interfaces (make test does)")
pytest.importorskip("tf2_msgs.msg", reason="run ddmpc-ros2-interfaces (make test does)")

from geometry_msgs.msg import TransformStamped  # noqa: E402
from lifecycle_msgs.msg import State, Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from nav2_msgs.action import FollowPath  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

from ddmpc.adapters.ros2.messages import array_to_path  # noqa: E402
from tests.adapters.rosgraph import in_process_domain  # noqa: E402
from tests.adapters.test_ros2 import graph  # noqa: E402,F401 - the fixture

pytestmark = pytest.mark.timeout(150)

CONTROLLER = "ddmpc.adapters.ros2.controller_node"
SERVER = "ddmpc.adapters.ros2.controller_server"
SIM = "ddmpc.adapters.ros2.sim_node"
STATUS_OK = 4        # action_msgs/GoalStatus: SUCCEEDED
STATUS_CANCELED = 5
STATUS_ABORTED = 6


def straight(x0, x1, y=0.0, n=30, frame="odom"):
    xs = np.linspace(x0, x1, n)
    return array_to_path(np.column_stack([xs, np.full(n, y), np.zeros(n)]), frame, rclpy.time.Time().to_msg())


class Nav2Client:
    """The test's FollowPath client, on the probe node."""

    def __init__(self, probe, name="follow_path"):
        self.probe = probe
        self.client = ActionClient(probe, FollowPath, name)
        self.feedback = []

    def wait_for_server(self, timeout_s=30):
        self.probe.spin_until(self.client.server_is_ready, timeout_s, "the follow_path server")

    def send(self, path, controller_id="", timeout_s=10):
        goal = FollowPath.Goal(path=path, controller_id=controller_id)
        future = self.client.send_goal_async(goal, feedback_callback=lambda fb: self.feedback.append(fb.feedback))
        self.probe.spin_until(future.done, timeout_s, "the goal's answer")
        return future.result()

    def result(self, handle, timeout_s=90):
        future = handle.get_result_async()
        self.probe.spin_until(future.done, timeout_s, "the goal's result")
        r = future.result()
        return r.status, r.result


def bring_up(start, probe, *controller_params, sim_params=()):
    """The sim and the plain controller node, up and serving follow_path; the test's client."""
    start(SIM, *sim_params)
    start(CONTROLLER, *controller_params)
    probe.wait_for_graph()
    nav2 = Nav2Client(probe)
    nav2.wait_for_server()
    return nav2


def test_the_interfaces_are_installed_and_match_ros2_kilted():
    """What ddmpc-ros2-interfaces built imports, is idempotent, and has the type hashes of a real
    Kilted installation (rosbags' type store), so it talks to real nodes."""
    import json
    from pathlib import Path

    from rosbags.typesys import Stores, get_typestore

    out = subprocess.run([sys.executable, "-m", "ddmpc.adapters.ros2.interfaces"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0 and "already importable: tf2_msgs, nav2_msgs, bond" in out.stdout, out.stdout + out.stderr
    store = get_typestore(Stores.ROS2_KILTED)
    for name in ("TFMessage", "TF2Error"):
        described = json.loads((Path(sys.prefix) / "share" / "tf2_msgs" / "msg" / f"{name}.json").read_text())
        ours = {h["type_name"]: h["hash_string"] for h in described["type_hashes"]}[f"tf2_msgs/msg/{name}"]
        assert ours == store.hash_rihs01(f"tf2_msgs/msg/{name}")
    assert FollowPath.Result.FAILED_TO_MAKE_PROGRESS == 105 and FollowPath.Result.NO_VALID_CONTROL == 106
    assert [f for f in FollowPath.Goal.get_fields_and_field_types()] == ["path", "controller_id", "goal_checker_id",
                                                                         "progress_checker_id"]
    from bond.msg import Status
    from nav2_msgs.msg import Costmap, CostmapMetaData

    assert list(Status.get_fields_and_field_types()) == ["header", "id", "instance_id", "active", "heartbeat_timeout",
                                                         "heartbeat_period"]
    assert list(Costmap.get_fields_and_field_types()) == ["header", "metadata", "data"]
    assert list(CostmapMetaData.get_fields_and_field_types()) == ["map_load_time", "update_time", "layer",
                                                                  "resolution", "size_x", "size_y", "origin"]


@pytest.mark.parametrize("args, code, says", [
    (["--check"], 0, "already importable"),
    (["--keep", "pyproject.toml"], 2, "ddmpc-ros2-interfaces: error: --keep: pyproject.toml is not a folder"),
    (["--frobnicate"], 2, "unrecognized arguments"),
])
def test_the_interfaces_command_options(args, code, says):
    out = subprocess.run([sys.executable, "-m", "ddmpc.adapters.ros2.interfaces", *args], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == code and says in out.stdout + out.stderr, out.stdout + out.stderr
    assert "Traceback" not in out.stderr


def test_a_missing_compiler_is_named(monkeypatch):
    import shutil

    from ddmpc.adapters.ros2 import interfaces

    real = shutil.which
    monkeypatch.setattr(interfaces.shutil, "which", lambda name: None if name in ("c++", "cc") else real(name))
    with pytest.raises(interfaces.InterfaceError, match=r"^c\+\+: no C/C\+\+ compiler"):
        interfaces.check_toolchain()


def test_a_follow_path_goal_is_tracked_with_feedback_and_succeeds(graph):  # noqa: F811
    start, probe = graph
    nav2 = bring_up(start, probe, "goal_position_tolerance_m:=0.05")
    handle = nav2.send(straight(0.0, 1.0), controller_id="FollowPath")
    assert handle.accepted
    status, result = nav2.result(handle)
    assert status == STATUS_OK and result.error_code == FollowPath.Result.NONE, result
    assert len(nav2.feedback) > 10
    remaining = [f.distance_to_goal for f in nav2.feedback]
    assert remaining[0] > 0.8 and remaining[-1] < 0.2            # the feedback counts down ...
    assert max(f.speed for f in nav2.feedback) > 0.05            # ... while the robot drives
    x = probe.odom[-1][1]
    assert abs(x - 1.0) < 0.06


def test_a_second_goal_preempts_the_first(graph):  # noqa: F811
    start, probe = graph
    nav2 = bring_up(start, probe, "goal_position_tolerance_m:=0.05")
    first = nav2.send(straight(0.0, 3.0))
    probe.spin_until(lambda: len(nav2.feedback) > 5, 20, "feedback on the first goal")
    second = nav2.send(straight(0.0, 0.5, y=0.0))
    status, result = nav2.result(first, 20)
    assert status == STATUS_ABORTED and "preempted" in result.error_msg
    status, result = nav2.result(second)
    assert status == STATUS_OK, result
    assert abs(probe.odom[-1][1] - 0.5) < 0.06       # the second goal's end, not the first's


def test_cancel_stops_the_robot_with_a_zero_command(graph):  # noqa: F811
    start, probe = graph
    nav2 = bring_up(start, probe)
    handle = nav2.send(straight(0.0, 3.0))
    probe.spin_until(lambda: any(v > 0.05 for _, v, _ in probe.cmds), 20, "motion")
    t_cancel = time.monotonic()
    future = handle.cancel_goal_async()
    probe.spin_until(future.done, 30, "the cancel's answer")
    status, _ = nav2.result(handle, 10)
    assert status == STATUS_CANCELED
    probe.spin_until(lambda: time.monotonic() - t_cancel > 1.0, 2, "")
    after = [c for c in probe.cmds if c[0] > t_cancel + 0.3]
    assert after and all(c[1:] == (0.0, 0.0) for c in after), after[-3:]


def test_a_path_into_a_wall_aborts_with_no_progress(graph, tmp_path):  # noqa: F811
    """The controller knows the wall (its map); the path runs through it. The MPC keeps the
    robot off the wall, so it stops short and makes no progress: after the allowance the goal
    is aborted with Nav2's FAILED_TO_MAKE_PROGRESS, and the robot is stopped."""
    start, probe = graph
    grid = tmp_path / "wall.txt"
    rows = ["." * 20 for _ in range(12)]
    rows = [r[:8] + "#" + r[9:] for r in rows]       # a wall across x in [0.8, 0.9] m
    grid.write_text("\n".join(rows) + "\n")
    nav2 = bring_up(start, probe, f"map_file:={grid}", "map_cell_size_m:=0.1", "movement_time_allowance_s:=3.0",
                    "required_movement_radius_m:=0.1",
                    sim_params=("initial_pose:=[0.2, 0.6, 0.0]", f"world_file:={grid}", "world_cell_size_m:=0.1",
                                "laser:=none"))
    handle = nav2.send(straight(0.2, 1.8, y=0.6))
    status, result = nav2.result(handle, 60)
    assert status == STATUS_ABORTED and result.error_code == FollowPath.Result.FAILED_TO_MAKE_PROGRESS, result
    assert probe.odom[-1][1] < 0.8 - 0.105            # it stopped short of the wall
    t_end = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - t_end > 0.5, 1, "")
    assert probe.cmds[-1][1:] == (0.0, 0.0)


def test_an_invalid_path_and_an_unknown_controller_are_refused(graph):  # noqa: F811
    start, probe = graph
    nav2 = bring_up(start, probe)
    status, result = nav2.result(nav2.send(straight(0.0, 1.0, frame="map")), 10)
    assert status == STATUS_ABORTED and result.error_code == FollowPath.Result.INVALID_PATH
    status, result = nav2.result(nav2.send(straight(0.0, 1.0), controller_id="MPPI"), 10)
    assert status == STATUS_ABORTED and result.error_code == FollowPath.Result.INVALID_CONTROLLER


#: the state a transition ends in when it succeeds
_TARGET_STATE = {Transition.TRANSITION_CONFIGURE: State.PRIMARY_STATE_INACTIVE,
                 Transition.TRANSITION_ACTIVATE: State.PRIMARY_STATE_ACTIVE,
                 Transition.TRANSITION_DEACTIVATE: State.PRIMARY_STATE_INACTIVE,
                 Transition.TRANSITION_CLEANUP: State.PRIMARY_STATE_UNCONFIGURED}


def _transition(probe, node, transition_id):
    """Ask ``node`` for a lifecycle transition; True if it took place. A service whose client has
    just been discovered may drop its first response (DDS matches the server's reply writer to
    the client's reader after ``service_is_ready``): a call unanswered for 15 s is judged by the
    state the node is in, and asked again if it did not happen."""
    client = probe.create_client(ChangeState, f"/{node}/change_state")
    probe.spin_until(client.service_is_ready, 30, f"{node}'s change_state")
    for _ in range(2):
        future = client.call_async(ChangeState.Request(transition=Transition(id=transition_id)))
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and not future.done():
            probe.executor_.spin_once(timeout_sec=0.05)
        if future.done():
            return future.result().success
        if transition_id in _TARGET_STATE and _state(probe, node) == _TARGET_STATE[transition_id]:
            return True
    raise AssertionError(f"{node}: no answer to transition {transition_id} in 2 x 15 s")


def _state(probe, node):
    client = probe.create_client(GetState, f"/{node}/get_state")
    probe.spin_until(client.service_is_ready, 30, f"{node}'s get_state")
    future = client.call_async(GetState.Request())
    probe.spin_until(future.done, 30, "the state")
    return future.result().current_state.id


def test_lifecycle_transitions_from_another_process_take_effect(graph):  # noqa: F811
    """Unconfigured and inactive: no command at all, goals refused. Active: a FollowPath goal is
    tracked. Deactivated mid-goal: the goal ends, a zero command, then silence."""
    start, probe = graph
    start(SIM)
    start(SERVER)
    probe.spin_until(lambda: len(probe.odom) > 5, 30, "the sim")
    assert _state(probe, "controller_server") == State.PRIMARY_STATE_UNCONFIGURED
    assert _transition(probe, "controller_server", Transition.TRANSITION_CONFIGURE)
    assert _state(probe, "controller_server") == State.PRIMARY_STATE_INACTIVE
    nav2 = Nav2Client(probe)
    nav2.wait_for_server()
    assert not nav2.send(straight(0.0, 2.0)).accepted          # inactive: refused
    t0 = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - t0 > 1.0, 2, "")
    assert not probe.cmds                                       # and nothing on cmd_vel
    assert _transition(probe, "controller_server", Transition.TRANSITION_ACTIVATE)
    handle = nav2.send(straight(0.0, 2.0))
    assert handle.accepted
    probe.spin_until(lambda: probe.odom[-1][1] > 0.1, 20, "tracking")
    assert _transition(probe, "controller_server", Transition.TRANSITION_DEACTIVATE)
    t_off = time.monotonic()
    status, _ = nav2.result(handle, 10)
    assert status == STATUS_ABORTED
    probe.spin_until(lambda: time.monotonic() - t_off > 1.5, 2, "")
    assert probe.cmds[-1][1:] == (0.0, 0.0)
    assert all(c[0] < t_off + 0.5 for c in probe.cmds)          # silent once deactivated
    assert _transition(probe, "controller_server", Transition.TRANSITION_CLEANUP)
    assert _state(probe, "controller_server") == State.PRIMARY_STATE_UNCONFIGURED


def test_a_goal_in_map_is_reached_while_map_to_odom_shifts(graph):  # noqa: F811
    """The sim publishes odom -> base_footprint; the test plays AMCL and publishes map -> odom,
    which slides 0.3 m sideways during the run. The controller (frame_id map, pose from TF)
    reaches the goal in map: the final odometry pose put through the final correction is the
    goal. Then the correction stops coming: the transform goes stale and the robot is stopped."""
    start, probe = graph
    start(SIM, "initial_pose:=[0.0, 0.0, 0.0]")
    start(CONTROLLER, "frame_id:=map", "pose_source:=tf", "goal_position_tolerance_m:=0.05")
    pub = probe.create_publisher(TFMessage, "/tf", 10)
    shift = {"y": 0.0, "on": True}

    def correction():
        if not shift["on"]:
            return
        shift["y"] = min(0.3, shift["y"] + 0.006)        # 0.3 m over 5 s
        ts = TransformStamped()
        ts.header.frame_id, ts.child_frame_id = "map", "odom"
        ts.header.stamp = probe.get_clock().now().to_msg()
        ts.transform.translation.y = shift["y"]
        ts.transform.rotation.w = 1.0
        pub.publish(TFMessage(transforms=[ts]))

    probe.create_timer(0.1, correction)
    probe.spin_until(lambda: len(probe.odom) > 5, 30, "the sim")
    # a goal before the controller's first pose through TF is aborted after failure_tolerance_s
    # (as Nav2's is): wait for it, as a bring-up waits for its transforms
    probe.spin_until(lambda: probe.status and probe.status[-1]["_"] == "idle", 30, "the controller's first pose")
    nav2 = Nav2Client(probe)
    nav2.wait_for_server()
    goal = (1.2, 0.4)
    path = array_to_path(np.column_stack([np.linspace(0.0, goal[0], 30), np.linspace(0.0, goal[1], 30),
                                          np.full(30, math.atan2(goal[1], goal[0]))]), "map",
                         rclpy.time.Time().to_msg())
    handle = nav2.send(path)
    assert handle.accepted
    status, result = nav2.result(handle)
    assert status == STATUS_OK, result
    assert shift["y"] == pytest.approx(0.3)
    _, x, y, _ = probe.odom[-1]
    assert math.hypot(x - goal[0], y + shift["y"] - goal[1]) < 0.06      # in map, not in odom
    assert math.hypot(x - goal[0], y - goal[1]) > 0.2                     # (odom alone is 0.3 m off)
    # AMCL stops: the correction goes stale, the controller says so and sends zeros
    nav2.send(straight(0.0, 3.0, y=0.3, frame="map"))
    probe.spin_until(lambda: any(v > 0.05 for _, v, _ in probe.cmds[-5:]), 20, "motion")
    shift["on"] = False
    probe.spin_until(lambda: probe.status and probe.status[-1]["_"] == "stale transform", 30, "a stale transform")
    t_stale = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - t_stale > 0.5, 1, "")
    assert probe.cmds[-1][1:] == (0.0, 0.0)


def test_a_speed_limit_caps_the_commands(graph):  # noqa: F811
    """nav2_msgs/SpeedLimit at 40 % of the burger's 0.22 m/s: every command after it is at most
    0.088 m/s (the path is driven at 0.2 m/s before it); 0 lifts it again."""
    from nav2_msgs.msg import SpeedLimit

    start, probe = graph
    nav2 = bring_up(start, probe, "reference_speed_mps:=0.2")
    limit_pub = probe.create_publisher(SpeedLimit, "speed_limit", 10)
    nav2.send(straight(0.0, 4.0))
    probe.spin_until(lambda: any(v > 0.15 for _, v, _ in probe.cmds), 20, "full speed")
    limit_pub.publish(SpeedLimit(percentage=True, speed_limit=40.0))
    t_limit = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - t_limit > 2.0, 3, "")
    later = [v for t, v, _ in probe.cmds if t > t_limit + 0.3]
    assert later and max(abs(v) for v in later) <= 0.088 + 1e-6 and max(later) > 0.05
    limit_pub.publish(SpeedLimit(percentage=False, speed_limit=0.0))
    t_free = time.monotonic()
    probe.spin_until(lambda: any(v > 0.15 for t, v, _ in probe.cmds if t > t_free), 30, "the limit lifted")


@pytest.mark.parametrize("robot", ["burger", "jackal"])
def test_the_nav2_parameter_file_configures_the_server(robot):
    """``params/nav2_<robot>.yaml`` names only parameters the server declares or reads under
    Nav2's name (none ignored), with valid values: the lifecycle node takes it and configures."""
    from pathlib import Path

    import yaml
    from rclpy.parameter import Parameter

    from ddmpc.adapters.ros2.controller_node import LifecycleControllerNode

    path = Path(__file__).parents[2] / f"src/ddmpc/adapters/ros2/params/nav2_{robot}.yaml"
    params = _flat(yaml.safe_load(path.read_text())["controller_server"]["ros__parameters"])
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=in_process_domain("test_nav2"))
    try:
        node = LifecycleControllerNode(context=context, parameter_overrides=[Parameter(k, value=v)
                                                                             for k, v in params.items()])
        try:
            assert node.nav2.notes == []
            assert node.dt_s == pytest.approx(0.05) and node.stamped and node.robot.name == robot
            assert node.trigger_configure().name == "SUCCESS"
            assert node.pose_source == "tf" and node.frame_id == "map" and node.follow_path is not None
            assert list(node.waitables)                   # the FollowPath action server
        finally:
            node.destroy_node()
        # rclpy's destroy_node leaves waitables to the collector (a crash in a later test's
        # collection): the node destroys its action server itself
        assert list(node.waitables) == [] and node.follow_path is None
    finally:
        rclpy.shutdown(context=context)


def _flat(params: dict, prefix: str = "") -> dict:
    """A params file's nested keys as ROS names (``progress_checker.plugin``)."""
    out = {}
    for k, v in params.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_the_colcon_wrapper_installs_what_ros2_run_and_the_launch_file_need():
    """The wrapper's files, as colcon reads them: executables where ``ros2 run`` looks, the launch
    file and the params it names installed, the interface packages declared. (No ``ros2
    launch`` here: the launch file is compiled and its Nav2 node list checked, not launched.)"""
    import ast
    import configparser
    import re
    from pathlib import Path

    root = Path(__file__).parents[2]
    wrapper = root / "ros2" / "ddmpc_ros"
    cfg = configparser.ConfigParser()
    cfg.read(wrapper / "setup.cfg")
    assert cfg["install"]["install_scripts"] == "$base/lib/ddmpc_ros"
    assert cfg["develop"]["script_dir"] == "$base/lib/ddmpc_ros"
    deps = set(re.findall(r"<exec_depend>(\w+)</exec_depend>", (wrapper / "package.xml").read_text()))
    assert {"tf2_msgs", "nav2_msgs", "bond", "launch_ros", "nav2_bringup"} <= deps
    launch = wrapper / "launch" / "nav2_ddmpc.launch.py"
    tree = ast.parse(launch.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    text = launch.read_text()
    assert 'executable="controller_server"' in text and '("cmd_vel", "cmd_vel_nav")' in text
    for robot in ("burger", "jackal"):
        assert (root / "src/ddmpc/adapters/ros2/params" / f"nav2_{robot}.yaml").is_file()
    setup = (wrapper / "setup.py").read_text()
    assert 'glob("launch/*.launch.py")' in setup and "controller_server = ddmpc_ros.controller_server:main" in setup


def test_a_goal_ended_just_before_shutdown_still_gets_its_result():
    """A goal that ended on the tick before a shutdown (it succeeded; its execute callback has not
    run on yet) is owed its result: ``stop()`` says so, so ``run_node`` spins on until it has gone
    (a stop() that owes nothing is not waited on). In one process: nothing runs unless spun."""
    from rclpy.executors import SingleThreadedExecutor

    from ddmpc.adapters.ros2.controller_node import LifecycleControllerNode
    from tests.adapters.rosgraph import destroy_node

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=in_process_domain("test_nav2"))
    executor = SingleThreadedExecutor(context=context)
    node = client_node = None
    try:
        node = LifecycleControllerNode(context=context)
        assert node.trigger_configure().name == "SUCCESS" and node.trigger_activate().name == "SUCCESS"
        client_node = rclpy.create_node("owed_result_client", context=context)
        client = ActionClient(client_node, FollowPath, "follow_path")
        for n in (node, client_node):
            executor.add_node(n)

        def spin_until(predicate, what, timeout_s=20.0):
            deadline = time.monotonic() + timeout_s
            while not predicate():
                assert time.monotonic() < deadline, f"timed out waiting for {what}"
                executor.spin_once(timeout_sec=0.05)

        spin_until(client.server_is_ready, "the server")
        assert not node.follow_path.owes_result()              # no goal: nothing owed
        sent = client.send_goal_async(FollowPath.Goal(path=straight(0.0, 1.0)))
        spin_until(sent.done, "the goal's answer")
        result = sent.result().get_result_async()
        spin_until(lambda: node.follow_path.goal is not None and node.follow_path.goal.started, "the goal to start")
        node.follow_path.finish("succeed", FollowPath.Result.NONE)     # as a tick at the goal does
        assert node.follow_path.owes_result() and node.stop()         # ended, its result not yet sent
        spin_until(result.done, "the result")
        assert result.result().status == STATUS_OK and not node.follow_path.owes_result()
    finally:
        if client_node is not None:
            destroy_node(client_node)                  # its action client first
        if node is not None:
            node.destroy_node()                        # which destroys its own action server
        executor.shutdown()
        rclpy.shutdown(context=context)
