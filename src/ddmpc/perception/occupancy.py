"""An occupancy grid built online from laser scans (log-odds).

Each beam lowers the log-odds of the cells it crosses (free space) and raises that of the
cell it ends in (a hit); a beam with no return clears up to ``free_range_m``; a dropped
beam, and one whose surface lies inside the laser's minimum range (``nan`` both), changes
nothing. Log-odds are clamped so that a cell can change its mind after a few
scans. For planning the map is an :class:`~ddmpc.planning.OccupancyGrid` (occupied where
the probability exceeds ``occupied_probability``; unknown cells are free, the optimistic
assumption that lets a robot plan through what it has not seen), inflated with scipy's
distance transform. For the MPC each occupied cell gives the mean of the returns that fell in
it: a point on the obstacle's surface, not the cell's centre, so a narrow gap is not closed
by the grid's quantisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ddmpc.perception.laser import Scan, dda_start, dda_step
from ddmpc.planning import OccupancyGrid, cell_circles

__all__ = ["LogOddsConfig", "LogOddsMap"]


@dataclass(frozen=True)
class LogOddsConfig:
    """Log-odds increments and limits (natural log of the odds)."""

    hit: float = 0.85                   #: added at a beam's end (p = 0.7)
    miss: float = -0.4                  #: added along a beam (p = 0.4)
    min_log_odds: float = -2.0
    max_log_odds: float = 3.5
    occupied_probability: float = 0.65  #: a cell is an obstacle above this
    prior_occupied: float = 3.5         #: a prior map's obstacle starts here (as sure as a cell gets)
    prior_free: float = -1.0            #: and its free cell here: two hits make an obstacle of it


class LogOddsMap:
    """An online occupancy grid on the geometry of ``shape`` cells of ``cell_size_m`` from
    ``origin_m``, optionally starting from a ``prior`` map of the same geometry."""

    def __init__(self, shape, cell_size_m: float, origin_m, prior: OccupancyGrid | None = None,
                 config: LogOddsConfig = LogOddsConfig(), free_range_m: float = math.inf) -> None:
        self.cfg = config
        self.cell_size_m = float(cell_size_m)
        self.origin_m = np.asarray(origin_m, dtype=float)
        self.log_odds = np.zeros(tuple(shape))
        self.hit_sum = np.zeros(tuple(shape) + (2,))
        self.hit_count = np.zeros(tuple(shape), dtype=np.int64)
        self.ever_occupied = np.zeros(tuple(shape), dtype=np.bool_)   # for "newly seen" obstacles
        self.free_range_m = free_range_m
        if prior is not None:
            if prior.shape != self.log_odds.shape:
                raise ValueError(f"prior: its grid is {prior.shape[0]}x{prior.shape[1]} cells, the world's "
                                 f"{self.log_odds.shape[0]}x{self.log_odds.shape[1]}")
            self.log_odds[:] = np.where(prior.occupied, config.prior_occupied, config.prior_free)
            self.ever_occupied[:] = prior.occupied
        self._threshold = math.log(config.occupied_probability / (1.0 - config.occupied_probability))
        self.scans = 0

    @classmethod
    def like(cls, grid: OccupancyGrid, prior: OccupancyGrid | None = None, **kw) -> LogOddsMap:
        """A map on ``grid``'s geometry (only its geometry: not its obstacles)."""
        return cls(grid.shape, grid.cell_size_m, grid.origin_m, prior, **kw)

    def grown(self, lo_xy, hi_xy, max_cells: int) -> bool:
        """Grow the map in whole cells (its lattice kept, what it holds kept) until it covers the
        box ``lo_xy``-``hi_xy`` (m); returns whether it grew. Raises ValueError past
        ``max_cells``."""
        c = self.cell_size_m
        shape = np.array(self.log_odds.shape)
        add_lo = np.maximum(0, np.ceil((self.origin_m - np.asarray(lo_xy, dtype=float)) / c - 1e-9)).astype(int)
        end = self.origin_m + shape * c
        add_hi = np.maximum(0, np.ceil((np.asarray(hi_xy, dtype=float) - end) / c - 1e-9)).astype(int)
        if not (add_lo.any() or add_hi.any()):
            return False
        new = shape + add_lo + add_hi
        if int(new[0]) * int(new[1]) > max_cells:
            raise ValueError(f"map: covering ({lo_xy[0]:g}, {lo_xy[1]:g})-({hi_xy[0]:g}, {hi_xy[1]:g}) m takes more than "
                             f"{max_cells} cells of {c:g} m")
        inner = (slice(add_lo[0], add_lo[0] + shape[0]), slice(add_lo[1], add_lo[1] + shape[1]))
        for name in ("log_odds", "hit_sum", "hit_count", "ever_occupied"):
            old = getattr(self, name)
            grown = np.zeros(tuple(new) + old.shape[2:], dtype=old.dtype)
            grown[inner] = old
            setattr(self, name, grown)
        self.origin_m = self.origin_m - add_lo * c
        return True

    @property
    def occupied(self) -> np.ndarray:
        """``(nx, ny)`` bool: the cells believed to be obstacles."""
        return self.log_odds > self._threshold

    @property
    def known(self) -> np.ndarray:
        """``(nx, ny)`` bool: cells a scan has touched or the prior described."""
        return self.log_odds != 0.0

    def update(self, scan: Scan, free_only: np.ndarray | None = None) -> int:
        """Fold one scan in; returns how many cells became obstacles for the first time (a cell
        at an obstacle's edge, hit by one beam and crossed by the next, may flip back and forth:
        that is not news). ``free_only`` ``(beams,)`` bool: beams whose return is not to be
        mapped (a mover's): the cells they cross are still free, up to a cell short of the return."""
        o = scan.origin()
        if free_only is None:
            free_only = np.zeros(len(scan.ranges_m), dtype=np.bool_)
        flipped = _integrate(self.log_odds, self.hit_sum, self.hit_count, self.ever_occupied,
                             (o[0] - self.origin_m[0]) / self.cell_size_m, (o[1] - self.origin_m[1]) / self.cell_size_m,
                             scan.pose[2], scan.angles_rad, scan.ranges_m, free_only,
                             min(self.free_range_m, scan.laser.range_max_m) / self.cell_size_m, self.origin_m[0],
                             self.origin_m[1], self.cell_size_m, self.cfg.hit, self.cfg.miss, self.cfg.min_log_odds,
                             self.cfg.max_log_odds, self._threshold)
        self.scans += 1
        return int(flipped)

    def firmly_occupied(self, xy: np.ndarray) -> np.ndarray:
        """``(m,)`` bool: do the points ``(m, 2)`` lie in cells held as obstacles for several
        scans (within one hit of the clamp)? Outside the map: no."""
        xy = np.ascontiguousarray(xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"xy: must be (m, 2) points, got shape {xy.shape}")
        return _firmly_occupied(self.log_odds, xy, float(self.origin_m[0]), float(self.origin_m[1]), self.cell_size_m,
                                self.cfg.max_log_odds - self.cfg.hit)

    def planning_grid(self) -> OccupancyGrid:
        """The map as the planner sees it: believed obstacles, unknown as free."""
        return OccupancyGrid(self.occupied, self.cell_size_m, self.origin_m.copy())

    def box(self, lo_xy, hi_xy) -> tuple[slice, slice]:
        """Index slices of the cells that the world box ``lo_xy``-``hi_xy`` (m) touches."""
        shape = np.array(self.log_odds.shape) - 1
        lo = np.floor((np.asarray(lo_xy) - self.origin_m) / self.cell_size_m).astype(int).clip(0, shape)
        hi = np.ceil((np.asarray(hi_xy) - self.origin_m) / self.cell_size_m).astype(int).clip(0, shape) + 1
        return slice(lo[0], hi[0]), slice(lo[1], hi[1])

    def obstacle_points(self, xy, reach_m: float, prior_cells: bool = True, point_radius_m: float = 0.0) -> np.ndarray:
        """Obstacle circles ``(k, 3)`` within ``reach_m`` of ``xy``: the mean return of each
        occupied cell that has returns (a disc of ``point_radius_m``), and (with
        ``prior_cells``) for obstacle cells that no return has confirmed (the prior map's),
        the circles that cover them. One compiled pass over the box round ``xy``."""
        xy = np.asarray(xy, dtype=float)
        bi, bj = self.box(xy - reach_m, xy + reach_m)
        points, unseen = _obstacle_points(self.log_odds, self.hit_sum, self.hit_count, self._threshold, bi.start,
                                          bi.stop, bj.start, bj.stop, float(xy[0]), float(xy[1]), float(reach_m),
                                          float(point_radius_m), self.origin_m[0], self.origin_m[1], self.cell_size_m,
                                          bool(prior_cells))
        if not len(unseen):
            return points
        circles = cell_circles(unseen, self.origin_m, self.cell_size_m)
        d = np.hypot(circles[:, 0] - xy[0], circles[:, 1] - xy[1]) - circles[:, 2]
        return np.vstack([points, circles[d < reach_m]])

    def blocks(self, xy: np.ndarray, clearance_m: float) -> bool:
        """Does an occupied cell come within ``clearance_m`` of any point ``xy`` ``(n, 2)``
        (point-to-square distance, as :func:`~ddmpc.planning.square_distances`)? Compiled: each
        point looks only at the cells within reach of it."""
        pts = np.ascontiguousarray(xy, dtype=float).reshape(-1, 2)
        return bool(_blocks(self.log_odds, self._threshold, pts, float(clearance_m), self.origin_m[0],
                            self.origin_m[1], self.cell_size_m))


