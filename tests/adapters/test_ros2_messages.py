"""Conversions between ROS 2 messages and ddmpc's arrays: round trips, REP 117 ranges, and
malformed messages refused with the field named (a node logs that and keeps running)."""

import math

import numpy as np
import pytest

pytest.importorskip("sensor_msgs.msg")

from ddmpc.adapters.ros2.messages import grid_from_msg, grid_msg, scan_from_msg, scan_msg  # noqa: E402
from ddmpc.perception import LASER_PRESETS, LaserWorld, cast_scan  # noqa: E402
from ddmpc.planning import from_array  # noqa: E402


def test_a_scan_survives_the_round_trip_through_laserscan():
    laser = LASER_PRESETS["jackal"]
    scan = cast_scan(LaserWorld(np.array([[2.0, 0.5, 0.3], [-1.0, 3.0, 0.5]])), [0.0, 0.0, 0.4], laser)
    back = scan_from_msg(scan_msg(scan, "base_scan", None), laser.mount_m)
    np.testing.assert_allclose(back.angles_rad, scan.angles_rad, atol=1e-6)
    finite = np.isfinite(scan.ranges_m)
    assert finite.sum() > 20 and np.array_equal(np.isfinite(back.ranges_m), finite)
    np.testing.assert_allclose(back.ranges_m[finite], scan.ranges_m[finite], rtol=1e-6)
    assert back.laser.range_max_m == laser.range_max_m and back.laser.mount_m == laser.mount_m


def test_laserscan_ranges_follow_rep_117():
    from sensor_msgs.msg import LaserScan

    msg = LaserScan(angle_min=-1.0, angle_max=1.5, angle_increment=0.5, range_min=0.1, range_max=5.0,
                    ranges=[1.0, math.inf, 7.0, math.nan, -math.inf, 0.05])
    r = scan_from_msg(msg).ranges_m
    assert r[0] == 1.0
    assert r[1] == math.inf and r[2] == math.inf        # no return within range: free to range_max
    assert np.all(np.isnan(r[3:]))                       # not measurements: dropped


@pytest.mark.parametrize("fields, name", [
    ({"ranges": [1.0]}, "scan.ranges"),
    ({"ranges": [1.0] * 20_001}, "scan.ranges"),
    ({"angle_increment": 0.0}, "scan.angle_increment"),
    ({"angle_increment": math.nan}, "scan.angle_increment"),
    ({"angle_increment": 1.0}, "scan.angle_increment"),          # 10 beams a radian apart: more than a turn
    ({"range_max": 0.0}, "scan.range_max"),
    ({"range_min": math.inf}, "scan.range_max"),
    ({"ranges": [1.0] * 5}, "scan.angle_max"),                  # angle_max says 10 beams, ranges holds 5
    ({"angle_max": math.nan}, "scan.angle_max"),
    ({"angle_min": 1.0, "angle_max": -1.0}, "scan.angle_max"),  # min > max with a positive step
])
def test_a_malformed_laserscan_is_refused_naming_the_field(fields, name):
    from sensor_msgs.msg import LaserScan

    base = {"angle_min": -1.0, "angle_max": -0.1, "angle_increment": 0.1, "range_min": 0.1, "range_max": 5.0,
            "ranges": [1.0] * 10}
    with pytest.raises(ValueError, match=rf"^{name}:"):
        scan_from_msg(LaserScan(**(base | fields)))


def test_a_grid_survives_the_round_trip_through_occupancygrid():
    rng = np.random.default_rng(0)
    grid = from_array(rng.random((23, 17)) < 0.3, 0.05, origin_m=(-1.5, 2.0))
    back = grid_from_msg(grid_msg(grid, "map", None))
    assert np.array_equal(back.occupied, grid.occupied)       # x along the width, y along the height
    assert back.cell_size_m == pytest.approx(0.05) and np.allclose(back.origin_m, [-1.5, 2.0])


def test_occupancygrid_values_and_unknown_cells():
    from nav_msgs.msg import OccupancyGrid

    msg = OccupancyGrid()
    msg.info.resolution, msg.info.width, msg.info.height = 0.1, 4, 1
    msg.info.origin.orientation.w = 1.0
    msg.data = [0, 64, 65, -1]
    assert grid_from_msg(msg).occupied[:, 0].tolist() == [False, False, True, True]
    assert grid_from_msg(msg, unknown_occupied=False).occupied[:, 0].tolist() == [False, False, True, False]


