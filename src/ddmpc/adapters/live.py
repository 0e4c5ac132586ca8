"""A live view of a run in Foxglove: a Foxglove WebSocket server (``foxglove-sdk``, loopback by
default) that streams, while the run goes on, what the 3D panel and the plots need.

Topics (Foxglove's own schemas): ``/tf`` (FrameTransforms: ``odom`` -> ``base_link``, and
``map`` -> ``odom`` in navigation), ``/ddmpc/footprint`` (SceneUpdate: the robot's circles,
in ``base_link``), ``/ddmpc/reference_path`` and ``/ddmpc/predicted_path`` (PosesInFrame),
``/ddmpc/obstacles`` (SceneUpdate: cylinders), in a world that moves ``/ddmpc/movers``
(SceneUpdate: the true movers where they are at each step) and ``/ddmpc/tracks`` (SceneUpdate:
the robot's latest tracked movers, each with a velocity arrow 1 s long, at each scan), ``/map`` (Grid: the map, or the robot's own
map when it senses), ``/scan`` (LaserScan, in ``base_link``) and ``/ddmpc/metrics`` (JSON:
time, v, omega, solve time, status, per step). The static topics are repeated every second so
that a client that connects late sees them. ``realtime`` paces the run at wall-clock speed so
that it can be watched. ``docs/foxglove-layout.json`` opens all of it in one click.
"""

from __future__ import annotations

import math
import time

import foxglove
import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    Grid,
    LaserScan,
    PackedElementField,
    PackedElementFieldNumericType,
    Pose,
    PosesInFrame,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    Vector2,
    Vector3,
)

__all__ = ["LiveView", "parse_address"]

#: the static topics (map, obstacles, reference, footprint) are sent again this often (s)
_STATIC_EVERY_S = 1.0


def parse_address(text: str, option: str = "--foxglove") -> tuple[str, int]:
    """``[HOST:]PORT`` -> ``(host, port)``; the host defaults to 127.0.0.1 (loopback)."""
    host, _, port = text.rpartition(":")
    host = host or "127.0.0.1"
    try:
        value = int(port)
    except ValueError:
        raise ValueError(f"{option}: must be [HOST:]PORT, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise ValueError(f"{option}: the port must be in [0, 65535], got {value}")
    return host, value


def _stamp(t_s: float):

    sec = int(math.floor(t_s))
    return Timestamp(sec, int((t_s - sec) * 1e9))


def _pose(x: float, y: float, yaw: float):

    return Pose(position=Vector3(x=float(x), y=float(y), z=0.0),
                orientation=Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw)))


