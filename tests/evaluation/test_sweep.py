"""Monte Carlo sweeps: seeded perturbations, a small sweep on a Dask LocalCluster, the CLI."""

import numpy as np
import pytest

pytest.importorskip("distributed")

from ddmpc.adapters.cli import main  # noqa: E402
from ddmpc.config import load_scenario  # noqa: E402
from ddmpc.evaluation.perturb import perturb  # noqa: E402
from ddmpc.evaluation.sweep import run_one, sweep  # noqa: E402


def test_perturbations_are_seeded_and_bounded():
    base = load_scenario("sine")
    a, da = perturb(base, "default", 3)
    b, db = perturb(base, "default", 3)
    c, dc = perturb(base, "default", 4)
    assert da == db and da != dc
    assert 0.9 <= a.plant.wheel_base_scale <= 1.1 and 0.9 <= a.plant.wheel_radius_scale <= 1.1
    assert a.plant.delay_steps in (1, 2)
    assert np.all(np.abs(np.subtract(a.initial_state, base.initial_state)) <= [0.1, 0.1, 0.2])
    assert perturb(base, "none", 1)[0].plant == base.plant


@pytest.mark.slow
def test_delay_compensation_rescues_a_two_step_delay():
    # seed 0 of 'delay' draws 2 steps
    assert perturb(load_scenario("circle"), "delay", 0)[1]["delay_steps"] == 2
    bad = run_one("circle", "nmpc-rti", "delay", 0, compensate_delay=0)
    good = run_one("circle", "nmpc-rti", "delay", 0, compensate_delay=1)
    assert not bad["success"] and good["success"]
    assert good["late_max_cross_track_error_m"] < 0.2 * bad["late_max_cross_track_error_m"]


@pytest.mark.slow
def test_small_sweep_on_a_local_cluster(tmp_path):
    rows = sweep(["sine"], ["lmpc", "nmpc-rti"], "default", runs=3, workers=2, progress=False)
    assert len(rows) == 6
    assert {r["controller"] for r in rows} == {"lmpc", "nmpc-rti"}
    assert {r["seed"] for r in rows} == {0, 1, 2}
    assert all(r["success"] for r in rows), [(r["controller"], r["seed"]) for r in rows if not r["success"]]
    # the same seed gives the same perturbation and the same result
    again = run_one("sine", "lmpc", "default", 1)
    first = next(r for r in rows if r["controller"] == "lmpc" and r["seed"] == 1)
    assert again["rms_cross_track_error_m"] == pytest.approx(first["rms_cross_track_error_m"], abs=1e-12)


@pytest.mark.slow
def test_sweep_cli_with_an_existing_scheduler(tmp_path, capsys):
    from dask.distributed import LocalCluster

    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    try:
        out = tmp_path / "runs.parquet"
        assert main(["sweep", "line", "--controllers", "lmpc", "--runs", "2", "--scheduler",
                     cluster.scheduler_address, "--out", str(out), "--quiet"]) == 0
        import pandas as pd

        frame = pd.read_parquet(out)
        assert len(frame) == 2 and set(frame["scenario"]) == {"line"}
        assert {"success", "seed", "rms_cross_track_error_m", "wheel_base_scale"} <= set(frame.columns)
    finally:
        cluster.close()


