"""What the navigator feeds its controller each tick besides the reference: the obstacle
circles within reach of the horizon, and the 'adaptive' hack's weights."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ddmpc.control.weights import MpcWeights, StageWeights
from ddmpc.navigation.footprint import Footprint

__all__ = ["AdaptiveWeights", "ObstacleSelector", "mover_speed_cap", "SPEED_CAP_FRACTIONS"]


class AdaptiveWeights:
    """The 'adaptive' hack: weights from the window ahead, passed at run time.

    The turn in the window (the spread of its reference headings) blends two weight sets:
    on a straight the heading weight is raised (the robot holds its course between sparse
    waypoints); through a turn the position weight and the input-change weight are raised
    (stay on the path, turn smoothly). Blending, rather than switching, keeps the weights
    from jumping, which would show up as jerk.
    """

    def __init__(self, base: MpcWeights, horizon: int, heading_gain: float, position_gain: float,
                 full_turn_rad: float = 1.0, smooth_gain: float = 4.0) -> None:
        q, r, rd = np.array(base.q), np.array(base.r), np.array(base.r_delta)
        # both sets tiled over the horizon once: a step then costs three blends, no tiling
        tile = lambda x: np.tile(x, (horizon, 1))  # noqa: E731
        self._straight = tuple(map(tile, (q * [1.0, 1.0, heading_gain], r, rd)))
        self._turn = tuple(map(tile, (q * [position_gain, position_gain, 1.0], r, rd * smooth_gain + 1e-3)))
        self.horizon = horizon
        self.full_turn_rad = full_turn_rad
        self.changes = 0
        # the compiled kernels loaded now, not in the first tick
        self.weights_for(_heading_spread(np.zeros((1, 3)))).check(horizon)

    def weights_for(self, turn_rad: float) -> StageWeights:
        a = min(1.0, turn_rad / self.full_turn_rad)
        return StageWeights(*_blend(*self._straight, *self._turn, a))

    def __call__(self, t_s, obs, window, controller) -> None:
        controller.set_weights(self.weights_for(_heading_spread(window.states)))
        self.changes += 1


# (compiled: the weights are blended every tick, and numpy's calls on (N, 3) arrays cost more
# than the arithmetic: 11 us a tick for the spread and the three blends, 3.4 compiled)
@nb.njit(cache=True)
def _blend_one(s: np.ndarray, t: np.ndarray, a: float) -> np.ndarray:
    out = np.empty_like(s)
    for i in range(s.shape[0]):
        for j in range(s.shape[1]):
            out[i, j] = s[i, j] + a * (t[i, j] - s[i, j])
    return out


@nb.njit(cache=True)
def _blend(sq, sr, srd, tq, tr, trd, a):
    """``s + a (t - s)`` for the three weight arrays of two sets (one call: a compiled call's
    dispatch costs more than its arithmetic), new arrays."""
    return _blend_one(sq, tq, a), _blend_one(sr, tr, a), _blend_one(srd, trd, a)


@nb.njit(cache=True)
def _heading_spread(states: np.ndarray) -> float:
    """The spread (max - min, rad) of the headings ``states[:, 2]`` of a window ``(N + 1, 3)``,
    NaN if any is (as ``np.ptp``)."""
    lo = hi = states[0, 2]
    for i in range(states.shape[0]):
        if states[i, 2] != states[i, 2]:
            return math.nan
        lo = min(lo, states[i, 2])
        hi = max(hi, states[i, 2])
    return hi - lo


class ObstacleSelector:
    """Pass the obstacle circles within reach of the horizon to the controller, nearest first:
    the static ``circles`` ``(k, 3)`` and the tracked movers (:meth:`set_movers`), predicted to
    the tick's time; the controller gets rows ``[x, y, r, vx, vy, growth]`` (``(k, 6)``; static
    ones at rest), radii grown by the footprint and the margin."""

    def __init__(self, circles: np.ndarray, fp: Footprint, margin_m: float, reach_m: float, limit: int | None,
                 horizon_s: float = 0.0):
        self.circles = np.asarray(circles, dtype=float).reshape(-1, 3)
        self.grow = fp.radius_m + margin_m
        self.reach = reach_m
        self.limit = limit
        self.horizon_s = horizon_s
        self.movers = np.zeros((0, 6))
        self.movers_time_s = 0.0
        _within_reach(self.circles, self.movers, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)    # compiled now, not in the first tick

    def set_movers(self, rows: np.ndarray, time_s: float) -> None:
        """Moving circles ``(k, 6)`` ``[x, y, r, vx, vy, growth_mps]`` as estimated at ``time_s``."""
        self.movers = np.asarray(rows, dtype=float).reshape(-1, 6)
        self.movers_time_s = float(time_s)

    def __call__(self, t_s, obs, window, controller) -> None:
        if not len(self.circles) and not len(self.movers):
            controller.set_obstacles(np.zeros((0, 6)))
            return
        ahead = max(0.0, t_s - self.movers_time_s)         # from the scan's time to the tick's
        rows, order, chosen = _within_reach(self.circles, self.movers, ahead, float(obs[0]), float(obs[1]), self.reach,
                                            self.horizon_s, self.grow)
        if self.limit is not None and len(order) > self.limit:
            along = window.states[:, :2] if window is not None else np.zeros((0, 2))
            order = along_the_horizon(rows[order], np.asarray(obs[:2], dtype=float), along, self.limit, order)
            chosen = rows[order]
            chosen[:, 2] += self.grow
        controller.set_obstacles(chosen)



@nb.njit(cache=True)
def _within_reach(circles, movers, ahead_s, x, y, reach_m, horizon_s, grow_m):
    """:class:`ObstacleSelector`'s candidates: ``rows`` ``(k + j, 6)``, the static ``circles``
    ``(k, 3)`` at rest and the ``movers`` ``(j, 6)`` moved on by ``ahead_s``; ``order``, the
    indexes of those within ``reach_m`` of ``(x, y)`` at some time of the horizon (a mover's
    distance less what it covers in ``horizon_s``), nearest first (stable); and ``chosen``,
    ``rows[order]`` with radii grown by ``grow_m`` (what the controller gets when it takes them
    all). Compiled: a dozen numpy calls on a BARN map's 200 circles cost 16 us a tick."""
    k, j = circles.shape[0], movers.shape[0]
    rows = np.zeros((k + j, 6))
    rows[:k, :3] = circles
    for i in range(j):
        rows[k + i] = movers[i]
        rows[k + i, 0] += movers[i, 3] * ahead_s
        rows[k + i, 1] += movers[i, 4] * ahead_s
        rows[k + i, 2] += movers[i, 5] * ahead_s
    near = np.empty(k + j, np.int64)
    d_soon = np.empty(k + j)
    n = 0
    for i in range(k + j):
        d = math.hypot(rows[i, 0] - x, rows[i, 1] - y) - rows[i, 2] - math.hypot(rows[i, 3], rows[i, 4]) * horizon_s
        if d < reach_m:             # sort only what is within reach
            near[n], d_soon[n] = i, d
            n += 1
    order = near[:n][np.argsort(d_soon[:n], kind="mergesort")]
    chosen = np.empty((n, 6))
    for i in range(n):
        chosen[i] = rows[order[i]]
        chosen[i, 2] += grow_m
    return rows, order, chosen


