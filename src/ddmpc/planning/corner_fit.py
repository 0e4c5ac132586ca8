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

import numpy as np

__all__ = ["arc_try_points", "corner_radii"]


def _leg(cursor: np.ndarray, end: np.ndarray, spacing_m: float) -> np.ndarray | None:
    """The points of a straight piece from ``cursor`` towards ``end`` (``end`` itself not
    included), every ``spacing_m`` at most; None when it is too short to have any."""
    seg = end - cursor
    length = np.hypot(*seg)
    if not length > 1e-9:
        return None
    n = max(1, int(math.ceil(length / spacing_m)))
    t = np.arange(n) / n
    return cursor + seg * t[:, None]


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
        """The try's points: ``rounded_path(v, [0, radius_m, 0], spacing_m).xy_m``."""
        v = self.v
        pieces = []
        cursor, end, arc = v[0], v[1], None
        if radius_m > 0 and self.turns:
            tan_len = self.tangent_length(radius_m)
            radius = tan_len / self.tan_half
            p_in, p_out = v[1] - self.ua * tan_len, v[1] + self.ub * tan_len
            center = p_in + self.normal * radius
            arc = (p_in, p_out, center, radius, self.phi)
            end = p_in
        leg = _leg(cursor, end, spacing_m)
        if leg is not None:
            pieces.append(leg)
        if arc is not None:
            p_in, p_out, center, radius, phi = arc
            n = max(2, int(math.ceil(abs(phi) * radius / spacing_m)))
            start_ang = math.atan2(p_in[1] - center[1], p_in[0] - center[0])
            ang = start_ang + phi * np.arange(n) / n
            pieces.append(center + radius * np.column_stack([np.cos(ang), np.sin(ang)]))
            cursor = p_out
        else:
            cursor = end
        leg = _leg(cursor, v[2], spacing_m)
        if leg is not None:
            pieces.append(leg)
        pieces.append(v[-1:])
        xy = np.vstack(pieces)
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        return xy[np.concatenate([[True], np.diff(s) > 1e-12])]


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
