"""From a grid path to a drivable reference: corners, variable waypoint resolution and
the speed profile that goes with it.

* :func:`corners` - the polyline's vertices where the heading changes.
* :func:`variable_resolution` - waypoints dense through turns, sparse on straights.
* :func:`waypoints_along` - the same along a path already drawn (a rounded one): the arc
  lengths of the waypoints the MPC is to track it through.
* :func:`polyline_path` - a :class:`~ddmpc.reference.PathTable` through waypoints (segment
  headings; a heading step at each corner).
* :func:`speed_profile` - the reference speed along the path: slow through sharp corners
  and near obstacles, a stop at the goal, within an acceleration limit.
"""

from __future__ import annotations

import math

import numpy as np

from ddmpc.reference import PathTable

__all__ = ["corners", "turn_angles", "variable_resolution", "waypoints_along", "uniform_resolution", "polyline_path",
           "rounded_path", "speed_profile"]


def corners(points_m: np.ndarray, min_turn_rad: float = math.radians(1.0)) -> np.ndarray:
    """Vertices ``(k, 2)`` of the polyline ``points_m`` where the heading turns by more than
    ``min_turn_rad`` (plus both ends): collinear intermediate points are dropped."""
    pts = np.asarray(points_m, dtype=float)
    keep = [0]
    for i in range(1, len(pts) - 1):
        a = pts[i] - pts[keep[-1]]
        b = pts[i + 1] - pts[i]
        if np.hypot(*a) < 1e-12 or np.hypot(*b) < 1e-12:
            continue
        turn = abs(math.atan2(a[0] * b[1] - a[1] * b[0], a @ b))
        if turn > min_turn_rad:
            keep.append(i)
    keep.append(len(pts) - 1)
    return pts[keep]


def turn_angles(vertices_m: np.ndarray) -> np.ndarray:
    """Unsigned heading change (rad) at each vertex ``(k,)``; zero at both ends."""
    v = np.asarray(vertices_m, dtype=float)
    out = np.zeros(len(v))
    for i in range(1, len(v) - 1):
        a, b = v[i] - v[i - 1], v[i + 1] - v[i]
        out[i] = abs(math.atan2(a[0] * b[1] - a[1] * b[0], a @ b))
    return out