def along_the_horizon(rows: np.ndarray, xy, reference_xy: np.ndarray, limit: int, order: np.ndarray) -> np.ndarray:
    """Of candidates ``order`` (nearest the robot first; ``rows`` ``(n, 3+)`` their circles), the
    ``limit`` a solver that takes only so many is handed: the nearest to the robot at ``xy``
    ``(2,)``, then the nearest to each of ``limit - 1`` points spread along the reference
    ``reference_xy`` ``(m, 2)`` (each not yet taken), then the nearest of the rest; nearest
    first. Beside a wall the ``limit`` nearest to the robot are all wall, and a post just
    ahead on the route would be left out."""
    dist = np.hypot(rows[:, 0] - xy[0], rows[:, 1] - xy[1]) - rows[:, 2]
    taken = np.zeros(len(order), dtype=bool)
    taken[int(np.argmin(dist))] = True
    if len(reference_xy) and limit > 1:
        for p in reference_xy[np.linspace(0, len(reference_xy) - 1, limit - 1).round().astype(int)]:
            d = np.hypot(rows[:, 0] - p[0], rows[:, 1] - p[1]) - rows[:, 2]
            d[taken] = np.inf
            taken[int(np.argmin(d))] = True
    for i in np.argsort(dist, kind="stable"):
        if taken.sum() >= limit:
            break
        taken[i] = True
    picked = np.flatnonzero(taken)
    return order[picked[np.argsort(dist[picked], kind="stable")]]


