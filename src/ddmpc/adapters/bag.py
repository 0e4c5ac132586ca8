"""Runs as ROS 2 bags: an MCAP file of odometry, transforms, commands, plan and predicted paths.

``/tf`` (tf2_msgs/TFMessage) carries ``odom`` -> ``base_footprint`` at every odometry message,
so Foxglove's 3D panel and RViz (``ros2 bag play``) can place the robot and draw the paths in
the ``odom`` frame; ``/ddmpc/footprint`` and ``/ddmpc/obstacles`` (visualization_msgs/MarkerArray,
cylinders) draw the robot's circles (frame-locked to ``base_footprint``) and the obstacles;
in a world that moves ``/movers`` (the true movers at every step) and ``/tracks`` (the robot's
tracked movers at each scan, with a velocity arrow) are MarkerArrays too.

Written with Foxglove's ``mcap`` / ``mcap-ros2-support`` libraries; the message definitions
come from ``rosbags``' ROS 2 Kilted type store, so ``ros2 bag``, Foxglove and ``rosbags`` all
read the file (the round-trip test reads it back with ``rosbags``). Needs the ``bags`` extra;
ROS itself is not needed.
"""

from __future__ import annotations

import math

import numpy as np

from ddmpc.model import wheels_to_twist

__all__ = ["BagWriter", "write_run_bag"]

TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped",
         "nav_msgs/msg/Path", "tf2_msgs/msg/TFMessage", "visualization_msgs/msg/MarkerArray")


def _stamp(t_s: float) -> dict:
    sec = int(math.floor(t_s))
    return {"sec": sec, "nanosec": int(round((t_s - sec) * 1e9)) % 1_000_000_000}


def _quat(yaw: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * yaw), "w": math.cos(0.5 * yaw)}


def _pose(x: float, y: float, yaw: float) -> dict:
    return {"position": {"x": float(x), "y": float(y), "z": 0.0}, "orientation": _quat(float(yaw))}


def _vec(x=0.0, y=0.0, z=0.0) -> dict:
    return {"x": float(x), "y": float(y), "z": float(z)}


class BagWriter:
    """Write ROS 2 messages into one MCAP file; use as a context manager."""

    def __init__(self, path: str, frame_id: str = "odom") -> None:
        from mcap_ros2.writer import Writer
        from rosbags.typesys import Stores, get_typestore

        self._file = open(path, "wb")
        self._writer = Writer(self._file)
        store = get_typestore(Stores.ROS2_KILTED)
        self._schemas = {t: self._writer.register_msgdef(t, store.generate_msgdef(t, ros_version=2)[0]) for t in TYPES}
        self.frame_id = frame_id

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._file is not None:
            self._writer.finish()
            self._file.close()
            self._file = None

    def _write(self, topic: str, msgtype: str, msg: dict, t_s: float) -> None:
        ns = int(round(t_s * 1e9))
        self._writer.write_message(topic, self._schemas[msgtype], msg, log_time=ns, publish_time=ns)

    def odometry(self, t_s: float, state, v_mps: float, omega_radps: float, topic: str = "/odom",
                 child_frame_id: str = "base_footprint") -> None:
        cov = [0.0] * 36
        self._write(topic, "nav_msgs/msg/Odometry", {
            "header": {"stamp": _stamp(t_s), "frame_id": self.frame_id}, "child_frame_id": child_frame_id,
            "pose": {"pose": _pose(*state), "covariance": cov},
            "twist": {"twist": {"linear": _vec(v_mps), "angular": _vec(z=omega_radps)}, "covariance": cov}}, t_s)

    def tf(self, t_s: float, state, child_frame_id: str = "base_footprint") -> None:
        """The robot's pose as the transform ``frame_id`` -> ``child_frame_id`` on ``/tf``."""
        x, y, yaw = (float(v) for v in state[:3])
        self._write("/tf", "tf2_msgs/msg/TFMessage", {"transforms": [{
            "header": {"stamp": _stamp(t_s), "frame_id": self.frame_id}, "child_frame_id": child_frame_id,
            "transform": {"translation": _vec(x, y), "rotation": _quat(yaw)}}]}, t_s)

    def _marker(self, header: dict, ns: str, i: int, kind: int, position, scale, rgba, frame_locked=False,
                points=(), action: int = 0) -> dict:
        return {
            "header": header, "ns": ns, "id": i, "type": kind, "action": action,
            "pose": {"position": _vec(*position), "orientation": _quat(0.0)}, "scale": _vec(*scale),
            "color": dict(zip("rgba", map(float, rgba))), "lifetime": {"sec": 0, "nanosec": 0},
            "frame_locked": frame_locked, "points": [_vec(*p) for p in points], "colors": [], "texture_resource": "",
            "texture": {"header": header, "format": "", "data": b""},
            "uv_coordinates": [], "text": "", "mesh_resource": "",
            "mesh_file": {"filename": "", "data": b""}, "mesh_use_embedded_materials": False}

    def cylinders(self, t_s: float, circles, topic: str, frame_id: str, rgba=(0.3, 0.3, 0.3, 0.9),
                  height_m: float = 0.3) -> None:
        """Circles ``(k, 3)`` ``[x_m, y_m, r_m]`` in ``frame_id`` as cylinder markers."""
        header = {"stamp": _stamp(t_s), "frame_id": frame_id}
        ns = topic.rsplit("/", 1)[-1]
        markers = [self._marker(header, ns, i, 3, (x, y, 0.5 * height_m), (2 * r, 2 * r, height_m), rgba,
                                frame_locked=frame_id != self.frame_id)
                   for i, (x, y, r) in enumerate(np.asarray(circles, dtype=float).reshape(-1, 3))]
        self._write(topic, "visualization_msgs/msg/MarkerArray", {"markers": markers}, t_s)

    def tracks(self, t_s: float, tracks, topic: str = "/tracks", ahead_s: float = 1.0, rgba=(0.1, 0.6, 0.9, 0.4),
               height_m: float = 0.35) -> None:
        """Tracked movers ``(k, 6)`` ``[x_m, y_m, r_m, vx_mps, vy_mps, growth_mps]`` in ``frame_id``:
        a DELETEALL marker first (the count changes from scan to scan), then a cylinder per track
        (ids ``0..k-1``) and, for one that moves, an arrow from it to where it will be ``ahead_s``
        later (ids ``k..``)."""
        header = {"stamp": _stamp(t_s), "frame_id": self.frame_id}
        ns = topic.rsplit("/", 1)[-1]
        rows = np.asarray(tracks, dtype=float).reshape(-1, 6)
        markers = [self._marker(header, ns, 0, 3, (0, 0, 0), (0, 0, 0), (0, 0, 0, 0), action=3)]
        markers += [self._marker(header, ns, i, 3, (x, y, 0.5 * height_m), (2 * r, 2 * r, height_m), rgba)
                    for i, (x, y, r, *_) in enumerate(rows)]
        for i, (x, y, _, vx, vy, _) in enumerate(rows):
            if vx or vy:
                markers.append(self._marker(header, ns, len(rows) + i, 0, (0, 0, 0), (0.04, 0.1, 0.1), rgba[:3] + (1.0,),
                                            points=[(x, y, height_m), (x + vx * ahead_s, y + vy * ahead_s, height_m)]))
        self._write(topic, "visualization_msgs/msg/MarkerArray", {"markers": markers}, t_s)

    def twist(self, t_s: float, v_mps: float, omega_radps: float, topic: str = "/cmd_vel") -> None:
        self._write(topic, "geometry_msgs/msg/Twist", {"linear": _vec(v_mps), "angular": _vec(z=omega_radps)}, t_s)

    def path(self, t_s: float, states, topic: str) -> None:
        header = {"stamp": _stamp(t_s), "frame_id": self.frame_id}
        poses = [{"header": header, "pose": _pose(*s)} for s in np.asarray(states, dtype=float)]
        self._write(topic, "nav_msgs/msg/Path", {"header": header, "poses": poses}, t_s)


