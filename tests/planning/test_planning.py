import heapq
import math

import numpy as np
import pytest

from ddmpc.planning import (
    MapError,
    OccupancyGrid,
    PlanningError,
    astar,
    corners,
    from_array,
    from_ascii,
    from_png,
    load_barn,
    load_map,
    polyline_path,
    random_grid,
    rounded_path,
    shortcut,
    speed_profile,
    variable_resolution,
)
from tests.conftest import BARN_FILE


def path_cost(path):
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(path[:-1], path[1:]))


def dijkstra_cost(blocked, start, goal, connectivity):
    """Plain Dijkstra as the oracle (no heuristic)."""
    moves = [(1, 0), (-1, 0), (0, 1), (0, -1)] + ([(1, 1), (1, -1), (-1, 1), (-1, -1)] if connectivity == 8 else [])
    dist, heap = {start: 0.0}, [(0.0, start)]
    while heap:
        d, c = heapq.heappop(heap)
        if c == goal:
            return d
        if d > dist[c]:
            continue
        for dx, dy in moves:
            n = (c[0] + dx, c[1] + dy)
            if not (0 <= n[0] < blocked.shape[0] and 0 <= n[1] < blocked.shape[1]) or blocked[n]:
                continue
            if dx and dy and (blocked[c[0] + dx, c[1]] or blocked[c[0], c[1] + dy]):
                continue
            nd = d + math.hypot(dx, dy)
            if nd < dist.get(n, math.inf):
                dist[n] = nd
                heapq.heappush(heap, (nd, n))
    return math.inf


def test_ascii_map_orientation_start_goal():
    g = from_ascii("S.#\n...\n#.G\n", cell_size_m=0.5)
    assert g.shape == (3, 3)
    assert g.start_cell == (0, 2) and g.goal_cell == (2, 0)      # first line is the top row
    assert g.occupied[2, 2] and g.occupied[0, 0]
    np.testing.assert_allclose(g.cell_center((0, 0)), [0.25, 0.25])
    assert g.cell_of([0.3, 1.4]) == (0, 2)
    with pytest.raises(MapError, match="unknown character"):
        from_ascii("S.x\n")
    with pytest.raises(MapError, match="same length"):
        from_ascii("...\n..\n")


@pytest.mark.parametrize("connectivity", [4, 8])
@pytest.mark.parametrize("seed", range(6))
def test_astar_is_optimal(connectivity, seed):
    g = random_grid(12, 40, seed=seed, connectivity=connectivity)
    path = astar(g.occupied, (0, 0), (11, 11), connectivity=connectivity)
    assert path[0] == (0, 0) and path[-1] == (11, 11)
    assert all(not g.occupied[c] for c in path)
    steps = {(b[0] - a[0], b[1] - a[1]) for a, b in zip(path[:-1], path[1:])}
    assert all(abs(dx) + abs(dy) <= (1 if connectivity == 4 else 2) for dx, dy in steps)
    assert path_cost(path) == pytest.approx(dijkstra_cost(g.occupied, (0, 0), (11, 11), connectivity))


def test_astar_hand_made_detour():
    g = from_ascii("""
.....
.###.
.#G#.
.#.#.
S....
""")
    path = astar(g.occupied, g.start_cell, g.goal_cell, connectivity=4)
    assert path == [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]    # round the wall, up through the gap
    assert path_cost(path) == 4


def test_unreachable_goal_is_a_clear_error():
    g = from_ascii("S.#.\n..#G\n")
    with pytest.raises(PlanningError, match=r"goal: cell \(3, 0\) cannot be reached"):
        astar(g.occupied, g.start_cell, g.goal_cell)
    with pytest.raises(PlanningError, match="inside an"):
        astar(g.occupied, g.start_cell, (2, 0))


def test_no_diagonal_squeeze_between_blocked_corners():
    g = from_ascii("S#\n#G\n")
    with pytest.raises(PlanningError):
        astar(g.occupied, g.start_cell, g.goal_cell, connectivity=8)


def test_shortcut_keeps_line_of_sight():
    g = from_ascii("S....\n.....\n....G\n")
    path = astar(g.occupied, g.start_cell, g.goal_cell)
    assert shortcut(g.occupied, path) == [g.start_cell, g.goal_cell]


def test_random_grid_is_seeded_and_connected():
    a, b, c = random_grid(10, 30, seed=4), random_grid(10, 30, seed=4), random_grid(10, 30, seed=5)
    assert np.array_equal(a.occupied, b.occupied) and not np.array_equal(a.occupied, c.occupied)
    assert a.occupied.sum() == 30 and not a.occupied[0, 0] and not a.occupied[9, 9]
    astar(a.occupied, (0, 0), (9, 9))


def test_png_and_array_maps(tmp_path):
    from PIL import Image

    img = np.full((4, 6), 255, dtype=np.uint8)
    img[0, 5] = 0                                  # top-right pixel
    Image.fromarray(img).save(tmp_path / "m.png")
    g = from_png(tmp_path / "m.png", cell_size_m=0.1)
    assert g.shape == (6, 4) and g.occupied[5, 3] and g.occupied.sum() == 1
    h = from_array(np.eye(3), 0.2)
    assert h.occupied[1, 1] and h.cell_size_m == 0.2