class LiveView:
    """Stream a run to Foxglove. ``address``: ``[HOST:]PORT``; ``path``: the reference (a
    :class:`~ddmpc.reference.PathTable`) or None; ``grid``: the map; ``obstacles`` ``(k, 3)``
    circles; ``perceiver``: a navigation's sensing (its map and latest scan replace ``grid``);
    ``offsets_m``/``radius_m``: the footprint's circles."""

    def __init__(self, address: str, dt_s: float, realtime: bool = False, path=None, grid=None, obstacles=None,
                 perceiver=None, offsets_m=((0.0, 0.0),), radius_m: float = 0.1, navigation: bool = False) -> None:
        host, port = parse_address(address)
        self.server = foxglove.start_server(name="ddmpc", host=host, port=port)
        self.port = self.server.port
        self.dt_s = dt_s
        self.realtime = realtime
        self.path = path
        self.grid = grid
        self.obstacles = np.zeros((0, 3)) if obstacles is None else np.asarray(obstacles, dtype=float).reshape(-1, 3)
        self.perceiver = perceiver
        self.offsets_m = np.asarray(offsets_m, dtype=float).reshape(-1, 2)
        self.radius_m = radius_m
        self.navigation = navigation
        self._t0_wall = None
        self._last_static = -math.inf
        self._scans_sent = 0
        self.movers = None      #: the true movers (a :class:`~ddmpc.planning.Movers`) or None

    def start(self, context: dict) -> None:
        """A navigation's context, before its run (see :func:`~ddmpc.navigation.navigate`)."""
        self.path = context["plan"].path
        self.perceiver = context.get("perceiver")
        self.movers = context.get("movers")
        self.obstacles = np.vstack([self.obstacles, context.get("extra_obstacles", np.zeros((0, 3)))])
        fp = context.get("footprint")
        if fp is not None:
            self.offsets_m, self.radius_m = np.asarray(fp.offsets_m, dtype=float).reshape(-1, 2), fp.radius_m
        self.navigation = True

    def close(self) -> None:
        self.server.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- per step ---------------------------------------------------------------------------
    def step(self, t_s: float, info: dict) -> None:
        """After each control step: ``info`` is :meth:`ClosedLoop.step`'s (``state``, ``record``)."""
        ns = int(t_s * 1e9)
        state = info["state"]
        transforms = [FrameTransform(timestamp=_stamp(t_s), parent_frame_id="odom", child_frame_id="base_link",
                                     translation=Vector3(x=float(state[0]), y=float(state[1]), z=0.0),
                                     rotation=Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * state[2]),
                                                         w=math.cos(0.5 * state[2])))]
        if self.navigation:
            transforms.append(FrameTransform(timestamp=_stamp(t_s), parent_frame_id="map", child_frame_id="odom",
                                             translation=Vector3(x=0.0, y=0.0, z=0.0),
                                             rotation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))
        foxglove.log("/tf", FrameTransforms(transforms=transforms), log_time=ns)
        record = info.get("record")
        if record is not None and record.predicted is not None and np.all(np.isfinite(record.predicted)):
            foxglove.log("/ddmpc/predicted_path", PosesInFrame(timestamp=_stamp(t_s), frame_id="odom",
                                                               poses=[_pose(*p) for p in record.predicted]),
                         log_time=ns)
        if record is not None:
            foxglove.log("/ddmpc/metrics", {"t_s": t_s, "solve_time_ms": record.solve_time_s * 1e3,
                                            "status": record.status.name, "fallback": bool(record.status.is_fallback)},
                         log_time=ns)
        if self.perceiver is not None and self.perceiver.scan_count > self._scans_sent and self.perceiver.scans:
            self._scans_sent = self.perceiver.scan_count
            self._scan(self.perceiver.scans[-1], t_s)
            if self.perceiver.tracker is not None:
                self._tracks(self.perceiver.tracker.obstacles(), t_s)
        if self.movers is not None:
            self._movers(t_s)
        if t_s - self._last_static >= _STATIC_EVERY_S:
            self._last_static = t_s
            self._static(t_s)
        if self.realtime:
            now = time.monotonic()
            if self._t0_wall is None:
                self._t0_wall = now - t_s
            ahead = self._t0_wall + t_s - now
            if ahead > 0:
                time.sleep(ahead)

    def _scan(self, scan, t_s: float) -> None:
        mx, my = scan.laser.mount_m
        ranges = np.where(np.isfinite(scan.ranges_m), scan.ranges_m, 0.0)
        foxglove.log("/scan", LaserScan(timestamp=_stamp(t_s), frame_id="base_link", pose=_pose(mx, my, 0.0),
                                        start_angle=float(scan.angles_rad[0]), end_angle=float(scan.angles_rad[-1]),
                                        ranges=ranges.tolist()), log_time=int(t_s * 1e9))

    def _movers(self, t_s: float) -> None:
        cyl = [CylinderPrimitive(pose=_pose(x, y, 0.0), size=Vector3(x=2 * r, y=2 * r, z=0.5), bottom_scale=1.0,
                                 top_scale=1.0, color=Color(r=0.9, g=0.2, b=0.1, a=0.8))
               for x, y, r in self.movers.circles_at(t_s)]
        foxglove.log("/ddmpc/movers", SceneUpdate(entities=[SceneEntity(timestamp=_stamp(t_s), frame_id="odom",
                                                                        id="movers", cylinders=cyl)]),
                     log_time=int(t_s * 1e9))

    def _tracks(self, rows, t_s: float, ahead_s: float = 1.0) -> None:
        """The tracked movers ``(k, 6)`` ``[x, y, r, vx, vy, growth]``: one entity, replaced whole
        at each scan (so a lost track goes), a cylinder and, if it moves, an arrow ``ahead_s`` long."""
        color = Color(r=0.1, g=0.6, b=0.9, a=0.5)
        cyl, arrows = [], []
        for x, y, r, vx, vy, _ in np.asarray(rows, dtype=float).reshape(-1, 6):
            cyl.append(CylinderPrimitive(pose=_pose(x, y, 0.0), size=Vector3(x=2 * r, y=2 * r, z=0.6), bottom_scale=1.0,
                                         top_scale=1.0, color=color))
            speed = math.hypot(vx, vy)
            if speed > 0:
                length = speed * ahead_s
                head = min(0.15, 0.5 * length)
                yaw = math.atan2(vy, vx)
                arrows.append(ArrowPrimitive(pose=Pose(position=Vector3(x=float(x), y=float(y), z=0.6),
                                                       orientation=Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw),
                                                                              w=math.cos(0.5 * yaw))),
                                             shaft_length=length - head, shaft_diameter=0.04, head_length=head,
                                             head_diameter=0.1, color=Color(r=0.1, g=0.6, b=0.9, a=1.0)))
        foxglove.log("/ddmpc/tracks", SceneUpdate(entities=[SceneEntity(timestamp=_stamp(t_s), frame_id="odom",
                                                                        id="tracks", cylinders=cyl, arrows=arrows)]),
                     log_time=int(t_s * 1e9))

    def _static(self, t_s: float) -> None:
        ns = int(t_s * 1e9)
        d = 2.0 * self.radius_m
        body = [CylinderPrimitive(pose=_pose(ox, oy, 0.0), size=Vector3(x=d, y=d, z=0.1), bottom_scale=1.0,
                                  top_scale=1.0, color=Color(r=0.1, g=0.4, b=0.9, a=0.5)) for ox, oy in self.offsets_m]
        foxglove.log("/ddmpc/footprint", SceneUpdate(entities=[SceneEntity(timestamp=_stamp(t_s), frame_id="base_link",
                                                                           id="footprint", cylinders=body)]), log_time=ns)
        if self.path is not None:
            xy, th = self.path.xy_m, self.path.theta_rad
            stride = max(1, len(xy) // 500)
            foxglove.log("/ddmpc/reference_path", PosesInFrame(timestamp=_stamp(t_s), frame_id="odom",
                                                               poses=[_pose(x, y, a) for (x, y), a in
                                                                      zip(xy[::stride], th[::stride])]), log_time=ns)
        circles = self.obstacles
        if self.grid is not None and self.grid.circles is not None:
            circles = np.vstack([self.grid.circles, circles])
        if len(circles):
            cyl = [CylinderPrimitive(pose=_pose(x, y, 0.0), size=Vector3(x=2 * r, y=2 * r, z=0.5), bottom_scale=1.0,
                                     top_scale=1.0, color=Color(r=0.3, g=0.3, b=0.3, a=0.9)) for x, y, r in circles]
            foxglove.log("/ddmpc/obstacles", SceneUpdate(entities=[SceneEntity(timestamp=_stamp(t_s), frame_id="odom",
                                                                               id="obstacles", cylinders=cyl)]),
                         log_time=ns)
        grid = self.perceiver.live.planning_grid() if self.perceiver is not None else self.grid
        if grid is not None:
            self._grid(grid, t_s)

    def _grid(self, grid, t_s: float) -> None:
        occ = grid.occupied.T.astype(np.uint8) * 100          # rows along y, columns along x
        foxglove.log("/map", Grid(timestamp=_stamp(t_s), frame_id="odom",
                                  pose=_pose(grid.origin_m[0], grid.origin_m[1], 0.0), column_count=occ.shape[1],
                                  cell_size=Vector2(x=grid.cell_size_m, y=grid.cell_size_m), row_stride=occ.shape[1],
                                  cell_stride=1, fields=[PackedElementField(name="occupied", offset=0,
                                                                            type=PackedElementFieldNumericType.Uint8)],
                                  data=occ.tobytes()), log_time=int(t_s * 1e9))
