"""Localisation against a known map: each scan matched to the map corrects the odometry's drift.

A robot that navigates a building it has a map of does not trust its odometry: AMCL (Nav2's
localiser) keeps the ``map`` -> ``odom`` transform that puts the drifting odometry back on the
map. :class:`MapLocaliser` does the same job with a correlative scan matcher, the simplest
method that is exact enough for a planar laser and a map of walls: around the odometry's
guess, a grid of candidate poses (coarse to fine) is scored by how close the scan's returns
fall to the map's occupied cells (a capped distance field, so returns of things the map lacks,
a new post or a person, count only up to the cap), and the best replaces the guess when it is
clearly better and enough returns land on the map.

The result is the correction ``map_from_odom`` (a planar transform, ``(3,)`` ``[x_m, y_m,
theta_rad]``), applied to every later odometry pose until the next scan refines it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ddmpc.model import wrap_angle

__all__ = ["MapLocaliser", "LocaliserConfig", "compose", "relative"]

#: the distance field's cells are at most this (m) ...
FIELD_CELL_M = 0.05
#: ... unless that would make more than this many cells (a large map keeps its own cells)
FIELD_MAX_CELLS = 4_000_000


@dataclass(frozen=True)
class LocaliserConfig:
    """The scan matcher's search and acceptance.

    window_m, window_rad : the search round the guess (+-): odometry drifts 1-2 % of the path,
        and a scan is 5-10 cm of driving, so a few mm a scan; kept below a thin wall's thickness
        (10 cm), whose far surface would otherwise fit the returns as well as its near one.
    levels : coarse-to-fine levels; each halves the step round the best so far (5 x 5 x 5).
    cap_m : a return's distance to the map counts at most this (m): things the map lacks.
    min_fraction : the share of returns within ``cap_m`` of the map needed to trust a match.
    min_gain : a match replaces the guess if its cost is below this x the guess's.
    prior_m : the odometry's prior: a candidate a whole window off the guess costs this much more
        (m of mean distance), so that where the scan cannot tell (a lone wall) the guess stays.
    """

    window_m: float = 0.06
    window_rad: float = 0.03
    levels: int = 4
    cap_m: float = 0.2
    min_fraction: float = 0.5
    min_gain: float = 0.9
    prior_m: float = 0.005

    def __post_init__(self) -> None:
        bounds = {"window_m": (1e-4, 1.0), "window_rad": (1e-4, 1.0), "cap_m": (1e-3, 5.0), "min_fraction": (0.0, 1.0),
                  "min_gain": (0.0, 1.0), "prior_m": (0.0, 1.0)}
        for name, (lo, hi) in bounds.items():
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and lo <= value <= hi):
                raise ValueError(f"localiser.{name}: must be in [{lo:g}, {hi:g}], got {value!r}")
        if not (isinstance(self.levels, int) and 1 <= self.levels <= 10):
            raise ValueError(f"localiser.levels: must be an integer in [1, 10], got {self.levels!r}")


def compose(a, b) -> np.ndarray:
    """The planar transform ``a`` applied after ``b`` (``a * b``): ``b``'s pose expressed in ``a``'s frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], float(wrap_angle(a[2] + b[2]))])


def relative(a, b) -> np.ndarray:
    """The transform ``t`` with ``compose(t, b) == a``: ``a * b^-1``."""
    th = float(wrap_angle(a[2] - b[2]))
    c, s = math.cos(th), math.sin(th)
    return np.array([a[0] - (c * b[0] - s * b[1]), a[1] - (s * b[0] + c * b[1]), th])


@nb.njit(cache=True)
def _mean_capped_distance(field, origin_x, origin_y, cell, cap, local, x, y, th):
    """Mean over the returns ``local`` ``(k, 2)`` (robot frame) placed at pose (x, y, th) of their
    distance to the map's surface (``field`` the signed distance, bilinear, capped; outside the
    map: the cap), and the share within the cap."""
    c, s = math.cos(th), math.sin(th)
    ni, nj = field.shape
    total, near = 0.0, 0
    for k in range(local.shape[0]):
        wx = x + c * local[k, 0] - s * local[k, 1]
        wy = y + s * local[k, 0] + c * local[k, 1]
        fi = (wx - origin_x) / cell - 0.5
        fj = (wy - origin_y) / cell - 0.5
        i0, j0 = int(math.floor(fi)), int(math.floor(fj))
        if i0 < 0 or j0 < 0 or i0 + 1 >= ni or j0 + 1 >= nj:
            total += cap
            continue
        a, b = fi - i0, fj - j0
        d = abs((1 - a) * (1 - b) * field[i0, j0] + a * (1 - b) * field[i0 + 1, j0]
                + (1 - a) * b * field[i0, j0 + 1] + a * b * field[i0 + 1, j0 + 1])
        if d < cap:
            near += 1
        else:
            d = cap
        total += d
    n = max(local.shape[0], 1)
    return total / n, near / n


