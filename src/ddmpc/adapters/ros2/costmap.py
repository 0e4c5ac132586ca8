"""What Nav2's behaviour server and collision monitor read from a controller server: its local
costmap (``local_costmap/costmap_raw``, nav2_msgs/Costmap) and the robot's footprint
(``local_costmap/published_footprint``, geometry_msgs/PolygonStamped), made from the
navigator's map.

The costmap is a rolling window round the robot, as Nav2's local costmap: an obstacle of the
robot's map is ``LETHAL`` (254), a cell within the footprint's inscribed radius of one
``INSCRIBED`` (253), anything else free (0; unknown space is free, as ddmpc's planner and
Nav2's default local costmap, ``track_unknown_space: false``, take it). So a Spin or a BackUp
is checked against what ddmpc itself sees.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

__all__ = ["LETHAL", "INSCRIBED", "costmap_window", "costmap_msg", "footprint_polygon"]

LETHAL = 254
INSCRIBED = 253
#: the most cells on a side of the window: 20 m at 5 cm
MAX_WINDOW_CELLS = 400


def costmap_window(occupied: np.ndarray, origin_m, cell_m: float, center_xy, size_m: float,
                   inscribed_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The costs ``(nx, ny)`` uint8 of the square ``size_m`` window of the bool grid
    ``occupied`` ``(x, y)`` centred on ``center_xy``, on the grid's own lattice, and the
    window's origin (m). Cells outside the grid are free."""
    n = int(min(MAX_WINDOW_CELLS, max(1, round(size_m / cell_m))))
    lo = np.floor((np.asarray(center_xy, dtype=float) - np.asarray(origin_m, dtype=float)) / cell_m).astype(int) - n // 2
    window = np.zeros((n, n), dtype=bool)
    src_lo = np.maximum(lo, 0)
    src_hi = np.minimum(lo + n, occupied.shape)
    if np.all(src_hi > src_lo):
        window[src_lo[0] - lo[0]:src_hi[0] - lo[0], src_lo[1] - lo[1]:src_hi[1] - lo[1]] = \
            occupied[src_lo[0]:src_hi[0], src_lo[1]:src_hi[1]]
    costs = np.zeros((n, n), dtype=np.uint8)
    if window.any():
        near = ndimage.distance_transform_edt(~window) * cell_m <= inscribed_m
        costs[near] = INSCRIBED
        costs[window] = LETHAL
    return costs, np.asarray(origin_m, dtype=float) + lo * cell_m


def costmap_msg(costs: np.ndarray, origin_m, cell_m: float, frame_id: str, stamp):
    """nav2_msgs/Costmap of ``costs`` ``(x, y)``: row-major with x fastest, as Nav2's."""
    from nav2_msgs.msg import Costmap

    msg = Costmap()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    meta = msg.metadata
    meta.map_load_time = stamp
    meta.update_time = stamp
    meta.layer = "ddmpc"
    meta.resolution = float(cell_m)
    meta.size_x, meta.size_y = int(costs.shape[0]), int(costs.shape[1])
    meta.origin.position.x, meta.origin.position.y = float(origin_m[0]), float(origin_m[1])
    meta.origin.orientation.w = 1.0
    msg.data = costs.T.reshape(-1).tobytes()
    return msg


def footprint_polygon(footprint, pose, frame_id: str, stamp, corners: int = 16):
    """geometry_msgs/PolygonStamped of the robot's outline at ``pose``: the rectangle's four
    corners, or a ``corners``-gon round a circle robot."""
    from geometry_msgs.msg import Point32, PolygonStamped

    if footprint.width_m:
        hl, hw = 0.5 * footprint.length_m, 0.5 * footprint.width_m
        body = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    else:
        a = np.linspace(0.0, 2 * math.pi, corners, endpoint=False)
        body = footprint.radius_m * np.column_stack([np.cos(a), np.sin(a)])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    world = body @ np.array([[c, s], [-s, c]]) + np.asarray(pose[:2], dtype=float)
    msg = PolygonStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in world]
    return msg
