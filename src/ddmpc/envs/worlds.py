"""The worlds of ``ddmpc/BARN-v0``: BARN's (from the BARN file) or a built-in small one.

The built-in world is written in BARN's own format and read by
:func:`~ddmpc.planning.load_barn`, so it is rasterised, checked and scored exactly as a BARN
world is: a 3 m wide corridor of 0.075 m cylinders, 7 m long, the start at its foot facing
along it and the goal 6 m ahead, and (``block``) a row of cylinders 0.9 m wide across the
middle 2.5 m ahead of the start, with 0.9 m gaps beside it: a robot driving straight ahead
hits it, a planner goes round.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from ddmpc.navigation.tasks import default_barn_file, default_dynabarn_file
from ddmpc.planning import BarnWorld, load_barn, load_map

__all__ = ["BARN_FILE_NAME", "SMALL_WORLD_START", "SMALL_WORLD_GOAL", "small_world", "barn_world", "resolve_barn_file"]

#: where :func:`~ddmpc.navigation.tasks.default_barn_file` looks for the BARN worlds
BARN_FILE_NAME = "../shared/datasets/barn/barn_0-149.json"
#: the built-in world's start pose (m, m, rad) and goal (m, m)
SMALL_WORLD_START = (0.0, 0.0, math.pi / 2)
SMALL_WORLD_GOAL = (0.0, 6.0)
_RADIUS_M = 0.075
_PITCH_M = 0.15


def _small_world_json(block: bool) -> dict:
    ys = np.arange(-1.0, 7.0 + 1e-9, _PITCH_M)
    walls = [[x, float(y)] for x in (-1.5, 1.5) for y in ys]
    row = [[float(x), 2.5] for x in np.arange(-0.45, 0.45 + 1e-9, _PITCH_M)] if block else []
    path = [[0.0, 1.0], [0.95, 2.5], [0.0, 4.0], [0.0, 5.5]] if block else [[0.0, 1.0], [0.0, 5.5]]
    return {"cylinder_radius": _RADIUS_M, "start_pose": list(SMALL_WORLD_START), "goal": list(SMALL_WORLD_GOAL),
            "goal_tolerance": 1.0, "time_limit_s": 30.0, "worlds": {"0": {"obstacles": walls + row, "path": path}}}


@lru_cache(maxsize=4)
def small_world(block: bool = True) -> BarnWorld:
    """The built-in small world (see the module's doc), index -1; ``block``: with the row of
    cylinders across the corridor (without it the way to the goal is straight and clear)."""
    fd, name = tempfile.mkstemp(suffix=".json", prefix="ddmpc-small-world-")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(_small_world_json(block), f)
        w = load_barn(name, 0)
    finally:
        os.unlink(name)
    return BarnWorld(w.grid, w.start_pose, w.goal_xy, w.path_xy, w.goal_tolerance_m, w.time_limit_s, -1)


def resolve_barn_file(barn_file: str | os.PathLike | None) -> Path:
    """The BARN file to read: ``barn_file``, else :func:`~ddmpc.navigation.tasks.default_barn_file`;
    raises FileNotFoundError naming the file looked for when there is none."""
    path = Path(barn_file) if barn_file is not None else default_barn_file()
    if path is None:
        raise FileNotFoundError(f"BARN worlds: {BARN_FILE_NAME} (the BARN file beside the project) is missing; "
                                "pass barn_file=..., or world='small' for the built-in small world")
    if not path.exists():
        raise FileNotFoundError(f"BARN worlds: {str(path)!r} does not exist")
    return path


@lru_cache(maxsize=256)
def _cached_barn(path: str, index: int) -> BarnWorld:
    return load_map(path, world=index)       # a BARN or a DynaBARN file, by its contents


def barn_world(barn_file: Path | None, index: int) -> BarnWorld:
    """World ``index`` of ``barn_file`` (read once per process), a BARN or a DynaBARN file; without
    a file, DynaBARN's indices (300-359) are read from the DynaBARN file beside the project and
    the others from the BARN file."""
    if barn_file is None and 300 <= int(index) <= 359:
        path = default_dynabarn_file()
        if path is None:
            raise FileNotFoundError("DynaBARN worlds: ../shared/datasets/dynabarn/dynabarn_dev.json is missing; "
                                    "pass barn_file=...")
        return _cached_barn(str(path), int(index))
    return _cached_barn(str(resolve_barn_file(barn_file)), int(index))
