"""Occupancy grids: loading (ASCII, PNG, NumPy, BARN JSON), a seeded random generator,
inflation and clearance queries.

Convention: ``occupied[i, j]`` is the cell in column ``i`` (x) and row ``j`` (y), cell
``(0, 0)`` is the bottom-left one and its centre is at ``origin_m + (0.5, 0.5) * cell_size_m``.
In an ASCII map the first line is the top row.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ddmpc.inputs import load_json

__all__ = ["OccupancyGrid", "MapError", "from_ascii", "from_array", "from_png",
           "load_barn", "barn_world_indices", "check_barn_worlds", "random_grid", "BarnWorld"]


class MapError(ValueError):
    """A map cannot be read or used; the message says why."""


@dataclass
class OccupancyGrid:
    """A 2-D occupancy grid.

    occupied : ``(nx, ny)`` bool, True where a cell is an obstacle.
    cell_size_m : edge of a cell (m).
    origin_m : ``(2,)`` world position of the lower-left corner of cell (0, 0).
    start_cell, goal_cell : optional ``(i, j)`` cells given by the map.
    circles : optional ``(k, 3)`` exact obstacle circles ``[x_m, y_m, r_m]`` (BARN worlds), used
        for collision checks and MPC constraints instead of the rasterised cells.
    """

    occupied: np.ndarray
    cell_size_m: float = 1.0
    origin_m: np.ndarray = field(default_factory=lambda: np.zeros(2))
    start_cell: tuple[int, int] | None = None
    goal_cell: tuple[int, int] | None = None
    circles: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.occupied = np.asarray(self.occupied, dtype=bool)
        if self.occupied.ndim != 2 or min(self.occupied.shape) < 1:
            raise MapError(f"map: must be a non-empty 2-D grid, got shape {self.occupied.shape}")
        if not (math.isfinite(self.cell_size_m) and self.cell_size_m > 0):
            raise MapError(f"map.cell_size_m: must be > 0, got {self.cell_size_m!r}")
        self.origin_m = np.asarray(self.origin_m, dtype=float)
        self._clearance: np.ndarray | None = None
        self._capped: tuple[np.ndarray, float] | None = None   # (clearance, cap_m): from use_clearance
        self._squares = None      # (occupied cells, their KD-tree or None, the origin it was built at): by clearance_at
        self._any_occupied: bool | None = None    # by clears

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    def cell_center(self, cell) -> np.ndarray:
        """World position (m) of the centre of ``cell`` ``(i, j)`` (or an ``(n, 2)`` array of cells)."""
        return self.origin_m + (np.asarray(cell, dtype=float) + 0.5) * self.cell_size_m

    def cell_of(self, xy) -> tuple[int, int]:
        """The cell containing world point ``xy`` (m)."""
        f = np.floor((np.asarray(xy, dtype=float) - self.origin_m) / self.cell_size_m)
        # far outside (1e300 m) is a cell far outside, not an integer overflow with a warning
        ij = np.clip(f, -2.0**62, 2.0**62).astype(int)
        return int(ij[0]), int(ij[1])

    def inside(self, cell) -> bool:
        i, j = cell
        return 0 <= i < self.shape[0] and 0 <= j < self.shape[1]

    def is_free(self, cell) -> bool:
        return self.inside(cell) and not self.occupied[cell[0], cell[1]]

    def inflated(self, radius_m: float) -> np.ndarray:
        """Cells whose centre lies within ``radius_m`` of an obstacle cell or circle (or of the
        map border), as a bool array like ``occupied``."""
        return self.clearance_grid(exact_below_m=radius_m) < radius_m

    def use_clearance(self, clearance: np.ndarray, cap_m: float) -> None:
        """Take ``clearance`` (m, ``shape``), computed elsewhere, as this grid's clearance exact
        below ``cap_m`` and ``cap_m`` where a cell is at least that clear (see
        :mod:`ddmpc.planning.clearance`, which keeps the live map's up to date between re-plans).
        :meth:`clearance_grid` hands it to those that ask for no more, :meth:`inflated` up to the
        cap and :meth:`clears` (a lower bound); the exact grid is still computed for the rest."""
        clearance = np.asarray(clearance, dtype=float)
        if clearance.shape != self.shape:
            raise MapError(f"clearance: must be {self.shape} like the grid, got {clearance.shape}")
        self._capped = (clearance, float(cap_m))

    def clearance_grid(self, exact_below_m: float = math.inf) -> np.ndarray:
        """Distance (m) from each cell centre to the nearest obstacle (cell boundary or circle),
        the map border counting as an obstacle. ``exact_below_m``: only values below this need
        be exact; a cell at least that clear may read less, though never less than it (a capped
        grid of :meth:`use_clearance`, when its cap is at least this)."""
        if self._capped is not None and self._capped[1] >= exact_below_m:
            return self._capped[0]
        if self._clearance is None:
            from scipy import ndimage  # here, not at import: a third of a second of start-up

            padded = np.pad(~self.occupied, 1, constant_values=False)
            # distance between centres, minus half a cell: to the obstacle cell's boundary
            dist = ndimage.distance_transform_edt(padded)[1:-1, 1:-1] * self.cell_size_m - 0.5 * self.cell_size_m
            dist = np.maximum(dist, 0.0)
            if self.circles is not None and len(self.circles):
                centers = self.cell_center(np.stack(np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]),
                                                                indexing="ij"), axis=-1))
                radii = self.circles[:, 2]
                if np.all(radii == radii[0]):
                    # equal radii (BARN): the nearest surface is that of the nearest centre
                    from scipy.spatial import cKDTree

                    d, _ = cKDTree(self.circles[:, :2]).query(centers.reshape(-1, 2))
                    dist = np.minimum(dist, np.maximum(d.reshape(dist.shape) - radii[0], 0.0))
                else:
                    for cx, cy, r in self.circles:
                        d = np.hypot(centers[..., 0] - cx, centers[..., 1] - cy) - r
                        dist = np.minimum(dist, np.maximum(d, 0.0))
            self._clearance = dist
        return self._clearance

    def clearance_at(self, xy) -> np.ndarray:
        """Distance (m) from points ``xy`` ``(n, 2)`` to the nearest obstacle: exact for circles,
        for cell obstacles (distance to the nearest occupied square) and for the map border
        (outside the map counts as an obstacle; negative outside)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        if self.circles is None and self._has_obstacle_cells() and np.all(np.isfinite(xy)):
            # cells only (the live map's): each point searches the blocks of cells round its own,
            # nearest first, until no farther one can hold a nearer square (compiled; the same
            # distances as square_distances, so the same numbers)
            return _nearest_square(self.occupied, np.ascontiguousarray(xy), float(self.origin_m[0]),
                                   float(self.origin_m[1]), float(self.cell_size_m))
        x0, x1, y0, y1 = self.extent_m
        best = np.minimum.reduce([xy[:, 0] - x0, x1 - xy[:, 0], xy[:, 1] - y0, y1 - xy[:, 1]])
        if self._squares is None or not np.array_equal(self._squares[2], self.origin_m):
            # the occupied cells and their KD-tree, once per grid: a route's corner search asks
            # about a hundred times, and the tree cost 80 % of a re-plan on a BARN map
            occ = np.argwhere(self.occupied)
            self._squares = (occ, _square_tree(occ, self.origin_m, self.cell_size_m) if len(occ) else None,
                             self.origin_m.copy())
        occ, tree, _ = self._squares
        if len(occ):
            # (as before: with occupied cells the border is not counted; see the closing note)
            best = square_distances(xy, occ, self.origin_m, self.cell_size_m, tree=tree)
        if self.circles is not None and len(self.circles):
            c = self.circles
            d = np.hypot(xy[:, None, 0] - c[None, :, 0], xy[:, None, 1] - c[None, :, 1]) - c[None, :, 2]
            best = np.minimum(best, d.min(axis=1))
        return best

    def clears(self, xy, clearance_m: float) -> bool:
        """Whether every point ``xy`` ``(n, 2)`` is at least ``clearance_m`` from the nearest
        obstacle as :meth:`clearance_at` measures it: the same answer, but most points are
        settled by a lower bound read off :meth:`clearance_grid` (the cell's value, less the
        point's distance from its centre and (sqrt 2 - 1) half cells: a centre-to-centre
        distance understates the distance to a square's corner by up to that), and only the
        rest are measured exactly."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        if clearance_m <= 0.0:        # the bound holds only where the cell is clear of obstacles
            return bool(np.min(self.clearance_at(xy)) >= clearance_m)
        if self.circles is None and self._has_obstacle_cells():
            # cells only (the live map's): the same two steps compiled, point by point (the corner
            # search asks some fifty times a re-plan). The answer is the exact one whatever the
            # bound's last bits: a point it does not settle is measured.
            return bool(_clears_cells(self.clearance_grid(exact_below_m=0.0), self.occupied, np.ascontiguousarray(xy),
                                      float(self.origin_m[0]), float(self.origin_m[1]), float(self.cell_size_m),
                                      float(clearance_m)))
        ij = np.floor((xy - self.origin_m) / self.cell_size_m).astype(int)
        inside = np.all((ij >= 0) & (ij < np.array(self.shape)), axis=1)
        lower = np.full(len(xy), -np.inf)
        if inside.any():
            cells = ij[inside]
            offset = np.hypot(*(xy[inside] - self.cell_center(cells.astype(float))).T)
            # (and 1e-9 m: the bound is tight at a corner diagonal to a square, where rounding could
            # put it a hair above the exact value)
            lower[inside] = (self.clearance_grid(exact_below_m=0.0)[cells[:, 0], cells[:, 1]] - offset
                             - (math.sqrt(2.0) - 1.0) * 0.5 * self.cell_size_m - 1e-9)
        unsure = lower < clearance_m
        return bool(not unsure.any() or np.min(self.clearance_at(xy[unsure])) >= clearance_m)

    def _has_obstacle_cells(self) -> bool:
        if self._any_occupied is None:
            self._any_occupied = bool(self.occupied.any())
        return self._any_occupied

    def obstacle_circles(self) -> np.ndarray:
        """Obstacles as circles ``(k, 3)`` for the MPC: the exact ones where given, otherwise four
        circles per occupied cell, one on each quarter, whose union covers the square (one
        circle round the whole square would close the free cells beside it)."""
        if self.circles is not None:
            return np.asarray(self.circles, dtype=float)
        return cell_circles(np.argwhere(self.occupied), self.origin_m, self.cell_size_m)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the grid (m)."""
        x0, y0 = self.origin_m
        return (x0, x0 + self.shape[0] * self.cell_size_m, y0, y0 + self.shape[1] * self.cell_size_m)


#: block edge (cells) of the buckets :func:`_nearest_square` sorts the occupied cells into
_BUCKET = 8


@nb.njit(cache=True)
def _buckets(occupied, b):
    """The occupied cells sorted into blocks of ``b`` x ``b`` cells: ``(start, cells)``, block
    ``(p, q)``'s cells being ``cells[start[p * nq + q]:start[p * nq + q + 1]]``."""
    nx, ny = occupied.shape
    nq = (ny + b - 1) // b
    start = np.zeros(((nx + b - 1) // b) * nq + 1, dtype=np.int64)
    for i in range(nx):
        for j in range(ny):
            if occupied[i, j]:
                start[(i // b) * nq + j // b + 1] += 1
    for k in range(1, start.shape[0]):
        start[k] += start[k - 1]
    fill = start[:-1].copy()
    cells = np.empty((start[-1], 2), dtype=np.int64)
    for i in range(nx):
        for j in range(ny):
            if occupied[i, j]:
                k = (i // b) * nq + j // b
                cells[fill[k], 0], cells[fill[k], 1] = i, j
                fill[k] += 1
    return start, cells


@nb.njit(cache=True)
def _nearest_square(occupied, xy, ox, oy, cell):
    """Distance (m) from each point of ``xy`` ``(n, 2)`` to the nearest occupied square (at
    least one must be), measured as :func:`square_distances` measures. The occupied cells are
    sorted into blocks of ``_BUCKET`` cells; each point visits the rings of blocks round its
    own, nearest first: a block ``m`` rings out is at least ``(m - 1) * _BUCKET`` cells away,
    so the search stops once that (less a cell, against rounding in finding the point's cell)
    reaches the best distance found, or once the rings cover the map."""
    nx, ny = occupied.shape
    b = _BUCKET
    start, cells = _buckets(occupied, b)
    n_p, n_q = (nx + b - 1) // b, (ny + b - 1) // b
    out = np.empty(xy.shape[0])
    for n in range(xy.shape[0]):
        px, py = xy[n, 0], xy[n, 1]
        # the cell index as a float held within +-1e15 before it becomes an integer (past 2**63
        # the conversion is undefined); and the search starts at the first ring that reaches
        # the map's blocks: the rings inside it are empty, and walking them one by one took
        # hours for a point 1e11 m away, in compiled code that no signal interrupts
        bp = int(min(max(math.floor((px - ox) / cell), -1e15), 1e15)) // b
        bq = int(min(max(math.floor((py - oy) / cell), -1e15), 1e15)) // b
        best = math.inf
        m = max(0, bp - (n_p - 1), -bp, bq - (n_q - 1), -bq)
        while ((m - 1) * b - 1) * cell < best:
            for p in range(max(bp - m, 0), min(bp + m, n_p - 1) + 1):
                edge_row = p == bp - m or p == bp + m
                for q in range(max(bq - m, 0), min(bq + m, n_q - 1) + 1):
                    if not edge_row and q != bq - m and q != bq + m:
                        continue                         # inside the ring: seen already
                    k = p * n_q + q
                    for c in range(start[k], start[k + 1]):
                        lx, ly = ox + cells[c, 0] * cell, oy + cells[c, 1] * cell
                        d = math.hypot(max(max(lx - px, px - (lx + cell)), 0.0),
                                       max(max(ly - py, py - (ly + cell)), 0.0))
                        if d < best:
                            best = d
            if bp - m <= 0 and bq - m <= 0 and bp + m >= n_p - 1 and bq + m >= n_q - 1:
                break                                    # every block seen
            m += 1
        out[n] = best
    return out


@nb.njit(cache=True)
def _clears_cells(clear, occupied, xy, ox, oy, cell, clearance_m):
    """:meth:`OccupancyGrid.clears` for a grid of cells with at least one occupied: each point
    of ``xy`` ``(n, 2)`` settled by the lower bound from ``clear`` (its cell's clearance, less
    its offset from the centre, less (sqrt 2 - 1) half cells and 1e-9 m) or else measured
    (:func:`_square_within`); False at the first point nearer than ``clearance_m``."""
    nx, ny = occupied.shape
    slack = (math.sqrt(2.0) - 1.0) * 0.5 * cell + 1e-9
    for n in range(xy.shape[0]):
        px, py = xy[n, 0], xy[n, 1]
        i, j = int(math.floor((px - ox) / cell)), int(math.floor((py - oy) / cell))
        if 0 <= i < nx and 0 <= j < ny:
            offset = math.hypot(px - (ox + (i + 0.5) * cell), py - (oy + (j + 0.5) * cell))
            if clear[i, j] - offset - slack >= clearance_m:
                continue
        if _square_within(occupied, xy[n:n + 1], ox, oy, cell, clearance_m):
            return False
    return True


@nb.njit(cache=True)
def _square_within(occupied, xy, ox, oy, cell, clearance_m):
    """Whether an occupied square of the grid lies nearer than ``clearance_m`` to a point of
    ``xy`` ``(n, 2)``: each point looks at the squares of the box round it (a cell more each way
    than the disc needs, against rounding), measured as :func:`square_distances` measures."""
    nx, ny = occupied.shape
    for n in range(xy.shape[0]):
        px, py = xy[n, 0], xy[n, 1]
        i0 = max(int(math.floor((px - clearance_m - ox) / cell)) - 1, 0)
        i1 = min(int(math.floor((px + clearance_m - ox) / cell)) + 2, nx)
        j0 = max(int(math.floor((py - clearance_m - oy) / cell)) - 1, 0)
        j1 = min(int(math.floor((py + clearance_m - oy) / cell)) + 2, ny)
        for i in range(i0, i1):
            lx = ox + i * cell
            dx = max(max(lx - px, px - (lx + cell)), 0.0)
            if dx >= clearance_m:
                continue
            for j in range(j0, j1):
                if occupied[i, j]:
                    ly = oy + j * cell
                    dy = max(max(ly - py, py - (ly + cell)), 0.0)
                    if math.hypot(dx, dy) < clearance_m:
                        return True
    return False


def _square_tree(cells: np.ndarray, origin_m, cell_size_m: float):
    """The KD-tree of the squares' centres that :func:`square_distances` searches."""
    from scipy.spatial import cKDTree

    return cKDTree(np.asarray(origin_m) + (cells + 0.5) * cell_size_m)


def square_distances(xy: np.ndarray, cells: np.ndarray, origin_m, cell_size_m: float, tree=None) -> np.ndarray:
    """Exact distance (m) from each point ``xy`` ``(n, 2)`` to the nearest of the square
    ``cells`` ``(k, 2)`` (indices of a grid with ``origin_m`` and ``cell_size_m``; 0 inside).
    The nearest square is within (distance to the nearest square's centre) + half a diagonal of
    the point's nearest centre, so only squares whose centres lie within that radius plus
    another half diagonal are measured (found with a KD-tree, ``tree`` if given: from
    :func:`_square_tree` of the same cells); small problems measure all."""
    lo_all = np.asarray(origin_m) + cells * cell_size_m
    half_diag = 0.5 * math.sqrt(2.0) * cell_size_m

    def to_squares(p, lo):
        d = np.maximum(np.maximum(lo - p, p - (lo + cell_size_m)), 0.0)
        return np.hypot(d[..., 0], d[..., 1])

    if tree is None and len(xy) * len(cells) <= 250_000:     # (with a tree at hand, searching it is cheaper)
        return to_squares(xy[:, None, :], lo_all[None]).min(axis=1)
    if tree is None:
        tree = _square_tree(cells, origin_m, cell_size_m)
    r, _ = tree.query(xy)
    near = tree.query_ball_point(xy, r + 2.0 * half_diag + 1e-12)
    counts = np.fromiter((len(n) for n in near), dtype=int, count=len(near))
    point = np.repeat(np.arange(len(xy)), counts)
    square = np.concatenate([np.asarray(n, dtype=int) for n in near])
    out = np.full(len(xy), np.inf)
    np.minimum.at(out, point, to_squares(xy[point], lo_all[square]))
    return out


def cell_circles(cells: np.ndarray, origin_m, cell_size_m: float) -> np.ndarray:
    """Circles ``(4k, 3)`` covering the square ``cells`` ``(k, 2)`` for the MPC: one on each
    quarter, whose union covers the square (one circle round the whole square would close the
    free cells beside it)."""
    if not len(cells):
        return np.zeros((0, 3))
    quarter = np.array([[-0.25, -0.25], [-0.25, 0.25], [0.25, -0.25], [0.25, 0.25]]) * cell_size_m
    centres = (np.asarray(origin_m) + (cells + 0.5) * cell_size_m)[:, None, :] + quarter[None]
    return np.column_stack([centres.reshape(-1, 2), np.full(4 * len(cells), cell_size_m * math.sqrt(2) / 4)])


def from_ascii(text: str, cell_size_m: float = 1.0) -> OccupancyGrid:
    """Parse an ASCII map: ``#`` obstacle, ``.`` free, ``S`` start, ``G`` goal; first line = top row."""
    lines = [ln.rstrip("\r") for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise MapError("map: the ASCII map is empty")
    width = len(lines[0])
    if any(len(ln) != width for ln in lines):
        raise MapError("map: every line of an ASCII map must have the same length")
    ny = len(lines)
    occ = np.zeros((width, ny), dtype=bool)
    start = goal = None
    for row, line in enumerate(lines):
        j = ny - 1 - row
        for i, ch in enumerate(line):
            if ch == "#":
                occ[i, j] = True
            elif ch == "S":
                start = (i, j)
            elif ch == "G":
                goal = (i, j)
            elif ch != ".":
                raise MapError(f"map: line {row + 1}, column {i + 1}: unknown character {ch!r} (allowed: # . S G)")
    return OccupancyGrid(occ, cell_size_m, start_cell=start, goal_cell=goal)


def from_array(array, cell_size_m: float = 1.0, origin_m=(0.0, 0.0)) -> OccupancyGrid:
    """A grid from an array indexed ``[i, j]`` (x, y); nonzero means occupied."""
    arr = np.asarray(array)
    if arr.ndim != 2:
        raise MapError(f"map: an array map must be 2-D, got shape {arr.shape}")
    if arr.size > MAX_MAP_CELLS:
        raise MapError(f"map: a {arr.shape} array has more than {MAX_MAP_CELLS} cells")
    if arr.dtype.kind not in "biuf":
        raise MapError(f"map: an array map must hold numbers or booleans, got dtype {arr.dtype}")
    return OccupancyGrid(arr != 0, cell_size_m, np.asarray(origin_m, dtype=float))


def from_png(path, cell_size_m: float = 1.0, threshold: int = 128) -> OccupancyGrid:
    """A grid from an image: dark pixels (below ``threshold``) are obstacles; top row = top."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            if image.width * image.height > MAX_MAP_CELLS:
                raise MapError(f"map: a {image.width} x {image.height} image has more than {MAX_MAP_CELLS} cells")
            img = np.asarray(image.convert("L"))
    except MapError:
        raise
    except Exception as exc:   # PIL raises many types for a broken file (decompression bombs included)
        raise MapError(f"map: {str(path)!r} is not a readable image ({type(exc).__name__})") from None
    return OccupancyGrid((img < threshold)[::-1].T.copy(), cell_size_m)


@dataclass(frozen=True)
class BarnWorld:
    """One BARN world: the grid (with exact circles), the start pose, the goal and the
    benchmark's reference path."""

    grid: OccupancyGrid
    start_pose: np.ndarray
    goal_xy: np.ndarray
    path_xy: np.ndarray
    goal_tolerance_m: float
    time_limit_s: float
    index: int
    #: what moves in it (a :class:`~ddmpc.planning.movers.Movers`; DynaBARN's), None when nothing does
    movers: object = None
    #: the robot preset the world is made for, None for the benchmark's default (the Jackal)
    robot: str | None = None


#: the most cells a map may have (a 4000 x 4000 grid; BARN worlds at 5 cm have about 14 000)
MAX_MAP_CELLS = 16_000_000
#: a BARN or DynaBARN file's size (the development files: 0.6 MB for 150 worlds, 0.13 MB for 30)
MAX_WORLD_FILE_BYTES = 64_000_000
#: the cells the cylinders of a BARN world may raster, box by box (a BARN world: about 3000;
#: 2000 cylinders of 100 m would be 3e10, minutes)
MAX_RASTER_CELLS = 100_000_000
#: BARN-format coordinates must lie within this of the origin (m)
MAX_BARN_COORD_M = 1000.0


def _points(value, where: str, min_count: int = 0, max_count: int = 100_000, size: int = 2) -> np.ndarray:
    """A list of ``size``-vectors of finite numbers within the coordinate bound, or a MapError naming ``where``."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise MapError(f"{where}: must be a list of [x, y] pairs, got {type(value).__name__}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise MapError(f"{where}: must be a list of [x, y] pairs of numbers") from None
    if arr.size > max_count * size:
        raise MapError(f"{where}: at most {max_count} points, got {arr.size // size}")
    if arr.size % size or (arr.ndim > 1 and arr.shape[-1] != size) or arr.ndim > 2:
        raise MapError(f"{where}: must be a list of [x, y] pairs, got shape {arr.shape}")
    arr = arr.reshape(-1, size)
    if len(arr) < min_count:
        raise MapError(f"{where}: needs at least {min_count} points, got {len(arr)}")
    if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > MAX_BARN_COORD_M):
        raise MapError(f"{where}: coordinates must be finite and within +-{MAX_BARN_COORD_M:g} m")
    return arr


def _barn_number(data: dict, key: str, default=None, lo: float = 0.0, hi: float = 1e6) -> float:
    value = data.get(key, default)
    if value is None:
        raise MapError(f"map.{key}: required in a BARN-format file")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not lo < value <= hi:
        raise MapError(f"map.{key}: must be a number in ({lo:g}, {hi:g}], got {value!r}")
    return float(value)


def load_world_file(path, kind: str = "BARN-format") -> object:
    """The parsed JSON of a BARN or DynaBARN file, read and bounded as every input is
    (:func:`~ddmpc.inputs.load_json`); MapError naming ``map`` otherwise."""
    return load_json(path, "map", MAX_WORLD_FILE_BYTES, MapError, f"{kind} JSON")


def _barn_data(path) -> dict:
    data = load_world_file(path)
    if not isinstance(data, dict):
        raise MapError(f"map: a BARN-format file holds a JSON object, got {type(data).__name__}")
    return data


#: the largest world index a BARN-format file may hold
MAX_BARN_WORLD = 9999


def _barn_worlds(data: dict) -> dict:
    worlds = data.get("worlds")
    if not isinstance(worlds, dict) or not worlds:
        raise MapError("map.worlds: must be a non-empty mapping of world index to world")
    return worlds


def barn_world_indices(path) -> list[int]:
    """The world indices a BARN-format file holds, in order: each a plain decimal integer in
    [0, MAX_BARN_WORLD] ("7", not "07", " 7" or "1_0", which ``int`` would also read)."""
    return _barn_indices(_barn_data(path))


def check_barn_worlds(path, worlds=None) -> list[int]:
    """Read every world of ``worlds`` (default all) of a BARN-format file as :func:`load_barn`
    does, the file parsed once (a file of 10 000 worlds is tens of MB); returns its indices.
    Raises MapError naming the first bad field."""
    data = _barn_data(path)
    held = _barn_indices(data)
    for w in held if worlds is None else worlds:
        _barn_world(data, w)
    return held


def _barn_indices(data: dict) -> list[int]:
    worlds = _barn_worlds(data)
    bad = [k for k in worlds if not re.fullmatch(r"0|[1-9][0-9]{0,3}", k)]
    if bad:
        raise MapError(f"map.worlds: the world indices must be integers in [0, {MAX_BARN_WORLD}] written plainly, "
                       f"got {bad[0][:20]!r}")
    return sorted(int(k) for k in worlds)


def load_barn(path, world: int, resolution_m: float = 0.05) -> BarnWorld:
    """World ``world`` of a BARN-format JSON file, rasterised at ``resolution_m``.

    Every field is checked and named in the error: ``cylinder_radius``, ``start_pose``
    ``[x, y, theta]``, ``goal`` ``[x, y]``, ``worlds`` (a mapping of index to a world with
    ``obstacles`` and ``path``, lists of ``[x, y]``), optional ``goal_tolerance`` and ``time_limit_s``.
    """
    return _barn_world(_barn_data(path), world, resolution_m)


def _barn_world(data: dict, world: int, resolution_m: float = 0.05) -> BarnWorld:
    radius = _barn_number(data, "cylinder_radius", hi=100.0)
    worlds = _barn_worlds(data)
    if str(world) not in worlds:
        try:
            span = f"{min(map(int, worlds))}..{max(map(int, worlds))}"
        except ValueError:
            span = ", ".join(sorted(map(str, worlds))[:5])
        raise MapError(f"map.world: must be one of the file's worlds ({span}), got {world}")
    w = worlds[str(world)]
    where = f"map.worlds.{world}"
    if not isinstance(w, dict):
        raise MapError(f"{where}: must be a mapping with 'obstacles' and 'path', got {type(w).__name__}")
    for key in ("obstacles", "path"):
        if key not in w:
            raise MapError(f"{where}.{key}: required")
    obstacles = _points(w["obstacles"], f"{where}.obstacles")
    # a cylinder listed twice is one cylinder: every later stage (the raster, the clearance, the MPC's
    # obstacle rows) would otherwise pay for each copy (100 000 copies of one cylinder took 10 s);
    # the first of each in the file's order, so a file without repeats is read as before
    _, first = np.unique(obstacles, axis=0, return_index=True)
    obstacles = obstacles[np.sort(first)]
    start = _points(data.get("start_pose"), "map.start_pose", 1, 1, size=3)[0]
    goal = _points(data.get("goal"), "map.goal", 1, 1)[0]
    route = _points(w["path"], f"{where}.path")
    pts = np.vstack([obstacles, start[None, :2], goal[None, :]])
    lo = np.floor(pts.min(axis=0) - 1.0)
    hi = np.ceil(pts.max(axis=0) + 1.0)
    n = np.ceil((hi - lo) / resolution_m).astype(int)
    if int(n[0]) * int(n[1]) > MAX_MAP_CELLS:
        raise MapError(f"map: the world spans {hi[0] - lo[0]:g} x {hi[1] - lo[1]:g} m, more than "
                       f"{MAX_MAP_CELLS} cells of {resolution_m} m")
    if np.hypot(*(goal - start[:2])) < resolution_m:
        raise MapError("map.goal: must differ from the start position")
    reach = radius + 0.5 * resolution_m
    # the raster's work, bounded before it is done: each cylinder's box of cells (within the map)
    box_cells = min(int(n[0]) * int(n[1]), int(np.ceil(2 * reach / resolution_m) + 1) ** 2)
    if box_cells * len(obstacles) > MAX_RASTER_CELLS:
        raise MapError(f"map.obstacles: {len(obstacles)} cylinders of radius {radius:g} m would raster "
                       f"{box_cells * len(obstacles):.3g} cells of {resolution_m} m; at most {MAX_RASTER_CELLS:g}")
    centers = lo + (np.stack(np.meshgrid(np.arange(n[0]), np.arange(n[1]), indexing="ij"), axis=-1) + 0.5) * resolution_m
    occ = np.zeros(tuple(n), dtype=bool)
    for cx, cy in obstacles:     # only the cells of each cylinder's bounding box can change
        i0, j0 = np.floor((np.array([cx, cy]) - reach - lo) / resolution_m).astype(int).clip(0, n - 1)
        i1, j1 = np.ceil((np.array([cx, cy]) + reach - lo) / resolution_m).astype(int).clip(0, n - 1) + 1
        box = centers[i0:i1, j0:j1]
        occ[i0:i1, j0:j1] |= np.hypot(box[..., 0] - cx, box[..., 1] - cy) <= reach
    circles = np.column_stack([obstacles, np.full(len(obstacles), radius)])
    grid = OccupancyGrid(occ, resolution_m, lo, circles=circles)
    grid.start_cell = grid.cell_of(start[:2])
    grid.goal_cell = grid.cell_of(goal)
    path_xy = np.vstack([start[None, :2], route, goal[None, :]])
    return BarnWorld(grid, start, goal, path_xy, _barn_number(data, "goal_tolerance", 1.0, hi=100.0),
                     _barn_number(data, "time_limit_s", 100.0, hi=1e4), int(world))


def random_grid(n: int, k: int, seed: int, start=(0, 0), goal=None, connectivity: int = 4,
                cell_size_m: float = 1.0, max_tries: int = 1000) -> OccupancyGrid:
    """A seeded ``n x n`` grid with ``k`` random obstacle cells; start and goal are free and
    connected (redrawn until they are)."""
    from ddmpc.planning.search import PlanningError, astar

    goal = (n - 1, n - 1) if goal is None else tuple(goal)
    if not 0 <= k <= n * n - 2:
        raise MapError(f"obstacles: must be in [0, {n * n - 2}], got {k}")
    rng = np.random.default_rng(seed)
    cells = [(i, j) for i in range(n) for j in range(n) if (i, j) not in (tuple(start), goal)]
    for _ in range(max_tries):
        occ = np.zeros((n, n), dtype=bool)
        for idx in rng.choice(len(cells), size=k, replace=False):
            occ[cells[idx]] = True
        grid = OccupancyGrid(occ, cell_size_m, start_cell=tuple(start), goal_cell=goal)
        try:
            astar(grid.occupied, tuple(start), goal, connectivity=connectivity)
            return grid
        except PlanningError:
            continue
    raise MapError(f"map: no connected {n}x{n} grid with {k} obstacles found in {max_tries} draws")
