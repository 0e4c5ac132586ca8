"""The navigation benchmark suites on tiny inputs: BARN on a one-world file, the plants'
comparison, DynaBARN on a one-world file; their summaries are their rows'."""

import json

import pytest

from ddmpc.bench import nav
from ddmpc.sim import LatencyConfig
from tests.worlds import corridor_barn_file

#: navigation, MuJoCo, Dask, subprocesses: seconds to minutes each; `make test-fast` leaves them out
pytestmark = pytest.mark.slow

NONE = LatencyConfig("none")


@pytest.mark.parametrize("sensing", ["none", "lidar"])
def test_barn_suite_on_one_world_summarises_its_row(tmp_path, sensing, capsys):
    out = nav.bench_barn(worlds=[0], barn_file=corridor_barn_file(tmp_path), sensing=sensing, latency=NONE)
    s, (row,) = out["barn"], out["barn_runs"]
    assert row["world"] == 0 and row["success"] and not row["collided"]
    assert s["worlds"] == 1 and s["success_rate"] == 1.0 and s["collisions"] == 0
    assert s["mean_barn_score"] == pytest.approx(row["barn_score"]) and s["localisation"] == "odometry"
    assert s["odometry_drift_m_max"] == pytest.approx(row["odometry_drift_m"])
    assert (row["replans"] >= 1) == (sensing == "lidar")      # the post is seen, not known
    table = capsys.readouterr().out
    assert "| 1 | 100.0% | 0 | 0 |" in table


def test_the_plants_comparison_orders_the_drops_and_names_their_cause():
    kin = [{"world": w, "barn_score": 0.5} for w in range(4)]
    phys = [{"world": 0, "barn_score": 0.5, "collided": False, "timed_out": False},
            {"world": 1, "barn_score": 0.0, "collided": True, "timed_out": False, "contact_time_s": 3.0},
            {"world": 2, "barn_score": 0.4, "collided": False, "timed_out": False},
            {"world": 3, "barn_score": 0.0, "collided": False, "timed_out": True}]
    drops = nav.compare_plants(kin, phys, top=3)
    assert [d["world"] for d in drops] == [1, 3, 2, 0]          # every world, largest drop first
    assert [d["cause"] for d in drops] == ["collision", "timeout", "slower", "-"]
    assert drops[0]["drop"] == pytest.approx(0.5) and drops[2]["drop"] == pytest.approx(0.1)


def _one_world_dynabarn_file(tmp_path):
    """World 300 alone: a wall behind the start, one slow mover far off."""
    world = {"index": 300, "start": [0.0, 0.0, 0.0], "goal": [4.0, 0.0],
             "walls": [{"center": [-1.0, 0.0], "size": [0.2, 4.0]}],
             "movers": [{"radius_m": 0.3, "period_s": 40.0, "keyframes": [[0.0, 8.0, -5.0], [40.0, 8.0, 35.0]]}]}
    path = tmp_path / "dyna.json"
    path.write_text(json.dumps({"worlds": [world]}))
    return path


def test_dynabarn_suite_on_the_batch_engine_runs_each_seed():
    """``--workers 2`` (the batch engine's jobs): each seed's run is its own drive, as in this
    process; the rows are the serial rows."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        path = _one_world_dynabarn_file(Path(folder))
        batch = nav.bench_dynabarn(worlds=[300], dynabarn_file=path, latency=NONE, seeds=(0, 1), workers=2)["dynabarn"]
        serial = nav.bench_dynabarn(worlds=[300], dynabarn_file=path, latency=NONE, seeds=(0, 1))["dynabarn"]
    rows = sorted(batch["tracked"]["runs"], key=lambda r: r["seed"])
    assert [r["seed"] for r in rows] == [0, 1]
    assert [r["odometry_drift_m"] for r in rows] == [r["odometry_drift_m"] for r in serial["tracked"]["runs"]]
    assert rows[0]["odometry_drift_m"] != rows[1]["odometry_drift_m"]


def test_dynabarn_suite_on_one_world_runs_both_arms(tmp_path, capsys):
    """World 300 of a tiny DynaBARN file (a wall behind the start, one slow mover far off):
    both arms (tracked, static returns) reach the goal; the levels' table is the rows'."""
    path = _one_world_dynabarn_file(tmp_path)
    out = nav.bench_dynabarn(worlds=[300], dynabarn_file=path, latency=NONE, seeds=(0, 1))["dynabarn"]
    for arm in ("tracked", "static"):
        first, second = out[arm]["runs"]           # the world once per seed
        assert (first["seed"], second["seed"]) == (0, 1) and first["world"] == second["world"] == 300
        assert first["level"] == "easy" and first["success"] and second["success"], out[arm]["runs"]
        easy = out[arm]["levels"]["easy"]
        assert easy["success_rate"] == 1.0 and easy["worlds"] == 1 and easy["runs"] == 2
        assert easy["success_interval"] == pytest.approx([0.342, 1.0], abs=1e-3)     # two in two says little
    # the seed is the laser's noise and the gyro's: the two runs are two drives
    assert out["tracked"]["runs"][0]["odometry_drift_m"] != out["tracked"]["runs"][1]["odometry_drift_m"]
    assert out["tracked"]["runs"][0]["movers_tracking"] and not out["static"]["runs"][0]["movers_tracking"]
    tr = out["tracker"]
    assert tr["sensing_tick_ratio"] == pytest.approx(tr["map_update_ms_tracked"] / tr["map_update_ms_static"])
    # on the same scans: the whole update over the fold alone, which the tracker's time is out of
    ratios = []
    for row in out["tracked"]["runs"]:
        assert 0.0 < row["map_fold_time_ms_median"] < row["map_update_time_ms_median"]
        ratios.append(row["map_update_time_ms_median"] / row["map_fold_time_ms_median"])
    assert tr["sensing_tick_ratio_same_scans"] == pytest.approx(sum(ratios) / 2)     # the median of two
    static_row = out["static"]["runs"][0]
    assert static_row["map_fold_time_ms_median"] <= static_row["map_update_time_ms_median"]
    assert "tracked, predicted | easy | 2 | 100% (34%-100%)" in capsys.readouterr().out


def test_the_success_interval_is_wilsons_and_shrinks_with_the_runs():
    from ddmpc.bench.tables import success_interval

    assert success_interval(11, 20) == pytest.approx((0.342, 0.742), abs=1e-3)     # the bench's 20 hard runs
    lo, hi = success_interval(110, 200)
    assert 0.342 < lo < 0.55 < hi < 0.742                                        # ten times the runs
    assert success_interval(0, 10)[0] == 0.0 and success_interval(10, 10)[1] == 1.0
    assert success_interval(0, 0) == (0.0, 1.0)


def test_a_dynabarn_row_takes_a_variants_fields_over_the_worlds(tmp_path):
    """``dynabarn_world_row(overrides=)``: a field the world also sets (its time limit) is the
    variant's (the two clashed: a TypeError)."""
    from ddmpc.navigation.tasks import dynabarn_world_row

    path = str(_one_world_dynabarn_file(tmp_path))
    short = dynabarn_world_row(path, 300, latency="none", overrides={"time_limit_s": 1.0})
    assert short["timed_out"] and not short["success"]
