"""Localisation against a known map: the scan matcher finds the true pose from an odometry guess
that is off, the correction it keeps moves later poses onto the map, and a return of something
the map lacks does not pull it off."""

import numpy as np
import pytest

from ddmpc.perception import LASER_PRESETS, LaserWorld, cast_scan
from ddmpc.perception.localisation import MapLocaliser, compose, relative
from ddmpc.planning import OccupancyGrid, load_map

ROOMS = "examples/maps/rooms.txt"


def _office() -> OccupancyGrid:
    """A 10 m x 8 m office at 5 cm cells: outer walls, two inner walls with doors, a pillar."""
    occ = np.zeros((200, 160), dtype=bool)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = True
    occ[80:82, :100] = True             # a wall across x = 4 m, a door above y = 5 m
    occ[140:142, 60:] = True            # a wall across x = 7 m, a door below y = 3 m
    occ[40:46, 110:116] = True          # a pillar
    return OccupancyGrid(occ, 0.05, origin_m=np.zeros(2))


@pytest.mark.parametrize("world", ["office", "rooms"])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_matcher_finds_the_true_pose_from_a_guess_that_is_off(world, seed):
    """20 random free poses, the LDS-01's scan from each (with its noise), guesses off by up to
    4 cm and 1.5 deg (many scans of drift): the matched pose is within 1 cm and 0.3 deg of the
    truth in the median, where the guesses were off by 2.5 cm in the median, and never further
    off than the guess (where the 3.5 m laser sees one wall only, the other axis cannot be
    told and stays at the guess)."""
    grid = _office() if world == "office" else load_map(ROOMS)
    laser = LASER_PRESETS["burger"]
    lw = LaserWorld.from_grid(grid)
    rng = np.random.default_rng(seed)
    free = np.argwhere(~grid.inflated(0.3))
    pos, ang, off = [], [], []
    for _ in range(20):
        true = np.array([*grid.cell_center(free[rng.integers(len(free))]), rng.uniform(-np.pi, np.pi)])
        scan = cast_scan(lw, true, laser, 0.0, rng)
        delta = np.array([*rng.uniform(-0.04, 0.04, 2), rng.uniform(-0.026, 0.026)])
        loc = MapLocaliser(grid)
        found = loc.correct(scan, true + delta)
        pos.append(np.hypot(*(found[:2] - true[:2])))
        ang.append(abs(np.remainder(found[2] - true[2] + np.pi, 2 * np.pi) - np.pi))
        off.append(np.hypot(*delta[:2]))
    assert np.median(off) > 0.02
    assert np.median(pos) < 0.01 and np.median(ang) < np.radians(0.3), (np.median(pos), np.median(ang))
    assert np.all(np.array(pos) <= np.array(off) + 0.01), np.array(pos) - np.array(off)


def test_the_correction_carries_to_later_poses_and_composes_exactly():
    """After one match the correction map_from_odom puts later odometry poses on the map; the
    planar transforms invert each other."""
    grid = _office()
    lw = LaserWorld.from_grid(grid)
    laser = LASER_PRESETS["burger"]
    true = np.array([2.0, 2.0, 0.3])
    drift = np.array([0.03, -0.02, 0.01])           # odometry = drift o truth
    odom = compose(drift, true)
    loc = MapLocaliser(grid)
    found = loc.correct(cast_scan(lw, true, laser, 0.0, np.random.default_rng(0)), odom)
    assert np.hypot(*(found[:2] - true[:2])) < 0.01
    later_true = np.array([3.0, 2.5, 0.8])
    later = loc.to_map(compose(drift, later_true))
    assert np.hypot(*(later[:2] - later_true[:2])) < 0.02
    a, b = np.array([1.0, -2.0, 2.5]), np.array([0.3, 0.4, -2.9])
    assert np.allclose(compose(relative(a, b), b), a)


def test_a_post_the_map_lacks_does_not_pull_the_match_off():
    """A 0.3 m post 0.8 m in front of the robot, not on the map: its returns are capped, the
    match still lands within 2 cm."""
    grid = _office()
    post = np.array([[3.0, 2.0, 0.3]])
    lw = LaserWorld.from_grid(grid, post)
    true = np.array([2.2, 2.0, 0.0])
    scan = cast_scan(lw, true, LASER_PRESETS["burger"], 0.0, np.random.default_rng(1))
    found = MapLocaliser(grid).correct(scan, true + np.array([0.03, 0.025, 0.015]))
    assert np.hypot(*(found[:2] - true[:2])) < 0.02


def test_an_empty_map_or_a_scan_with_no_returns_leaves_the_guess():
    empty = OccupancyGrid(np.zeros((50, 50), dtype=bool), 0.1)
    lw = LaserWorld.from_grid(empty)
    guess = np.array([2.0, 2.0, 0.1])
    scan = cast_scan(lw, guess, LASER_PRESETS["burger"], 0.0)
    loc = MapLocaliser(empty)
    assert np.allclose(loc.correct(scan, guess), guess, atol=1e-12) and loc.matches == 0


def test_a_scan_mostly_of_what_the_map_lacks_is_not_trusted():
    """Ringed by posts the map lacks (0.6 m round, hiding the walls), the scan's returns are
    mostly off the map: the match is refused and the guess kept."""
    grid = _office()
    ring = np.array([[2.5 + 0.6 * np.cos(a), 2.0 + 0.6 * np.sin(a), 0.12] for a in np.linspace(0, 2 * np.pi, 14)[:-1]])
    lw = LaserWorld.from_grid(grid, ring)
    true = np.array([2.5, 2.0, 0.0])
    guess = true + np.array([0.03, -0.02, 0.01])
    loc = MapLocaliser(grid)
    found = loc.correct(cast_scan(lw, true, LASER_PRESETS["burger"], 0.0, np.random.default_rng(2)), guess)
    assert loc.refused == 1 and loc.matches == 0 and np.allclose(found, guess)


def test_the_localiser_refuses_a_bad_setting_by_name():
    from ddmpc.perception.localisation import LocaliserConfig

    for field, value in (("window_m", 0.0), ("cap_m", -1.0), ("levels", 0), ("min_fraction", 2.0)):
        with pytest.raises(ValueError, match=f"localiser.{field}"):
            LocaliserConfig(**{field: value})