@pytest.mark.parametrize("change, name", [
    (lambda m: setattr(m.info, "width", 0), "map.info"),
    (lambda m: setattr(m.info, "width", 10_000_000), "map.info"),     # 20 M cells
    (lambda m: setattr(m, "data", [0] * 5), "map.data"),
    (lambda m: setattr(m.info, "resolution", 0.0), "map.info.resolution"),
    (lambda m: setattr(m.info.origin.orientation, "z", 0.5), "map.info.origin"),
    (lambda m: setattr(m.info.origin.position, "x", math.nan), "map.info.origin.position"),
    (lambda m: setattr(m.info.origin.orientation, "w", math.nan), "map.info.origin.orientation"),
    (lambda m: setattr(m.info.origin.orientation, "w", 0.0), "map.info.origin.orientation"),   # a zero quaternion
    (lambda m: setattr(m, "data", [0, 0, 101, 0, 0, 0]), "map.data"),
    (lambda m: setattr(m, "data", [0, 0, -2, 0, 0, 0]), "map.data"),
])
def test_a_malformed_occupancygrid_is_refused_naming_the_field(change, name):
    from nav_msgs.msg import OccupancyGrid

    msg = OccupancyGrid()
    msg.info.resolution, msg.info.width, msg.info.height = 0.1, 3, 2
    msg.info.origin.orientation.w = 1.0
    msg.data = [0] * 6
    change(msg)
    with pytest.raises(ValueError, match=rf"^{name}"):
        grid_from_msg(msg)


def _scan_of(ranges, a0, inc):
    from sensor_msgs.msg import LaserScan

    return LaserScan(angle_min=a0, angle_max=a0 + inc * (len(ranges) - 1), angle_increment=inc, range_min=0.1,
                     range_max=10.0, ranges=[float(r) for r in ranges])


def test_a_clockwise_scan_is_read_in_its_order():
    """A negative increment: beam k at angle_min + k * increment, so the same beams listed the
    other way round give the same points."""
    rng = np.random.default_rng(3)
    r = rng.uniform(0.5, 5.0, 90)
    ccw = scan_from_msg(_scan_of(r, -1.0, 0.02))
    cw = scan_from_msg(_scan_of(r[::-1], -1.0 + 0.02 * 89, -0.02))
    pts = lambda s: np.column_stack([s.ranges_m * np.cos(s.angles_rad), s.ranges_m * np.sin(s.angles_rad)])  # noqa: E731
    np.testing.assert_allclose(pts(cw)[::-1], pts(ccw), atol=1e-9)


def test_a_long_scan_is_thinned_to_the_nearest_return_of_each_group():
    r = np.full(10_000, np.inf)
    r[5003] = 2.0                      # one beam sees a thin post
    r[7000:7010] = np.nan              # a group of dropped beams stays dropped
    scan = scan_from_msg(_scan_of(r, -math.pi, 2 * math.pi / 10_000), max_beams=1000)
    assert len(scan.ranges_m) == 1000
    k = int(np.nanargmin(np.where(np.isfinite(scan.ranges_m), scan.ranges_m, np.nan)))
    assert scan.ranges_m[k] == 2.0 and scan.angles_rad[k] == pytest.approx(-math.pi + 5003 * 2 * math.pi / 10_000)
    assert np.isnan(scan.ranges_m[700]) and np.isinf(scan.ranges_m[699])
    assert np.sum(np.isfinite(scan.ranges_m)) == 1


def test_odometry_quaternions_are_normalised_and_a_zero_one_refused():
    from ddmpc.adapters.ros2.messages import odometry_msg, pose_from_odometry

    msg = odometry_msg([1.0, 2.0, 0.7], 0.0, 0.0, "odom", "base", None)
    q = msg.pose.pose.orientation
    q.z, q.w = q.z * 3.0, q.w * 3.0                     # not unit: the same heading
    assert pose_from_odometry(msg)[2] == pytest.approx(0.7)
    q.x, q.y, q.z, q.w = 0.0, 0.0, 0.0, 0.0
    with pytest.raises(ValueError, match="^odom.pose.pose.orientation:"):
        pose_from_odometry(msg)
    q.w, msg.pose.pose.position.x = 1.0, math.nan
    with pytest.raises(ValueError, match="^odom.pose.pose.position:"):
        pose_from_odometry(msg)


def test_a_path_read_from_its_bytes_equals_rclpys_reading():
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Path
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header

    from ddmpc.adapters.ros2.messages import array_to_path, path_from_cdr, path_to_array

    rng = np.random.default_rng(7)
    for n, frame in ((0, "map"), (1, ""), (37, "odom"), (500, "a_longer_frame_name")):
        msg = array_to_path(np.column_stack([rng.normal(size=(n, 2)) * 10, rng.uniform(-3, 3, n)]), frame, Time())
        for k, ps in enumerate(msg.poses):          # per-pose frames of any length, as planners write them
            ps.header = Header(frame_id="m" * (k % 5))
        msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
        got_frame, stamp, poses = path_from_cdr(serialize_message(msg), 1000)
        assert got_frame == frame and (stamp.sec, stamp.nanosec) == (12, 345)
        np.testing.assert_array_equal(poses, path_to_array(msg))
    raw = serialize_message(msg)
    with pytest.raises(ValueError, match=r"^plan.poses: at most 100 poses, got 500"):
        path_from_cdr(raw, 100)
    for cut in (3, 20, len(raw) // 2, len(raw) - 1):
        with pytest.raises(ValueError, match="^plan"):
            path_from_cdr(raw[:cut], 1000)
    # a count that claims more poses than the bytes can hold is refused before any is read
    forged = bytearray(serialize_message(Path()))
    forged[-4:] = (19_999).to_bytes(4, "little")
    with pytest.raises(ValueError, match="too short"):
        path_from_cdr(bytes(forged), 20_000)