@nb.njit(cache=True)
def _search(field, origin_x, origin_y, cell, cap, local, guess, window_m, window_rad, levels, prior_m):
    """Coarse-to-fine grid search round ``guess`` ``(3,)``: 5 x 5 x 5 candidates per level, each
    level halving the step round the best; each candidate's cost is its mean capped distance
    plus ``prior_m`` x its squared offset from the guess in window units (the odometry's
    prior: along a lone wall, where the scan cannot tell, the guess stays). Returns the best
    pose, its cost and its share of returns on the map."""
    best = guess.copy()
    best_cost, best_near = _mean_capped_distance(field, origin_x, origin_y, cell, cap, local, guess[0], guess[1], guess[2])
    step_m, step_rad = window_m / 2.0, window_rad / 2.0
    for _ in range(levels):
        centre = best.copy()
        for di in range(-2, 3):
            for dj in range(-2, 3):
                for dk in range(-2, 3):
                    x = centre[0] + di * step_m
                    y = centre[1] + dj * step_m
                    th = centre[2] + dk * step_rad
                    cost, near = _mean_capped_distance(field, origin_x, origin_y, cell, cap, local, x, y, th)
                    cost += prior_m * (((x - guess[0]) ** 2 + (y - guess[1]) ** 2) / window_m ** 2
                                       + (th - guess[2]) ** 2 / window_rad ** 2)
                    if cost < best_cost:
                        best_cost, best_near = cost, near
                        best[0], best[1], best[2] = x, y, th
        step_m *= 0.5
        step_rad *= 0.5
    return best, best_cost, best_near


class MapLocaliser:
    """Keeps ``map_from_odom`` by matching each scan to a known ``grid``
    (:class:`~ddmpc.planning.OccupancyGrid`); starts at the identity (the odometry starts on the
    map, as a robot's initial pose is given)."""

    def __init__(self, grid, cfg: LocaliserConfig | None = None) -> None:
        from scipy.ndimage import distance_transform_edt

        self.cfg = cfg or LocaliserConfig()
        occ = np.asarray(grid.occupied, dtype=bool)
        # a coarse map (rooms.txt has 1 m cells) is split into cells of at most FIELD_CELL_M, so
        # that the interpolated distance is true near corners; at most FIELD_MAX_CELLS cells
        split = max(1, min(math.ceil(grid.cell_size_m / FIELD_CELL_M - 1e-9),
                           int(math.sqrt(FIELD_MAX_CELLS / max(occ.size, 1)))))
        occ = np.repeat(np.repeat(occ, split, axis=0), split, axis=1) if split > 1 else occ
        cell_m = grid.cell_size_m / split
        # the signed distance (m) of each cell centre to the obstacles' surface (negative inside),
        # so that interpolated it is zero on the surface a laser return lies on: the distance to
        # the nearest occupied cell's centre would pull the returns half a cell into the walls
        h = 0.5 * cell_m
        outside = distance_transform_edt(~occ) * cell_m - h if occ.any() else np.full(occ.shape, np.inf)
        inside = distance_transform_edt(occ) * cell_m - h
        field = np.where(occ, -inside, outside)
        self._field = np.clip(field, -2 * self.cfg.cap_m, 2 * self.cfg.cap_m).astype(np.float64)
        self._origin = np.asarray(grid.origin_m, dtype=float)
        self._cell = float(cell_m)
        self.usable = bool(occ.any())
        self.map_from_odom = np.zeros(3)
        self.matches = 0             #: scans whose match was taken
        self.refused = 0             #: scans whose match was not trusted (too few returns on the map)
        # compile now, not in the first scan
        _search(self._field, 0.0, 0.0, 1.0, 0.1, np.zeros((1, 2)), np.zeros(3), 0.1, 0.1, 1, 0.0)

    def to_map(self, odom_pose) -> np.ndarray:
        """The odometry's pose ``(3,)`` on the map."""
        return compose(self.map_from_odom, np.asarray(odom_pose, dtype=float))

    def correct(self, scan, odom_pose) -> np.ndarray:
        """Match ``scan`` (a :class:`~ddmpc.perception.Scan`) taken at ``odom_pose`` to the map;
        update the correction if the match is trusted; return the scan's pose on the map."""
        guess = self.to_map(odom_pose)
        local = _returns_in_robot_frame(scan)
        if not self.usable or len(local) < 10:
            return guess
        c = self.cfg
        guess_cost, _ = _mean_capped_distance(self._field, self._origin[0], self._origin[1], self._cell, c.cap_m,
                                              local, guess[0], guess[1], guess[2])
        best, cost, near = _search(self._field, self._origin[0], self._origin[1], self._cell, c.cap_m, local,
                                   guess.astype(np.float64), c.window_m, c.window_rad, c.levels, c.prior_m)
        if near < c.min_fraction or not cost < c.min_gain * guess_cost:
            if near < c.min_fraction:
                self.refused += 1
            return guess
        best[2] = float(wrap_angle(best[2]))
        self.map_from_odom = relative(best, np.asarray(odom_pose, dtype=float))
        self.matches += 1
        return best


def _returns_in_robot_frame(scan) -> np.ndarray:
    """The scan's returns ``(k, 2)`` in the robot's frame (its laser's mount applied)."""
    ok = np.isfinite(scan.ranges_m)
    r, a = scan.ranges_m[ok], scan.angles_rad[ok]
    mx, my = scan.laser.mount_m
    return np.ascontiguousarray(np.column_stack([mx + r * np.cos(a), my + r * np.sin(a)]), dtype=np.float64)