def write_run_bag(run, path: str, footprint=None, obstacles=None, movers=None, tracks=None) -> int:
    """Write a :class:`~ddmpc.sim.RunResult` as a bag; returns the number of messages.
    ``footprint``: a :class:`~ddmpc.navigation.Footprint` (default: the robot's circle);
    ``obstacles`` ``(k, 3)``: circles to draw; ``movers``: a :class:`~ddmpc.planning.Movers`,
    the true movers, drawn on ``/movers`` where they are at every step; ``tracks``: pairs
    ``(t_s, (k, 6))``, the robot's tracked movers at each scan (a navigation's
    ``perceiver.track_snapshots`` with the times of its ``map_snapshots``), drawn on ``/tracks``
    with a velocity arrow (1 s ahead)."""
    count = 0
    with BagWriter(path) as bag:
        if footprint is not None:
            body = [(ox, oy, footprint.radius_m) for ox, oy in footprint.offsets_m]
        else:
            body = [(0.0, 0.0, run.robot.footprint_radius_m)]
        bag.cylinders(0.0, body, "/ddmpc/footprint", "base_footprint", rgba=(0.1, 0.4, 0.9, 0.5), height_m=0.1)
        count += 1
        if obstacles is not None and len(obstacles):
            bag.cylinders(0.0, obstacles, "/ddmpc/obstacles", bag.frame_id)
            count += 1
        if run.path is not None:
            plan = np.column_stack([run.path.xy_m, run.path.theta_rad])[:: max(1, len(run.path.s_m) // 500)]
            bag.path(0.0, plan, "/plan")
            count += 1
        twist = wheels_to_twist(run.commands, run.robot.wheel_base_m)
        achieved = wheels_to_twist(run.wheels, run.robot.wheel_base_m)
        pending = sorted(((float(t), rows) for t, rows in (tracks or ())), key=lambda p: p[0])
        for k in range(run.steps):
            t = float(run.t_s[k])
            bag.odometry(t, run.states[k], *(achieved[k - 1] if k else (0.0, 0.0)))
            bag.tf(t, run.states[k])
            bag.twist(t, *twist[k])
            count += 3
            while pending and pending[0][0] <= t:     # the tracks in time order with the rest
                bag.tracks(float(pending[0][0]), pending.pop(0)[1])
                count += 1
            if movers is not None:
                bag.cylinders(t, movers.circles_at(t), "/movers", bag.frame_id, rgba=(0.9, 0.2, 0.1, 0.8))
                count += 1
            if np.all(np.isfinite(run.predicted[k])):
                bag.path(t, run.predicted[k], "/ddmpc/predicted_path")
                count += 1
        for t, rows in pending:        # scans after the last step
            bag.tracks(float(t), rows)
            count += 1
    return count
