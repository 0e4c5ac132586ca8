import math

import numpy as np

from ddmpc.perception import LaserConfig, LaserWorld, LogOddsMap, cast_scan
from ddmpc.planning import from_ascii

LASER = LaserConfig("test", 2 * math.pi, 720, 0.05, 6.0, 10.0)


def test_a_few_scans_map_a_hand_made_world():
    """A 6 x 4 m room (0.1 m cells) with a 0.4 m post: after scans from two places the post's
    lit side and the walls are occupied, the floor between robot and post free, and what no
    beam reached (behind the post) unknown."""
    occ = np.zeros((60, 40), dtype=bool)
    truth = from_ascii("\n".join(["." * 60] * 40), 0.1)
    world = LaserWorld.from_grid(truth, extra_circles=[[4.0, 2.0, 0.2]])
    m = LogOddsMap(occ.shape, 0.1, (0.0, 0.0))
    for pose in ([1.0, 2.0, 0.0], [1.0, 1.5, 0.0], [1.0, 2.5, 0.0]):
        for _ in range(2):
            m.update(cast_scan(world, pose, LASER))
    cell = lambda x, y: (int(x / 0.1), int(y / 0.1))  # noqa: E731
    assert m.occupied[cell(3.82, 2.0)]                 # the post's face towards the robot
    assert not m.occupied[cell(2.5, 2.0)] and m.known[cell(2.5, 2.0)] and m.log_odds[cell(2.5, 2.0)] < 0
    assert not m.known[cell(4.4, 2.0)]                 # in the post's shadow
    assert m.occupied[cell(0.05, 2.0)] and m.occupied[cell(5.95, 3.0)]   # the walls (map border)
    # the mean return of the post's cells lies on its surface, not at the cells' centres
    pts = m.obstacle_points(np.array([1.0, 2.0]), 3.5)
    near = pts[np.hypot(pts[:, 0] - 4.0, pts[:, 1] - 2.0) < 0.4]
    assert len(near) >= 3
    np.testing.assert_allclose(np.hypot(near[:, 0] - 4.0, near[:, 1] - 2.0), 0.2, atol=0.01)


def test_a_prior_obstacle_that_is_gone_is_cleared_and_new_cells_are_counted():
    prior = from_ascii("\n".join(["." * 30] * 10), 0.1)
    prior.occupied[20, 5] = True                       # in the prior, not in the world
    world = LaserWorld.from_grid(from_ascii("\n".join(["." * 30] * 10), 0.1), extra_circles=[[1.5, 0.8, 0.05]])
    m = LogOddsMap.like(prior, prior)
    assert m.occupied[20, 5]
    new = [m.update(cast_scan(world, [0.5, 0.5, 0.0], LASER)) for _ in range(12)]
    assert not m.occupied[20, 5]
    assert new[0] > 0 and new[-1] == 0                 # the post (and walls) appear once
