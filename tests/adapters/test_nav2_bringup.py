"""The lifecycle server (``ddmpc-ros2-controller-server``) among what Nav2's own nodes do in a
bring-up, each played by the test: the planner publishing ``/plan`` at 1 Hz and RViz's
``goal_pose`` (ignored: goals come only through ``follow_path``), the behaviour server's Spin on
the same ``cmd_vel`` (the server is silent when idle), the behaviour tree re-sending one path
every second to a robot against a wall (FAILED_TO_MAKE_PROGRESS still arrives), SIGTERM during
a goal (the client gets its result), the lifecycle manager's bond, and the local costmap the
behaviour server reads; a controller failing past its tolerance (PATIENCE_EXCEEDED, or
NO_VALID_CONTROL with none) and a map with no scans (CONTROLLER_TIMED_OUT). Nav2's parameter
names: in-process."""

import math
import signal
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("nav2_msgs.msg", reason="run ddmpc-ros2-interfaces (make test does)")
pytest.importorskip("bond.msg", reason="run ddmpc-ros2-interfaces (make test does)")

from bond.msg import Status  # noqa: E402
from geometry_msgs.msg import PolygonStamped, Twist  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from nav2_msgs.action import FollowPath  # noqa: E402
from nav2_msgs.msg import Costmap  # noqa: E402

from tests.adapters.rosgraph import in_process_domain  # noqa: E402
from tests.adapters.test_nav2 import (  # noqa: E402
    SERVER,
    SIM,
    STATUS_ABORTED,
    STATUS_OK,
    Nav2Client,
    _transition,
    straight,
)
from tests.adapters.test_ros2 import _send_goal, graph  # noqa: E402,F401 - the fixture

pytestmark = pytest.mark.timeout(150)


def _bring_up_server(start, probe, *params, sim_params=()):
    sim = start(SIM, *sim_params)
    server = start(SERVER, *params)
    probe.spin_until(lambda: len(probe.odom) > 5, 30, "the sim")
    for t in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        assert _transition(probe, "controller_server", t)
    nav2 = Nav2Client(probe)
    nav2.wait_for_server()
    return sim, server, nav2


def _wait(probe, seconds):
    t0 = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - t0 > seconds, seconds + 1, "")


def test_plan_and_goal_pose_topics_do_not_touch_a_follow_path_goal(graph):  # noqa: F811
    start, probe = graph
    _, _, nav2 = _bring_up_server(start, probe, "goal_position_tolerance_m:=0.05")
    done = nav2.send(straight(0.0, 1.0)).get_result_async()
    t0 = time.monotonic()
    while not done.done() and time.monotonic() - t0 < 60:
        probe.plan_pub.publish(straight(0.0, 3.0, y=1.0))      # the planner's 1 Hz re-plans
        _send_goal(probe, -2.0, 2.0, 0.0)                        # an RViz click
        _wait(probe, 1.0)
    assert done.done() and done.result().status == STATUS_OK, done.result().result.error_msg
    _, x, y, _ = probe.odom[-1]
    assert abs(x - 1.0) < 0.06 and abs(y) < 0.05                 # the goal's path, not the topics'
    _wait(probe, 2.0)
    assert abs(probe.odom[-1][1] - x) < 0.01                     # and nothing driven afterwards


def test_the_server_is_silent_when_idle_so_a_spin_on_the_same_topic_turns_the_robot(graph):  # noqa: F811
    start, probe = graph
    _, _, nav2 = _bring_up_server(start, probe, "goal_position_tolerance_m:=0.05")
    assert nav2.result(nav2.send(straight(0.0, 0.4)), 60)[0] == STATUS_OK
    t_end = time.monotonic()
    _wait(probe, 1.0)
    after = [c for c in probe.cmds if c[0] > t_end + 0.2]
    assert len(after) <= 2 and all(c[1:] == (0.0, 0.0) for c in after), after     # one zero, then nothing
    spin = probe.create_publisher(Twist, "cmd_vel", 10)            # the behaviour server's Spin
    th0 = probe.odom[-1][3]
    t0 = time.monotonic()
    while time.monotonic() - t0 < 3.0:
        spin.publish(Twist(angular=type(Twist().angular)(z=0.5)))
        probe.spin_until(lambda: False if time.monotonic() - t0 < 0 else True, 0.2, "")
        time.sleep(0.09)
    spin.publish(Twist())
    _wait(probe, 0.5)
    turned = abs(math.remainder(probe.odom[-1][3] - th0, 2 * math.pi))
    assert turned > 0.8 * 0.5 * 3.0, f"a 1.5 rad spin turned the robot {turned:.2f} rad"
    assert not [c for c in probe.cmds if c[0] > t_end + 0.2 and c[1:] != (0.0, 0.0) and abs(c[2] - 0.5) > 1e-9]