@nb.njit(cache=True)
def _firmly_occupied(lo, xy, gx, gy, cell, threshold):
    """:meth:`LogOddsMap.firmly_occupied`: ``lo[i, j] >= threshold`` at each point's cell, False
    outside. Compiled: the tracker asks it of every scan's returns, and the dozen numpy calls
    cost 95 us a scan on DynaBARN (a third of the tracker's time)."""
    out = np.zeros(xy.shape[0], np.bool_)
    for k in range(xy.shape[0]):
        fi = math.floor((xy[k, 0] - gx) / cell)
        fj = math.floor((xy[k, 1] - gy) / cell)
        if 0 <= fi < lo.shape[0] and 0 <= fj < lo.shape[1]:
            out[k] = lo[int(fi), int(fj)] >= threshold
    return out


@nb.njit(cache=True)
def _obstacle_points(lo, hit_sum, hit_count, threshold, i0, i1, j0, j1, x, y, reach, radius, gx, gy, cell,
                     prior_cells):
    """The mean returns ``(k, 3)`` of the occupied cells in ``[i0, i1) x [j0, j1)`` within
    ``reach`` of ``(x, y)``, and the indices ``(m, 2)`` of occupied cells with no return."""
    n = (i1 - i0) * (j1 - j0)
    points = np.empty((n, 3))
    unseen = np.empty((n if prior_cells else 0, 2), dtype=np.int64)
    k = 0
    m = 0
    for i in range(i0, i1):
        for j in range(j0, j1):
            if lo[i, j] <= threshold:
                continue
            c = hit_count[i, j]
            if c > 0:
                px = hit_sum[i, j, 0] / c
                py = hit_sum[i, j, 1] / c
                if math.sqrt((px - x) ** 2 + (py - y) ** 2) - radius < reach:
                    points[k, 0] = px
                    points[k, 1] = py
                    points[k, 2] = radius
                    k += 1
            elif prior_cells:
                unseen[m, 0] = i
                unseen[m, 1] = j
                m += 1
    return points[:k], unseen[:m]


