"""Conversions between ROS 2 messages and ddmpc's numpy arrays.

Every reader checks what it is given and raises ValueError naming the field: a message that
cannot be what it says (a scan whose angles contradict its beam count, a zero quaternion, a
map cell value outside -1..100) is refused, never turned into a pose, an obstacle or free
space. A non-unit quaternion is normalised (what it means is clear).
"""

from __future__ import annotations

import math
import struct

import numba as nb
import numpy as np
from geometry_msgs.msg import Point, PoseStamped, Quaternion, Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import LaserScan

__all__ = ["yaw_from_quaternion", "quaternion_from_yaw", "pose_from_odometry", "path_to_array",
           "path_from_cdr", "array_to_path", "make_twist", "odometry_msg", "scan_from_msg", "scan_msg",
           "grid_from_msg", "grid_msg", "cylinder_markers", "MAX_FOLDED_BEAMS", "MAX_PLAN_POSES", "MOVER_COLOUR",
           "TRACK_COLOURS", "MARKER_HEIGHT_M"]

#: map_server's trinary thresholds, in percent: above this a cell is occupied, below free_thresh free
OCCUPIED_PERCENT = 65
FREE_PERCENT = 19.6


#: the most poses a plan (``plan`` topic or FollowPath goal) may have: 1 km at 5 cm
MAX_PLAN_POSES = 20_000

#: a scan with more beams is folded as this many (the nearest return of each group): the cost
#: of a scan is bounded whatever the driver sends, and 2048 beams resolve 5 cm cells to 16 m
MAX_FOLDED_BEAMS = 2048


def _yaw(x: float, y: float, z: float, w: float) -> float:
    """Heading (rad) of the quaternion ``(x, y, z, w)`` of any non-zero length (nan for zero)."""
    n2 = x * x + y * y + z * z + w * w
    if not (math.isfinite(n2) and n2 > 1e-12):
        return math.nan
    return math.atan2(2.0 * (w * z + x * y), n2 - 2.0 * (y * y + z * z))


def yaw_from_quaternion(q, name: str = "orientation") -> float:
    """Heading (rad) of a planar orientation quaternion, normalised first. Raises ValueError
    naming ``name`` for a zero or non-finite one."""
    yaw = _yaw(q.x, q.y, q.z, q.w)
    if math.isnan(yaw):
        raise ValueError(f"{name}: must be a non-zero, finite quaternion, got ({q.x!r}, {q.y!r}, {q.z!r}, {q.w!r})")
    return yaw


def quaternion_from_yaw(yaw: float) -> Quaternion:
    q = Quaternion()
    q.z = math.sin(0.5 * yaw)
    q.w = math.cos(0.5 * yaw)
    return q


def pose_from_odometry(msg: Odometry) -> np.ndarray:
    """``[x_m, y_m, theta_rad]`` of an Odometry message. Raises ValueError naming the field for
    a non-finite position or a zero quaternion."""
    p = msg.pose.pose
    if not (math.isfinite(p.position.x) and math.isfinite(p.position.y)):
        raise ValueError(f"odom.pose.pose.position: must be finite, got ({p.position.x!r}, {p.position.y!r})")
    return np.array([p.position.x, p.position.y, yaw_from_quaternion(p.orientation, "odom.pose.pose.orientation")])


def _poses_to_array(xyzw: np.ndarray) -> np.ndarray:
    """``(n, 3)`` poses of ``(n, 6)`` rows ``x, y, qx, qy, qz, qw`` (nan heading for a zero
    quaternion)."""
    x, y, qx, qy, qz, qw = xyzw.T
    n2 = qx * qx + qy * qy + qz * qz + qw * qw
    with np.errstate(invalid="ignore"):
        yaw = np.arctan2(2.0 * (qw * qz + qx * qy), n2 - 2.0 * (qy * qy + qz * qz))
    yaw[~(np.isfinite(n2) & (n2 > 1e-12))] = np.nan
    return np.column_stack([x, y, yaw])


def path_to_array(msg: Path) -> np.ndarray:
    """Poses ``(n, 3)`` of a Path message (a zero quaternion gives a nan heading)."""
    rows = [(ps.pose.position.x, ps.pose.position.y, ps.pose.orientation.x, ps.pose.orientation.y,
             ps.pose.orientation.z, ps.pose.orientation.w) for ps in msg.poses]
    return _poses_to_array(np.array(rows, dtype=float).reshape(-1, 6))


@nb.njit(cache=True)
def _pose_offsets(body: np.ndarray, pos: int, count: int) -> np.ndarray:
    """Where each PoseStamped's ``geometry_msgs/Pose`` (7 doubles) starts in ``body``, from
    ``pos``: a header (stamp, frame_id of any length) then the pose, 8-aligned. Fewer than
    ``count`` offsets: the message ended early."""
    out = np.empty(count, np.int64)
    n = body.shape[0]
    for k in range(count):
        pos += (4 - pos % 4) % 4
        pos += 8                                        # the pose's stamp
        if pos + 4 > n:
            return out[:k]
        length = np.int64(body[pos]) | np.int64(body[pos + 1]) << 8 | np.int64(body[pos + 2]) << 16 | \
            np.int64(body[pos + 3]) << 24
        if length == 0:
            return out[:k]                              # a CDR string holds at least its NUL
        pos += 4 + length
        pos += (8 - pos % 8) % 8
        if pos + 56 > n:
            return out[:k]
        out[k] = pos
        pos += 56
    return out


