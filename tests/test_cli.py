"""The command line: runs, writes the promised keys, and rejects bad input with exit code 2."""

import json
import subprocess
import sys

import pytest

from ddmpc.adapters.cli import main

REQUIRED_KEYS = {"rms_cross_track_error_m", "max_cross_track_error_m", "rms_tracking_error_m",
                 "final_position_error_m", "max_abs_wheel_speed_mps", "wheel_speed_violations",
                 "step_time_ms", "solve_time_ms", "solver_failures", "steps", "rms_linear_jerk",
                 "rms_angular_jerk", "safety_clips", "solver_max_iter", "max_abs_planned_wheel_speed_mps",
                 "time_to_goal_s"}


@pytest.mark.slow
def test_run_writes_metrics_plot_and_animation(tmp_path, capsys):
    out = tmp_path / "m.json"
    rc = main(["run", "sine", "--duration", "3", "--json", str(out), "--plot", str(tmp_path / "p.png"),
               "--animate", str(tmp_path / "a.gif")])
    assert rc == 0
    metrics = json.loads(out.read_text())
    assert REQUIRED_KEYS <= set(metrics)
    assert set(metrics["step_time_ms"]) == {"median", "p95", "max"}
    assert metrics["steps"] == 30
    assert (tmp_path / "p.png").stat().st_size > 10_000
    assert (tmp_path / "a.gif").read_bytes()[:3] == b"GIF"
    assert "RMS cross-track error" in capsys.readouterr().out


def test_options_override_the_scenario(tmp_path):
    out = tmp_path / "m.json"
    assert main(["run", "sine", "--controller", "lmpc-unconstrained", "--horizon", "7", "--dt", "0.05",
                 "--duration", "1", "--robot", "waffle", "--json", str(out), "--quiet"]) == 0
    m = json.loads(out.read_text())
    assert m["controller"] == "lmpc-unconstrained" and m["steps"] == 20 and m["robot"] == "waffle"


def test_list_shows_scenarios_controllers_robots(capsys):
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    for word in ("sine", "circle", "lmpc", "lmpc-unconstrained", "burger", "jackal"):
        assert word in text


