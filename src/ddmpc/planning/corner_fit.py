"""The corrective arcs' radii, found cheaply: the search of
:func:`ddmpc.navigation.route.corner_radii` (the largest radius, halved until the arc and the
legs either side keep clear of every obstacle), with each try's points laid down directly
instead of through a :class:`~ddmpc.reference.PathTable`.

:func:`~ddmpc.planning.rounded_path` builds a whole reference per try (headings, unwrapping,
curvature, arc lengths): about 0.2 ms, and a re-plan on a BARN map tries some fifty radii, so
it cost a third of the re-plan. The search needs only the points. :func:`arc_try_points`
computes the points ``rounded_path(vertices[i - 1:i + 2], [0, r, 0], spacing_m)`` has, with the
same operations in the same order (so the same bits, and the same answers from
:meth:`~ddmpc.planning.OccupancyGrid.clears`); the tests hold it to that.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["arc_try_points", "corner_radii"]

_NO_ARC = np.zeros((0, 2))


@nb.njit(cache=True)
def _leg_count(x0, y0, x1, y1, spacing_m):
    """How many points the straight piece from ``(x0, y0)`` towards ``(x1, y1)`` has (0 when too short)."""
    length = math.hypot(x1 - x0, y1 - y0)
    if not length > 1e-9:
        return 0
    return max(1, int(math.ceil(length / spacing_m)))


@nb.njit(cache=True)
def _put_leg(xy, at, x0, y0, x1, y1, n):
    """Write the piece's ``n`` points (``end`` itself not among them) from row ``at``; as
    rounded_path computes them: ``cursor + seg * (k / n)``."""
    sx, sy = x1 - x0, y1 - y0
    for k in range(n):
        t = k / n
        xy[at + k, 0] = x0 + sx * t
        xy[at + k, 1] = y0 + sy * t
    return at + n


@nb.njit(cache=True)
def _assemble(leg_a, arc, leg_b, spacing_m):
    """The try's points: the first leg ``leg_a`` ``[x0, y0, x1, y1]``, the arc's points ``arc``
    ``(m, 2)``, the second leg ``leg_b``, then its end; a point within 1e-12 m (in arc
    length) of the one before dropped, as rounded_path drops it."""
    na = _leg_count(leg_a[0], leg_a[1], leg_a[2], leg_a[3], spacing_m)
    nb_ = _leg_count(leg_b[0], leg_b[1], leg_b[2], leg_b[3], spacing_m)
    xy = np.empty((na + arc.shape[0] + nb_ + 1, 2))
    at = _put_leg(xy, 0, leg_a[0], leg_a[1], leg_a[2], leg_a[3], na)
    for k in range(arc.shape[0]):
        xy[at + k, 0], xy[at + k, 1] = arc[k, 0], arc[k, 1]
    at = _put_leg(xy, at + arc.shape[0], leg_b[0], leg_b[1], leg_b[2], leg_b[3], nb_)
    xy[at, 0], xy[at, 1] = leg_b[2], leg_b[3]
    keep = np.ones(xy.shape[0], dtype=np.bool_)
    s = 0.0
    for k in range(1, xy.shape[0]):
        s_next = s + math.hypot(xy[k, 0] - xy[k - 1, 0], xy[k, 1] - xy[k - 1, 1])
        keep[k] = s_next - s > 1e-12
        s = s_next
    return xy[keep]


class _Corner:
    """What a corner's tries share, whatever the radius: its vertices ``v`` ``(3, 2)``, the
    legs' directions and lengths and the signed turn (as rounded_path computes them)."""

    def __init__(self, v: np.ndarray) -> None:
        self.v = v
        a, b = v[1] - v[0], v[2] - v[1]
        self.la, self.lb = np.hypot(*a), np.hypot(*b)
        self.phi = math.atan2(a[0] * b[1] - a[1] * b[0], a @ b)     # signed turn
        self.turns = abs(self.phi) > 1e-3
        if self.turns:
            self.tan_half = math.tan(abs(self.phi) / 2)
            self.ua, self.ub = a / self.la, b / self.lb
            self.normal = np.array([-self.ua[1], self.ua[0]]) * math.copysign(1.0, self.phi)

    def tangent_length(self, radius_m: float) -> float:
        """How far before and after the vertex the arc of ``radius_m`` touches the legs (m)."""
        return min(radius_m * self.tan_half, 0.5 * self.la, 0.5 * self.lb)

    def points(self, radius_m: float, spacing_m: float) -> np.ndarray:
        """The try's points: ``rounded_path(v, [0, radius_m, 0], spacing_m).xy_m``. The arc's
        are computed as rounded_path computes them (numpy's cos and sin of the same angles),
        the legs and the rest compiled with the same operations."""
        v = self.v
        if not (radius_m > 0 and self.turns):
            return _assemble(np.concatenate([v[0], v[1]]), _NO_ARC, np.concatenate([v[1], v[2]]), spacing_m)
        tan_len = self.tangent_length(radius_m)
        radius = tan_len / self.tan_half
        p_in, p_out = v[1] - self.ua * tan_len, v[1] + self.ub * tan_len
        center = p_in + self.normal * radius
        phi = self.phi
        n = max(2, int(math.ceil(abs(phi) * radius / spacing_m)))
        start_ang = math.atan2(p_in[1] - center[1], p_in[0] - center[0])
        ang = start_ang + phi * np.arange(n) / n
        arc = center + radius * np.column_stack([np.cos(ang), np.sin(ang)])
        return _assemble(np.concatenate([v[0], p_in]), arc, np.concatenate([p_out, v[2]]), spacing_m)


def arc_try_points(v: np.ndarray, radius_m: float, spacing_m: float) -> np.ndarray:
    """Points ``(n, 2)`` of the path through the three vertices ``v`` ``(3, 2)`` with the middle
    corner rounded by an arc of ``radius_m``: ``rounded_path(v, [0, radius_m, 0], spacing_m).xy_m``
    (the legs, the arc, the last vertex; a point within 1e-12 m of the one before dropped)."""
    return _Corner(np.asarray(v, dtype=float)).points(radius_m, spacing_m)


def corner_radii(grid, vertices: np.ndarray, angles: np.ndarray, keep_clear_m: float,
                 max_radius_m: float, max_depth_m: float) -> np.ndarray:
    """Arc radius (m) at each vertex, as :func:`ddmpc.navigation.route.corner_radii` finds it:
    the largest whose midpoint, ``R (1/cos(phi/2) - 1)`` inside the vertex, is at most
    ``max_depth_m`` deep, at most ``max_radius_m``, and whose whole try (the arc and both legs,
    points every 2 cm) keeps ``keep_clear_m`` from every obstacle of ``grid``, halving R until
    it does; 0 where none above 2 cm does.

    A try whose arc is cut to half a leg has the points of the try before it when that was cut
    as well (the same tangent length gives the same points), so it is not measured again."""
    v = np.asarray(vertices, dtype=float)
    radii = np.zeros(len(v))
    for i in range(1, len(v) - 1):
        if angles[i] < 1e-3:
            continue
        corner = _Corner(v[i - 1:i + 2])
        r = min(max_radius_m, max_depth_m / (1.0 / math.cos(0.5 * angles[i]) - 1.0))
        failed_at = None          # the tangent length of the last try that did not clear
        while r > 0.02:
            tan_len = corner.tangent_length(r) if corner.turns else None
            if tan_len is None or tan_len != failed_at:
                if grid.clears(corner.points(r, 0.02), keep_clear_m):
                    break
                failed_at = tan_len
            r *= 0.5
        radii[i] = r if r > 0.02 else 0.0
    return radii
