"""Grid search: A* (8- or 4-connected) and line-of-sight shortcutting."""

from __future__ import annotations

import heapq
import math

import numba as nb
import numpy as np

__all__ = ["PlanningError", "astar", "shortcut", "line_of_sight"]

_SQRT2 = math.sqrt(2.0)


class PlanningError(ValueError):
    """No path exists (or the start/goal is blocked)."""


def astar(blocked: np.ndarray, start, goal, connectivity: int = 8) -> list[tuple[int, int]]:
    """Shortest cell path from ``start`` to ``goal`` on ``blocked`` ``(nx, ny)`` bool.

    8-connected moves cost 1 or sqrt(2) and may not cut a blocked corner; 4-connected
    moves cost 1. The heuristic (octile or Manhattan) is consistent, so the path is optimal.
    Ties are broken towards the goal, then by insertion order, so results are deterministic.
    """
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity: must be 4 or 8, got {connectivity!r}")
    nx, ny = blocked.shape
    start, goal = tuple(int(v) for v in start), tuple(int(v) for v in goal)
    for name, c in (("start", start), ("goal", goal)):
        if not (0 <= c[0] < nx and 0 <= c[1] < ny):
            raise PlanningError(f"{name}: cell {c} is outside the {nx}x{ny} map")
        if blocked[c]:
            raise PlanningError(f"{name}: cell {c} is inside an (inflated) obstacle")
    flat = _astar(np.ascontiguousarray(blocked, dtype=np.bool_), start[0], start[1], goal[0], goal[1],
                  connectivity == 8)
    if len(flat) == 0:
        raise PlanningError(f"goal: cell {goal} cannot be reached from {start}")
    return [(int(c) // ny, int(c) % ny) for c in flat]


@nb.njit(cache=True)
def _astar(blocked, si, sj, gi, gj, eight):
    """The search of :func:`astar`, compiled: cells are flat indices ``i * ny + j``; returns
    the path's cells start first, or an empty array. The heap holds ``(f, h, counter, cell)``,
    so ties break towards the goal, then by insertion order (deterministic)."""
    nx, ny = blocked.shape
    g = np.full(nx * ny, np.inf)
    parent = np.full(nx * ny, -1, dtype=np.int64)
    closed = np.zeros(nx * ny, dtype=np.bool_)
    di = np.array([1, -1, 0, 0, 1, 1, -1, -1])
    dj = np.array([0, 0, 1, -1, 1, -1, 1, -1])
    n_moves = 8 if eight else 4

    def h(i, j):
        dx, dy = abs(i - gi), abs(j - gj)
        if not eight:
            return float(dx + dy)
        return max(dx, dy) + (_SQRT2 - 1.0) * min(dx, dy)

    start, goal = si * ny + sj, gi * ny + gj
    g[start] = 0.0
    counter = 0
    heap = [(h(si, sj), 0.0, counter, start)]
    while len(heap):
        _, _, _, cell = heapq.heappop(heap)
        if closed[cell]:
            continue
        if cell == goal:
            n = 1
            c = cell
            while parent[c] >= 0:
                c = parent[c]
                n += 1
            out = np.empty(n, dtype=np.int64)
            c = cell
            for k in range(n - 1, -1, -1):
                out[k] = c
                c = parent[c]
            return out
        closed[cell] = True
        ci, cj = cell // ny, cell % ny
        for m in range(n_moves):
            ni, nj = ci + di[m], cj + dj[m]
            if not (0 <= ni < nx and 0 <= nj < ny) or blocked[ni, nj] or closed[ni * ny + nj]:
                continue
            if m >= 4 and (blocked[ci + di[m], cj] or blocked[ci, cj + dj[m]]):
                continue  # no squeezing diagonally past a blocked corner
            ng = g[cell] + (1.0 if m < 4 else _SQRT2)
            nbr = ni * ny + nj
            if ng < g[nbr] - 1e-12:
                g[nbr] = ng
                parent[nbr] = cell
                counter += 1
                hn = h(ni, nj)
                heapq.heappush(heap, (ng + hn, hn, counter, nbr))
    return np.empty(0, dtype=np.int64)


def line_of_sight(blocked: np.ndarray, a, b) -> bool:
    """True if the straight segment between cell centres ``a`` and ``b`` crosses no blocked
    cell (supercover traversal: every cell the segment touches is checked)."""
    (x0, y0), (x1, y1) = a, b
    n = int(2 * max(abs(x1 - x0), abs(y1 - y0)) * 2) + 2
    for t in np.linspace(0.0, 1.0, n):
        x = x0 + (x1 - x0) * t
        y = y0 + (y1 - y0) * t
        for cx in {math.floor(x + 0.5 - 1e-9), math.floor(x + 0.5 + 1e-9)}:
            for cy in {math.floor(y + 0.5 - 1e-9), math.floor(y + 0.5 + 1e-9)}:
                if 0 <= cx < blocked.shape[0] and 0 <= cy < blocked.shape[1] and blocked[cx, cy]:
                    return False
    return True


def shortcut(blocked: np.ndarray, path: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Drop intermediate cells while the straight segment stays clear (greedy, farthest first)."""
    if len(path) <= 2:
        return list(path)
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not line_of_sight(blocked, path[i], path[j]):
            j -= 1
        out.append(path[j])
        i = j
    return out
