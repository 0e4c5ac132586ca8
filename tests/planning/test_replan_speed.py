"""Cheap re-plans: the live map's clearance kept up to date from the changed cells
(:mod:`ddmpc.planning.clearance`), the free-start box, the compiled exact check of ``clears``.
Each must give what the full computation gives, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from ddmpc.planning import OccupancyGrid, rounded_path
from ddmpc.planning.clearance import ClearanceCache, cap_cells, capped_clearance, live_clearance


def exact_clearance(occupied: np.ndarray, cell: float) -> np.ndarray:
    """The full computation, as OccupancyGrid.clearance_grid did it before the cache: scipy's
    Euclidean distance transform, the border an obstacle."""
    padded = np.pad(~occupied, 1, constant_values=False)
    return np.maximum(ndimage.distance_transform_edt(padded)[1:-1, 1:-1] * cell - 0.5 * cell, 0.0)


def _blobs(rng, shape, n, max_r=3) -> np.ndarray:
    """A bool mask of ``n`` random discs (what a laser sees of cylinders: clusters of cells)."""
    ii, jj = np.indices(shape)
    out = np.zeros(shape, dtype=bool)
    for _ in range(n):
        ci, cj, r = rng.integers(0, shape[0]), rng.integers(0, shape[1]), rng.integers(0, max_r + 1)
        out |= (ii - ci) ** 2 + (jj - cj) ** 2 <= r * r
    return out


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("k", [1, 3, 12])
def test_the_capped_clearance_is_the_distance_transform_below_the_cap(seed, k):
    """From scratch: bit for bit the distance transform's value where that is below the cap, the
    cap where it is not."""
    rng = np.random.default_rng(seed)
    occ = _blobs(rng, (120, 90), 12) | (rng.random((120, 90)) < 0.001)
    cache = ClearanceCache(occ.shape, 0.05, k)
    exact = exact_clearance(occ, 0.05)
    got = capped_clearance(occ, 0.05, k)
    assert np.array_equal(got, np.minimum(exact, cache.cap_m))
    assert np.array_equal(got[exact < cache.cap_m], exact[exact < cache.cap_m])
    assert (exact >= cache.cap_m).any() and (exact < cache.cap_m).any()


@pytest.mark.parametrize("seed", range(6))
def test_an_incrementally_updated_clearance_equals_the_full_computation(seed):
    """A map that changes as a live one does (obstacles seen, a few cells freed again, now and
    then many at once): after every update the cache's grid is the full computation's, capped."""
    rng = np.random.default_rng(100 + seed)
    shape, cell, k = (90, 60), 0.05, int(rng.integers(2, 13))
    cache = ClearanceCache(shape, cell, k)
    occ = _blobs(rng, shape, 5)
    incremental = freed_cells = 0
    for step in range(25):
        if step % 9 == 8:                                  # many at once (a new view)
            occ = _blobs(rng, shape, 40)
        else:
            occ = occ | _blobs(rng, shape, int(rng.integers(0, 4)), max_r=2)
            flip = (rng.random(shape) < 0.05) & occ       # the log-odds map changes its mind
            occ = occ & ~flip
        got = cache.update(occ)
        assert np.array_equal(got, np.minimum(exact_clearance(occ, cell), cache.cap_m)), f"step {step}"
        incremental += not cache.last_full
        freed_cells += cache.last_recomputed
    assert incremental >= 15 and freed_cells > 0          # both kinds of update were exercised


def test_freeing_the_only_nearby_obstacle_restores_the_clearance_round_it():
    """A single obstacle seen then freed: every cell round it is clear to the cap (or the border) again."""
    occ = np.zeros((40, 40), dtype=bool)
    cache = ClearanceCache(occ.shape, 0.1, 6)
    before = cache.update(occ)
    occ[20, 20] = True
    assert cache.update(occ)[20, 23] < cache.cap_m
    occ[20, 20] = False
    assert np.array_equal(cache.update(occ), before) and cache.last_recomputed > 0


def test_a_grid_handed_a_capped_clearance_stays_exact_for_what_asks_more():
    """inflated() past the cap and clearance_grid() without a bound compute the exact grid."""
    rng = np.random.default_rng(7)
    occ = _blobs(rng, (60, 50), 6)
    grid = OccupancyGrid(occ, 0.05)
    live_clearance(grid, 0.2)
    exact = exact_clearance(occ, 0.05)
    assert np.array_equal(grid.inflated(0.2), exact < 0.2)
    assert np.array_equal(grid.inflated(0.6), exact < 0.6)
    assert np.array_equal(grid.clearance_grid(), exact)
    assert grid.clearance_grid(exact_below_m=0.2).max() < exact.max()     # the capped one, where it does


@pytest.mark.parametrize("seed", range(4))
def test_clears_on_a_capped_grid_answers_as_the_exact_clearance_does(seed):
    """``clears`` takes the capped grid as the lower bound it is, and measures the rest exactly
    (the compiled check of the occupied squares)."""
    rng = np.random.default_rng(seed)
    occ = _blobs(rng, (50, 40), 8) | (rng.random((50, 40)) < 0.01)
    grid = OccupancyGrid(occ, 0.05, np.array([0.3, -0.2]))
    live_clearance(grid, 0.15)
    for _ in range(200):
        pts = rng.uniform([0.2, -0.3], [2.9, 1.9], (int(rng.integers(1, 12)), 2))
        exact = grid.clearance_at(pts)
        for keep in (0.02, 0.1, 0.3, 0.6):
            assert grid.clears(pts, keep) == bool(np.min(exact) >= keep)


def test_the_cap_in_cells_covers_the_cap_asked_for():
    for cell in (0.05, 0.1, 0.3):
        for cap in (0.01, 0.245, 0.5, 1.0):
            k = cap_cells(cap, cell)
            assert (k - 0.5) * cell >= cap - 1e-12 and (k - 1.5) * cell < cap


def _live_like_sequence(seed: int):
    """Grids of a map that fills in as a robot drives through a field of cylinders (seen a few at
    a time, a few cells freed again), with the robot's pose along a line through it."""
    rng = np.random.default_rng(seed)
    shape, cell = (120, 200), 0.05
    ii, jj = np.indices(shape)
    centres = rng.uniform([10, 40], [110, 170], (45, 2))
    occ = np.zeros(shape, dtype=bool)
    for step in range(8):
        for ci, cj in centres[step * 5:(step + 1) * 5 + 2]:
            occ |= (ii - ci) ** 2 + (jj - cj) ** 2 <= 2.2 ** 2
        occ &= ~((rng.random(shape) < 0.02) & occ)
        start = np.array([3.0, 0.5 + 1.1 * step])
        yield OccupancyGrid(occ.copy(), cell), start, np.array([3.0, 9.5])


