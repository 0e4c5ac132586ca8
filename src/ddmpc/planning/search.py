"""Grid search: A* (8- or 4-connected) and line-of-sight shortcutting."""

from __future__ import annotations

import heapq
import math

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
    moves = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0)]
    if connectivity == 8:
        moves += [(1, 1, _SQRT2), (1, -1, _SQRT2), (-1, 1, _SQRT2), (-1, -1, _SQRT2)]

    def h(c):
        dx, dy = abs(c[0] - goal[0]), abs(c[1] - goal[1])
        if connectivity == 4:
            return dx + dy
        return max(dx, dy) + (_SQRT2 - 1.0) * min(dx, dy)

    g = {start: 0.0}
    parent: dict = {start: None}
    counter = 0
    heap = [(h(start), 0.0, counter, start)]
    closed = set()
    while heap:
        _, _, _, cell = heapq.heappop(heap)
        if cell in closed:
            continue
        if cell == goal:
            path = [cell]
            while parent[path[-1]] is not None:
                path.append(parent[path[-1]])
            return path[::-1]
        closed.add(cell)
        for dx, dy, cost in moves:
            nb = (cell[0] + dx, cell[1] + dy)
            if not (0 <= nb[0] < nx and 0 <= nb[1] < ny) or blocked[nb] or nb in closed:
                continue
            if dx and dy and (blocked[cell[0] + dx, cell[1]] or blocked[cell[0], cell[1] + dy]):
                continue  # no squeezing diagonally past a blocked corner
            ng = g[cell] + cost
            if ng < g.get(nb, math.inf) - 1e-12:
                g[nb] = ng
                parent[nb] = cell
                counter += 1
                heapq.heappush(heap, (ng + h(nb), h(nb), counter, nb))
    raise PlanningError(f"goal: cell {goal} cannot be reached from {start}")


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
