"""The robot's pose from TF: a transform graph kept from ``/tf`` and ``/tf_static``
(tf2_msgs/TFMessage), since tf2_ros is not on PyPI.

:class:`TransformGraph` keeps the latest transform of each parent -> child edge (TF is a tree:
one parent per child) in a pytransform3d ``TransformManager``, which composes the chain between
any two frames. A dynamic edge (``/tf``) that has not been updated for ``timeout_s`` is stale,
and a lookup through it fails, as does one between frames that are not connected: the caller
stops the robot, as it does for stale odometry. Static edges (``/tf_static``) never go stale.
Freshness is measured from when a transform arrived, so a clock offset between machines does
not make every transform look old or new.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TransformGraph", "transforms_msg", "MAX_FRAMES"]

#: the most frames the graph keeps (a robot has tens; a flood of made-up frames is refused)
MAX_FRAMES = 1000


def _matrix(t) -> np.ndarray:
    """The 4 x 4 matrix of a geometry_msgs/Transform."""
    from pytransform3d.transformations import transform_from_pq

    q = t.rotation
    norm = math.sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z)
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError("transform: rotation is not a unit quaternion")
    return transform_from_pq([t.translation.x, t.translation.y, t.translation.z,
                              q.w / norm, q.x / norm, q.y / norm, q.z / norm])


class TransformGraph:
    """Latest transforms by edge; :meth:`lookup` gives a planar pose ``(x, y, yaw)``."""

    def __init__(self, timeout_s: float = 0.5) -> None:
        from pytransform3d.transform_manager import TransformManager

        self.timeout_s = timeout_s
        self._tm = TransformManager(strict_check=False, check=False)
        self._parent: dict[str, str] = {}          # child -> parent
        self._received_ns: dict[str, int] = {}     # child -> when its edge last arrived
        self._static: set[str] = set()             # children of static edges

    def update(self, msg, now_ns: int, static: bool = False) -> int:
        """Fold in a TFMessage; returns how many transforms were taken (malformed ones, and
        ones that would give a frame a second parent, are skipped)."""
        taken = 0
        for ts in msg.transforms:
            parent, child = ts.header.frame_id.lstrip("/"), ts.child_frame_id.lstrip("/")
            if not parent or not child or parent == child:
                continue
            if self._parent.get(child, parent) != parent:
                continue                          # TF is a tree: the first parent stays
            if child not in self._parent and len(self._parent) >= MAX_FRAMES:
                continue
            t = ts.transform.translation
            if not all(math.isfinite(v) for v in (t.x, t.y, t.z)):
                continue
            try:
                matrix = _matrix(ts.transform)
            except ValueError:
                continue
            self._tm.add_transform(child, parent, matrix)
            self._parent[child] = parent
            self._received_ns[child] = now_ns
            if static:
                self._static.add(child)
            taken += 1
        return taken

    def _chain(self, frame: str) -> list[str]:
        """``frame`` and its ancestors up to the root."""
        chain = [frame]
        while chain[-1] in self._parent and len(chain) <= len(self._parent) + 1:
            chain.append(self._parent[chain[-1]])
        return chain

    def lookup(self, target: str, source: str, now_ns: int) -> tuple[np.ndarray | None, str]:
        """The pose ``(3,)`` ``[x_m, y_m, yaw_rad]`` of ``source`` in ``target``, and ''; or
        ``(None, reason)`` when the frames are not connected or an edge between them is stale."""
        if target == source:
            return np.zeros(3), ""
        up_s, up_t = self._chain(source), self._chain(target)
        common = next((f for f in up_s if f in set(up_t)), None)
        if common is None:
            missing = source if source not in self._parent else target
            return None, f"no transform from '{source}' to '{target}' ('{missing}' is not connected)"
        edges = up_s[: up_s.index(common)] + up_t[: up_t.index(common)]      # children of the edges used
        for child in edges:
            if child in self._static:
                continue
            age = (now_ns - self._received_ns[child]) * 1e-9
            if age > self.timeout_s:
                return None, f"transform '{self._parent[child]}' -> '{child}' is stale ({age:.2f} s old)"
        m = self._tm.get_transform(source, target)
        return np.array([m[0, 3], m[1, 3], math.atan2(m[1, 0], m[0, 0])]), ""


def transforms_msg(edges, stamp):
    """A TFMessage of ``edges``: ``(parent, child, (x, y, yaw))`` planar transforms at ``stamp``."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    msg = TFMessage()
    for parent, child, (x, y, yaw) in edges:
        ts = TransformStamped()
        if stamp is not None:
            ts.header.stamp = stamp
        ts.header.frame_id, ts.child_frame_id = parent, child
        ts.transform.translation.x, ts.transform.translation.y = float(x), float(y)
        ts.transform.rotation.z, ts.transform.rotation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
        msg.transforms.append(ts)
    return msg
