"""Things that move: cylinders on looping keyframed paths (DynaBARN's movers, people walking a
corridor), constant-velocity and random-walk movers; and the DynaBARN world file.

A :class:`Movers` is the simulator's truth about them, a function of time only; the robot is
never told it (it sees the movers with its laser, see :mod:`ddmpc.perception.tracking`).
Positions are linear between keyframes (DynaBARN's keyframes are 0.5-6 s apart; Gazebo's
spline through them is close). A looping mover starts again from its first keyframe at its
period (a jump where the last and first keyframes differ, as in the dataset); one that does
not loop goes on along its last segment (a constant-velocity mover is two keyframes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np

from ddmpc.planning.grid import MAX_BARN_COORD_M, MAX_MAP_CELLS, BarnWorld, MapError, OccupancyGrid, load_world_file

__all__ = ["Movers", "MAX_MOVERS", "MAX_KEYFRAMES", "load_dynabarn", "is_dynabarn_file", "parse_mover",
           "DYNABARN_LEVELS", "dynabarn_level"]

#: a world may hold at most this many movers (DynaBARN's hardest have 24), and each this many keyframes
MAX_MOVERS = 1000
MAX_KEYFRAMES = 10_000
#: movers x the most keyframes of one (the tables are dense: 2e6 is 48 MB)
MAX_KEYFRAME_CELLS = 2_000_000
#: DynaBARN's difficulty levels by world index (the challenge's 300-359)
DYNABARN_LEVELS = (("easy", 300, 319), ("medium", 320, 339), ("hard", 340, 359))
#: the challenge's rules: the optimal path is 20 m (start to goal), a 100 s limit, arrival within 1 m
DYNABARN_PATH_M = 20.0
#: how far (m) the grid of a world of walls reaches beyond its start, goal and walls. Such a
#: world is open ground beyond its walls (DynaBARN's arena is open on the side the robot enters
#: from, and Gazebo's ground plane has no edge), but the grid's border is a wall to the laser
#: and to the judge: 1 m behind the start it was one the real world does not have (a Jackal
#: backing out of the arena from a cylinder "collided" with it). Past the laser's 10 m, neither
#: meets it where a robot drives.
OPEN_GROUND_M = 11.0


def dynabarn_level(index: int) -> str:
    """'easy', 'medium' or 'hard' for a DynaBARN world index, 'other' outside 300-359."""
    for name, lo, hi in DYNABARN_LEVELS:
        if lo <= index <= hi:
            return name
    return "other"


@dataclass(frozen=True)
class Movers:
    """``n`` moving cylinders: ``radius_m`` ``(n,)``; keyframes ``times_s`` ``(n, K)`` and
    ``xy_m`` ``(n, K, 2)``, the first ``counts[i]`` of row ``i`` used (increasing times from 0);
    ``period_s`` ``(n,)``: the loop period (``inf``: no loop, the last segment goes on)."""

    radius_m: np.ndarray
    times_s: np.ndarray
    xy_m: np.ndarray
    counts: np.ndarray
    period_s: np.ndarray

    def __len__(self) -> int:
        return int(len(self.radius_m))

    # --- construction ----------------------------------------------------------------------
    @classmethod
    def none(cls) -> Movers:
        return cls(np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros(0, dtype=np.int64), np.zeros(0))

    @classmethod
    def from_keyframes(cls, movers: list[tuple[float, float, list]]) -> Movers:
        """From ``[(radius_m, period_s, [[t_s, x_m, y_m], ...]), ...]`` (``period_s`` ``inf``: no
        loop). Raises ValueError naming the mover and field."""
        if len(movers) > MAX_MOVERS:
            raise ValueError(f"movers: at most {MAX_MOVERS}, got {len(movers)}")
        for i, (_, _, kf) in enumerate(movers):     # sized before the tables are
            if not isinstance(kf, (list, tuple, np.ndarray)) or not 1 <= len(kf) <= MAX_KEYFRAMES:
                raise ValueError(f"movers[{i}].keyframes: must be 1 to {MAX_KEYFRAMES} triples [t_s, x_m, y_m]")
        k_max = max([2] + [len(kf) for _, _, kf in movers])
        if len(movers) * k_max > MAX_KEYFRAME_CELLS:
            raise ValueError(f"movers: {len(movers)} movers of up to {k_max} keyframes; at most "
                             f"{MAX_KEYFRAME_CELLS} in all (movers x the most keyframes of one)")
        n = len(movers)
        times = np.zeros((n, k_max))
        xy = np.zeros((n, k_max, 2))
        counts = np.zeros(n, dtype=np.int64)
        radius = np.zeros(n)
        period = np.zeros(n)
        for i, (r, p, kf) in enumerate(movers):
            where = f"movers[{i}]"
            try:
                kf = np.asarray(kf, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{where}.keyframes: must be triples of numbers [t_s, x_m, y_m]") from None
            if kf.ndim != 2 or kf.shape[1] != 3 or not 1 <= len(kf) <= MAX_KEYFRAMES:
                raise ValueError(f"{where}.keyframes: must be 1 to {MAX_KEYFRAMES} triples [t_s, x_m, y_m]")
            if not np.all(np.isfinite(kf)) or np.any(np.abs(kf[:, 1:]) > MAX_BARN_COORD_M):
                raise ValueError(f"{where}.keyframes: must be finite, positions within +-{MAX_BARN_COORD_M:g} m")
            if abs(kf[0, 0]) > 1e-9 or np.any(np.diff(kf[:, 0]) <= 0):
                raise ValueError(f"{where}.keyframes: times must start at 0 and increase")
            if not (math.isfinite(r) and 0 < r <= 10.0):
                raise ValueError(f"{where}.radius_m: must be in (0, 10] m, got {r!r}")
            if not (p == math.inf or (math.isfinite(p) and p >= kf[-1, 0] and p > 0)):
                raise ValueError(f"{where}.period_s: must be at least the last keyframe's time, got {p!r}")
            if len(kf) == 1:         # a mover that stands still
                kf = np.vstack([kf, [1.0, kf[0, 1], kf[0, 2]]])
            counts[i] = len(kf)
            times[i, : len(kf)] = kf[:, 0]
            xy[i, : len(kf)] = kf[:, 1:]
            radius[i] = r
            period[i] = p
        return cls(radius, times, xy, counts, period)

    @classmethod
    def constant_velocity(cls, rows) -> Movers:
        """From rows ``[x_m, y_m, vx_mps, vy_mps, radius_m]``: straight on for ever."""
        rows = np.asarray(rows, dtype=float).reshape(-1, 5)
        return cls.from_keyframes([(r[4], math.inf, [[0.0, r[0], r[1]], [1.0, r[0] + r[2], r[1] + r[3]]])
                                   for r in rows])

    @classmethod
    def random_walk(cls, n: int, area_m, speed_mps: float, radius_m: float, seed: int, duration_s: float = 200.0,
                    leg_s: float = 2.0) -> Movers:
        """``n`` movers walking at ``speed_mps`` in legs of ``leg_s`` toward points drawn (seeded)
        in ``area_m`` ``(x0, x1, y0, y1)``, for ``duration_s`` and then looping back to the start."""
        rng = np.random.default_rng(seed)
        x0, x1, y0, y1 = area_m
        out = []
        for _ in range(n):
            p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            kf, t = [[0.0, *p]], 0.0
            while t < duration_s:
                q = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
                step = q - p
                dist = float(np.hypot(*step))
                travel = min(dist, speed_mps * leg_s)
                if travel < 1e-6:
                    continue
                p = p + step / dist * travel
                t += travel / speed_mps
                kf.append([t, *p])
            back = float(np.hypot(*(np.array(kf[0][1:]) - p)))    # and home, so that the loop does not jump
            if back > 1e-6:
                t += back / speed_mps
                kf.append([t, *kf[0][1:]])
            out.append((radius_m, t, kf))
        return cls.from_keyframes(out)

    def merged(self, other: Movers) -> Movers:
        """Both sets of movers in one."""
        if not len(other):
            return self
        if not len(self):
            return other
        k = max(self.times_s.shape[1], other.times_s.shape[1])
        pad = lambda a, extra: np.pad(a, [(0, 0), (0, k - a.shape[1])] + extra)  # noqa: E731
        return Movers(np.concatenate([self.radius_m, other.radius_m]),
                      np.vstack([pad(self.times_s, []), pad(other.times_s, [])]),
                      np.vstack([pad(self.xy_m, [(0, 0)]), pad(other.xy_m, [(0, 0)])]),
                      np.concatenate([self.counts, other.counts]), np.concatenate([self.period_s, other.period_s]))

    # --- where they are --------------------------------------------------------------------
    def circles_at(self, t_s: float) -> np.ndarray:
        """``(n, 3)`` ``[x_m, y_m, radius_m]`` at time ``t_s``."""
        out = np.empty((len(self), 5))
        _state_at(float(t_s), self.times_s, self.xy_m, self.counts, self.period_s, out)
        out[:, 2] = self.radius_m
        return out[:, :3]

    def state_at(self, t_s: float) -> np.ndarray:
        """``(n, 5)`` ``[x_m, y_m, radius_m, vx_mps, vy_mps]`` at time ``t_s``."""
        out = np.empty((len(self), 5))
        _state_at(float(t_s), self.times_s, self.xy_m, self.counts, self.period_s, out)
        out[:, 2] = self.radius_m
        return out

    def mean_speed_mps(self) -> float:
        """The mean over movers of each one's path length over its period (0 without movers)."""
        speeds = []
        for i in range(len(self)):
            k = int(self.counts[i])
            length = float(np.sum(np.hypot(*np.diff(self.xy_m[i, :k], axis=0).T)))
            span = self.period_s[i] if math.isfinite(self.period_s[i]) else self.times_s[i, k - 1]
            speeds.append(length / span if span > 0 else 0.0)
        return float(np.mean(speeds)) if speeds else 0.0