def path_from_cdr(raw: bytes, max_poses: int) -> tuple[str, object, np.ndarray]:
    """``(frame_id, stamp, poses (n, 3))`` of a nav_msgs/Path as its serialized bytes (what a raw
    subscription receives), read without building a Python message per pose: rclpy takes
    about 50 us a pose to deserialize one, 1 s for a 20000-pose plan, in the thread that runs
    the control tick. The pose count is read first, so a plan over ``max_poses`` costs
    nothing to refuse. Little-endian CDR (what ROS 2's DDS layers write); any other encoding
    goes through rclpy. Raises ValueError naming the field."""
    if len(raw) < 4 or raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError("plan: not a CDR-encoded message")
    if raw[1] == 0:                         # big-endian: rare, and rclpy reads it
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(raw, Path)
        if len(msg.poses) > max_poses:
            raise ValueError(f"plan.poses: at most {max_poses} poses, got {len(msg.poses)}")
        return msg.header.frame_id, msg.header.stamp, path_to_array(msg)
    from builtin_interfaces.msg import Time

    body = np.frombuffer(raw, dtype=np.uint8, offset=4)    # CDR aligns relative to the body
    if len(body) < 16:
        raise ValueError("plan: the message ends early (malformed)")
    sec, nanosec, n_frame = struct.unpack_from("<iII", body, 0)
    pos = 12 + n_frame
    if n_frame == 0 or pos + 4 > len(body):
        raise ValueError("plan.header.frame_id: runs past the message's end (malformed)")
    frame_id = bytes(body[12:pos - 1]).decode("utf-8", "replace")
    pos += -pos % 4
    (count,) = struct.unpack_from("<I", body, pos)
    if count > max_poses:
        raise ValueError(f"plan.poses: at most {max_poses} poses, got {count}")
    if count * 72 > len(body):              # each pose takes at least 72 bytes
        raise ValueError(f"plan.poses: the message is too short for {count} poses (malformed)")
    offsets = _pose_offsets(body, pos + 4, count)
    if len(offsets) < count:
        raise ValueError("plan: the message ends early (malformed)")
    doubles = np.frombuffer(raw, dtype="<f8", count=(len(raw) - 4) // 8, offset=4)
    block = doubles[offsets[:, None] // 8 + np.arange(7)]     # x y z qx qy qz qw of each pose
    rows = block[:, [0, 1, 3, 4, 5, 6]]
    return frame_id, Time(sec=sec, nanosec=nanosec), _poses_to_array(rows)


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


def scan_from_msg(msg: LaserScan, mount_m=(0.0, 0.0), name: str = "scan", max_beams: int | None = None):
    """A :class:`~ddmpc.perception.Scan` (no pose yet: the caller places it) of a LaserScan,
    whose frame sits ``mount_m`` ``(x, y)`` in the robot's frame. Ranges follow REP 117:
    ``+inf`` or beyond ``range_max`` is no return (free to ``range_max``); ``nan``, ``-inf``
    and anything below ``range_min`` are not measurements (dropped). Beam ``k`` is at
    ``angle_min + k * angle_increment`` (a negative increment is a scan taken clockwise,
    read in its order). With ``max_beams``, a longer scan keeps the nearest return of each
    group of consecutive beams (an obstacle is never thinned away). Raises ValueError naming
    the field for a scan that cannot be one (no beams, more than ``MAX_BEAMS``, a zero or
    non-finite angle step, an ``angle_max`` that contradicts the beam count, bad range
    limits)."""
    from ddmpc.perception import LaserConfig, Scan
    from ddmpc.perception.laser import MAX_BEAMS, MAX_RANGE_M

    n = len(msg.ranges)
    if not 2 <= n <= MAX_BEAMS:
        raise ValueError(f"scan.ranges: must hold 2 to {MAX_BEAMS} beams, got {n}")
    inc, a0 = float(msg.angle_increment), float(msg.angle_min)
    if not (math.isfinite(inc) and math.isfinite(a0) and inc != 0.0 and abs(inc) * (n - 1) <= 2 * math.pi + 1e-6):
        raise ValueError(f"scan.angle_increment: must be finite, non-zero and span at most a turn, got {inc!r}")
    # drivers differ on whether angle_max is the last beam or the end of the last one
    a_max, last = float(msg.angle_max), a0 + inc * (n - 1)
    if not (math.isfinite(a_max) and abs(a_max - last) <= abs(inc) * 1.01 + 1e-4):
        raise ValueError(f"scan.angle_max: {a_max!r} contradicts {n} beams from angle_min {a0!r} in steps of "
                         f"{inc!r} (the last is at {last:.6g})")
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
    fov = min(2 * math.pi, abs(inc) * n)
    if max_beams is not None and n > max_beams:
        ranges, angles = _nearest_of_groups(ranges, angles, -(-n // max_beams))
    laser = LaserConfig(name, fov, len(ranges), lo, hi, 1000.0, mount_m=(float(mount_m[0]), float(mount_m[1])))
    return Scan(ranges, angles, np.zeros(3), 0.0, laser)


def _nearest_of_groups(ranges: np.ndarray, angles: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """One beam of each ``k`` consecutive ones: the nearest return (else a no-return, else a
    dropped beam), at its own angle."""
    n = len(ranges)
    pad = -n % k
    r = np.concatenate([ranges, np.full(pad, np.nan)]).reshape(-1, k)
    a = np.concatenate([angles, np.full(pad, np.nan)]).reshape(-1, k)
    key = np.where(np.isnan(r), np.inf, r)
    key = np.where(np.isinf(r) & ~np.isnan(r), 1e300, key)      # a no-return before a dropped beam
    pick = np.argmin(key, axis=1)
    rows = np.arange(len(r))
    return r[rows, pick], a[rows, pick]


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
    origin = np.array([o.position.x, o.position.y], dtype=float)
    if not np.all(np.isfinite(origin)):
        raise ValueError(f"map.info.origin.position: must be finite, got {origin.tolist()!r}")
    if not abs(yaw_from_quaternion(o.orientation, "map.info.origin.orientation")) <= 1e-6:
        raise ValueError("map.info.origin.orientation: a rotated map is not supported (ddmpc's grids are "
                         "axis-aligned)")
    data = np.asarray(msg.data, dtype=np.int16).reshape(h, w).T        # (x, y), as ddmpc's grids
    if data.min() < -1 or data.max() > 100:
        bad = int(data.min()) if data.min() < -1 else int(data.max())
        raise ValueError(f"map.data: cell values must be -1 (unknown) or 0-100 (percent occupied), got {bad}")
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


#: the markers' colours (r, g, b, a): the true movers (the sim's ``~/movers``) and the tracks by
#: what the tracker judges them (the controller's ``~/tracks``)
MOVER_COLOUR = (0.2, 0.45, 0.95, 0.6)
TRACK_COLOURS = {"moving": (0.95, 0.25, 0.1, 0.8), "static": (0.55, 0.55, 0.55, 0.6),
                 "unconfirmed": (0.95, 0.8, 0.1, 0.6)}
#: a cylinder marker's height (m); a velocity arrow is drawn on its top, 1 s of travel long
MARKER_HEIGHT_M = 0.4


def cylinder_markers(states, frame_id: str, stamp, ns, colour, arrows=None, ids=None,
                     height_m: float = MARKER_HEIGHT_M):
    """A visualization_msgs/MarkerArray of moving circles ``states`` ``(n, 5)`` ``[x_m, y_m,
    radius_m, vx_mps, vy_mps]``: first a DELETEALL (what the last array showed goes), then a
    cylinder each in namespace ``ns`` (a string, or one per row), coloured ``colour`` (r, g, b,
    a; or one per row), and where ``arrows`` ``(n,)`` is true an ARROW in ``<ns>/velocity``
    from its top along its velocity, 1 s of travel. ``ids``: the markers' ids (default 0..n-1)."""
    from visualization_msgs.msg import Marker, MarkerArray

    states = np.asarray(states, dtype=float).reshape(-1, 5)
    n = len(states)
    names = [ns] * n if isinstance(ns, str) else list(ns)
    colours = np.broadcast_to(np.asarray(colour, dtype=float), (n, 4)) if n else np.zeros((0, 4))
    arrows = np.zeros(n, dtype=bool) if arrows is None else np.asarray(arrows, dtype=bool)
    ids = range(n) if ids is None else ids
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id, clear.header.stamp = frame_id, stamp
    out = MarkerArray(markers=[clear])
    for (x, y, r, vx, vy), name, rgba, arrow, i in zip(states, names, colours, arrows, ids):
        m = Marker(ns=name, id=int(i), type=Marker.CYLINDER, action=Marker.ADD)
        m.header.frame_id, m.header.stamp = frame_id, stamp
        m.pose.position.x, m.pose.position.y, m.pose.position.z = float(x), float(y), 0.5 * height_m
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = 2.0 * float(r)
        m.scale.z = float(height_m)
        m.color.r, m.color.g, m.color.b, m.color.a = (float(c) for c in rgba)
        out.markers.append(m)
        if arrow:
            a = Marker(ns=f"{name}/velocity", id=int(i), type=Marker.ARROW, action=Marker.ADD)
            a.header = m.header
            a.pose.orientation.w = 1.0
            a.points = [Point(x=float(x), y=float(y), z=float(height_m)),
                        Point(x=float(x + vx), y=float(y + vy), z=float(height_m))]
            a.scale.x, a.scale.y, a.scale.z = 0.04, 0.09, 0.1       # shaft and head diameters, head length
            a.color = m.color
            out.markers.append(a)
    return out