@pytest.mark.parametrize("seed", range(4))
def test_replanned_routes_equal_the_from_scratch_ones(seed):
    """plan_route on the live map with the cached clearance gives the route planned from scratch:
    the same cells, corners, corner radii and speeds, re-plan after re-plan (from beside
    obstacles too: the free-start box)."""
    from ddmpc.model import preset
    from ddmpc.navigation.config import NavConfig
    from ddmpc.navigation.route import plan_route
    from ddmpc.planning import PlanningError

    robot, cfg = preset("jackal"), NavConfig()
    planned = 0
    for grid, start, goal in _live_like_sequence(seed):
        fresh = OccupancyGrid(grid.occupied.copy(), grid.cell_size_m, grid.origin_m.copy())
        try:
            want = plan_route(fresh, start, goal, robot, cfg, free_start_m=0.45, cached=False)
        except PlanningError:
            with pytest.raises(PlanningError):
                plan_route(grid, start, goal, robot, cfg, free_start_m=0.45)
            continue
        got = plan_route(grid, start, goal, robot, cfg, free_start_m=0.45)
        assert got.cells == want.cells
        assert np.array_equal(got.vertices, want.vertices)
        assert np.array_equal(got.corner_radii_m, want.corner_radii_m)
        assert np.array_equal(got.speed_mps, want.speed_mps)
        planned += 1
    assert planned >= 4