BAD_FILES = {
    "negative amplitude": ("reference: {type: sine, amplitude_m: -1}\n", "reference.amplitude_m: must be > 0, got -1"),
    "unknown key": ("dt_s: 0.1\nwheels: 3\n", "scenario.wheels: unknown key"),
    "unknown reference": ("reference: {type: spiral}\n", "reference.type: must be one of"),
    "zero horizon": ("controller: {horizon: 0}\nreference: {type: sine}\n", "controller.horizon: must be >= 1"),
    "huge horizon": ("controller: {horizon: 100000}\nreference: {type: sine}\n", "controller.horizon: must be <= 1000"),
    "nan dt": ("dt_s: .nan\nreference: {type: sine}\n", "dt_s: must be finite"),
    "string dt": ("dt_s: fast\nreference: {type: sine}\n", "dt_s: must be a number"),
    "short state": ("initial_state: [0, 0]\nreference: {type: sine}\n", "initial_state: must have 3 numbers"),
    "bad robot": ("robot: roomba\nreference: {type: sine}\n", "robot: unknown preset 'roomba'"),
    "negative wheel base": ("robot: {wheel_base_m: -0.1}\nreference: {type: sine}\n", "robot.wheel_base_m: must be >= 0.01"),
    "no reverse at all": ("robot: {max_reverse_speed_mps: 0}\nreference: {type: sine}\n",
                          "robot.max_reverse_speed_mps: must be >= 0.001"),
    "bad weights": ("controller: {weights: {q: [1, 2]}}\nreference: {type: sine}\n", "controller.weights.q: must have 3 numbers"),
    "bad controller": ("controller: {type: magic}\nreference: {type: sine}\n", "controller.type: must be one of"),
    "bad plant": ("plant: {delay_steps: -2}\nreference: {type: sine}\n", "plant.delay_steps: must be >= 0"),
    "point needs goal": ("tracking: {mode: point}\n", "tracking.goal: required"),
    "lmpc point": ("tracking: {mode: point, goal: [1, 1, 0]}\n", "tracking.mode: 'point' needs a nonlinear"),
    "missing csv": ("reference: {type: csv, file: nowhere.csv}\n", "reference.file: cannot read"),
    "waypoints short": ("reference: {type: waypoints, points: [[0, 0]]}\n", "reference.points"),
    "not a mapping": ("- 1\n- 2\n", "scenario: must be a mapping"),
    "bad yaml": ("reference: {type: sine\n", "scenario: not valid YAML"),
    "empty": ("", "is empty"),
    "duration shorter than dt": ("duration_s: 0.01\nreference: {type: sine}\n", "duration_s: must be at least dt_s"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scenario_file_exits_2_naming_the_field(case, tmp_path, capsys):
    text, expected = BAD_FILES[case]
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    assert main(["run", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err
    assert "\n" not in err and "Traceback" not in err


def test_binary_junk_exits_2(tmp_path, capsys):
    f = tmp_path / "junk.yaml"
    f.write_bytes(bytes(range(256)) * 4)
    assert main(["run", str(f), "--quiet"]) == 2
    assert "scenario:" in capsys.readouterr().err


@pytest.mark.parametrize("argv, expected", [
    (["run", "sine", "--horizon", "0"], "--horizon: must be in [1, 1000]"),
    (["run", "sine", "--dt", "-1"], "--dt: must be a finite number > 0"),
    (["run", "sine", "--dt", "nan"], "--dt: must be a finite number > 0"),
    (["run", "sine", "--controller", "magic"], "--controller: invalid choice"),
    (["run", "no-such-scenario"], "scenario: 'no-such-scenario' is neither a built-in"),
    (["run", "sine", "--seed", "-3"], "--seed: must be >= 0"),
    (["bench", "loop", "--sensing", "lidar"], "--sensing: only the nav suite has a sensing variant"),
    (["bench", "loop", "--workers", "2"], "--workers: only the nav suite runs on the batch engine"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--lidar", "jackal"], "--sensing: the --lidar* options"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--sensing", "lidar", "--prior-map", "no.yaml"],
     "--prior-map: no such file"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--robot", "tiago", "--sensing", "lidar"],
     "--lidar: the tiago has no laser of its own"),
    (["navigate", "--map", "examples/maps/corner.txt", "--latency", "fixed"], "--latency-s: needed with --latency fixed"),
    (["navigate", "--map", "examples/maps/corner.txt", "--latency-s", "0.1"], "--latency-s: needs --latency fixed"),
    (["navigate", "--map", "examples/maps/corner.txt", "--latency", "fixed", "--latency-s", "11"],
     "--latency-s: must be in [0, 10]"),
    (["bench", "loop", "--latency", "none"], "--suite, --localisation, --map: only the nav suite has them"),
    (["bench", "loop", "--suite", "dynabarn"], "--suite, --localisation, --map: only the nav suite has them"),
    (["bench", "nav", "--suite", "dynabarn", "--plant", "mujoco"], "--suite: dynabarn always runs the laser"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--add-mover", "1,2,3,4"], "--add-mover"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--add-mover", "1,2,0,0,-1"], "--add-mover: position within"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--add-mover", "1,2,30,0,0.3"], "--add-mover: position within"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--tracking"], "--tracking: needs the laser"),
    (["bench", "nav", "--worlds", "5-2"], "--worlds: a range must run upwards"),
    (["bench", "loop", "--map", "w.json"], "--map: only the nav suite has them"),
    (["bench", "nav", "--suite", "dynabarn", "--map", "w.json"], "--map: only the barn suite takes a file"),
    (["bench", "nav", "--seeds", "0,1"], "--seeds: only the dynabarn suite"),
    (["bench", "nav", "--suite", "dynabarn", "--seeds", "0,0"], "--seeds: must be 1 to 100 distinct seeds"),
    (["bench", "nav", "--suite", "dynabarn", "--seeds", ",".join(map(str, range(101)))], "--seeds: must be 1 to 100"),
    (["bench", "nav", "--suite", "dynabarn", "--seeds", "-1"], "--seeds: each seed must be in [0, 2^31)"),
    (["bench", "nav", "--suite", "dynabarn", "--seeds", "one"], "--seeds: must be whole numbers"),
    (["bench", "nav", "--map", "/no/such/worlds.json"], "--map: map: cannot read '/no/such/worlds.json' (no such file)"),
    (["bench", "nav", "--map", "examples/maps/rooms.txt"], "--map: map: 'examples/maps/rooms.txt' is not a BARN"),
    (["worlds", "--out", "w.json", "--count", "0"], "--count: must be in [1, 10000]"),
    (["worlds", "--out", "w.json", "--count", "10001"], "--count: must be in [1, 10000]"),
    (["worlds", "--out", "w.json", "--seed", "-1"], "--seed: must be in [0, 9223372036854775807]"),
    (["worlds", "--out", "w.json", "--seed", str(2 ** 63)], "--seed: must be in [0, 9223372036854775807]"),
    (["worlds", "--count", "3"], "--out"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--max-turn-rate", "0"], "--max-turn-rate: must be"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--max-turn-rate", "1e9"], "--max-turn-rate: must be in"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--max-reverse-speed", "0"], "--max-reverse-speed: must be"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--max-reverse-speed", "1e9"], "--max-reverse-speed: must be in"),
    (["navigate", "--map", "examples/maps/rooms.txt", "--max-reverse-speed", "nan"], "--max-reverse-speed: must be"),
])
def test_bad_options_exit_2(argv, expected, capsys):
    with pytest.raises(SystemExit) as exc:
        rc = main(argv)
        raise SystemExit(rc)
    assert exc.value.code == 2
    assert expected in capsys.readouterr().err