@pytest.mark.parametrize("argv, expected", [
    (["sweep", "sine", "--controllers", "magic"], "--controllers: unknown 'magic'"),
    (["sweep", "sine", "--perturb", "chaos"], "--perturb: must be one of"),
    (["sweep", "sine", "--scheduler", "localhost"], "--scheduler: must be an address"),
    (["sweep", "nowhere"], "scenario: 'nowhere' is neither a built-in"),
    (["sweep"], "sweep: give SCENARIO names or --nav"),
    (["sweep", "sine", "--resume"], "--resume: needs --out"),
    (["sweep", "sine", "--out", "rows.txt"], "--out: must end in .csv, .jsonl, .parquet"),
    (["sweep", "sine", "--run-time-limit", "0"], "--run-time-limit"),
    (["sweep", "sine", "--retries", "99"], "--retries"),
    (["sweep", "sine", "--workers", "100000"], "--workers"),
    (["sweep", "--nav", "nowhere.json"], "--nav: must be a BARN file"),
    (["sweep", "--nav", "NAV:abc"], "--nav: WORLDS must be N or N-M"),
    (["sweep", "--nav", "NAV:5-2"], "--nav: WORLDS must be an increasing range"),
    (["sweep", "--nav", "NAV:0-100000"], "--nav:"),
    (["sweep", "--nav", "NAV", "--controllers", "nmpc-ms,lmpc-closed-form"], "--controllers:"),
    (["sweep", "--nav", "NAV", "--hacks", "turbo"], "--hacks: unknown hack"),
    (["tune", "sine", "--holdout", "nowhere"], "scenario: 'nowhere' is neither a built-in"),
    (["tune", "sine", "--scheduler", "localhost"], "--scheduler: must be an address"),
])
def test_sweep_cli_bad_input(argv, expected, capsys, tmp_path):
    """Each refused before any worker starts: exit 2, one line naming the option."""
    nav = tmp_path / "barn.json"
    nav.write_text('{"worlds": [{"no": "fields"}]}')
    argv = [a.replace("NAV", str(nav)) for a in argv]
    try:
        code = main(argv if argv[0] == "tune" else argv + ["--quiet"])
    except SystemExit as exc:          # the parser's own checks (ranges)
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err


@pytest.mark.slow
def test_weight_tuning_in_parallel_improves_the_cost_and_reports_held_out_scenarios():
    """Two generations of differential evolution on a 2-worker LocalCluster find weights better
    than the defaults on the tuning scenario, and report both on a scenario not tuned on."""
    from ddmpc.evaluation.tuning import tune_weights

    result = tune_weights(["line"], "lmpc", max_evaluations=40, holdout=["circle"], workers=2)
    assert result["evaluations"] == 41                    # the start, then 2 generations of 20
    assert result["best_cost"] < result["start_cost"] and result["improvement"] > 0.0
    assert result["holdout"] == ["circle"]
    assert result["holdout_start_cost"] > 0 and result["holdout_best_cost"] > 0
    again = tune_weights(["line"], "lmpc", max_evaluations=40, workers=1)
    assert again["best_weights"] == result["best_weights"]      # seeded: the same with 1 worker


def _tiny_dynabarn(path):
    """A DynaBARN-format file with world 300: an empty arena, one cylinder crossing far ahead."""
    import json

    world = {"index": 300, "start": [0.0, 0.0, 0.0], "goal": [4.0, 0.0],
             "walls": [{"center": [-1.0, 0.0], "size": [0.2, 4.0]}],
             "movers": [{"radius_m": 0.3, "period_s": 40.0, "keyframes": [[0.0, 8.0, -5.0], [40.0, 8.0, 35.0]]}]}
    path.write_text(json.dumps({"worlds": [world]}))
    return path


@pytest.mark.slow           # a navigation with the tracker on the batch engine: half a minute
def test_a_navigation_sweep_runs_a_dynabarn_world_with_its_movers(tmp_path, capsys):
    """``sweep --nav DYNABARN.json`` runs the file's worlds by their index, with the laser and the
    movers tracked (its row has the movers' metrics); without the laser it is refused naming --sensing."""
    import json

    nav = _tiny_dynabarn(tmp_path / "dyn.json")
    out = tmp_path / "rows.jsonl"
    assert main(["sweep", "--nav", str(nav), "--sensing", "none", "--quiet"]) == 2
    assert "--sensing: a DynaBARN file" in capsys.readouterr().err
    assert main(["sweep", "--nav", str(nav), "--sensing", "lidar", "--controllers", "nmpc-rti", "--workers", "1",
                 "--out", str(out), "--quiet"]) == 0
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(rows) == 1 and rows[0]["world"] == 300 and rows[0]["status"] == "ok"
    assert rows[0]["movers_count"] == 1 and rows[0]["movers_tracking"] is True and rows[0]["level"] == "easy"
