"""A run written as a ROS 2 MCAP bag (by the mcap libraries) and read back with rosbags."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap_ros2")
rosbags = pytest.importorskip("rosbags")

import dataclasses  # noqa: E402

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from ddmpc.adapters.cli import main  # noqa: E402
from ddmpc.config import load_scenario  # noqa: E402
from ddmpc.runner import run_scenario  # noqa: E402


@pytest.mark.slow
def test_run_bag_round_trip(tmp_path):
    bag = tmp_path / "sine.mcap"
    assert main(["run", "sine", "--duration", "4", "--bag", str(bag), "--quiet"]) == 0
    run = run_scenario(dataclasses.replace(load_scenario("sine"), duration_s=4.0))
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert topics["/odom"].msgtype == "nav_msgs/msg/Odometry"
        assert topics["/cmd_vel"].msgtype == "geometry_msgs/msg/Twist"
        assert topics["/plan"].msgtype == "nav_msgs/msg/Path"
        assert topics["/ddmpc/predicted_path"].msgtype == "nav_msgs/msg/Path"
        assert topics["/tf"].msgtype == "tf2_msgs/msg/TFMessage"
        odom, cmds, tf = [], [], []
        for conn, t_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/tf":
                (tr,) = msg.transforms
                assert (tr.header.frame_id, tr.child_frame_id) == ("odom", "base_footprint")
                q = tr.transform.rotation
                tf.append([tr.transform.translation.x, tr.transform.translation.y, 2 * np.arctan2(q.z, q.w)])
            elif conn.topic == "/odom":
                q = msg.pose.pose.orientation
                odom.append([msg.pose.pose.position.x, msg.pose.pose.position.y, 2 * np.arctan2(q.z, q.w)])
                assert msg.header.frame_id == "odom"
            elif conn.topic == "/cmd_vel":
                cmds.append([msg.linear.x, msg.angular.z])
            elif conn.topic == "/ddmpc/predicted_path":
                assert len(msg.poses) == 21
    assert len(odom) == run.steps == 40
    np.testing.assert_allclose(np.array(odom), run.states[:-1], atol=1e-9)
    np.testing.assert_allclose(np.array(tf), run.states[:-1], atol=1e-9)      # Foxglove's 3D panel places the robot by it
    from ddmpc.model import wheels_to_twist

    np.testing.assert_allclose(np.array(cmds), wheels_to_twist(run.commands, run.robot.wheel_base_m), atol=1e-12)


@pytest.mark.slow
def test_a_navigation_bag_draws_the_footprint_and_the_obstacles(tmp_path):
    """``navigate --bag``: the Jackal's five footprint circles frame-locked to base_footprint and
    the BARN cylinders (and an added one) in odom, as cylinder markers Foxglove and RViz draw."""
    from ddmpc.navigation.tasks import default_barn_file

    barn = default_barn_file()
    if barn is None:
        pytest.skip("../shared/datasets/barn not present")
    bag = tmp_path / "nav.mcap"
    assert main(["navigate", "--map", str(barn), "--world", "0", "--add-obstacle=-1.5,7.0,0.1", "--bag", str(bag),
                 "--quiet"]) == 0
    from ddmpc.planning import load_barn

    cylinders = load_barn(barn, 0).grid.circles
    markers, tf = {}, 0
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        for conn, _, raw in reader.messages():
            if conn.msgtype == "visualization_msgs/msg/MarkerArray":
                markers[conn.topic] = reader.deserialize(raw, conn.msgtype).markers
            tf += conn.topic == "/tf"
    body, obstacles = markers["/ddmpc/footprint"], markers["/ddmpc/obstacles"]
    assert len(body) == 5 and all(m.header.frame_id == "base_footprint" and m.frame_locked and m.type == 3 for m in body)
    assert len(obstacles) == len(cylinders) + 1 and all(m.header.frame_id == "odom" for m in obstacles)
    np.testing.assert_allclose([m.scale.x / 2 for m in obstacles[:-1]], cylinders[:, 2])
    assert tf > 10


@pytest.mark.slow
def test_a_navigation_bag_draws_the_movers_and_the_tracks(tmp_path):
    """``navigate --bag`` in a world with a constant-velocity mover: ``/movers`` (cylinders in
    odom) is where the mover is at each message's time, and ``/tracks`` holds the robot's tracks
    (a DELETEALL first, cylinders, a velocity arrow for a track that moves)."""
    from ddmpc.planning import Movers

    bag = tmp_path / "movers.mcap"
    row = [3.5, 6.5, 0.0, 0.3, 0.3]       # in the first room, seen from the start (1.5, 9.5)
    assert main(["navigate", "--map", "examples/maps/rooms.txt", "--sensing", "lidar", "--add-mover", ",".join(map(str, row)),
                 "--time-limit", "3", "--latency", "none", "--bag", str(bag), "--quiet"]) == 0
    movers = Movers.constant_velocity([row])
    drawn, tracks = [], []
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics["/movers"] == topics["/tracks"] == "visualization_msgs/msg/MarkerArray"
        for conn, t_ns, raw in reader.messages():
            if conn.topic in ("/movers", "/tracks"):
                msg = reader.deserialize(raw, conn.msgtype)
                stamp = msg.markers[0].header.stamp
                assert stamp.sec * 10**9 + stamp.nanosec == t_ns
                (drawn if conn.topic == "/movers" else tracks).append((t_ns * 1e-9, msg.markers))
    assert len(drawn) > 20
    for t, markers in drawn[::7]:
        (m,) = markers
        assert m.type == 3 and m.header.frame_id == "odom" and not m.frame_locked
        np.testing.assert_allclose([m.pose.position.x, m.pose.position.y, m.scale.x / 2], movers.circles_at(t)[0],
                                   atol=1e-3)
    assert len({round(m[0].pose.position.y, 3) for _, m in drawn}) > 10      # it moves
    assert tracks and all(m[0].action == 3 for _, m in tracks)
    arrows = [m for _, ms in tracks for m in ms[1:] if m.type == 0]
    assert arrows and all(len(a.points) == 2 for a in arrows)
    # the mover is tracked: a cylinder within 0.3 m of where it truly was at that scan
    near = [t for t, ms in tracks for m in ms[1:] if m.type == 3 and np.hypot(
        *(np.array([m.pose.position.x, m.pose.position.y]) - movers.circles_at(t)[0, :2])) < 0.3]
    assert len(near) > 3, len(near)