def test_navigate_hands_the_reverse_bound_to_the_stack(monkeypatch):
    """``--max-reverse-speed`` reaches the NavConfig the run is given (what the stack does with it
    is tests/control's and tests/adapters/test_one_stack's); without it the robot's own."""
    import ddmpc.navigation

    class Stop(BaseException):      # past the CLI's own error handling
        pass

    given = []

    def spy(grid, start, goal, robot, cfg, **kw):
        given.append(cfg)
        raise Stop

    monkeypatch.setattr(ddmpc.navigation, "navigate", spy)
    for extra in (["--max-reverse-speed", "0.05"], []):
        with pytest.raises(Stop):
            main(["navigate", "--map", "examples/maps/rooms.txt", "--quiet", *extra])
    assert [c.max_reverse_speed_mps for c in given] == [0.05, None]


def test_navigate_takes_the_turn_rate_bound(tmp_path):
    """``--max-turn-rate``: the controller turns no faster (the burger's own bound is 2.84 rad/s),
    so the corner takes longer; an out-of-range value is refused above."""
    base = ["navigate", "--map", "examples/maps/corner.txt", "--latency", "fixed", "--latency-s", "0.01", "--quiet"]
    times = {}
    for extra in ((), ("--max-turn-rate", "0.3")):
        out = tmp_path / f"m{len(extra)}.json"
        assert main([*base, *extra, "--json", str(out)]) == 0
        m = json.loads(out.read_text())
        assert m["success"], m
        times[extra] = m["time_to_goal_s"]
    assert times[("--max-turn-rate", "0.3")] > times[()] + 1.0, times


def test_navigate_reports_the_latency_it_applied(tmp_path):
    """``--latency fixed``: every command takes effect 80 ms after its tick, and the metrics say so;
    the default is the measured computation time."""
    out = tmp_path / "m.json"
    base = ["navigate", "--map", "examples/maps/corner.txt", "--time-limit", "2", "--quiet", "--json", str(out)]
    assert main([*base, "--latency", "fixed", "--latency-s", "0.08"]) == 0
    m = json.loads(out.read_text())
    assert m["latency"] == "fixed 0.08 s"
    assert m["latency_ms"] == pytest.approx({"median": 80.0, "p95": 80.0, "max": 80.0})
    assert main(base) == 0
    m = json.loads(out.read_text())
    assert m["latency"] == "measured" and 0.0 < m["latency_ms"]["median"] <= m["latency_ms"]["max"]