@pytest.mark.parametrize("seed", range(3))
def test_the_free_start_box_holds_every_cell_near_the_start(seed):
    """The cells within the radius of the start, found in the box round it, are those the whole
    map's distances find (the start at the map's edge too)."""
    from ddmpc.navigation.route import _near_start

    rng = np.random.default_rng(seed)
    grid = OccupancyGrid(rng.random((60, 40)) < 0.1, 0.05, np.array([-1.0, 0.5]))
    for start in [rng.uniform([-1.0, 0.5], [2.0, 2.5]) for _ in range(20)] + [np.array([-1.0, 0.5])]:
        r = float(rng.uniform(0.05, 0.6))
        ij = np.indices(grid.shape).transpose(1, 2, 0)
        want = np.hypot(*(grid.cell_center(ij) - start).transpose(2, 0, 1)) <= r
        want &= ~grid.occupied
        box, near = _near_start(grid, start, r)
        got = np.zeros(grid.shape, dtype=bool)
        got[box] = near
        assert np.array_equal(got, want)


@pytest.mark.parametrize("seed", range(4))
def test_an_arc_try_has_the_points_of_the_rounded_path(seed):
    """corner_fit lays down each try's points itself: bit for bit those of rounded_path."""
    from ddmpc.planning import rounded_path
    from ddmpc.planning.corner_fit import arc_try_points

    rng = np.random.default_rng(seed)
    for _ in range(300):
        v = rng.uniform(-3, 3, (3, 2))
        if seed == 1:                                      # grid-like: cell centres, slight jogs
            v = np.round(v * 20) / 20 + 0.025
        if rng.random() < 0.1:
            v[2] = v[1] + (v[1] - v[0]) * rng.uniform(0.1, 2)     # straight on: no arc
        r = float(rng.choice([0.0, 0.03, 0.3, 2.0, rng.uniform(0.02, 3)]))
        want = rounded_path(v, [0.0, r, 0.0], spacing_m=0.02).xy_m
        assert np.array_equal(arc_try_points(v, r, 0.02), want)


@pytest.mark.parametrize("seed", range(3))
def test_the_corner_fit_finds_the_radii_of_the_route_corner_search(seed):
    """corner_fit.corner_radii gives route.corner_radii's radii on routes planned on random maps."""
    from ddmpc.model import preset
    from ddmpc.navigation.config import NavConfig, footprint_of
    from ddmpc.navigation.route import plan_route
    from ddmpc.planning import turn_angles
    from ddmpc.planning.corner_fit import corner_radii as fitted

    robot, cfg = preset("jackal"), NavConfig()
    fp = footprint_of(robot, cfg)
    compared = 0
    for grid, start, goal in _live_like_sequence(10 + seed):
        try:
            plan = plan_route(grid, start, goal, robot, cfg, free_start_m=0.45)
        except Exception:
            continue
        angles = turn_angles(plan.vertices)
        args = (plan.vertices, angles, fp.bounding_radius_m + cfg.safety_margin_m, cfg.corner_radius_m,
                cfg.corner_depth_m)
        for keep_scale in (1.0, 0.3):                 # tight and loose: arcs that fit and arcs that do not
            a = (args[0], args[1], args[2] * keep_scale, args[3], args[4])
            want = reference_corner_radii(grid, *a)
            assert np.array_equal(fitted(grid, *a), want)
            compared += int((want > 0).sum())
    assert compared > 0


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_clearance_at_is_the_square_distances(seed):
    """clearance_at on a grid of cells (the ring search) gives square_distances' numbers, bit for
    bit: points inside, on cell edges, outside the map, sparse and dense maps."""
    from ddmpc.planning.grid import square_distances

    rng = np.random.default_rng(seed)
    occ = (rng.random((45, 30)) < (0.002 if seed % 2 else 0.1))
    occ[rng.integers(0, 45), rng.integers(0, 30)] = True
    grid = OccupancyGrid(occ, 0.05, np.array([-0.7, 1.3]))
    pts = np.vstack([rng.uniform([-1.5, 0.5], [2.0, 3.5], (1500, 2)),
                     grid.origin_m + rng.integers(-3, 48, (300, 2)) * 0.05])      # on cell corners
    want = square_distances(pts, np.argwhere(occ), grid.origin_m, grid.cell_size_m)
    assert np.array_equal(grid.clearance_at(pts), want)


