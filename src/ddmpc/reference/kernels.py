"""Compiled kernels of the path windows: one control tick's window in a few microseconds.

The numpy form of a path window (projection, four ``np.interp`` calls, unwrap, stacking) cost
about 0.2 ms per tick, more than the real-time NMPC's whole step; these loops compute the same
numbers (tested against the numpy form to 1e-9). Compiled once by numba and cached on disk.
"""

from __future__ import annotations

import math

import numba as nb

__all__ = ["path_window", "project_forward", "projected_arc_length", "waypoint_scale"]


@nb.njit(cache=True, inline="always")
def _interp(s, grid, values, i_hint):
    """``np.interp(s, grid, values)`` for ``grid`` increasing, searching up from ``i_hint``;
    returns the value and the index of the segment used."""
    n = grid.shape[0]
    if s <= grid[0]:
        return values[0], 0
    if s >= grid[n - 1]:
        return values[n - 1], n - 2
    i = min(max(i_hint, 0), n - 2)
    while i > 0 and grid[i] > s:
        i -= 1
    while i < n - 2 and grid[i + 1] < s:
        i += 1
    w = (s - grid[i]) / (grid[i + 1] - grid[i])
    return values[i] + w * (values[i + 1] - values[i]), i


@nb.njit(cache=True)
def project_forward(xy, start, stop, px, py):
    """Index in ``[start, stop)`` of the sample of ``xy`` ``(n, 2)`` nearest to ``(px, py)``."""
    best, best_i = math.inf, start
    for i in range(start, stop):
        d = (xy[i, 0] - px) ** 2 + (xy[i, 1] - py) ** 2
        if d < best:
            best, best_i = d, i
    return best_i


@nb.njit(cache=True)
def path_window(s_tab, x_tab, y_tab, th_tab, k_tab, profile, s0, speed_mps, decel_mps2, dt_s,
                heading_to_rad, reverse, wheel_base_m, out_states, out_wheels):
    """Fill ``out_states`` ``(N+1, 3)`` and ``out_wheels`` ``(N, 2)`` with the window that starts
    at arc length ``s0`` (m) and advances by ``v(s) dt`` a step, where ``v(s)`` is ``profile``
    interpolated at s (when it is not empty) or ``speed_mps``, capped by ``sqrt(2 decel (L - s))``
    when ``decel_mps2 > 0``, and 0 past the end. Headings are the path's tangent (+ pi when
    ``reverse``: driven backwards), aligned so the first lies within pi of ``heading_to_rad``."""
    n = out_wheels.shape[0]
    length = s_tab[s_tab.shape[0] - 1]
    has_profile = profile.shape[0] > 0
    s = s0
    hint = 0
    offset = math.pi if reverse else 0.0
    sign = -1.0 if reverse else 1.0
    shift = 0.0
    for k in range(n + 1):
        sc = min(max(s, 0.0), length)
        x, hint = _interp(sc, s_tab, x_tab, hint)
        y, _ = _interp(sc, s_tab, y_tab, hint)
        th, _ = _interp(sc, s_tab, th_tab, hint)
        kap, _ = _interp(sc, s_tab, k_tab, hint)
        th += offset
        if k == 0:
            # the shift of align_angles: the first heading within pi of the measured one
            d = th - heading_to_rad
            shift = heading_to_rad + ((d + math.pi) % (2.0 * math.pi) - math.pi) - th
        out_states[k, 0] = x
        out_states[k, 1] = y
        out_states[k, 2] = th + shift
        if k == n:
            break
        if has_profile:
            v, _ = _interp(sc, s_tab, profile, hint)
        else:
            v = speed_mps
        if decel_mps2 > 0.0:
            v = min(v, math.sqrt(2.0 * decel_mps2 * max(length - s, 0.0)))
        nxt = s + v * dt_s
        if decel_mps2 > 0.0:
            nxt = min(length, nxt)
        if s >= length:
            v = 0.0
        omega = v * kap
        half = 0.5 * wheel_base_m * omega
        out_wheels[k, 0] = sign * v - half
        out_wheels[k, 1] = sign * v + half
        s = nxt


@nb.njit(cache=True)
def projected_arc_length(s_tab, xy, i, px, py):
    """Arc length of the projection of ``(px, py)`` onto the two segments of the polyline ``xy``
    beside its sample ``i``: continuous in the point, unlike the nearest sample's."""
    best_s, best_d = s_tab[i], math.inf
    n = s_tab.shape[0]
    for lo in (i - 1, i):
        if lo < 0 or lo + 1 >= n:
            continue
        ax, ay = xy[lo, 0], xy[lo, 1]
        bx, by = xy[lo + 1, 0] - ax, xy[lo + 1, 1] - ay
        u = ((px - ax) * bx + (py - ay) * by) / max(bx * bx + by * by, 1e-18)
        u = min(1.0, max(0.0, u))
        d = math.hypot(ax + u * bx - px, ay + u * by - py)
        if d < best_d:
            best_s, best_d = s_tab[lo] + u * (s_tab[lo + 1] - s_tab[lo]), d
    return best_s


@nb.njit(cache=True)
def waypoint_scale(s0, dt_s, wheels, length_m, knots_s, reach_m, free_weight, out):
    """The state-weight scale ``out`` ``(f, 3)`` of a path window whose waypoints are tracked:
    each stage's arc length from the speeds the window advanced by (``s0`` plus ``dt_s`` times
    the running sum of the wheels' mean, held at ``length_m``), its position weight by
    :meth:`~ddmpc.reference.trajectories.TrackedWaypoints.stage_position_weights` over the
    waypoints' arc lengths ``knots_s``, heading weight 1. Compiled: in numpy this cost 45 us a
    navigation tick; a test checks both give the same numbers."""
    s = s0
    run = 0.0
    last = knots_s.shape[0] - 1
    for i in range(wheels.shape[0]):
        run += 0.5 * (wheels[i, 0] + wheels[i, 1])
        s = min(s0 + dt_s * run, length_m)
        lo_i, hi_i = 0, last + 1             # numpy's searchsorted (side left): the first knot >= s
        while lo_i < hi_i:
            mid = (lo_i + hi_i) // 2
            if knots_s[mid] < s:
                lo_i = mid + 1
            else:
                hi_i = mid
        j = min(max(lo_i, 1), last)
        lo, hi = knots_s[j - 1], knots_s[j]
        pin = max(0.0, 1.0 - abs(s - lo) / reach_m) + max(0.0, 1.0 - abs(hi - s) / reach_m)
        w = free_weight + (1.0 - free_weight) * min(pin, 1.0)
        out[i, 0] = w
        out[i, 1] = w
        out[i, 2] = 1.0