def test_variable_resolution_keeps_every_turn_and_thins_straights():
    vertices = np.array([[0, 0], [4, 0], [4, 3], [1, 3]], dtype=float)
    dense, _ = variable_resolution(vertices, dense_m=0.1, sparse_m=0.1, turn_zone_m=0.5)
    wp, in_turn = variable_resolution(vertices, dense_m=0.1, sparse_m=0.5, turn_zone_m=0.5)
    for v in vertices:
        assert np.min(np.hypot(*(wp - v).T)) < 1e-9              # every turn (and both ends) kept
    assert len(wp) < 0.5 * len(dense)                           # points dropped
    gaps = np.hypot(*np.diff(wp, axis=0).T)
    assert gaps[in_turn[1:] & in_turn[:-1]].max() <= 0.1 + 1e-9  # dense in the turn zones
    assert gaps.max() == pytest.approx(0.5)                      # sparse on the straights
    np.testing.assert_allclose(corners(wp), vertices)            # and the geometry is unchanged


def test_rounded_corner_is_tangent_with_curvature_feed_forward():
    path = rounded_path(np.array([[0, 0], [2, 0], [2, 2]], dtype=float), [0, 0.5, 0])
    assert path.theta_rad[-1] == pytest.approx(math.pi / 2, abs=1e-6)
    assert np.max(np.abs(np.diff(path.theta_rad))) < 0.05        # no heading step
    assert np.max(path.curvature_inv_m) == pytest.approx(2.0)
    # the arc midpoint lies R (sqrt(2) - 1) inside the corner
    depth = np.min(np.hypot(path.xy_m[:, 0] - 2, path.xy_m[:, 1]))
    assert depth == pytest.approx(0.5 * (math.sqrt(2) - 1), abs=2e-3)


def test_speed_profile_respects_limits():
    path = polyline_path(np.array([[0, 0], [5, 0]], dtype=float))
    v = speed_profile(path, 1.0, 0.5, corner_s_m=[2.5], corner_speed_mps=0.2)
    assert v[-1] == 0 and v.max() <= 1.0
    assert v[np.argmin(np.abs(path.s_m - 2.5))] == pytest.approx(0.2)
    dv2 = np.abs(np.diff(v ** 2)) / np.diff(path.s_m)
    assert dv2.max() <= 2 * 0.5 + 1e-6                           # |dv/dt| <= a


@pytest.mark.skipif(BARN_FILE is None, reason="../shared/datasets/barn not present")
def test_barn_loader():
    w = load_barn(BARN_FILE, 3)
    assert w.grid.circles.shape[1] == 3 and np.allclose(w.grid.circles[:, 2], 0.075)
    np.testing.assert_allclose(w.start_pose, [-2, 3, 1.57])
    np.testing.assert_allclose(w.goal_xy, [-2, 13])
    assert w.grid.occupied[w.grid.cell_of(w.grid.circles[0, :2])]
    with pytest.raises(MapError, match="^map.world: "):
        load_barn(BARN_FILE, 999)


def test_clearance_to_squares_agrees_with_brute_force():
    """The KD-tree path (many points, many occupied cells) gives the exact square distances."""
    from ddmpc.planning.grid import OccupancyGrid

    rng = np.random.default_rng(11)
    grid = OccupancyGrid(rng.random((80, 60)) < 0.15, 0.1, np.array([-1.0, 2.0]))
    pts = rng.uniform([-1.5, 1.5], [7.5, 8.5], size=(3000, 2))
    occ = np.argwhere(grid.occupied)
    lo = grid.origin_m + occ * grid.cell_size_m
    d = np.maximum(np.maximum(lo[None] - pts[:, None], pts[:, None] - (lo[None] + 0.1)), 0.0)
    brute = np.hypot(d[..., 0], d[..., 1]).min(axis=1)
    np.testing.assert_allclose(grid.clearance_at(pts), brute, atol=1e-12)


def test_barn_raster_and_clearance_grid_equal_the_all_cells_computation(tmp_path):
    """The bounding-box raster and the KD-tree clearance of equal cylinders give what the plain
    loops over every cell gave."""
    import json

    from ddmpc.planning import load_barn

    rng = np.random.default_rng(2)
    obstacles = rng.uniform([-3, 0], [3, 10], size=(60, 2)).tolist()
    path = tmp_path / "w.json"
    path.write_text(json.dumps({"cylinder_radius": 0.075, "start_pose": [0.0, -0.5, 1.57], "goal": [0.0, 11.0],
                                "worlds": {"0": {"obstacles": obstacles, "path": []}}}))
    grid = load_barn(path, 0).grid
    centers = grid.cell_center(np.stack(np.meshgrid(np.arange(grid.shape[0]), np.arange(grid.shape[1]),
                                                    indexing="ij"), axis=-1))
    occ = np.zeros(grid.shape, dtype=bool)
    dist = np.full(grid.shape, np.inf)
    for cx, cy in obstacles:
        d = np.hypot(centers[..., 0] - cx, centers[..., 1] - cy)
        occ |= d <= 0.075 + 0.025
        dist = np.minimum(dist, np.maximum(d - 0.075, 0.0))
    assert np.array_equal(grid.occupied, occ)
    from scipy import ndimage

    padded = np.pad(~occ, 1, constant_values=False)
    cells = np.maximum(ndimage.distance_transform_edt(padded)[1:-1, 1:-1] * 0.05 - 0.025, 0.0)
    np.testing.assert_allclose(grid.clearance_grid(), np.minimum(cells, dist), atol=1e-12)