@nb.njit(cache=True)
def _state_at(t, times, xy, counts, period, out):
    """Position and velocity of each mover at ``t`` into ``out[:, [0, 1, 3, 4]]``."""
    for i in range(times.shape[0]):
        k = counts[i]
        tau = t
        if math.isfinite(period[i]):
            tau = t - math.floor(t / period[i]) * period[i]
        if tau >= times[i, k - 1]:
            if math.isfinite(period[i]):
                # between the last keyframe and the period's end: hold the last keyframe
                out[i, 0], out[i, 1], out[i, 3], out[i, 4] = xy[i, k - 1, 0], xy[i, k - 1, 1], 0.0, 0.0
                continue
            j = k - 2          # no loop: along the last segment, on and on
        else:
            j = 0
            while times[i, j + 1] <= tau:
                j += 1
        dt = times[i, j + 1] - times[i, j]
        vx = (xy[i, j + 1, 0] - xy[i, j, 0]) / dt
        vy = (xy[i, j + 1, 1] - xy[i, j, 1]) / dt
        out[i, 0] = xy[i, j, 0] + vx * (tau - times[i, j])
        out[i, 1] = xy[i, j, 1] + vy * (tau - times[i, j])
        out[i, 3] = vx
        out[i, 4] = vy


def parse_mover(text: str, option: str = "mover") -> np.ndarray:
    """``'X,Y,VX,VY,R'`` (m, m/s, m) as a row ``(5,)``; ValueError naming ``option``."""
    try:
        row = np.array([float(v) for v in str(text).split(",")])
    except ValueError:
        raise ValueError(f"{option}: must be X,Y,VX,VY,R (numbers), got {text!r}") from None
    if row.shape != (5,) or not np.all(np.isfinite(row)):
        raise ValueError(f"{option}: must be five finite numbers X,Y,VX,VY,R, got {text!r}")
    if np.any(np.abs(row[:2]) > MAX_BARN_COORD_M) or np.any(np.abs(row[2:4]) > 20.0) or not 0 < row[4] <= 10.0:
        raise ValueError(f"{option}: position within +-{MAX_BARN_COORD_M:g} m, speed within 20 m/s, radius in (0, 10] m; "
                         f"got {text!r}")
    return row


