"""The laser's blind zone: a surface nearer than ``range_min_m`` is an invalid beam (``nan``,
as a real driver reports it, REP 117), not a no-return. Read as a no-return it was traced as
free space through the obstacle, and an obstacle the robot had come close to vanished from
its map and from the MPC's constraints."""

import math

import numpy as np

from ddmpc.model import preset
from ddmpc.navigation import Navigator, SensingConfig
from ddmpc.navigation.tasks import task_config
from ddmpc.perception import LASER_PRESETS, LaserConfig, LaserWorld, LogOddsMap, cast_scan, measured_ranges
from ddmpc.planning import OccupancyGrid

BURGER = preset("burger")
CELL_M = 0.05
#: the gap (m) between the burger's back and the obstacle behind it (the issue's case)
GAP_M = 0.015


def test_nearer_than_range_min_is_invalid_and_beyond_range_max_is_no_return():
    laser = LaserConfig("test", 2 * math.pi, 4, 0.12, 3.5, 5.0)
    r = measured_ranges(np.array([0.05, 0.5, 20.0, np.inf]), laser)
    assert np.isnan(r[0])                    # the blind zone: says nothing
    assert r[1] == 0.5 and np.isinf(r[2]) and np.isinf(r[3])


def test_an_obstacle_the_robot_closes_in_on_stays_in_the_map():
    """A laser with a 0.3 m blind zone maps a post from 1.5 m, then the robot drives up to it
    until the post's face is 0.1 m away, inside the blind zone, and scans ten times more: the
    post's face is still an obstacle, and its returns still lie on the post's surface."""
    laser = LaserConfig("blind", 2 * math.pi, 360, 0.3, 5.0, 10.0)
    cx, cy, r = 2.02, 1.02, 0.1
    world = LaserWorld(np.array([[cx, cy, r]]), extent_m=(0.0, 4.0, 0.0, 2.0))
    m = LogOddsMap((80, 40), CELL_M, (0.0, 0.0))
    for x in np.linspace(0.5, 1.5, 6):                     # driving up, the post in view
        m.update(cast_scan(world, [x, cy, 0.0], laser))
    face = (int((cx - r + 0.01) / CELL_M), int(cy / CELL_M))   # the cell of the face towards the robot
    assert m.occupied[face]
    close = [cx - r - 0.1, cy, 0.0]
    assert np.isnan(cast_scan(world, close, laser).ranges_m[180])   # the beam ahead: inside the blind zone
    for _ in range(10):
        m.update(cast_scan(world, close, laser))
    assert m.occupied[face]
    pts = m.obstacle_points(close[:2], 1.0)
    assert len(pts) and np.min(np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r)) < 0.01


def _burger_navigator(prior=None) -> Navigator:
    laser = LASER_PRESETS["burger"]
    cfg = task_config("default", BURGER, sensing=SensingConfig(mode="lidar", laser=laser))
    return Navigator(BURGER, cfg, prior=prior)


def _in_front_of(face_x_m: float, y_m: float) -> np.ndarray:
    """The burger's pose with its back ``GAP_M`` in front of a face at ``face_x_m``, facing away
    (+x): its laser, mounted 3.2 cm behind its centre, is 8.8 cm from the face, inside its
    12 cm minimum range."""
    return np.array([face_x_m + GAP_M + BURGER.footprint_radius_m, y_m, 0.0])


def test_a_post_just_behind_the_burger_stays_in_its_map_and_its_mpcs_obstacles():
    """The burger sees a 0.1 m post from 0.55 m, turns away and stands with its back 1.5 cm
    from it: after ten scans the post's face is still in the live map and among the MPC's
    obstacles (before the fix the first scan wiped it). A thinner post still loses its cells
    at this range to the valid beams that graze it (a cell holding its edge is crossed by
    several of them): a limit of the cell model, not of the blind zone."""
    cx, cy, r = 1.02, 1.02, 0.1
    world = LaserWorld(np.array([[cx, cy, r]]), extent_m=(0.0, 3.0, 0.0, 2.0))
    nav = _burger_navigator()
    laser = LASER_PRESETS["burger"]
    for t, y in enumerate((0.9, 1.02, 1.1)):
        pose = np.array([cx + r + 0.55, y, math.pi])
        nav.observe_scan(cast_scan(world, pose, laser, 0.2 * t), pose, 0.2 * t)
    pose = _in_front_of(cx + r, cy)
    assert np.hypot(*(cast_scan(world, pose, laser).origin() - [cx, cy])) - r < laser.range_min_m
    for k in range(10):
        nav.observe_scan(cast_scan(world, pose, laser, 1.0 + 0.2 * k), pose, 1.0 + 0.2 * k)
    live = nav.perceiver.live
    centres = live.origin_m + (np.argwhere(live.occupied) + 0.5) * live.cell_size_m
    assert np.any(np.hypot(centres[:, 0] - cx, centres[:, 1] - cy) < r + live.cell_size_m)
    circles = nav.selector.circles
    on_post = np.abs(np.hypot(circles[:, 0] - cx, circles[:, 1] - cy) - r) < 0.01
    assert np.any(on_post & (circles[:, 0] > cx))          # on the face the burger's back is to


def test_a_prior_obstacle_just_behind_the_burger_stays_in_its_map_and_its_mpcs_obstacles():
    """A prior map knows a 0.1 m block; the burger stands with its back 1.5 cm from the block's
    face: after ten scans the block's cells are still obstacles and still the MPC's."""
    occ = np.zeros((60, 40), dtype=bool)
    occ[20:22, 20:22] = True                                  # [1.0, 1.1] x [1.0, 1.1] m
    grid = OccupancyGrid(occ, CELL_M, np.zeros(2))
    world = LaserWorld.from_grid(grid)
    nav = _burger_navigator(prior=grid)
    laser = LASER_PRESETS["burger"]
    pose = _in_front_of(1.1, 1.05)
    for k in range(10):
        nav.observe_scan(cast_scan(world, pose, laser, 0.2 * k), pose, 0.2 * k)
    assert np.all(nav.perceiver.live.occupied[20:22, 20:22])
    circles = nav.selector.circles
    inside = (np.abs(circles[:, 0] - 1.05) < 0.05) & (np.abs(circles[:, 1] - 1.05) < 0.05)
    assert np.count_nonzero(inside) == 4 * 4                 # four circles for each of the four cells