@pytest.mark.slow
def test_console_entry_point_runs_as_a_module():
    proc = subprocess.run([sys.executable, "-m", "ddmpc", "run", "sine", "--duration", "1", "--quiet",
                           "--json", "-"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["steps"] == 10


def test_builtin_circle_ends_its_three_laps_on_the_reference():
    from ddmpc.config import load_scenario
    from ddmpc.metrics import compute_metrics
    from ddmpc.runner import run_scenario

    m = compute_metrics(run_scenario(load_scenario("circle")))
    assert m["finished"] and m["final_position_error_m"] < 0.02
    assert 125.0 < m["time_to_goal_s"] <= 130.0


def test_plant_shorthand_and_the_long_form_are_the_same(tmp_path):
    from ddmpc.config import load_scenario

    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("reference: {type: sine}\nplant: mujoco\n")
    b.write_text("reference: {type: sine}\nplant: {model: mujoco}\n")
    assert load_scenario(str(a)).plant == load_scenario(str(b)).plant
    assert load_scenario(str(a)).plant.model == "mujoco"


@pytest.mark.parametrize("text, field", [
    ("reference: {type: sine, amplitude_m: 1.0e+12}\n", "reference.amplitude_m"),
    ("reference: {type: circle, radius_m: 5000.0, laps: 1000}\n", "reference"),
    ("reference: {type: line, length_m: 1.0e+9}\n", "reference.length_m"),
    ("reference: {type: sine, origin: [1.0e+300, 0]}\n", "reference.origin"),
    ("reference: {type: sine}\nduration_s: 90000\ndt_s: 0.01\n", "duration_s"),
    ("reference: {type: sine}\nduration_s: 50000\ncontroller: {horizon: 1000}\n", "duration_s"),
])
def test_every_size_a_file_can_set_is_bounded(tmp_path, capsys, text, field):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    assert main(["run", str(path), "--quiet"]) == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and line.startswith(f"ddmpc: error: {field}")


@pytest.mark.slow
def test_warmup_compiles_the_kernels_into_the_cache(tmp_path):
    """``ddmpc warmup`` on an empty numba cache (``NUMBA_CACHE_DIR``): each path's kernels are
    compiled and written there (57 of them here: the compiled controller step and its condensing,
    the reference window, the plant, the laser, the map, the planner, the tracker, the localiser,
    the Riccati solver)."""
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-m", "ddmpc", "warmup"], capture_output=True, text=True, env=env,
                          timeout=280)
    assert proc.returncode == 0, proc.stderr
    assert "kernels compiled and cached" in proc.stdout
    cached = {p.name.split("-")[0] for p in tmp_path.rglob("*.nbi")}
    for kernel in ("compiled_step.rti_step", "condensing.condense_into", "kernels.path_window",
                   "kernels.waypoint_scale", "kernels.travel_and_turn", "laser._cast", "occupancy._integrate",
                   "search._astar", "tracking._kf_predict", "localisation._search", "riccati.solve_tracking_qp"):
        assert kernel in cached, kernel
    assert len(cached) >= 45
    # and the next process loads them: the compiled step calls C through addresses passed as
    # integers, so its cached code holds none of the first process's (that one would crash here)
    code = ("import json; from ddmpc.control import compiled_step as cs; from ddmpc.control.rti import RealTimeNmpc; "
            "from ddmpc.control.lmpc import LmpcConfig; from ddmpc.model import preset; "
            "c = RealTimeNmpc(preset('burger'), LmpcConfig(horizon=10, dt_s=0.1, compiled_step=True)); c.warm_up(); "
            "print(json.dumps([sum(cs.rti_step.stats.cache_hits.values()), sum(cs.rti_step.stats.cache_misses.values())]))")
    hits, misses = json.loads(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                             check=True, timeout=120).stdout)
    assert hits > 0 and misses == 0