#: the speeds tried by :func:`mover_speed_cap`, as fractions of the route's top speed (0: wait)
SPEED_CAP_FRACTIONS = np.array([1.0, 0.85, 0.7, 0.55, 0.4, 0.25, 0.1, 0.0])
#: the time step of its look-ahead (s)
SPEED_CAP_STEP_S = 0.1


def mover_speed_cap(path_s_m: np.ndarray, path_xy_m: np.ndarray, s0_m: float, v_now_mps: float, v_top_mps: float,
                    accel_mps2: float, movers: np.ndarray, clearance_m: float, lookahead_s: float) -> float | None:
    """The reference speed (m/s) at which the route ahead stays clear of the predicted movers
    (path-velocity decomposition, Kant and Zucker 1986): along the route (arc lengths ``path_s_m``
    ``(n,)``, points ``path_xy_m`` ``(n, 2)``) from ``s0_m``, for each speed of
    :data:`SPEED_CAP_FRACTIONS` x ``v_top_mps`` reached from ``v_now_mps`` at ``accel_mps2``, the
    first time within ``lookahead_s`` that the robot comes within a mover's grown radius plus
    ``clearance_m`` of it (``movers`` ``(k, 6)`` ``[x, y, r, vx, vy, growth]`` at the time of the
    route's start). The fastest speed with no such time; if every speed meets one, the one that
    meets it latest (of as late, the faster): more time for the MPC to steer round it, and waiting
    where a mover will cross is no safer than going on. None when the top speed is clear: no cap.

    Why: the MPC's obstacle rows are linearised at its last plan, and against a mover crossing
    the route their gradient is sideways: braking, the field robot's first answer, has no first-
    order effect on them, and the robot drove on at top speed into the crossing (DynaBARN hard)."""
    if not len(movers) or lookahead_s <= 0.0 or v_top_mps <= 0.0:
        return None
    t = np.arange(1, int(round(lookahead_s / SPEED_CAP_STEP_S)) + 1) * SPEED_CAP_STEP_S     # (m,)
    v_goal = SPEED_CAP_FRACTIONS * v_top_mps                                                   # (c,)
    v_now = float(np.clip(v_now_mps, 0.0, v_top_mps))
    # the speed ramps from now to the candidate at the acceleration bound, then holds it
    ramp_s = np.abs(v_goal - v_now) / max(accel_mps2, 1e-6)                                     # (c,)
    sign = np.sign(v_goal - v_now)
    tr = np.minimum(t[None, :], ramp_s[:, None])                                                # (c, m)
    s = s0_m + v_now * tr + 0.5 * sign[:, None] * accel_mps2 * tr ** 2 + v_goal[:, None] * (t[None, :] - tr)
    s = np.clip(s, path_s_m[0], path_s_m[-1])
    x = np.interp(s, path_s_m, path_xy_m[:, 0])
    y = np.interp(s, path_s_m, path_xy_m[:, 1])
    mx = movers[:, 0, None] + movers[:, 3, None] * t[None, :]                                 # (k, m)
    my = movers[:, 1, None] + movers[:, 4, None] * t[None, :]
    reach = movers[:, 2, None] + movers[:, 5, None] * t[None, :] + clearance_m
    d = np.hypot(x[:, None, :] - mx[None], y[:, None, :] - my[None]) - reach[None]            # (c, k, m)
    hit = np.any(d < 0.0, axis=1)                                                               # (c, m)
    first = np.where(hit.any(axis=1), np.argmax(hit, axis=1), len(t))                          # (c,)
    if first[0] == len(t):
        return None
    # the latest first conflict wins; argmax takes the first of equals: the faster
    return float(v_goal[int(np.argmax(first))])
