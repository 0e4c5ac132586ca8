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

    msg = LaserScan(angle_min=-1.0, angle_increment=0.5, range_min=0.1, range_max=5.0,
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
])
def test_a_malformed_laserscan_is_refused_naming_the_field(fields, name):
    from sensor_msgs.msg import LaserScan

    base = {"angle_min": -1.0, "angle_increment": 0.1, "range_min": 0.1, "range_max": 5.0, "ranges": [1.0] * 10}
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
