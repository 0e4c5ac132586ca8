import math

import numpy as np
import pytest

from ddmpc.perception import LaserConfig, LaserWorld, LogOddsMap, cast_scan
from ddmpc.planning import cell_circles, from_ascii, square_distances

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


def _random_map(seed: int) -> LogOddsMap:
    """A map with random log-odds, some cells with returns in them, some without (a prior's)."""
    rng = np.random.default_rng(seed)
    m = LogOddsMap((60, 40), 0.05, np.array([-1.0, 0.5]))
    m.log_odds[:] = rng.uniform(-2.0, 3.5, m.log_odds.shape)
    m.hit_count[:] = rng.integers(0, 3, m.hit_count.shape)
    corner = m.origin_m + np.indices(m.log_odds.shape).transpose(1, 2, 0) * m.cell_size_m
    m.hit_sum[:] = (corner + rng.uniform(0, m.cell_size_m, corner.shape)) * m.hit_count[..., None]
    return m


@pytest.mark.parametrize("seed", range(5))
def test_obstacle_points_are_every_occupied_cell_within_reach(seed):
    """The compiled pass against the plain definition: the mean return of each occupied cell
    with returns within reach (a disc of the given radius), the covering circles of the
    occupied cells without."""
    m = _random_map(seed)
    xy, reach, radius = np.array([0.3, 1.4]), 0.6, 0.01
    got = m.obstacle_points(xy, reach, prior_cells=True, point_radius_m=radius)
    occ = m.log_odds > m._threshold
    seen = occ & (m.hit_count > 0)
    pts = m.hit_sum[seen] / m.hit_count[seen][:, None]
    pts = pts[np.hypot(*(pts - xy).T) - radius < reach]
    circles = cell_circles(np.argwhere(occ & (m.hit_count == 0)), m.origin_m, m.cell_size_m)
    circles = circles[np.hypot(*(circles[:, :2] - xy).T) - circles[:, 2] < reach]
    expected = np.vstack([np.column_stack([pts, np.full(len(pts), radius)]), circles])
    assert len(got) == len(expected) > 10
    np.testing.assert_allclose(got[np.lexsort(got.T)], expected[np.lexsort(expected.T)], atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_blocks_agrees_with_the_exact_distance_to_the_occupied_squares(seed):
    m = _random_map(seed)
    m.log_odds[m.log_odds < 3.3] = -1.0       # a sparse map (about 3 % occupied): some points are blocked, some not
    occ = np.argwhere(m.log_odds > m._threshold)
    rng = np.random.default_rng(100 + seed)
    outcomes = set()
    for _ in range(40):
        pts = rng.uniform(m.origin_m, m.origin_m + [3.0, 2.0], (rng.integers(1, 6), 2))
        clearance = rng.uniform(0.01, 0.2)
        expected = bool(np.any(square_distances(pts, occ, m.origin_m, m.cell_size_m) < clearance))
        assert m.blocks(pts, clearance) == expected
        outcomes.add(expected)
    assert outcomes == {True, False}


# One beam along a corridor of cells, from the middle of cell 1: a post in cell 15 (it returns
# from it) or no post (the beam returns from a wall in cell 25, crossing cell 15).
BEAM_CELL_M = 0.1
POST_CELL = (15, 1)
BEAM = LaserConfig("beam", 2 * math.pi, 4, 0.05, 5.0, 10.0)


def _beam_scan(post: bool):
    from ddmpc.perception import Scan

    end_m = (POST_CELL[0] if post else 25) * BEAM_CELL_M + 0.05
    return Scan(np.array([end_m - 0.15]), np.array([0.0]), np.array([0.15, 0.15, 0.0]), 0.0, BEAM)


def _scans_to_change(m: LogOddsMap, post: bool, most: int = 1000) -> int:
    """Scans (with or without the post) until the post's cell becomes (or stops being) occupied."""
    for k in range(1, most + 1):
        m.update(_beam_scan(post))
        if m.occupied[POST_CELL] == post:
            return k
    return most + 1


def _beam_map(prior=None) -> LogOddsMap:
    return LogOddsMap((30, 3), BEAM_CELL_M, (0.0, 0.0), prior)


def test_a_cell_changes_its_mind_in_a_few_scans_however_long_it_was_sure():
    """The clamp: a post seen for 200 scans that is gone is cleared in as few scans as one
    seen for 5 (8 misses at most: from the 3.5 ceiling down past the threshold at 0.4 a miss),
    and a post that appears where 200 scans saw free space is mapped in as few as where 5 did
    (4 hits: from the -2 floor up at 0.85 a hit)."""
    cleared = []
    for seen in (5, 200):
        m = _beam_map()
        for _ in range(seen):
            m.update(_beam_scan(post=True))
        assert m.occupied[POST_CELL]
        cleared.append(_scans_to_change(m, post=False))
    assert cleared[0] == cleared[1] <= 8, cleared
    mapped = []
    for seen in (5, 200):
        m = _beam_map()
        for _ in range(seen):
            m.update(_beam_scan(post=False))
        mapped.append(_scans_to_change(m, post=True))
    assert mapped[0] == mapped[1] <= 4, mapped


def test_a_prior_obstacle_that_is_gone_is_cleared_after_a_few_scans():
    """A prior map's obstacle is as sure as a cell gets, no surer: gone from the world, it is
    cleared by as few misses as an obstacle the laser saw for 200 scans (8 at most), one beam
    crossing it per scan."""
    prior = from_ascii("\n".join(["." * 30] * 3), BEAM_CELL_M)
    prior.occupied[POST_CELL] = True
    m = _beam_map(prior)
    assert m.occupied[POST_CELL]
    from_prior = _scans_to_change(m, post=False)
    seen = _beam_map()
    for _ in range(200):
        seen.update(_beam_scan(post=True))
    assert from_prior <= _scans_to_change(seen, post=False) <= 8, from_prior


def test_firm_structure_is_a_cell_held_within_a_hit_of_the_clamp_and_nothing_outside():
    """What the tracker never tracks (a return on long-held structure): a cell at the clamp, or a
    hit below it, is firm; a cell less than that is not; a point outside the map or not a number
    is not; each point is judged at its own cell (x rows, y columns)."""
    m = LogOddsMap((10, 10), 0.1, [0.0, 0.0])
    top, hit = m.cfg.max_log_odds, m.cfg.hit
    m.log_odds[3, 4] = top
    m.log_odds[6, 6] = top - hit
    m.log_odds[5, 5] = top - hit - 0.01
    pts = np.array([[0.35, 0.45], [0.45, 0.35], [0.65, 0.65], [0.55, 0.55], [-0.05, 0.45], [1.05, 0.45],
                    [0.35, 1.05], [np.nan, 0.45], [np.inf, 0.45], [0.301, 0.401]])
    assert m.firmly_occupied(pts).tolist() == [True, False, True, False, False, False, False, False, False, True]
    with pytest.raises(ValueError, match=r"^xy: must be \(m, 2\)"):
        m.firmly_occupied(np.zeros((2, 3)))