def test_one_path_resent_every_second_into_a_wall_still_fails_to_make_progress(graph, tmp_path):  # noqa: F811
    start, probe = graph
    grid = tmp_path / "wall.txt"
    rows = [("." * 8) + "#" + ("." * 11) for _ in range(12)]     # a wall across x in [0.8, 0.9] m
    grid.write_text("\n".join(rows) + "\n")
    _, _, nav2 = _bring_up_server(start, probe, f"map_file:={grid}", "map_cell_size_m:=0.1",
                                  "movement_time_allowance_s:=3.0", "required_movement_radius_m:=0.1",
                                  sim_params=("initial_pose:=[0.2, 0.6, 0.0]", f"world_file:={grid}",
                                              "world_cell_size_m:=0.1", "laser:=none"))
    t0 = time.monotonic()
    pending, results = [], []
    while time.monotonic() - t0 < 25 and not any(r.error_code == FollowPath.Result.FAILED_TO_MAKE_PROGRESS
                                                 for r in results):
        path = straight(0.2, 1.8, y=0.6)
        path.header.stamp = probe.get_clock().now().to_msg()       # the tree's path changes: its stamp
        pending.append(nav2.send(path).get_result_async())
        _wait(probe, 1.0)
        results += [f.result().result for f in pending if f.done()]
        pending = [f for f in pending if not f.done()]
    assert any(r.error_code == FollowPath.Result.FAILED_TO_MAKE_PROGRESS for r in results), \
        [r.error_msg for r in results[-3:]]
    assert time.monotonic() - t0 < 12                             # the allowance, not never


def test_sigterm_during_a_goal_gives_the_client_its_result(graph):  # noqa: F811
    start, probe = graph
    _, server, nav2 = _bring_up_server(start, probe)
    done = nav2.send(straight(0.0, 3.0)).get_result_async()
    probe.spin_until(lambda: any(v > 0.05 for _, v, _ in probe.cmds), 20, "motion")
    server.send_signal(signal.SIGTERM)
    probe.spin_until(done.done, 30, "the goal's result")
    assert done.result().status == STATUS_ABORTED and "shutting down" in done.result().result.error_msg
    assert server.wait(timeout=10) == 0
    assert probe.cmds[-1][1:] == (0.0, 0.0)


def test_the_bond_heartbeat_runs_while_active_and_breaks_on_deactivate(graph):  # noqa: F811
    start, probe = graph
    beats = []
    probe.create_subscription(Status, "bond", lambda m: beats.append((time.monotonic(), m)), 50)
    _bring_up_server(start, probe)
    n0 = len(beats)
    # events, not wall-clock rates: 12 beats arrive, and their own stamps say 10 Hz (as Nav2's
    # servers), however late a loaded machine delivers them
    probe.spin_until(lambda: len(beats) >= n0 + 12, 20, "12 heartbeats")
    recent = [m for _, m in beats[n0:]]
    assert all(m.id == "controller_server" and m.active and m.heartbeat_timeout > 0 for m in recent)
    assert len({m.instance_id for m in recent}) == 1
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in recent])
    assert 0.07 < float(np.median(np.diff(stamps))) < 0.13, np.diff(stamps)
    assert _transition(probe, "controller_server", Transition.TRANSITION_DEACTIVATE)
    probe.spin_until(lambda: any(not m.active for _, m in beats), 30, "a broken-bond status on deactivation")
    _wait(probe, 1.0)
    first_off = next(i for i, (_, m) in enumerate(beats) if not m.active)
    off_stamp = beats[first_off][1].header.stamp
    off_s = off_stamp.sec + 1e-9 * off_stamp.nanosec
    # no heartbeat stamped after the bond broke
    assert not [m for _, m in beats[first_off:] if m.active and m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec > off_s]


def test_the_local_costmap_and_footprint_show_what_the_robot_sees(graph):  # noqa: F811
    start, probe = graph
    maps, prints = [], []
    probe.create_subscription(Costmap, "local_costmap/costmap_raw", maps.append, 5)
    probe.create_subscription(PolygonStamped, "local_costmap/published_footprint", prints.append, 5)
    _bring_up_server(start, probe, sim_params=("obstacles:=[1.0, 0.0, 0.15]",))    # a post 1 m ahead
    probe.spin_until(lambda: len(maps) >= 2 and len(prints) >= 2, 20, "the costmap and the footprint")
    m = maps[-1]
    costs = np.frombuffer(bytes(m.data), dtype=np.uint8).reshape(m.metadata.size_y, m.metadata.size_x).T
    x0, y0, res = m.metadata.origin.position.x, m.metadata.origin.position.y, m.metadata.resolution
    lethal = np.argwhere(costs == 254) * res + [x0, y0]
    assert len(lethal) > 0 and np.min(np.hypot(lethal[:, 0] - 1.0, lethal[:, 1])) < 0.25   # the post
    assert np.all(np.hypot(lethal[:, 0] - 1.0, lethal[:, 1]) < 0.3)                     # and nothing else
    pts = np.array([(p.x, p.y) for p in prints[-1].polygon.points])
    assert len(pts) >= 4 and np.all(np.hypot(pts[:, 0], pts[:, 1]) < 0.2)             # round the robot


