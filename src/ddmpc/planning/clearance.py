"""The clearance grid of a map that changes a little between re-plans (the robot's live map),
kept up to date from the cells that changed instead of recomputed over the whole map.

A re-plan on the live map needs the cells within the planner's inflation of an obstacle and,
near the robot, how clear each cell is: distances up to a fraction of a metre. So distances
are kept *capped*, as squared numbers of cells: ``d2[i, j] = min(D**2, k**2)``, where ``D`` is
the distance (cells) from the centre of cell ``(i, j)`` to the centre of the nearest obstacle
cell (the ring of cells just outside the map counting as obstacles, as in
:meth:`~ddmpc.planning.OccupancyGrid.clearance_grid`) and ``k`` the cap in cells. A capped
distance depends only on the obstacles within ``k`` cells, so a changed cell changes ``d2``
only within ``k`` cells of it:

* a cell that became an obstacle lowers ``d2`` to its own distance where that is less (a
  stamp of the disc of radius ``k`` round it);
* a cell that stopped being one (the log-odds map changed its mind, rare) may have been the
  nearest obstacle of the cells round it: those whose ``d2`` equals their squared distance
  to it are recomputed from the obstacles within ``k`` cells of them.

Below the cap the values are exact integers, so the clearance in metres,
``max(sqrt(d2) * cell - cell / 2, 0)``, is the number the full Euclidean distance transform
gives, bit for bit; at the cap it is ``(k - 1/2) * cell``, the cap in metres, which every
cell at least that clear gets (:attr:`ClearanceCache.cap_m`).

:func:`live_clearance` hands a grid its clearance from a small cache of these, one per map
geometry (a re-plan gets a fresh :class:`~ddmpc.planning.OccupancyGrid` of the live map each
time, so the state lives here): the changed cells are found by comparing the grid's
occupancy with the one the cache last saw, so the answer is the full computation's whatever
happened in between (another map of the same geometry included).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict

import numba as nb
import numpy as np

__all__ = ["ClearanceCache", "live_clearance", "capped_clearance", "warm_up"]


@nb.njit(cache=True)
def _border_d2(nx, ny, k2):
    """Squared distance (cells) of each cell's centre to the nearest cell just outside the
    ``nx`` x ``ny`` map (the nearest of that ring is straight across), capped at ``k2``."""
    out = np.empty((nx, ny), dtype=np.int32)      # (k**2 fits: 4 bytes a cell, kept per map)
    for i in range(nx):
        for j in range(ny):
            b = min(i + 1, nx - i, j + 1, ny - j)
            out[i, j] = min(b * b, k2)
    return out


@nb.njit(cache=True)
def _stamp(d2, cells, k):
    """Lower ``d2`` round each obstacle cell of ``cells`` ``(m, 2)`` to the squared distance
    from it (0 on it), within ``k`` cells (beyond, the capped value cannot drop)."""
    nx, ny = d2.shape
    for n in range(cells.shape[0]):
        ci, cj = cells[n, 0], cells[n, 1]
        for i in range(max(ci - k, 0), min(ci + k + 1, nx)):
            di2 = (i - ci) * (i - ci)
            for j in range(max(cj - k, 0), min(cj + k + 1, ny)):
                dd = di2 + (j - cj) * (j - cj)
                if dd < d2[i, j]:
                    d2[i, j] = dd


@nb.njit(cache=True)
def _dependents(d2, occupied, cells, k):
    """The free cells ``(m, 2)`` whose nearest obstacle (as ``d2`` holds it, before the change)
    may have been one of the freed ``cells`` ``(f, 2)``: those at exactly their ``d2`` from
    one, each once. Only the boxes round the freed cells are visited (twice: mark, collect)."""
    nx, ny = d2.shape
    mark = np.zeros((nx, ny), dtype=np.uint8)
    count = 0
    for n in range(cells.shape[0]):
        ci, cj = cells[n, 0], cells[n, 1]
        for i in range(max(ci - k, 0), min(ci + k + 1, nx)):
            for j in range(max(cj - k, 0), min(cj + k + 1, ny)):
                if mark[i, j] == 0 and not occupied[i, j] and d2[i, j] == (i - ci) * (i - ci) + (j - cj) * (j - cj):
                    mark[i, j] = 1
                    count += 1
    out = np.empty((count, 2), dtype=np.int64)
    m = 0
    for n in range(cells.shape[0]):
        ci, cj = cells[n, 0], cells[n, 1]
        for i in range(max(ci - k, 0), min(ci + k + 1, nx)):
            for j in range(max(cj - k, 0), min(cj + k + 1, ny)):
                if mark[i, j] == 1:
                    mark[i, j] = 2
                    out[m, 0], out[m, 1] = i, j
                    m += 1
    return out


@nb.njit(cache=True)
def _recompute(d2, occupied, cells, k, k2):
    """Set ``d2`` at each of ``cells`` ``(m, 2)`` from scratch: the capped squared distance
    to the nearest obstacle of ``occupied`` within ``k`` cells, or to the map's border. Rows
    and columns are visited nearest first (0, -1, +1, -2, ...), so the search stops as soon as
    the next cannot beat the best found."""
    nx, ny = d2.shape
    for n in range(cells.shape[0]):
        ci, cj = cells[n, 0], cells[n, 1]
        b = min(ci + 1, nx - ci, cj + 1, ny - cj)
        best = min(b * b, k2)
        for t in range(2 * k + 1):
            di = (t + 1) // 2 if t % 2 else -(t // 2)
            di2 = di * di
            if di2 >= best:
                break
            i = ci + di
            if i < 0 or i >= nx:
                continue
            for u in range(2 * k + 1):
                dj = (u + 1) // 2 if u % 2 else -(u // 2)
                dd = di2 + dj * dj
                if dd >= best:
                    break
                j = cj + dj
                if 0 <= j < ny and occupied[i, j]:
                    best = dd
        d2[ci, cj] = best


@nb.njit(cache=True)
def _edge_cells(occupied):
    """Indices ``(m, 2)`` of the obstacle cells with a free 4-neighbour in the map. The nearest
    obstacle of a free cell is always one of them (a step from an obstacle towards the cell
    brings it closer), so stamping these alone gives every free cell its distance."""
    nx, ny = occupied.shape
    edge = np.zeros((nx, ny), dtype=np.bool_)
    count = 0
    for i in range(nx):
        for j in range(ny):
            if occupied[i, j] and ((i > 0 and not occupied[i - 1, j]) or (i < nx - 1 and not occupied[i + 1, j])
                                   or (j > 0 and not occupied[i, j - 1]) or (j < ny - 1 and not occupied[i, j + 1])):
                edge[i, j] = True
                count += 1
    out = np.empty((count, 2), dtype=np.int64)
    m = 0
    for i in range(nx):
        for j in range(ny):
            if edge[i, j]:
                out[m, 0], out[m, 1] = i, j
                m += 1
    return out


def capped_d2(occupied: np.ndarray, k: int) -> np.ndarray:
    """``min(D**2, k**2)`` for every cell of ``occupied`` (the module's docstring), computed
    from scratch: the border's distances, 0 on the obstacles, then a stamp round every edge
    obstacle cell."""
    d2 = _border_d2(occupied.shape[0], occupied.shape[1], k * k)
    d2[occupied] = 0
    _stamp(d2, _edge_cells(occupied), k)
    return d2


@nb.njit(cache=True)
def _changes(occupied, before):
    """The cells ``(m, 2)`` that became obstacles and those that stopped being ones, in one pass."""
    nx, ny = occupied.shape
    n_added = n_freed = 0
    for i in range(nx):
        for j in range(ny):
            if occupied[i, j] != before[i, j]:
                if occupied[i, j]:
                    n_added += 1
                else:
                    n_freed += 1
    added = np.empty((n_added, 2), dtype=np.int64)
    freed = np.empty((n_freed, 2), dtype=np.int64)
    a = f = 0
    for i in range(nx):
        for j in range(ny):
            if occupied[i, j] != before[i, j]:
                if occupied[i, j]:
                    added[a, 0], added[a, 1] = i, j
                    a += 1
                else:
                    freed[f, 0], freed[f, 1] = i, j
                    f += 1
    return added, freed


@nb.njit(cache=True)
def _lookup(table, d2):
    """``table[d2]``, as a new float array."""
    nx, ny = d2.shape
    out = np.empty((nx, ny))
    for i in range(nx):
        for j in range(ny):
            out[i, j] = table[d2[i, j]]
    return out


def _metres(d2: np.ndarray, cell_size_m: float, k: int) -> np.ndarray:
    """Clearance (m) from squared cell distances capped at ``k**2``, as
    :meth:`OccupancyGrid.clearance_grid` computes it from the distance transform (the same
    operations, so the same bits), looked up in a table of the ``k**2 + 1`` values."""
    table = np.maximum(np.sqrt(np.arange(k * k + 1).astype(float)) * cell_size_m - 0.5 * cell_size_m, 0.0)
    return _lookup(table, d2)


def capped_clearance(occupied: np.ndarray, cell_size_m: float, k: int) -> np.ndarray:
    """The clearance grid (m) of ``occupied``, exact below ``(k - 1/2)`` cells and that cap
    where a cell is at least that clear, computed from scratch (no cache)."""
    return _metres(capped_d2(np.asarray(occupied, dtype=bool), k), cell_size_m, k)


def cap_cells(cap_m: float, cell_size_m: float) -> int:
    """The smallest cap ``k`` (cells) whose clearance cap ``(k - 1/2) * cell`` is at least ``cap_m``."""
    return max(1, int(math.ceil(cap_m / cell_size_m + 0.5)))


class ClearanceCache:
    """The capped clearance grid of a map of one geometry (``shape`` cells of ``cell_size_m``,
    cap ``k`` cells), updated from the changes to its occupancy (:meth:`update`)."""

    def __init__(self, shape, cell_size_m: float, k: int) -> None:
        self.shape = tuple(int(n) for n in shape)
        self.cell_size_m = float(cell_size_m)
        self.k = int(k)
        #: the cap (m): values below are exact, cells at least this clear read this
        self.cap_m = float(_metres(np.array([[self.k * self.k]], dtype=np.int32), self.cell_size_m, self.k)[0, 0])
        self._occupied: np.ndarray | None = None
        self._n_occupied = 0
        self._d2: np.ndarray | None = None
        #: cells changed and cells recomputed at the last update, and whether it started afresh (for tests)
        self.last_changed = 0
        self.last_recomputed = 0
        self.last_full = False

    def update(self, occupied: np.ndarray) -> np.ndarray:
        """The clearance grid (m, a new array) of ``occupied`` (bool, this cache's shape)."""
        occupied = np.asarray(occupied, dtype=bool)
        if occupied.shape != self.shape:
            raise ValueError(f"occupied: the cache is for {self.shape} cells, got {occupied.shape}")
        if self._d2 is None:
            self._reset(occupied)
        else:
            added, freed = _changes(occupied, self._occupied)
            self.last_changed = len(added) + len(freed)
            # (many obstacles gone, another map: starting afresh costs less. Each freed cell has
            # some twenty dependents to recompute, about what stamping an obstacle costs)
            if 20 * len(freed) > self._n_occupied + 1000 or self.last_changed > self._n_occupied + 1000:
                self._reset(occupied)
            else:
                self._apply(occupied, added, freed)
        return _metres(self._d2, self.cell_size_m, self.k)

    def _reset(self, occupied: np.ndarray) -> None:
        self._d2 = capped_d2(occupied, self.k)
        self._occupied = occupied.copy()
        self._n_occupied = int(np.count_nonzero(occupied))
        self.last_full, self.last_recomputed = True, 0

    def _apply(self, occupied: np.ndarray, added: np.ndarray, freed: np.ndarray) -> None:
        """The changes: first mark what the freed cells were nearest to (on the old distances),
        then stamp the new obstacles, then recompute the marked cells on the new occupancy."""
        k = self.k
        redo = _dependents(self._d2, occupied, freed, k) if len(freed) else np.zeros((0, 2), dtype=np.int64)
        _stamp(self._d2, added, k)         # (0 on each new obstacle)
        _recompute(self._d2, occupied, redo, k, k * k)
        self._occupied = occupied.copy()
        self._n_occupied += len(added) - len(freed)
        self.last_full, self.last_recomputed = False, len(redo)


def warm_up() -> None:
    """Load (or compile) the re-plan's compiled kernels now, on a tiny map: the first call of
    each in a process costs tens of milliseconds, which the first re-plan is not to pay."""
    from ddmpc.planning.corner_fit import arc_try_points
    from ddmpc.planning.grid import OccupancyGrid

    occ = np.zeros((6, 6), dtype=bool)
    occ[2, 2] = True
    cache = ClearanceCache(occ.shape, 0.1, 2)
    cache.update(occ)
    occ[2, 2], occ[3, 3] = False, True
    cache.update(occ)
    grid = OccupancyGrid(occ, 0.1)
    grid.clears(np.array([[0.05, 0.05], [0.35, 0.35]]), 0.2)
    grid.clearance_at(np.array([[0.05, 0.05]]))
    arc_try_points(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.5, 0.02)


#: the caches :func:`live_clearance` keeps, the latest used last (a few maps in one process)
_CACHES: OrderedDict = OrderedDict()
_KEEP = 2
_LOCK = threading.Lock()


def live_clearance(grid, cap_m: float) -> None:
    """Give ``grid`` (an :class:`~ddmpc.planning.OccupancyGrid` without exact circles) its
    clearance grid, exact up to at least ``cap_m`` (:meth:`OccupancyGrid.use_clearance`), from
    the cache of its geometry, updated from the cells that changed since that cache's last
    call. Thread-safe; at most a few geometries are kept (the live map grows now and then:
    its new geometry starts afresh)."""
    if grid.circles is not None and len(grid.circles):
        raise ValueError("grid: a grid with exact circles has no cached clearance; use clearance_grid()")
    k = cap_cells(cap_m, grid.cell_size_m)
    key = (grid.shape, float(grid.cell_size_m), tuple(np.round(grid.origin_m / grid.cell_size_m, 6)), k)
    with _LOCK:
        cache = _CACHES.pop(key, None) or ClearanceCache(grid.shape, grid.cell_size_m, k)
        _CACHES[key] = cache
        while len(_CACHES) > _KEEP:
            _CACHES.popitem(last=False)
        clearance = cache.update(grid.occupied)
    grid.use_clearance(clearance, cache.cap_m)