@nb.njit(cache=True)
def _blocks(lo, threshold, pts, clearance, gx, gy, cell):
    nx, ny = lo.shape
    w = int(math.ceil(clearance / cell)) + 1
    for p in range(pts.shape[0]):
        px, py = pts[p, 0], pts[p, 1]
        ci = int(math.floor((px - gx) / cell))
        cj = int(math.floor((py - gy) / cell))
        for i in range(max(ci - w, 0), min(ci + w + 1, nx)):
            for j in range(max(cj - w, 0), min(cj + w + 1, ny)):
                if lo[i, j] <= threshold:
                    continue
                x0 = gx + i * cell
                y0 = gy + j * cell
                dx = max(x0 - px, px - (x0 + cell), 0.0)
                dy = max(y0 - py, py - (y0 + cell), 0.0)
                if math.sqrt(dx * dx + dy * dy) < clearance:
                    return True
    return False


@nb.njit(cache=True)
def _integrate(lo, hit_sum, hit_count, ever, px, py, heading, angles, ranges, free_only, free_cells, gx, gy, cell,
               l_hit, l_miss, l_min, l_max, threshold):
    """Trace each beam from the laser at grid coordinates ``(px, py)`` (in cells) through the
    cells it crosses (Amanatides-Woo); the crossed cells get ``l_miss``, the end cell ``l_hit``
    and the return's world position (not for a ``free_only`` beam, which stops a cell short).
    Returns how many cells a hit took over ``threshold`` for the first time (``ever`` marks them)."""
    nx, ny = lo.shape
    flipped = 0
    for k in range(angles.shape[0]):
        r = ranges[k]
        if math.isnan(r):
            continue
        hit = math.isfinite(r) and not free_only[k]
        if math.isfinite(r) and free_only[k]:
            length = max(0.0, r / cell - 1.0)
        else:
            length = r / cell if hit else free_cells
        a = heading + angles[k]
        dx, dy = math.cos(a), math.sin(a)
        i, j, step_i, step_j, t_max_i, t_max_j, t_di, t_dj = dda_start(px, py, dx, dy)
        end_i, end_j = int(math.floor(px + dx * length)), int(math.floor(py + dy * length))
        t = 0.0
        while t < length:
            if i == end_i and j == end_j:
                break
            if 0 <= i < nx and 0 <= j < ny:
                lo[i, j] = max(l_min, lo[i, j] + l_miss)
            elif (i < 0 and step_i < 0) or (i >= nx and step_i > 0) or (j < 0 and step_j < 0) or \
                    (j >= ny and step_j > 0):
                break          # outside and leaving the grid: a long beam costs what the map holds
            t, i, j, t_max_i, t_max_j = dda_step(i, j, step_i, step_j, t_max_i, t_max_j, t_di, t_dj)
        if hit and 0 <= end_i < nx and 0 <= end_j < ny:
            was = lo[end_i, end_j]
            lo[end_i, end_j] = min(l_max, was + l_hit)
            if was <= threshold < lo[end_i, end_j] and not ever[end_i, end_j]:
                ever[end_i, end_j] = True
                flipped += 1
            hit_sum[end_i, end_j, 0] += gx + (px + dx * length) * cell
            hit_sum[end_i, end_j, 1] += gy + (py + dy * length) * cell
            hit_count[end_i, end_j] += 1
    return flipped