def is_dynabarn_file(path) -> bool:
    """Does ``path`` look like a DynaBARN world file (a JSON object whose ``worlds`` is a list)?"""
    try:
        p = Path(path)
        if not p.is_file():
            return False
        with open(p, "rb") as f:
            head = f.read(100_000).decode("utf-8", errors="replace")
    except OSError:
        return False
    return '"movers"' in head and '"walls"' in head


def load_dynabarn(path, world: int | None, resolution_m: float = 0.05) -> BarnWorld:
    """World ``world`` (None: the first) of a DynaBARN file (``../shared/datasets/dynabarn``'s format: walls as
    boxes, movers as looping keyframes), its walls rasterised at ``resolution_m``; a
    :class:`~ddmpc.planning.BarnWorld` with ``movers``, the straight 20 m reference path, the
    challenge's 1 m arrival and 100 s limit (a world's own ``goal_tolerance`` and
    ``time_limit_s`` when it has them) and its ``robot`` preset, if named. Errors name the field."""
    data = load_world_file(path, "DynaBARN")
    worlds = data.get("worlds") if isinstance(data, dict) else None
    if not isinstance(worlds, list) or not worlds:
        raise MapError("map.worlds: must be a non-empty list of worlds")
    for i, w in enumerate(worlds):
        index = w.get("index") if isinstance(w, dict) else None
        if not isinstance(w, dict) or isinstance(index, bool) or not isinstance(index, int) or not 0 <= index <= 10**9:
            raise MapError(f"map.worlds[{i}].index: each world must be a mapping with an integer index in [0, 1e9]")
    by_index = {w["index"]: w for w in worlds}
    if world is None:           # the file's first world
        world = worlds[0].get("index") if isinstance(worlds[0], dict) else None
    if world not in by_index:
        known = sorted(i for i in by_index if isinstance(i, int))
        raise MapError(f"map.world: must be one of the file's worlds ({', '.join(map(str, known[:40]))}), got {world}")
    w = by_index[world]
    where = f"map.worlds[{world}]"
    start = _vector(w.get("start"), f"{where}.start", 3)
    goal = _vector(w.get("goal"), f"{where}.goal", 2)
    walls = w.get("walls", [])
    if not isinstance(walls, list) or len(walls) > 10_000:
        raise MapError(f"{where}.walls: must be a list of at most 10000 boxes")
    boxes = []
    for i, box in enumerate(walls):
        if not isinstance(box, dict):
            raise MapError(f"{where}.walls[{i}]: must be a mapping with center and size")
        c = _vector(box.get("center"), f"{where}.walls[{i}].center", 2)
        s = _vector(box.get("size"), f"{where}.walls[{i}].size", 2)
        if np.any(s <= 0) or np.any(s > 1000):
            raise MapError(f"{where}.walls[{i}].size: must be in (0, 1000] m")
        boxes.append((c - s / 2, c + s / 2))
    raw = w.get("movers", [])
    if not isinstance(raw, list) or len(raw) > MAX_MOVERS:
        raise MapError(f"{where}.movers: must be a list of at most {MAX_MOVERS}")
    spec = []
    for i, m in enumerate(raw):
        if not isinstance(m, dict):
            raise MapError(f"{where}.movers[{i}]: must be a mapping with radius_m, period_s and keyframes")
        try:
            spec.append((float(m.get("radius_m")), float(m.get("period_s")), m.get("keyframes")))
        except (TypeError, ValueError):
            raise MapError(f"{where}.movers[{i}]: radius_m and period_s must be numbers") from None
    try:
        movers = Movers.from_keyframes(spec)
    except (ValueError, TypeError) as exc:
        raise MapError(f"{where}.{exc}" if isinstance(exc, ValueError) else f"{where}.movers: malformed") from None
    pts = np.vstack([start[None, :2], goal[None, :]] + [np.vstack(b) for b in boxes])
    lo = np.floor(pts.min(axis=0) - OPEN_GROUND_M)
    hi = np.ceil(pts.max(axis=0) + OPEN_GROUND_M)
    n = np.ceil((hi - lo) / resolution_m).astype(int)
    if int(n[0]) * int(n[1]) > MAX_MAP_CELLS:
        raise MapError(f"map: the world spans {hi[0] - lo[0]:g} x {hi[1] - lo[1]:g} m, more than {MAX_MAP_CELLS} cells")
    occ = np.zeros(tuple(n), dtype=bool)
    for b0, b1 in boxes:     # the cells whose centre lies in the box
        i0, j0 = np.ceil((b0 - lo) / resolution_m - 0.5 - 1e-9).astype(int).clip(0, n)
        i1, j1 = np.floor((b1 - lo) / resolution_m - 0.5 + 1e-9).astype(int).clip(-1, n - 1) + 1
        occ[i0:i1, j0:j1] = True
    grid = OccupancyGrid(occ, resolution_m, lo)
    grid.start_cell = grid.cell_of(start[:2])
    grid.goal_cell = grid.cell_of(goal)
    robot = w.get("robot")
    if robot is not None and not (isinstance(robot, str) and robot.isidentifier() and len(robot) < 40):
        raise MapError(f"{where}.robot: must be a robot preset's name, got {robot!r}")
    tolerance = _number(w, "goal_tolerance", 1.0, where, hi=100.0)
    limit = _number(w, "time_limit_s", 100.0, where, hi=1e4)
    # the challenge scores against a 20 m path: the straight line from start to goal
    return BarnWorld(grid, start, goal, np.vstack([start[:2], goal]), tolerance, limit, int(world), movers=movers,
                     robot=robot)


def _number(w: dict, key: str, default: float, where: str, hi: float) -> float:
    value = w.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and 0 < value <= hi):
        raise MapError(f"{where}.{key}: must be a number in (0, {hi:g}], got {value!r}")
    return float(value)


def _vector(value, where: str, size: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise MapError(f"{where}: must be {size} numbers") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > MAX_BARN_COORD_M):
        raise MapError(f"{where}: must be {size} finite numbers within +-{MAX_BARN_COORD_M:g} m")
    return arr