@pytest.mark.parametrize("seed", range(3))
def test_the_corner_fit_matches_where_the_radius_is_halved(seed):
    """A corner with an obstacle inside its cut, where the largest arcs do not clear and a
    halved one does (or none does), and random obstacles about: corner_fit finds
    route.corner_radii's radius in each."""
    import math

    from ddmpc.planning import turn_angles
    from ddmpc.planning.corner_fit import corner_radii as fitted

    rng = np.random.default_rng(50 + seed)
    halved = zeroed = 0
    ii, jj = np.indices((120, 120))
    for _ in range(60):
        v = np.array([[1.0, 3.0], [3.0, 3.0], [3.0, 5.0]]) + rng.normal(0, 0.05, (3, 2))
        if rng.random() < 0.5:
            v = np.round(v * 20) / 20 + 0.025           # on cell centres: an A* route's corners
        d = rng.uniform(0.1, 0.5)                       # the obstacle, d inside the corner both ways
        occ = _blobs(rng, (120, 120), 4, max_r=2) | ((ii - (3.0 - d) / 0.05) ** 2 + (jj - (3.0 + d) / 0.05) ** 2 <= 2.0)
        grid = OccupancyGrid(occ, 0.05)
        angles = turn_angles(v)
        for keep in (0.03, 0.08):
            want = reference_corner_radii(grid, v, angles, keep, 2.0, 0.3)
            assert np.array_equal(fitted(grid, v, angles, keep, 2.0, 0.3), want)
            r0 = min(2.0, 0.3 / (1.0 / math.cos(0.5 * angles[1]) - 1.0))
            halved += bool(0 < want[1] < r0)
            zeroed += bool(want[1] == 0)
    assert halved >= 5 and zeroed >= 5, (halved, zeroed)


def reference_corner_radii(grid, vertices, angles, keep_clear_m, max_radius_m, max_depth_m):
    """The corrective arcs' radii as they were found before corner_fit: each try laid down by
    rounded_path and asked of grid.clears, halving R until it fits."""
    import math

    radii = np.zeros(len(vertices))
    for i in range(1, len(vertices) - 1):
        if angles[i] < 1e-3:
            continue
        r = min(max_radius_m, max_depth_m / (1.0 / math.cos(0.5 * angles[i]) - 1.0))
        while r > 0.02:
            arc = rounded_path(vertices[i - 1:i + 2], [0.0, r, 0.0], spacing_m=0.02)
            if grid.clears(arc.xy_m, keep_clear_m):
                break
            r *= 0.5
        radii[i] = r if r > 0.02 else 0.0
    return radii


def test_the_ring_search_reaches_a_far_point_at_once_with_the_square_distances():
    """A point far off the map (1e5 to 1e300 m) is measured as square_distances measures it,
    and at once: the search starts at the first ring of blocks that reaches the map (it walked
    every empty ring before: hours of a compiled loop, which no signal stops, for 1e11 m; the
    test's watchdog, tests/conftest.py, ends that)."""
    from ddmpc.planning.grid import square_distances

    occ = np.zeros((40, 30), bool)
    occ[[0, 39, 17], [0, 29, 5]] = True
    grid = OccupancyGrid(occ, 0.05, np.array([-0.7, 1.3]))
    far = [1e5, -3e7, 1e11, 1e13, -1e17, 1e300]
    pts = np.array([[x, 2.0] for x in far] + [[0.1, y] for y in far] + [[x, x] for x in far])
    got = grid.clearance_at(pts)
    want = square_distances(pts, np.argwhere(occ), grid.origin_m, grid.cell_size_m)
    assert np.array_equal(got[:6], want[:6]) and np.allclose(got, want, rtol=1e-12), (got, want)
