"""BARN-like worlds from a seed: more worlds of the benchmark's kind than the 150 in ``../shared``.

BARN's worlds (Perille et al. 2020) are a field of 0.15 m cells, 30 wide and 30 deep, grown by a
cellular automaton between two walls; a cylinder of radius 0.075 m stands in each occupied cell,
and only worlds whose field a Jackal can cross are kept. The worlds the project is judged on
beside its own (BARN 150-299) are not here; these are the same kind of world drawn afresh, so
that margins tuned on the development worlds can be checked on worlds nobody tuned them on.

The automaton and its parameters were fitted to the 150 development worlds' statistics (in the
field's inner 28 x 30 cells; development / generated, 5th, 50th and 95th percentiles):
occupied fraction 0.037, 0.085, 0.211 / 0.04, 0.08, 0.17; obstacle clusters 9, 13, 18 / 7, 11,
15; the cells beside the walls occupied 0.33, 0.62, 0.83 / 0.38, 0.65, 0.89; and the crossing's
bottleneck (the largest clearance a path across can keep, in cells between centres) 25th, 50th,
75th percentile 3, 4, 5 / 3.2, 4, 5. Every development world's bottleneck is at least 3 cells
(0.45 m from a cylinder's centre), so a generated world is kept only if its own is.

The file written is BARN's own format (``load_barn`` reads it; ``navigate --map``, ``bench nav
--map`` and the sweeps take it): the same start, goal, radius and layout as the development
file, the field's cylinders, the walls as cylinders, and a reference path (4-connected A* across the
field, as BARN's cell paths are, on the cells at least the bottleneck's 3 cells from every
cylinder) for the score.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ddmpc.planning.grid import MapError

__all__ = ["CELL_M", "MAX_SEED", "MAX_WORLDS", "barn_like_world", "barn_like_file", "crossing_bottleneck"]

#: BARN's cell and cylinder (m), and where its grid's first cell centre lies
CELL_M = 0.15
RADIUS_M = 0.075
ORIGIN_XY = (-4.425, 0.075)
#: the world's cells: 30 columns (two of them the walls), 64 rows (row 0 the back wall, the field
#: rows 34-63, the corridor from the start below it)
COLUMNS, ROWS, FIELD_FROM = 30, 64, 34
START_POSE = (-2.0, 3.0, 1.57)
GOAL_XY = (-2.0, 13.0)
#: the automaton: initial fill drawn from this range, this many smoothing passes, a free cell
#: becomes occupied with at least BIRTH occupied neighbours of eight, an occupied one stays so
#: with at least SURVIVE (the walls count as occupied)
FILL_RANGE = (0.30, 0.50)
PASSES, BIRTH, SURVIVE = 2, 6, 4
#: a world is kept if a path across keeps at least this many cells from every cylinder centre
MIN_BOTTLENECK_CELLS = 3.0
#: the most worlds one file holds, and the most draws for one world before giving up
MAX_WORLDS = 10_000
MAX_DRAWS = 1000
#: the largest seed (numpy's SeedSequence takes any; a bound keeps the file's name of it exact)
MAX_SEED = 2 ** 63 - 1


def _field(rng: np.random.Generator) -> np.ndarray:
    """One automaton's field ``(30 rows, 30 columns)`` bool, walls in columns 0 and 29."""
    g = rng.random((ROWS - FIELD_FROM, COLUMNS)) < rng.uniform(*FILL_RANGE)
    for _ in range(PASSES):
        g[:, 0] = g[:, -1] = True
        p = np.pad(g, 1)
        p[:, 0] = p[:, -1] = True               # beyond the walls is wall; above and below, open
        neighbours = sum(p[1 + a: p.shape[0] - 1 + a, 1 + b: p.shape[1] - 1 + b]
                         for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0))
        g = np.where(g, neighbours >= SURVIVE, neighbours >= BIRTH)
    g[:, 0] = g[:, -1] = True
    return g


def _world_cells(field: np.ndarray) -> np.ndarray:
    """The whole world's cells ``(64 rows, 30 columns)``: walls, back wall, field."""
    world = np.zeros((ROWS, COLUMNS), dtype=bool)
    world[:, 0] = world[:, -1] = True
    world[0, :] = True
    world[FIELD_FROM:] = field
    return world