def test_a_map_server_yaml_round_trip_keeps_every_cell_and_the_geometry(tmp_path):
    """save_map_yaml writes what map_saver_cli writes (a trinary PGM and its YAML); reading it
    back gives the same cells, resolution and origin, and unknown cells are obstacles for a
    world and free for a prior map."""
    from ddmpc.planning.mapfile import load_map_yaml, save_map_yaml

    rng = np.random.default_rng(5)
    grid = OccupancyGrid(rng.random((37, 23)) < 0.3, 0.05, np.array([-1.25, 3.5]))
    unknown = rng.random(grid.shape) < 0.1
    path = save_map_yaml(grid, tmp_path / "map.yaml", unknown=unknown)
    assert (tmp_path / "map.pgm").read_bytes().startswith(b"P5")
    back = load_map(path, unknown_occupied=False)
    np.testing.assert_array_equal(back.occupied, grid.occupied)
    assert back.cell_size_m == 0.05 and np.allclose(back.origin_m, [-1.25, 3.5])
    np.testing.assert_array_equal(load_map_yaml(path).occupied, grid.occupied | unknown)


@pytest.mark.parametrize("change, field", [({"resolution": -1}, "map.resolution"), ({"origin": [0, 0]}, "map.origin"),
                                           ({"origin": [0, 0, 0.5]}, "map.origin"), ({"negate": 2}, "map.negate"),
                                           ({"mode": "weird"}, "map.mode"), ({"image": "missing.pgm"}, "map.image"),
                                           ({"free_thresh": 0.9}, "map.free_thresh"), ({"image": None}, "map.image")])
def test_a_broken_map_yaml_names_its_field(tmp_path, change, field):
    import yaml

    from ddmpc.planning.mapfile import save_map_yaml

    path = save_map_yaml(OccupancyGrid(np.zeros((4, 4), dtype=bool), 0.1), tmp_path / "m.yaml")
    doc = yaml.safe_load(path.read_text())
    doc.update(change)
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(MapError, match=f"^{field}:"):
        load_map(path)


@pytest.mark.parametrize("seed", range(6))
def test_clears_answers_as_the_exact_clearance_does(seed):
    """``clears`` settles most points by a lower bound from the distance transform: its answer
    must be the exact one's for every threshold, with cells, circles and the border."""
    from ddmpc.planning.grid import OccupancyGrid

    rng = np.random.default_rng(seed)
    occ = rng.random((40, 30)) < (0.02 if seed % 2 else 0.15)
    circles = np.column_stack([rng.uniform(0, 2, (5, 2)), np.full(5, 0.075)]) if seed % 3 == 0 else None
    grid = OccupancyGrid(occ if seed != 5 else np.zeros_like(occ), 0.05, np.array([0.0, 0.0]), circles=circles)
    settled = 0
    for _ in range(300):
        pts = rng.uniform([-0.1, -0.1], [2.1, 1.6], (int(rng.integers(1, 12)), 2))
        exact = grid.clearance_at(pts)
        for keep in (0.0, 0.02, 0.1, 0.3):
            assert grid.clears(pts, keep) == bool(np.min(exact) >= keep)
            settled += bool(np.min(exact) >= keep)
    assert settled > 50          # the cases where the bound does the work are among them


def test_a_cylinder_listed_many_times_is_one_cylinder_in_the_files_order(tmp_path):
    """Repeats in a BARN file's obstacles are dropped at load (each later stage would pay for
    every copy), the first of each kept where the file has it."""
    import json

    from ddmpc.planning import load_barn

    obstacles = [[1.0, 2.0], [-1.0, 3.0], [1.0, 2.0], [0.5, 4.0]] + [[-1.0, 3.0]] * 50_000
    path = tmp_path / "w.json"
    path.write_text(json.dumps({"cylinder_radius": 0.075, "start_pose": [0.0, -0.5, 1.57], "goal": [0.0, 6.0],
                                "worlds": {"0": {"obstacles": obstacles, "path": []}}}))
    circles = load_barn(path, 0).grid.circles
    np.testing.assert_array_equal(circles[:, :2], [[1.0, 2.0], [-1.0, 3.0], [0.5, 4.0]])