def uniform_resolution(vertices_m: np.ndarray, spacing_m: float) -> np.ndarray:
    """Waypoints every ``spacing_m`` along the polyline, every vertex kept."""
    v = np.asarray(vertices_m, dtype=float)
    out = [v[0]]
    for a, b in zip(v[:-1], v[1:]):
        n = max(1, int(math.ceil(np.hypot(*(b - a)) / spacing_m - 1e-9)))
        out.extend(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.array(out)


def variable_resolution(vertices_m: np.ndarray, dense_m: float = 0.1, sparse_m: float = 0.5,
                        turn_zone_m: float = 0.5):
    """Waypoints dense (``dense_m``) within ``turn_zone_m`` of a turn, sparse (``sparse_m``)
    on straights; every vertex (every turn) is kept.

    Returns ``(waypoints (m, 2), in_turn (m,) bool)``.
    """
    v = np.asarray(vertices_m, dtype=float)
    turning = turn_angles(v) > math.radians(1.0)
    pts, flags = [v[0]], [bool(turning[0])]
    for i, (a, b) in enumerate(zip(v[:-1], v[1:])):
        length = float(np.hypot(*(b - a)))
        d = (b - a) / length
        zone_a = turn_zone_m if turning[i] else 0.0
        zone_b = turn_zone_m if turning[i + 1] else 0.0
        s_marks = [0.0]
        s = 0.0
        while s < length - 1e-9:
            in_zone = s < zone_a - 1e-9 or s >= length - zone_b - 1e-9
            step = dense_m if in_zone else sparse_m
            # do not jump over the start of a turn zone
            if not in_zone and s + step > length - zone_b:
                step = max(length - zone_b - s, 1e-6)
            s = min(s + step, length)
            s_marks.append(s)
        for s in s_marks[1:]:
            pts.append(a + d * s)
            flags.append(bool(s < zone_a or s > length - zone_b - 1e-9))
    return np.array(pts), np.array(flags)


def waypoints_along(path: PathTable, turn_s_m, dense_m: float = 0.1, sparse_m: float = 0.5,
                    turn_zone_m: float = 0.5) -> np.ndarray:
    """Arc lengths ``(m,)`` of waypoints along ``path``: dense (``dense_m``) within
    ``turn_zone_m`` of a turn (the arc lengths ``turn_s_m``, a rounded corner's midpoint) and
    wherever the path curves (a corrective arc, however long), sparse (``sparse_m``) elsewhere;
    a sparse step stops where a dense stretch starts; both ends are waypoints.

    On a polyline (no arcs, turns at its vertices) these are :func:`variable_resolution`'s
    waypoints; on a rounded path they lie on the arcs, so corner rounding and the waypoints
    compose: the waypoints are dense through the arc the robot is to drive.
    """
    s = path.s_m
    length = float(s[-1])
    turns = np.atleast_1d(np.asarray(turn_s_m, dtype=float))
    curved = np.abs(path.curvature_inv_m) > 1e-9
    # where each dense stretch starts: a turn zone's start, an arc's first sample
    starts = np.sort(np.concatenate([turns - turn_zone_m,
                                     s[np.flatnonzero(curved & ~np.concatenate([[False], curved[:-1]]))]]))
    out = [0.0]
    cur = 0.0
    while cur < length - 1e-9:
        i = min(int(np.searchsorted(s, cur, side="right")) - 1, len(s) - 1)
        if curved[i] or np.any((turns - turn_zone_m - 1e-9 <= cur) & (cur < turns + turn_zone_m - 1e-9)):
            nxt = cur + dense_m
        else:
            nxt = cur + sparse_m
            ahead = starts[starts > cur + 1e-9]
            if len(ahead) and ahead[0] < nxt:
                nxt = float(ahead[0])
        cur = min(nxt, length)
        if length - cur < 0.25 * dense_m:       # no sliver of a step before the end
            cur = length
        out.append(cur)
    return np.array(out)


def polyline_path(waypoints_m: np.ndarray, spacing_m: float = 0.01) -> PathTable:
    """A dense :class:`PathTable` along the polyline: headings of the segments (a step at
    each corner, unwrapped), zero curvature on the straight pieces."""
    w = np.asarray(waypoints_m, dtype=float)[:, :2]
    # repeated points would give zero-length segments without a heading: drop them
    w = w[np.concatenate([[True], np.hypot(*np.diff(w, axis=0).T) > 1e-9])]
    if len(w) < 2:
        raise ValueError("waypoints: need at least two distinct points")
    seg = np.diff(w, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    headings = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
    s_vertices = np.concatenate([[0.0], np.cumsum(lengths)])
    n = max(2, int(math.ceil(s_vertices[-1] / spacing_m)) + 1)
    s = np.linspace(0.0, s_vertices[-1], n)
    xy = np.column_stack([np.interp(s, s_vertices, w[:, 0]), np.interp(s, s_vertices, w[:, 1])])
    idx = np.clip(np.searchsorted(s_vertices, s, side="right") - 1, 0, len(seg) - 1)
    return PathTable(s, xy, headings[idx], np.zeros(n))


def rounded_path(vertices_m: np.ndarray, radii_m, spacing_m: float = 0.01) -> PathTable:
    """A :class:`PathTable` along the polyline with each interior vertex ``i`` replaced by a
    circular arc of radius ``radii_m[i]`` tangent to both segments (0 keeps the sharp corner).

    The arc's tangent points lie ``R tan(phi / 2)`` before and after the vertex (shrunk to fit
    half of each adjacent segment) and its midpoint ``R (1 / cos(phi / 2) - 1)`` inside the
    corner. Curvature is ``+-1/R`` on the arcs: the controllers' angular feed-forward.
    """
    v = np.asarray(vertices_m, dtype=float)
    radii = np.broadcast_to(np.asarray(radii_m, dtype=float), (len(v),))
    pieces_xy, pieces_th, pieces_k = [], [], []
    cursor = v[0]
    for i in range(1, len(v)):
        end = v[i]
        arc = None
        if i < len(v) - 1 and radii[i] > 0:
            a, b = v[i] - v[i - 1], v[i + 1] - v[i]
            la, lb = np.hypot(*a), np.hypot(*b)
            phi = math.atan2(a[0] * b[1] - a[1] * b[0], a @ b)     # signed turn
            if abs(phi) > 1e-3:
                tan_len = min(radii[i] * math.tan(abs(phi) / 2), 0.5 * la, 0.5 * lb)
                radius = tan_len / math.tan(abs(phi) / 2)
                ua, ub = a / la, b / lb
                p_in, p_out = v[i] - ua * tan_len, v[i] + ub * tan_len
                normal = np.array([-ua[1], ua[0]]) * math.copysign(1.0, phi)
                center = p_in + normal * radius
                arc = (p_in, p_out, center, radius, phi)
                end = p_in
        seg = end - cursor
        length = np.hypot(*seg)
        if length > 1e-9:
            n = max(1, int(math.ceil(length / spacing_m)))
            t = np.arange(n) / n
            pieces_xy.append(cursor + seg * t[:, None])
            pieces_th.append(np.full(n, math.atan2(seg[1], seg[0])))
            pieces_k.append(np.zeros(n))
        if arc is not None:
            p_in, p_out, center, radius, phi = arc
            n = max(2, int(math.ceil(abs(phi) * radius / spacing_m)))
            start_ang = math.atan2(p_in[1] - center[1], p_in[0] - center[0])
            ang = start_ang + phi * np.arange(n) / n
            pieces_xy.append(center + radius * np.column_stack([np.cos(ang), np.sin(ang)]))
            heading0 = math.atan2(*(v[i] - v[i - 1])[::-1])
            pieces_th.append(heading0 + phi * np.arange(n) / n)
            pieces_k.append(np.full(n, math.copysign(1.0 / radius, phi)))
            cursor = p_out
        else:
            cursor = end
    last = v[-1] - v[-2]
    pieces_xy.append(v[-1:])
    pieces_th.append(np.array([math.atan2(last[1], last[0])]))
    pieces_k.append(np.zeros(1))
    xy = np.vstack(pieces_xy)
    theta = np.unwrap(np.concatenate(pieces_th))
    kappa = np.concatenate(pieces_k)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    keep = np.concatenate([[True], np.diff(s) > 1e-12])
    return PathTable(s[keep], xy[keep], theta[keep], kappa[keep])


def speed_profile(path: PathTable, v_max_mps: float, accel_mps2: float, corner_s_m=(),
                  corner_speed_mps: float | None = None, clearance_m: np.ndarray | None = None,
                  slow_clearance_m: float = 0.0, min_speed_mps: float = 0.05,
                  max_omega_radps: float | None = None) -> np.ndarray:
    """Reference speed ``(n,)`` (m/s) along ``path``.

    ``v_max`` everywhere, capped to ``corner_speed_mps`` (one value, or one per corner) at the
    arc lengths ``corner_s_m``,
    to ``max_omega / |curvature|`` on curved pieces, scaled down linearly where the clearance
    falls below ``slow_clearance_m``, zero at the end; then limited so that
    ``|dv/dt| <= accel_mps2`` both ways (v dv/ds = a).
    """
    s = path.s_m
    v = np.full(len(s), float(v_max_mps))
    if max_omega_radps is not None:
        curved = np.abs(path.curvature_inv_m) > 1e-9
        v[curved] = np.minimum(v[curved], max_omega_radps / np.abs(path.curvature_inv_m[curved]))
    if corner_speed_mps is not None:
        caps = np.broadcast_to(np.asarray(corner_speed_mps, dtype=float), (len(corner_s_m),))
        for sc, cap in zip(corner_s_m, caps):
            i = np.argmin(np.abs(s - sc))
            v[i] = min(v[i], v_max_mps, cap)
    if clearance_m is not None and slow_clearance_m > 0:
        scale = np.clip(clearance_m / slow_clearance_m, 0.3, 1.0)
        v = np.minimum(v, np.maximum(v_max_mps * scale, min_speed_mps))
    v[-1] = 0.0
    ds = np.diff(s)
    for i in range(len(s) - 2, -1, -1):          # decelerate into each limit
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * accel_mps2 * ds[i]))
    for i in range(1, len(s)):                    # accelerate out of each limit
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * accel_mps2 * ds[i - 1]))
    v[:-1] = np.maximum(v[:-1], min_speed_mps)
    return v
