"""Robot footprints as circles: one circle for a round robot, a few for a rectangle."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

__all__ = ["Footprint"]


@dataclass(frozen=True)
class Footprint:
    """Circles covering the robot: body-frame centres ``offsets_m`` ``(c, 2)`` and a common
    ``radius_m`` (what the MPC keeps clear); for a rectangle also its ``length_m`` and
    ``width_m``, which the collision check uses exactly."""

    offsets_m: tuple
    radius_m: float
    length_m: float = 0.0
    width_m: float = 0.0

    @classmethod
    def circle(cls, radius_m: float) -> Footprint:
        return cls(((0.0, 0.0),), float(radius_m))

    @classmethod
    def rectangle(cls, length_m: float, width_m: float, n_circles: int = 3) -> Footprint:
        """``n_circles`` equal circles along the length whose union covers the rectangle."""
        if n_circles < 1:
            raise ValueError("footprint.n_circles: must be >= 1")
        piece = length_m / n_circles
        xs = -0.5 * length_m + piece * (np.arange(n_circles) + 0.5)
        radius = math.hypot(0.5 * piece, 0.5 * width_m)
        return cls(tuple((float(x), 0.0) for x in xs), radius, float(length_m), float(width_m))

    @classmethod
    def for_robot(cls, robot) -> Footprint:
        """The footprint ddmpc uses for a preset: the Jackal's 0.508 x 0.430 m rectangle (five
        circles: three left the MPC a wider robot than the planner and deadlocked it in BARN's
        narrowest gaps), a circle of ``footprint_radius_m`` otherwise."""
        if robot.name == "jackal":
            return cls.rectangle(0.508, 0.430, 5)
        return cls.circle(robot.footprint_radius_m)

    @property
    def inscribed_radius_m(self) -> float:
        """Half the width for a rectangle, the radius for a circle."""
        return 0.5 * self.width_m if self.width_m else self.radius_m

    def clearance(self, pose, grid) -> float:
        """Distance (m) from the robot's body at ``pose`` to the nearest obstacle of ``grid``
        (negative when they overlap): exact for a circle robot, and for a rectangle robot
        among circle obstacles; a rectangle among square cells is checked by sampling its
        outline every 2 cm."""
        if not self.width_m:
            return float(np.min(grid.clearance_at(self.centers(pose))) - self.radius_m)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        hl, hw = 0.5 * self.length_m, 0.5 * self.width_m
        best = math.inf
        if grid.circles is not None and len(grid.circles):
            best = _rectangle_to_circles(float(pose[0]), float(pose[1]), c, s, hl, hw, grid.circles)
        if grid.occupied.any() and grid.circles is None:
            n = max(4, int(2 * (self.length_m + self.width_m) / 0.02))
            t = np.linspace(0, 1, n, endpoint=False)
            per = 2 * (self.length_m + self.width_m)
            u = t * per
            pts = np.where(u[:, None] < self.length_m, np.column_stack([u - hl, np.full(n, -hw)]),
                  np.where(u[:, None] < self.length_m + self.width_m,
                           np.column_stack([np.full(n, hl), u - self.length_m - hw]),
                  np.where(u[:, None] < 2 * self.length_m + self.width_m,
                           np.column_stack([hl - (u - self.length_m - self.width_m), np.full(n, hw)]),
                           np.column_stack([np.full(n, -hl), hw - (u - 2 * self.length_m - self.width_m)]))))
            world = np.column_stack([pose[0] + c * pts[:, 0] - s * pts[:, 1], pose[1] + s * pts[:, 0] + c * pts[:, 1]])
            best = min(best, float(np.min(grid.clearance_at(world))))
        x0, x1, y0, y1 = grid.extent_m
        corners = np.array([[hl, hw], [hl, -hw], [-hl, hw], [-hl, -hw]])
        wx = pose[0] + c * corners[:, 0] - s * corners[:, 1]
        wy = pose[1] + s * corners[:, 0] + c * corners[:, 1]
        border = min(np.min(wx - x0), np.min(x1 - wx), np.min(wy - y0), np.min(y1 - wy))
        return min(best, float(border))

    def clearance_to_circles(self, pose, circles) -> float:
        """Distance (m) from the robot's body at ``pose`` to the nearest of ``circles``
        ``(k, 3)`` (``inf`` when there are none), exact for both shapes."""
        if not len(circles):
            return math.inf
        if not self.width_m:
            c = self.centers(pose)
            d = np.hypot(c[:, None, 0] - circles[None, :, 0], c[:, None, 1] - circles[None, :, 1]) - circles[None, :, 2]
            return float(d.min() - self.radius_m)
        return _rectangle_to_circles(float(pose[0]), float(pose[1]), math.cos(pose[2]), math.sin(pose[2]),
                                     0.5 * self.length_m, 0.5 * self.width_m, np.asarray(circles, dtype=float))

    @property
    def bounding_radius_m(self) -> float:
        return max(math.hypot(*o) for o in self.offsets_m) + self.radius_m

    def centers(self, pose) -> np.ndarray:
        """World centres ``(c, 2)`` of the circles at ``pose`` ``(3,)``."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        o = np.asarray(self.offsets_m, dtype=float)
        return np.column_stack([pose[0] + c * o[:, 0] - s * o[:, 1], pose[1] + s * o[:, 0] + c * o[:, 1]])


@nb.njit(cache=True)
def _rectangle_to_circles(x, y, c, s, hl, hw, circles):
    """Signed distance (m) from a rectangle (centre ``x, y``, heading cosine/sine ``c, s``,
    half sizes ``hl, hw``) to the nearest of ``circles (k, 3)``: negative inside. Compiled,
    because the simulator asks it at every plant substep against every BARN cylinder."""
    best = math.inf
    for k in range(circles.shape[0]):
        rx, ry = circles[k, 0] - x, circles[k, 1] - y
        bx, by = abs(c * rx + s * ry), abs(-s * rx + c * ry)     # the circle's centre in the body frame
        if bx <= hl and by <= hw:
            d = -min(hl - bx, hw - by)
        else:
            d = math.hypot(max(bx - hl, 0.0), max(by - hw, 0.0))
        best = min(best, d - circles[k, 2])
    return best