def test_nav2_parameter_names_configure_the_server():
    """A ``controller_server`` section written with Nav2's names only: each is read for what
    ddmpc does; what ddmpc does not implement is named, not silently dropped."""
    from rclpy.parameter import Parameter

    from ddmpc.adapters.ros2.controller_node import LifecycleControllerNode

    params = {"controller_frequency": 10.0, "failure_tolerance": -1.0, "enable_stamped_cmd_vel": True,
              "transform_tolerance": 0.3, "odom_topic": "odom_fused", "use_sim_time": False,
              "costmap_update_timeout": 0.4,
              "controller_plugins": ["FollowPath"], "FollowPath.plugin": "nav2_mppi_controller::MPPIController",
              "FollowPath.batch_size": 2000, "progress_checker_plugins": ["progress_checker"],
              "progress_checker.plugin": "nav2_controller::SimpleProgressChecker",
              "progress_checker.required_movement_radius": 0.3, "progress_checker.movement_time_allowance": 7.0,
              "goal_checker_plugins": ["general_goal_checker"], "general_goal_checker.xy_goal_tolerance": 0.2,
              "general_goal_checker.yaw_goal_tolerance": 0.4, "general_goal_checker.stateful": True,
              "min_x_velocity_threshold": 0.001, "robot_base_frame": "base_link", "a_typo": 1}
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=in_process_domain("test_nav2_bringup"))
    try:
        node = LifecycleControllerNode(context=context, parameter_overrides=[Parameter(k, value=v)
                                                                             for k, v in params.items()])
        try:
            assert node.dt_s == pytest.approx(0.1) and node.failure_tolerance_s == 60.0
            assert node.stamped and node.tf_timeout_s == pytest.approx(0.3) and node.odom_topic == "odom_fused"
            assert node.map_timeout_s == pytest.approx(0.4)
            assert node.progress_radius_m == pytest.approx(0.3) and node.progress_time_s == pytest.approx(7.0)
            assert node.nav_cfg.goal_tolerance_m == pytest.approx(0.2)
            assert node.nav_cfg.goal_heading_tolerance_rad == pytest.approx(0.4)
            assert node.base_frame == "base_link" and node.controller_id == "FollowPath"
            assert node.nav2.goal_checker_ids == ("general_goal_checker",)
            notes = " | ".join(node.nav2.notes)
            for named in ("FollowPath.batch_size", "min_x_velocity_threshold", "a_typo"):
                assert named in notes
            for read in ("controller_frequency", "progress_checker.required_movement_radius", "FollowPath.plugin",
                         "costmap_update_timeout"):
                assert read not in notes
            assert node.trigger_configure().name == "SUCCESS"
        finally:
            node.destroy_node()
        from ddmpc.adapters.ros2.nav2_params import from_nav2

        # Nav2 tolerates failures only for -1 or a positive failure_tolerance: -0.5 is none
        assert from_nav2({"failure_tolerance": -0.5}).params["failure_tolerance_s"] == 0.0
        with pytest.raises(ValueError, match="^controller_frequency:"):
            LifecycleControllerNode(context=context, parameter_overrides=[Parameter("controller_frequency", value=0.0)])
    finally:
        rclpy.shutdown(context=context)


def test_a_goal_naming_a_checker_the_server_lacks_is_refused(graph):  # noqa: F811
    start, probe = graph
    _, _, nav2 = _bring_up_server(start, probe)
    from nav2_msgs.action import FollowPath as FP

    for field in ("goal_checker_id", "progress_checker_id"):
        goal = FP.Goal(path=straight(0.0, 1.0), **{field: "precise_goal_checker"})
        future = nav2.client.send_goal_async(goal)
        probe.spin_until(future.done, 30, "the answer")
        status, result = nav2.result(future.result(), 10)
        assert status == STATUS_ABORTED and result.error_code == FollowPath.Result.INVALID_CONTROLLER, field
    ok = FP.Goal(path=straight(0.0, 0.3), goal_checker_id="goal_checker", progress_checker_id="progress_checker")
    future = nav2.client.send_goal_async(ok)
    probe.spin_until(future.done, 30, "the answer")
    assert nav2.result(future.result(), 60)[0] == STATUS_OK