def _clearance_cells(world: np.ndarray) -> np.ndarray:
    """Distance (cells, centre to centre) of every cell of the crossing (the row below the field,
    the field, one open row above) to the nearest cylinder."""
    from scipy import ndimage

    rows = np.vstack([world[FIELD_FROM - 1:], np.zeros((1, COLUMNS), dtype=bool)])
    return ndimage.distance_transform_edt(~rows)


def crossing_bottleneck(world: np.ndarray) -> float:
    """The largest clearance (cells between centres) a 4-connected path across the field keeps
    from every cylinder: from the row below the field to the open row above it. ``world`` is the
    ``(64, 30)`` cell grid."""
    from scipy import ndimage

    dist = _clearance_cells(world)
    best = 0.0
    for level in np.unique(dist[dist > 0]):     # the bottleneck is one of the distances
        lab, _ = ndimage.label(dist >= level)
        if not (set(lab[0][lab[0] > 0]) & set(lab[-1][lab[-1] > 0])):
            break
        best = float(level)
    return best


def _reference_path(world: np.ndarray) -> np.ndarray:
    """A* across the field on the cells at least MIN_BOTTLENECK_CELLS from every cylinder,
    from below the start to the exit nearest the goal's column ``(n, 2)`` m."""
    from scipy import ndimage

    from ddmpc.planning.search import astar

    lab, _ = ndimage.label(_clearance_cells(world) >= MIN_BOTTLENECK_CELLS)
    across = sorted(set(lab[0][lab[0] > 0]) & set(lab[-1][lab[-1] > 0]))
    clear = lab == across[0]              # the clear cells that reach across (a pocket does not)
    goal_col = int(round((GOAL_XY[0] - ORIGIN_XY[0]) / CELL_M))

    def nearest(row: np.ndarray) -> int:
        cols = np.flatnonzero(row)
        return int(cols[np.argmin(np.abs(cols - goal_col))])

    # astar's cells are (i, j) of a (nx, ny) array: columns across, rows along
    blocked = ~clear.T
    # 4-connected, as BARN's own reference paths are (steps of one cell along x or y): the score's
    # optimal time is then measured as the benchmark's is (8-connected paths were 7 % shorter)
    cells = astar(blocked, (nearest(clear[0]), 0), (nearest(clear[-1]), clear.shape[0] - 1), connectivity=4)
    ij = np.array(cells, dtype=float)
    return np.column_stack([ORIGIN_XY[0] + ij[:, 0] * CELL_M, ORIGIN_XY[1] + (ij[:, 1] + FIELD_FROM - 1) * CELL_M])


def barn_like_world(seed: int) -> dict:
    """One BARN-format world (``obstacles``, ``path``) drawn from ``seed`` (redrawn from the same
    stream until a Jackal can cross it). Raises MapError if MAX_DRAWS draws all fail."""
    rng = np.random.default_rng(seed)
    for _ in range(MAX_DRAWS):
        world = _world_cells(_field(rng))
        if crossing_bottleneck(world) >= MIN_BOTTLENECK_CELLS:
            rows, cols = np.nonzero(world)
            obstacles = np.column_stack([ORIGIN_XY[0] + cols * CELL_M, ORIGIN_XY[1] + rows * CELL_M])
            return {"obstacles": np.round(obstacles, 4).tolist(), "path": np.round(_reference_path(world), 4).tolist()}
    raise MapError(f"worlds: no crossable world in {MAX_DRAWS} draws from seed {seed}")


def barn_like_file(path, count: int, seed: int = 0) -> Path:
    """Write ``count`` BARN-like worlds (indices 0 .. count-1; world i drawn from seed ``(seed,
    i)``, so a world does not change with the count) to ``path`` in BARN's format."""
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_WORLDS:
        raise MapError(f"worlds.count: must be an integer in [1, {MAX_WORLDS}], got {count!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise MapError(f"worlds.seed: must be an integer in [0, {MAX_SEED}], got {seed!r}")
    data = {"source": f"ddmpc BARN-like worlds, seed {seed} (ddmpc.planning.barn_like)",
            "cylinder_radius": RADIUS_M, "start_pose": list(START_POSE), "goal": list(GOAL_XY),
            "goal_tolerance": 1.0, "time_limit_s": 100.0,
            "worlds": {str(i): barn_like_world(int(np.random.SeedSequence([seed, i]).generate_state(1)[0]))
                       for i in range(count)}}
    out = Path(path)
    out.write_text(json.dumps(data), encoding="utf-8")
    return out
