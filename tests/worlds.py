"""Small world files the tests write: shared so that two suites do not each keep a copy."""

import json

import numpy as np


def corridor_barn_file(tmp_path):
    """A one-world BARN-format file: a 6 m corridor of cylinders with a post in the middle."""
    obstacles = [[x, y] for x in np.arange(-1.0, 5.01, 0.3) for y in (-1.2, 1.2)] + [[2.0, 0.0], [2.0, 0.3]]
    doc = {"source": "test", "units": "m", "cylinder_radius": 0.075, "start_pose": [-0.5, 0.0, 0.0],
           "goal": [4.5, 0.0], "goal_tolerance": 0.5, "time_limit_s": 40.0,
           "worlds": {"0": {"obstacles": obstacles, "path": [[-0.5, 0.0], [2.0, -0.7], [4.5, 0.0]]}}}
    path = tmp_path / "corridor.json"
    path.write_text(json.dumps(doc))
    return path