def test_a_goal_sent_before_the_first_pose_waits_for_it(graph):  # noqa: F811
    """Activated before odometry arrives (a bring-up where the driver starts late): a goal
    waits for the first pose instead of failing after failure_tolerance_s, then is followed; its
    progress is judged from that first pose (the wait is longer than the progress allowance: a
    checker counting from the goal's arrival aborts it at once)."""
    start, probe = graph
    # the sim is started 3.5 s after activation and, on a loaded 2-core machine (CI with both test
    # workers busy), took more than the 10 s default's remaining 6.5 s to publish: the wait is what
    # is tested, not its length, so it is long here; odometry may pause once it flows (the sim loads
    # its kernels between its first messages)
    start(SERVER, "goal_position_tolerance_m:=0.05", "movement_time_allowance_s:=3.0", "required_movement_radius_m:=0.1",
          "odom_timeout_s:=3.0", "initial_pose_timeout_s:=120.0")
    for t in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        assert _transition(probe, "controller_server", t)
    nav2 = Nav2Client(probe)
    nav2.wait_for_server()
    done = nav2.send(straight(0.0, 0.4)).get_result_async()
    _wait(probe, 3.5)                                # seven times failure_tolerance_s, past the allowance
    assert not done.done(), done.result().result.error_msg if done.done() else ""
    start(SIM)
    probe.spin_until(done.done, 60, "the goal's result")
    assert done.result().status == STATUS_OK, done.result().result.error_msg


def test_a_controller_failing_past_failure_tolerance_exceeds_its_patience(graph):  # noqa: F811
    """Nav2's rule: with ``failure_tolerance`` > 0 a controller that has produced no valid command
    for that long ends the goal PATIENCE_EXCEEDED; with 0 its first failure ends it
    NO_VALID_CONTROL. The server runs in this process, on the probe's executor, so that its real
    controller can be given a time budget no step meets (every step then falls back)."""
    from rclpy.parameter import Parameter

    from ddmpc.adapters.ros2.controller_node import LifecycleControllerNode

    start, probe = graph
    start(SIM)
    probe.spin_until(lambda: len(probe.odom) > 5, 30, "the sim")
    for tolerance, code in ((0.6, FollowPath.Result.PATIENCE_EXCEEDED), (0.0, FollowPath.Result.NO_VALID_CONTROL)):
        node = LifecycleControllerNode(context=probe.context,
                                       parameter_overrides=[Parameter("failure_tolerance", value=tolerance)])
        probe.executor_.add_node(node)
        try:
            assert node.trigger_configure().name == "SUCCESS" and node.trigger_activate().name == "SUCCESS"
            node.controller.time_budget_s = 1e-9
            nav2 = Nav2Client(probe)
            nav2.wait_for_server()
            probe.spin_until(lambda: node.last_odom_ns is not None, 20, "the server's first odometry")
            t0 = time.monotonic()
            status, result = nav2.result(nav2.send(straight(0.0, 2.0)), 20)
            took = time.monotonic() - t0
            assert status == STATUS_ABORTED and result.error_code == code, (result.error_code, result.error_msg)
            assert tolerance <= took < tolerance + 2.0, took          # the tolerance, then at once
        finally:
            probe.executor_.remove_node(node)
            node.destroy_node()


def test_a_map_with_no_scans_times_the_controller_out(graph):  # noqa: F811
    """Nav2's rule: a local costmap not current (an observation source silent for longer than
    its ``expected_update_rate``) for ``costmap_update_timeout`` ends the goal
    CONTROLLER_TIMED_OUT. Here the sim has no laser, so the server's map never gets a scan."""
    start, probe = graph
    _, _, nav2 = _bring_up_server(start, probe, "scan_expected_period_s:=0.2", "costmap_update_timeout:=0.3",
                                  sim_params=("laser:=none",))
    status, result = nav2.result(nav2.send(straight(0.0, 2.0)), 20)
    assert status == STATUS_ABORTED and result.error_code == FollowPath.Result.CONTROLLER_TIMED_OUT, \
        (result.error_code, result.error_msg)
    assert "no scan" in result.error_msg
    assert abs(probe.odom[-1][1]) < 0.3                           # stopped at once, not driven the 2 m


def test_a_map_whose_scans_come_at_their_rate_does_not_time_out(graph):  # noqa: F811
    start, probe = graph
    _, _, nav2 = _bring_up_server(start, probe, "scan_expected_period_s:=0.5", "goal_position_tolerance_m:=0.05")
    status, result = nav2.result(nav2.send(straight(0.0, 0.5)), 60)
    assert status == STATUS_OK, (result.error_code, result.error_msg)
