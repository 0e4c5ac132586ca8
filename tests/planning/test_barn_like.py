"""BARN-like worlds drawn from a seed (``ddmpc.planning.barn_like``, ``ddmpc worlds``): BARN's
format, crossable by a Jackal as every development world is, of the development worlds' kind
(their statistics), the same for the same seed, and navigable."""

import json

import numpy as np
import pytest

from ddmpc.adapters.cli import main
from ddmpc.planning import load_barn
from ddmpc.planning.barn_like import (
    CELL_M,
    COLUMNS,
    FIELD_FROM,
    MAX_WORLDS,
    MIN_BOTTLENECK_CELLS,
    ORIGIN_XY,
    ROWS,
    barn_like_file,
    barn_like_world,
    crossing_bottleneck,
)
from tests.conftest import BARN_FILE


def _cells(obstacles) -> np.ndarray:
    """A BARN world's obstacles as its (64, 30) cell grid."""
    ij = np.round((np.asarray(obstacles) - ORIGIN_XY) / CELL_M).astype(int)
    grid = np.zeros((ROWS, COLUMNS), dtype=bool)
    grid[ij[:, 1], ij[:, 0]] = True
    return grid


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    path = tmp_path_factory.mktemp("worlds") / "barn_like.json"
    barn_like_file(path, 40, seed=3)
    return path, json.loads(path.read_text())


def test_the_file_is_barn_format_and_every_world_loads(drawn):
    path, data = drawn
    assert sorted(map(int, data["worlds"])) == list(range(40))
    for i in (0, 17, 39):
        w = load_barn(path, i)
        assert w.grid.circles is not None and np.all(w.grid.circles[:, 2] == 0.075)
        np.testing.assert_allclose(w.start_pose, [-2.0, 3.0, 1.57])
        # the reference path crosses the field, from below it to past its far end
        assert w.path_xy[1, 1] < ORIGIN_XY[1] + FIELD_FROM * CELL_M and w.path_xy[-2, 1] > 9.5


def test_every_world_is_crossable_with_the_development_worlds_clearance(drawn):
    _, data = drawn
    bottlenecks = [crossing_bottleneck(_cells(w["obstacles"])) for w in data["worlds"].values()]
    assert min(bottlenecks) >= MIN_BOTTLENECK_CELLS
    # the reference path keeps that clearance from every cylinder
    for w in list(data["worlds"].values())[:10]:
        obstacles, path = np.asarray(w["obstacles"]), np.asarray(w["path"])
        gaps = np.hypot(*(path[:, None, :] - obstacles[None, :, :]).transpose(2, 0, 1)).min(axis=1)
        assert gaps.min() >= MIN_BOTTLENECK_CELLS * CELL_M - 1e-9


def test_a_world_is_the_same_for_its_seed_whatever_the_count(tmp_path, drawn):
    _, data = drawn
    fewer = json.loads(barn_like_file(tmp_path / "five.json", 5, seed=3).read_text())
    assert fewer["worlds"]["4"] == data["worlds"]["4"]
    other = json.loads(barn_like_file(tmp_path / "other.json", 5, seed=4).read_text())
    assert other["worlds"]["4"] != data["worlds"]["4"]
    assert barn_like_world(11) == barn_like_world(11)


def test_the_fields_are_of_the_development_worlds_kind(drawn):
    """The statistics the generator was fitted to (barn_like's docstring): occupied fraction of the
    inner field, the cells beside the walls, the bottleneck; an automaton with other rules (more
    passes, another birth rule) or no clearance check falls outside these bands."""
    _, data = drawn
    grids = [_cells(w["obstacles"]) for w in data["worlds"].values()]
    inner = [g[FIELD_FROM:, 1:-1].mean() for g in grids]
    edges = [(g[FIELD_FROM:, 1] | g[FIELD_FROM:, -2]).mean() for g in grids]
    assert 0.05 <= np.median(inner) <= 0.12 and np.percentile(inner, 95) <= 0.25
    assert 0.45 <= np.median(edges) <= 0.85
    assert np.median([crossing_bottleneck(g) for g in grids]) <= 5.0     # tight, as BARN's are


@pytest.mark.skipif(BARN_FILE is None, reason="../shared/datasets/barn not present")
def test_every_development_world_passes_the_clearance_check():
    data = json.loads(BARN_FILE.read_text())
    bottlenecks = [crossing_bottleneck(_cells(w["obstacles"])) for w in data["worlds"].values()]
    assert min(bottlenecks) >= MIN_BOTTLENECK_CELLS and len(bottlenecks) == 150


def test_a_drawn_world_is_navigated(drawn):
    from ddmpc.navigation.tasks import barn_world_row

    path, _ = drawn
    row = barn_world_row(str(path), 0, latency="fixed", latency_s=0.01)
    assert row["success"] and not row["collided"], row


def test_the_command_writes_the_file_and_bench_takes_it(tmp_path, capsys):
    out = tmp_path / "sub" / "w.json"
    assert main(["worlds", "--count", "2", "--seed", "9", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["worlds"]["1"] == json.loads(
        barn_like_file(tmp_path / "again.json", 2, seed=9).read_text())["worlds"]["1"]
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["bench", "nav", "--map", str(out), "--worlds", "0,5"]))
    assert exc.value.code == 2 and "--worlds: " in capsys.readouterr().err


def test_the_cli_bound_is_the_library_bound():
    from ddmpc.adapters.cli import worlds
    from ddmpc.planning.barn_like import MAX_SEED

    assert worlds._MAX_WORLDS == MAX_WORLDS and worlds._MAX_SEED == MAX_SEED
    with pytest.raises(ValueError, match="worlds.count"):
        barn_like_file("unused.json", MAX_WORLDS + 1)


@pytest.mark.parametrize("worlds, expected", [
    ({"0": "A", "1": {"path": []}}, "map.worlds.1.obstacles: required"),     # a later world is checked too
    ({"00": {}, "0": {}}, "map.worlds: the world indices must be integers"),
    ({"1_0": {}}, "map.worlds: the world indices must be integers"),
    ({" 3": {}}, "map.worlds: the world indices must be integers"),
    ({"-1": {}}, "map.worlds: the world indices must be integers"),
    ({"1" + "0" * 30: {}}, "map.worlds: the world indices must be integers"),
])
def test_a_bad_world_anywhere_in_a_bench_file_is_one_line_and_exit_2(tmp_path, drawn, capsys, worlds, expected):
    path, data = drawn
    data = json.loads(json.dumps(data))
    good = data["worlds"]["0"]
    data["worlds"] = {k: (good if v == "A" else v) for k, v in worlds.items()}
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["bench", "nav", "--map", str(bad)]))
    err = capsys.readouterr().err
    assert exc.value.code == 2 and expected in err and err.count("\n") == 1, err
