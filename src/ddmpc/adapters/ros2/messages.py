"""Conversions between ROS 2 messages and ddmpc's numpy arrays."""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseStamped, Quaternion, Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import LaserScan

__all__ = ["yaw_from_quaternion", "quaternion_from_yaw", "pose_from_odometry", "path_to_array",
           "array_to_path", "make_twist", "odometry_msg", "scan_from_msg", "scan_msg", "grid_from_msg",
           "grid_msg"]

#: map_server's trinary thresholds, in percent: above this a cell is occupied, below free_thresh free
OCCUPIED_PERCENT = 65
FREE_PERCENT = 19.6


def yaw_from_quaternion(q) -> float:
    """Heading (rad) of a planar orientation quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    q = Quaternion()
    q.z = math.sin(0.5 * yaw)
    q.w = math.cos(0.5 * yaw)
    return q


def pose_from_odometry(msg: Odometry) -> np.ndarray:
    """``[x_m, y_m, theta_rad]`` of an Odometry message."""
    p = msg.pose.pose
    return np.array([p.position.x, p.position.y, yaw_from_quaternion(p.orientation)])


def path_to_array(msg: Path) -> np.ndarray:
    """Poses ``(n, 3)`` of a Path message."""
    return np.array([[ps.pose.position.x, ps.pose.position.y, yaw_from_quaternion(ps.pose.orientation)]
                     for ps in msg.poses]).reshape(-1, 3)


def array_to_path(states: np.ndarray, frame_id: str, stamp) -> Path:
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    for x, y, th in np.asarray(states, dtype=float):
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation = quaternion_from_yaw(float(th))
        msg.poses.append(ps)
    return msg


def make_twist(v_mps: float, omega_radps: float, stamped: bool, frame_id: str, stamp):
    twist = Twist()
    twist.linear.x = float(v_mps)
    twist.angular.z = float(omega_radps)
    if not stamped:
        return twist
    msg = TwistStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.twist = twist
    return msg


def odometry_msg(state, v_mps: float, omega_radps: float, frame_id: str, child_frame_id: str, stamp) -> Odometry:
    msg = Odometry()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(state[0]), float(state[1])
    msg.pose.pose.orientation = quaternion_from_yaw(float(state[2]))
    msg.twist.twist.linear.x = float(v_mps)
    msg.twist.twist.angular.z = float(omega_radps)
    return msg


def scan_from_msg(msg: LaserScan, mount_m=(0.0, 0.0), name: str = "scan"):
    """A :class:`~ddmpc.perception.Scan` (no pose yet: the caller places it) of a LaserScan,
    whose frame sits ``mount_m`` ``(x, y)`` in the robot's frame. Ranges follow REP 117:
    ``+inf`` or beyond ``range_max`` is no return (free to ``range_max``); ``nan``, ``-inf``
    and anything below ``range_min`` are not measurements (dropped). Raises ValueError naming
    the field for a scan that cannot be one (no beams, more than ``MAX_BEAMS``, a zero or
    non-finite angle step, bad ranges limits)."""
    from ddmpc.perception import LaserConfig, Scan
    from ddmpc.perception.laser import MAX_BEAMS, MAX_RANGE_M

    n = len(msg.ranges)
    if not 2 <= n <= MAX_BEAMS:
        raise ValueError(f"scan.ranges: must hold 2 to {MAX_BEAMS} beams, got {n}")
    inc, a0 = float(msg.angle_increment), float(msg.angle_min)
    if not (math.isfinite(inc) and math.isfinite(a0) and inc != 0.0 and abs(inc) * (n - 1) <= 2 * math.pi + 1e-6):
        raise ValueError(f"scan.angle_increment: must be finite, non-zero and span at most a turn, got {inc!r}")
    lo, hi = float(msg.range_min), float(msg.range_max)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi <= MAX_RANGE_M):
        raise ValueError(f"scan.range_max: must satisfy 0 <= range_min < range_max <= {MAX_RANGE_M:g}, "
                         f"got {lo!r}, {hi!r}")
    ranges = np.asarray(msg.ranges, dtype=float).copy()
    no_return = (ranges == np.inf) | (ranges > hi)
    invalid = ~np.isfinite(ranges) & ~no_return | (ranges < lo)
    ranges[no_return] = np.inf
    ranges[invalid] = np.nan
    angles = a0 + inc * np.arange(n)
    laser = LaserConfig(name, min(2 * math.pi, abs(inc) * n), n, lo, hi, 1000.0,
                        mount_m=(float(mount_m[0]), float(mount_m[1])))
    return Scan(ranges, angles, np.zeros(3), 0.0, laser)


def scan_msg(scan, frame_id: str, stamp) -> LaserScan:
    """The LaserScan of a ddmpc scan (no return: ``+inf``; dropped beam: ``nan``)."""
    msg = LaserScan()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    a = scan.angles_rad
    msg.angle_min, msg.angle_max = float(a[0]), float(a[-1])
    msg.angle_increment = float(a[1] - a[0])
    msg.scan_time = 1.0 / scan.laser.rate_hz
    msg.time_increment = 0.0
    msg.range_min, msg.range_max = float(scan.laser.range_min_m), float(scan.laser.range_max_m)
    msg.ranges = scan.ranges_m.astype(np.float32).tolist()
    return msg


def grid_from_msg(msg: OccupancyGridMsg, unknown_occupied: bool = True):
    """The :class:`~ddmpc.planning.OccupancyGrid` of a nav_msgs/OccupancyGrid (row-major, row
    ``y``; values 0-100, -1 unknown; occupied from 65 %, map_server's threshold). Raises
    ValueError naming the field for a map that cannot be one (no cells, a data length that
    is not width x height, too many cells, a rotated origin, a bad resolution)."""
    from ddmpc.planning import MAX_MAP_CELLS, OccupancyGrid

    info = msg.info
    w, h = int(info.width), int(info.height)
    if not (w >= 1 and h >= 1 and w * h <= MAX_MAP_CELLS):
        raise ValueError(f"map.info: width x height must be 1 to {MAX_MAP_CELLS} cells, got {w} x {h}")
    if len(msg.data) != w * h:
        raise ValueError(f"map.data: must hold width x height = {w * h} cells, got {len(msg.data)}")
    res = float(info.resolution)
    if not (math.isfinite(res) and 1e-3 <= res <= 100.0):
        raise ValueError(f"map.info.resolution: must be in [0.001, 100] m, got {res!r}")
    o = info.origin
    if abs(yaw_from_quaternion(o.orientation)) > 1e-6:
        raise ValueError("map.info.origin: a rotated map is not supported (ddmpc's grids are axis-aligned)")
    origin = np.array([o.position.x, o.position.y], dtype=float)
    if not np.all(np.isfinite(origin)):
        raise ValueError("map.info.origin: must be finite")
    data = np.asarray(msg.data, dtype=np.int16).reshape(h, w).T        # (x, y), as ddmpc's grids
    occupied = (data >= OCCUPIED_PERCENT) | ((data < 0) & unknown_occupied)
    return OccupancyGrid(occupied, res, origin)


def grid_msg(grid, frame_id: str, stamp) -> OccupancyGridMsg:
    """The nav_msgs/OccupancyGrid of a ddmpc grid: 100 occupied, 0 free."""
    msg = OccupancyGridMsg()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.info.resolution = float(grid.cell_size_m)
    msg.info.width, msg.info.height = int(grid.shape[0]), int(grid.shape[1])
    msg.info.origin.position.x, msg.info.origin.position.y = float(grid.origin_m[0]), float(grid.origin_m[1])
    msg.info.origin.orientation.w = 1.0
    msg.data = (grid.occupied.T.astype(np.int8) * 100).reshape(-1).tolist()
    return msg
