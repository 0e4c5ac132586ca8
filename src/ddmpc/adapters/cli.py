"""The ``ddmpc`` command line. Parses, loads, runs, writes: no control logic lives here."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ddmpc.config import ConfigError, builtin_scenarios, load_scenario
from ddmpc.model import PRESETS

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse that reports errors as one line and exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        # an argument may hold a line break; the message stays one line
        one_line = message.replace("\r", "\\r").replace("\n", "\\n")
        sys.stderr.write(f"ddmpc: error: {one_line}\n")
        raise SystemExit(2)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 1 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"must be in [1, 1000], got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _float_in(lo: float, hi: float):
    """A number in ``[lo, hi]``: every size a user can set has a bound."""
    def parse(text: str) -> float:
        value = _positive_float(text)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo:g}, {hi:g}], got {text!r}")
        return value

    return parse


def _int_in(lo: int, hi: int):
    """An integer in ``[lo, hi]``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}], got {value}")
        return value

    return parse


def _floats(count: int):
    def parse(text: str) -> list[float]:
        parts = text.split(",")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {count} comma-separated numbers, got {text!r}") from None
        if len(values) != count or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"must be {count} comma-separated finite numbers, got {text!r}")
        return values

    return parse


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _build_parser() -> argparse.ArgumentParser:
    from ddmpc.control.registry import CONTROLLERS

    parser = _Parser(prog="ddmpc", description="Model predictive control for differential-drive robots.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run a scenario in closed loop and report metrics")
    run.add_argument("scenario", help="built-in scenario name (see 'ddmpc list') or a YAML file")
    run.add_argument("--controller", choices=list(CONTROLLERS), help="controller name (overrides the file)")
    run.add_argument("--robot", choices=list(PRESETS), help="robot preset (overrides the file)")
    run.add_argument("--horizon", type=_positive_int, help="prediction horizon N (steps)")
    run.add_argument("--dt", type=_positive_float, help="control period (s)")
    run.add_argument("--duration", type=_positive_float, help="run length (s)")
    run.add_argument("--seed", type=_seed, help="seed for every random draw (noise)")
    run.add_argument("--plant", choices=["kinematic", "mujoco"], help="simulated robot: kinematic or MuJoCo physics")
    run.add_argument("--plot", metavar="FILE", help="write the summary figure (PNG, PDF, SVG)")
    run.add_argument("--animate", metavar="FILE", help="write an animated GIF of the run")
    run.add_argument("--json", metavar="FILE", help="write the metrics as JSON ('-' for stdout)")
    run.add_argument("--render", metavar="FILE.gif", help="with --plant mujoco: an offscreen-rendered GIF of "
                     "the physics simulation (uses MUJOCO_GL=egl unless set)")
    run.add_argument("--bag", metavar="FILE.mcap", help="write odometry, commands, plan and predictions as a "
                     "ROS 2 bag (MCAP; needs the 'bags' extra)")
    _live_options(run)
    run.add_argument("--quiet", action="store_true", help="no table, no progress bar")

    sub.add_parser("list", help="list scenarios, controllers and robots")

    nav = sub.add_parser("navigate", help="plan and drive through a map (ASCII, PNG, .npy or BARN JSON)")
    nav.add_argument("--map", required=True, metavar="FILE", help="map file")
    nav.add_argument("--world", type=_seed, help="world index of a BARN-format file")
    nav.add_argument("--cell-size", type=_float_in(0.01, 100.0), default=1.0, metavar="M",
                     help="cell size of ASCII/PNG/.npy maps (m, default 1)")
    nav.add_argument("--start", type=_floats(3), metavar="X,Y,THETA", help="start pose (default: the map's)")
    nav.add_argument("--goal", type=_floats(2), metavar="X,Y", help="goal position (default: the map's)")
    nav.add_argument("--robot", choices=list(PRESETS), help="robot preset (default: jackal for BARN, else burger)")
    nav.add_argument("--controller", default="nmpc-rti", choices=["nmpc-rti", "nmpc-ms", "lmpc", "pure-pursuit"])
    nav.add_argument("--hacks", default="all", metavar="LIST|all|none",
                     help="comma list of resolution, corrective, adaptive (default all)")
    nav.add_argument("--no-obstacle-avoidance", action="store_true", help="drop the MPC's obstacle constraints")
    nav.add_argument("--sensing", default="none", choices=["none", "lidar"],
                     help="none: the map is known (default); lidar: the robot sees with a laser and maps online")
    nav.add_argument("--lidar", default=None, choices=["jackal", "burger"],
                     help="laser preset (default: the robot's, jackal for the Jackal, burger otherwise)")
    nav.add_argument("--lidar-range", type=_float_in(0.2, 1000.0), metavar="M", help="laser maximum range (m)")
    nav.add_argument("--lidar-beams", type=_int_in(2, 20_000), metavar="N", help="laser beams")
    nav.add_argument("--lidar-fov", type=_float_in(1.0, 360.0), metavar="DEG", help="laser field of view (degrees)")
    nav.add_argument("--lidar-rate", type=_float_in(0.1, 1000.0), metavar="HZ", help="scans per second")
    nav.add_argument("--prior-map", metavar="FILE", help="with --sensing lidar: the map the robot starts with "
                     "(any --map format; default none, the world is unknown and planned as free)")
    nav.add_argument("--add-obstacle", type=_floats(3), action="append", default=[], metavar="X,Y,R",
                     help="a cylinder in the true world only (no map shows it); repeatable")
    nav.add_argument("--no-replan", action="store_true", help="with --sensing lidar: never re-plan (ablation)")
    nav.add_argument("--plant", default="kinematic", choices=["kinematic", "mujoco"],
                     help="simulated robot: kinematic, or MuJoCo physics (the Jackal skid-steers; obstacles are solid)")
    nav.add_argument("--render", metavar="FILE.gif", help="with --plant mujoco: a 3-D rendered GIF of the run "
                     "(robot, laser rays, obstacles, route)")
    nav.add_argument("--dt", type=_positive_float, help="control period (s)")
    nav.add_argument("--horizon", type=_positive_int, default=20, help="prediction horizon N")
    nav.add_argument("--time-limit", type=_positive_float, help="give up after this long (s)")
    nav.add_argument("--seed", type=_seed, default=0)
    nav.add_argument("--plot", metavar="FILE")
    nav.add_argument("--animate", metavar="FILE")
    nav.add_argument("--bag", metavar="FILE.mcap", help="write the run as a ROS 2 bag with /tf, the footprint and "
                     "the obstacles as markers (needs the 'bags' extra)")
    _live_options(nav)
    nav.add_argument("--json", metavar="FILE", help="write the metrics as JSON ('-' for stdout)")
    nav.add_argument("--quiet", action="store_true")

    sw = sub.add_parser("sweep", help="Monte Carlo robustness sweep, or navigation worlds, on Dask")
    sw.add_argument("scenarios", nargs="*", metavar="SCENARIO", help="built-in names or YAML files")
    sw.add_argument("--nav", metavar="FILE[:WORLDS]", help="sweep navigation worlds instead: a BARN file and a "
                    "range of its worlds, e.g. barn_0-149.json:0-149 (default: all)")
    sw.add_argument("--sensing", default="none", choices=["none", "lidar"], help="with --nav: the known map or the laser")
    sw.add_argument("--hacks", default="all", help="with --nav: all, none or a comma list")
    sw.add_argument("--controllers", default="nmpc-rti", metavar="LIST", help="comma list of controller names")
    sw.add_argument("--perturb", default="default", metavar="SET",
                    help="default, noise, slip, mismatch, delay, offset or none (see README)")
    sw.add_argument("--runs", type=_positive_int, default=20, help="seeded runs per scenario and controller")
    sw.add_argument("--seed", type=_seed, default=0, help="first perturbation seed")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler, e.g. tcp://127.0.0.1:8786 "
                    "(default: a LocalCluster)")
    sw.add_argument("--workers", type=_int_in(1, 256), default=2, help="LocalCluster worker processes")
    sw.add_argument("--compensate-delay", type=int, default=1, choices=range(0, 11), metavar="STEPS",
                    help="actuator delay the loop compensates (default 1)")
    sw.add_argument("--out", metavar="FILE", help="results, one row per run, written as each run finishes "
                    "(.csv, .jsonl, or .parquet: a folder of parts)")
    sw.add_argument("--resume", action="store_true", help="skip the runs already in --out")
    sw.add_argument("--run-time-limit", type=_float_in(0.1, 86_400), default=600.0, metavar="S",
                    help="a run past this is ended and recorded as a timeout (default 600 s)")
    sw.add_argument("--retries", type=_int_in(0, 20), default=2, help="restarts of a run whose worker died")
    sw.add_argument("--plot", metavar="FILE", help="error distributions per scenario and controller")
    sw.add_argument("--quiet", action="store_true")

    tune = sub.add_parser("tune", help="search controller weights over scenarios (SciPy differential evolution on Dask)")
    tune.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    tune.add_argument("--controller", default="nmpc-rti", choices=list(CONTROLLERS))
    tune.add_argument("--evaluations", type=_int_in(1, 100_000), default=60,
                      help="closed-loop evaluations (whole generations of 20)")
    tune.add_argument("--holdout", default="", metavar="LIST",
                      help="comma list of scenarios not tuned on, to report the weights on")
    tune.add_argument("--workers", type=_int_in(1, 256), default=2, help="LocalCluster worker processes")
    tune.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler (default: a LocalCluster)")
    tune.add_argument("--seed", type=_seed, default=0, help="seed of the search")
    tune.add_argument("--json", metavar="FILE")

    st = sub.add_parser("study", help="what one or two MPC settings do to tracking, effort and cost")
    st.add_argument("scenario", metavar="SCENARIO", help="built-in name or YAML file")
    st.add_argument("--vary", action="append", required=True, metavar="PARAM",
                    help="w4, w3, r (weight scales), horizon, control-horizon or dt; once or twice")
    st.add_argument("--values", action="append", required=True, metavar="LIST",
                    help="comma list of values, one --values per --vary")
    st.add_argument("--controller", choices=list(CONTROLLERS), help="controller name (overrides the file)")
    st.add_argument("--seeds", type=_int_in(1, 100), default=1, help="seeded runs per value")
    st.add_argument("--perturb", default="none", metavar="SET", help="perturbations drawn per seed (as sweep)")
    st.add_argument("--workers", type=_int_in(1, 256), default=2, help="LocalCluster worker processes")
    st.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler (default: a LocalCluster)")
    st.add_argument("--plot", metavar="FILE")
    st.add_argument("--json", metavar="FILE")
    st.add_argument("--quiet", action="store_true")

    bench = sub.add_parser("bench", help="benchmarks")
    bench.add_argument("suite", choices=["tracking", "lmpc", "nav", "physics", "soak", "ipopt", "loop", "batch"], help="benchmark suite")
    bench.add_argument("--json", metavar="FILE", help="write the results as JSON")
    bench.add_argument("--sensing", default="none", choices=["none", "lidar"],
                       help="nav: also run BARN with the Jackal's laser and no map, beside the known map")
    bench.add_argument("--workers", type=_int_in(1, 256), default=1,
                       help="nav: run the BARN worlds on the batch engine with this many worker processes "
                            "(default 1: in this process, so that the step timings are not shared with other runs)")
    bench.add_argument("--plant", default="kinematic", choices=["kinematic", "mujoco"],
                       help="nav: also run BARN on the MuJoCo Jackal (skid-steer, solid cylinders), beside the "
                            "kinematic plant, and compare them world by world")
    return parser


def _scenario_with_overrides(args):
    """The scenario with the command line's options merged in (validated like the file)."""
    controller = {k: v for k, v in (("type", args.controller), ("horizon", args.horizon)) if v is not None}
    overrides = {k: v for k, v in (("robot", args.robot), ("dt_s", args.dt), ("duration_s", args.duration),
                                   ("seed", args.seed)) if v is not None}
    if controller:
        overrides["controller"] = controller
    if args.plant is not None:
        overrides["plant"] = {"model": args.plant}
    return load_scenario(args.scenario, overrides)


def _print_table(scenario, metrics: dict) -> None:
    rows = [
        ("scenario", scenario.name),
        ("controller", metrics["controller"]),
        ("robot", scenario.robot.name),
        ("steps", metrics["steps"]),
    ]
    for key, label, scale, unit in [
        ("rms_cross_track_error_m", "RMS cross-track error", 100, "cm"),
        ("max_cross_track_error_m", "max cross-track error", 100, "cm"),
        ("rms_tracking_error_m", "RMS tracking error", 100, "cm"),
        ("rms_heading_error_rad", "RMS heading error", 180 / math.pi, "deg"),
        ("final_position_error_m", "final position error", 100, "cm"),
        ("max_abs_wheel_speed_mps", "max |wheel speed|", 1, "m/s"),
        ("rms_linear_jerk", "RMS linear jerk", 1, "m/s^3"),
        ("rms_angular_jerk", "RMS angular jerk", 1, "rad/s^3"),
    ]:
        if key in metrics:
            rows.append((label, f"{metrics[key] * scale:.4g} {unit}"))
    rows.append(("wheel bound violations (solver)", metrics["wheel_speed_violations"]))
    rows.append(("safety clips", metrics["safety_clips"]))
    st, so = metrics["step_time_ms"], metrics["solve_time_ms"]
    rows.append(("step time (whole tick) median/p95/max", f"{st['median']:.3f} / {st['p95']:.3f} / {st['max']:.3f} ms"))
    rows.append(("solve time (controller) median/p95/max", f"{so['median']:.3f} / {so['p95']:.3f} / {so['max']:.3f} ms"))
    rows.append(("solver failures (fallbacks)", metrics["solver_failures"]))
    rows.append(("solver iteration limit (MAX_ITER)", metrics["solver_max_iter"]))
    width = max(len(r[0]) for r in rows)
    for label, value in rows:
        print(f"  {label:<{width}}  {value}")


def _live_options(parser) -> None:
    parser.add_argument("--foxglove", metavar="[HOST:]PORT", help="stream the run live to Foxglove (a WebSocket "
                        "server, 127.0.0.1 unless HOST is given; needs the 'live' extra)")
    parser.add_argument("--realtime", action="store_true", help="pace the run at wall-clock speed (to watch it)")


def _live_view(args, dt_s: float, **kwargs):
    """The live view the options ask for, or None."""
    if args.realtime and not args.foxglove:
        raise ConfigError("--realtime: needs --foxglove (there is nothing to watch otherwise)")
    if not args.foxglove:
        return None
    try:
        from ddmpc.adapters.live import LiveView, parse_address
    except ImportError:
        raise ConfigError("--foxglove: needs the 'live' extra (pip install 'ddmpc[live]')") from None
    try:
        parse_address(args.foxglove)
    except ValueError as exc:                 # names the option already
        raise ConfigError(str(exc)) from None
    try:
        return LiveView(args.foxglove, dt_s, realtime=args.realtime, **kwargs)
    except (RuntimeError, OSError) as exc:    # e.g. the port in use
        raise ConfigError(f"--foxglove: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None


def _cmd_run(args) -> int:
    from tqdm import tqdm

    from ddmpc.metrics import compute_metrics
    from ddmpc.runner import build_loop

    scenario = _scenario_with_overrides(args)
    if args.render:
        if scenario.plant.model != "mujoco":
            raise ConfigError("--render: needs the physics plant (--plant mujoco or plant.model: mujoco)")
        import os

        os.environ.setdefault("MUJOCO_GL", "egl")   # must precede the first import of mujoco
    try:
        loop = build_loop(scenario)
    except ValueError as exc:         # a bound of the loop or the plant, naming its field
        raise ConfigError(str(exc)) from None
    frames: list = []
    every = max(1, int(round(0.1 / scenario.dt_s)))   # 10 frames per simulated second

    def capture():
        if args.render and loop._k % every == 0:
            frames.append(loop.plant.render())

    live = _live_view(args, scenario.dt_s, path=loop.tracking.path,
                      radius_m=scenario.robot.footprint_radius_m)
    # tqdm's delay keeps short runs silent: the bar appears only after 2 s.
    try:
        with tqdm(total=loop.n_steps, desc=scenario.name, unit="step", delay=2.0, leave=False,
                  disable=args.quiet, file=sys.stderr) as bar:
            result = loop.run(seed=scenario.seed, progress=lambda: (bar.update(), capture()),
                              on_step=live.step if live is not None else None)
    finally:
        if live is not None:
            live.close()
    metrics = compute_metrics(result)
    metrics["scenario"] = scenario.name
    metrics["robot"] = scenario.robot.name
    if not args.quiet:
        _print_table(scenario, metrics)
    if args.json:
        text = json.dumps(_json_ready(metrics), indent=2, allow_nan=False)
        if args.json == "-":
            print(text)
        else:
            _write(args.json, text)
    if args.plot:
        from ddmpc.adapters.plots import plot_run

        _ensure_parent(args.plot)
        plot_run(result, title=f"{scenario.name}: {metrics['controller']} on {scenario.robot.name}").savefig(
            args.plot, dpi=120)
    if args.animate:
        from ddmpc.adapters.plots import animate_run

        _ensure_parent(args.animate)
        animate_run(result, args.animate)
    if args.render:
        from PIL import Image

        _ensure_parent(args.render)
        images = [Image.fromarray(f) for f in frames]
        images[0].save(args.render, save_all=True, append_images=images[1:], duration=100, loop=0)
    if args.bag:
        try:
            from ddmpc.adapters.bag import write_run_bag
        except ImportError:
            raise ConfigError("--bag: needs the 'bags' extra (pip install 'ddmpc[bags]')") from None
        _ensure_parent(args.bag)
        write_run_bag(result, args.bag)
    return 0


def _json_ready(obj):
    """JSON has no NaN or inf: write them as null."""
    if isinstance(obj, dict):
        return {k: _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _ensure_parent(path: str) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)


def _write(path: str, text: str) -> None:
    _ensure_parent(path)
    Path(path).write_text(text + "\n", encoding="utf-8")


def _cmd_list(_args) -> int:
    from ddmpc.control.registry import controller_descriptions

    print("scenarios:")
    for name, path in sorted(builtin_scenarios().items()):
        import yaml

        desc = (yaml.safe_load(path.read_text()) or {}).get("description", "")
        print(f"  {name:<20} {desc}")
    print("controllers:")
    for name, desc in controller_descriptions().items():
        print(f"  {name:<20} {desc}")
    print("robots:")
    for name, r in PRESETS.items():
        print(f"  {name:<20} wheel base {r.wheel_base_m:g} m, wheel radius {r.wheel_radius_m:g} m, "
              f"|wheel| <= {r.max_wheel_speed_mps:g} m/s, |omega| <= {r.max_angular_speed_radps:g} rad/s")
    return 0


#: the navigation config's field paths and the options of ``navigate`` that set them
_NAV_FLAGS = {"navigation.controller": "--controller", "navigation.hacks": "--hacks", "navigation.horizon": "--horizon",
              "navigation.dt_s": "--dt", "navigation.time_limit_s": "--time-limit", "sensing.mode": "--sensing"}


def _flag_error(exc: Exception) -> str:
    """A core error, its field path (``navigation.horizon: ...``) named as the option that sets it."""
    text = str(exc)
    field, sep, rest = text.partition(": ")
    return f"{_NAV_FLAGS[field]}: {rest}" if sep and field in _NAV_FLAGS else text


def _cmd_navigate(args) -> int:
    import dataclasses

    import numpy as np

    from ddmpc.model import preset
    from ddmpc.navigation import navigate, parse_hacks
    from ddmpc.navigation.tasks import task_config
    from ddmpc.planning import BarnWorld, MapError, PlanningError, load_map
    from ddmpc.sim import PlantConfig

    try:
        loaded = load_map(args.map, cell_size_m=args.cell_size, world=args.world)
        hacks = parse_hacks(args.hacks, "--hacks")
    except (MapError, ValueError) as exc:
        raise ConfigError(str(exc)) from None
    barn = isinstance(loaded, BarnWorld)
    grid = loaded.grid if barn else loaded
    robot = preset(args.robot or ("jackal" if barn else "burger"))
    if args.start is not None:
        start = np.array(args.start)
    elif barn:
        start = loaded.start_pose
    elif grid.start_cell is not None:
        start = np.array([*grid.cell_center(grid.start_cell), 0.0])
    else:
        raise ConfigError("--start: required, the map marks no start cell 'S'")
    if args.goal is not None:
        goal = np.array(args.goal)
    elif barn:
        goal = loaded.goal_xy
    elif grid.goal_cell is not None:
        goal = grid.cell_center(grid.goal_cell)
    else:
        raise ConfigError("--goal: required, the map marks no goal cell 'G'")
    sensing, prior, extra = _sensing_options(args, robot, grid, start, goal)
    if args.dt is not None and args.dt > 1.0:
        raise ConfigError(f"--dt: must be in (0, 1] s for navigation, got {args.dt:g}")
    if args.time_limit is not None and not 0.5 <= args.time_limit <= 1e5:
        raise ConfigError(f"--time-limit: must be in [0.5, 1e5] s, got {args.time_limit:g}")
    fields = {"controller": args.controller, "hacks": hacks, "horizon": args.horizon, "sensing": sensing,
              "obstacle_avoidance": not args.no_obstacle_avoidance, "plant": PlantConfig(model=args.plant)}
    if args.dt:
        fields["dt_s"] = args.dt
    if barn:
        fields.update(goal_tolerance_m=loaded.goal_tolerance_m, time_limit_s=loaded.time_limit_s)
    if args.time_limit:
        fields["time_limit_s"] = args.time_limit
    try:      # the task's set-up (BARN's, or a map file's), the bench's on the physics plant too
        cfg = task_config("barn" if barn else "default", robot, **fields)
    except ValueError as exc:
        raise ConfigError(_flag_error(exc)) from None
    optimal = float(np.sum(np.hypot(*np.diff(loaded.path_xy, axis=0).T))) if barn else None
    render = _physics_render(args)
    live = _live_view(args, cfg.dt_s, grid=grid if not sensing.enabled else None)
    observers = [o for o in (live, render) if o is not None]
    try:
        result = navigate(grid, start, goal, robot, cfg, seed=args.seed, optimal_path_m=optimal, prior=prior,
                          extra_obstacles=extra, observer=_Observers(observers) if observers else None)
    except (PlanningError, ValueError) as exc:   # ValueError: a bound of the loop, naming its field
        raise ConfigError(_flag_error(exc)) from None
    finally:
        if live is not None:
            live.close()
    metrics = result.metrics
    if not args.quiet:
        rows = [("map", args.map + (f" world {args.world}" if barn else "")), ("robot", robot.name),
                ("controller", args.controller), ("hacks", "+".join(hacks) or "none"),
                ("sensing", args.sensing if not sensing.enabled else
                 f"lidar ({sensing.laser.name}, {sensing.laser.beams} beams, {sensing.laser.range_max_m:g} m, "
                 f"{sensing.laser.rate_hz:g} Hz), {'prior map' if prior is not None else 'no map'}, "
                 f"{metrics['replans']} re-plans"),
                ("plant", args.plant),
                ("result", "success" if metrics["success"] else ("COLLISION" if metrics["collided"] else "timeout")),
                ("time", f"{metrics['steps'] * cfg.dt_s:.2f} s"),
                ("path length", f"{metrics['path_length_m']:.2f} m"),
                ("RMS cross-track (to plan)", f"{metrics['rms_cross_track_error_m'] * 100:.2f} cm"),
                ("min clearance", f"{metrics['min_clearance_m'] * 100:.1f} cm"),
                ("RMS angular jerk", f"{metrics['rms_angular_jerk']:.2f} rad/s^3"),
                ("step time median", f"{metrics['step_time_ms']['median']:.3f} ms")]
        if metrics.get("contact"):
            c = metrics["contact"]
            rows.append(("contact", f"{c['obstacle']} at ({c['x_m']:.2f}, {c['y_m']:.2f}) m, t = {c['time_s']:.2f} s"))
        if "barn_score" in metrics:
            rows.append(("BARN score", f"{metrics['barn_score']:.3f}"))
        width = max(len(r[0]) for r in rows)
        for label, value in rows:
            print(f"  {label:<{width}}  {value}")
    if args.json:
        text = json.dumps(_json_ready(metrics), indent=2, allow_nan=False)
        print(text) if args.json == "-" else _write(args.json, text)
    if args.plot:
        from ddmpc.adapters.plots import plot_navigation, plot_sensing

        _ensure_parent(args.plot)
        figure = plot_sensing(result, grid) if result.perceiver is not None else plot_navigation(result, grid)
        figure.savefig(args.plot, dpi=120)
    if args.animate:
        from ddmpc.adapters.plots import animate_run

        _ensure_parent(args.animate)
        animate_run(dataclasses.replace(result.run, path=result.plan.path), args.animate, grid=grid,
                    perceiver=result.perceiver)
    if render is not None:
        _ensure_parent(args.render)
        render.save(args.render)
    if args.bag:
        from ddmpc.adapters.bag import write_run_bag

        _ensure_parent(args.bag)
        known = grid.circles if grid.circles is not None else grid.obstacle_circles()
        write_run_bag(dataclasses.replace(result.run, path=result.plan.path), args.bag, footprint=cfg.footprint,
                      obstacles=np.vstack([known, result.extra_obstacles]))
    return 0


class _Observers:
    """Several navigation observers as one (the live view and the 3-D render)."""

    def __init__(self, observers) -> None:
        self.observers = list(observers)

    def start(self, context: dict) -> None:
        for o in self.observers:
            o.start(context)

    def step(self, t_s: float, info: dict) -> None:
        for o in self.observers:
            o.step(t_s, info)


def _physics_render(args):
    """The 3-D render of ``--render`` (None without it); it needs ``--plant mujoco``."""
    if not args.render:
        return None
    if args.plant != "mujoco":
        raise ConfigError("--render: needs the physics plant (--plant mujoco)")
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")   # must precede the first import of mujoco
    from ddmpc.adapters.render3d import PhysicsRender

    return PhysicsRender()


def _sensing_options(args, robot, grid, start, goal):
    """``(SensingConfig, prior map or None, added obstacles (k, 3))`` from the navigate options."""
    from ddmpc.navigation import SensingConfig
    from ddmpc.navigation.sensing import added_obstacles
    from ddmpc.perception import laser_from_options
    from ddmpc.planning import BarnWorld, load_map

    try:
        extra = added_obstacles(args.add_obstacle, grid.extent_m, (("start", start), ("goal", goal)))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    lidar_opts = (args.lidar, args.lidar_range, args.lidar_beams, args.lidar_fov, args.lidar_rate, args.prior_map)
    if args.sensing == "none":
        if any(o is not None for o in lidar_opts) or args.no_replan:
            raise ConfigError("--sensing: the --lidar* options, --prior-map and --no-replan need --sensing lidar")
        return SensingConfig(), None, extra
    try:
        laser = laser_from_options(args.lidar or ("jackal" if robot.name == "jackal" else "burger"), args.lidar_range,
                                   args.lidar_beams, args.lidar_fov, args.lidar_rate)
        prior = None
        if args.prior_map is not None:
            loaded = load_map(args.prior_map, cell_size_m=args.cell_size, world=args.world, unknown_occupied=False,
                              option="--prior-map")
            prior = loaded.grid if isinstance(loaded, BarnWorld) else loaded
    except ValueError as exc:     # MapError included
        raise ConfigError(str(exc)) from None
    return SensingConfig(mode="lidar", laser=laser, replan=not args.no_replan), prior, extra


def _check_scheduler(address: str | None) -> None:
    if address and not address.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise ConfigError(f"--scheduler: must be an address like tcp://HOST:PORT, got {address!r}")


def check_batch_options(args) -> list[str] | None:
    """Validate the options of ``sweep`` and ``tune`` before any job starts (a ConfigError
    naming the option); returns the sweep's controller list. The fuzz tests call this."""
    for name in args.scenarios:
        load_scenario(name)
    _check_scheduler(args.scheduler)
    if args.command != "sweep":
        return None
    from ddmpc.control.registry import CONTROLLERS
    from ddmpc.evaluation.perturb import PERTURBATION_SETS

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if not controllers:
        raise ConfigError(f"--controllers: at least one controller name, got {args.controllers!r}")
    for c in controllers:
        if c not in CONTROLLERS:
            raise ConfigError(f"--controllers: unknown {c!r}; allowed: {', '.join(CONTROLLERS)}")
    if args.perturb not in PERTURBATION_SETS:
        raise ConfigError(f"--perturb: must be one of {', '.join(PERTURBATION_SETS)}, got {args.perturb!r}")
    return controllers


def _nav_sweep_jobs(args, controllers):
    """The jobs of ``sweep --nav FILE[:WORLDS]``."""
    from pathlib import Path

    from ddmpc.evaluation.sweep import nav_jobs
    from ddmpc.navigation import NAV_CONTROLLERS, parse_hacks
    from ddmpc.planning import load_barn

    for c in controllers:
        if c not in NAV_CONTROLLERS:
            raise ConfigError(f"--controllers: {c!r} cannot navigate; allowed with --nav: {', '.join(NAV_CONTROLLERS)}")

    try:
        hacks = parse_hacks(args.hacks, "--hacks")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    spec = args.nav
    file, _, worlds = spec.rpartition(":") if ":" in Path(spec).name else (spec, "", "")
    if not Path(file).is_file() or Path(file).suffix.lower() != ".json":
        raise ConfigError(f"--nav: must be a BARN file (.json), optionally with :WORLDS, got {spec!r}")
    import json

    try:
        count = len(json.loads(Path(file).read_text(encoding="utf-8"))["worlds"]) if not worlds else None
    except (OSError, ValueError, KeyError, TypeError):
        raise ConfigError(f"--nav: {file!r} is not a readable BARN file") from None
    if worlds:
        try:
            lo, _, hi = worlds.partition("-")
            indices = list(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            raise ConfigError(f"--nav: WORLDS must be N or N-M, got {worlds!r}") from None
        if not indices or len(indices) > 100_000 or indices[0] < 0:
            raise ConfigError(f"--nav: WORLDS must be an increasing range of world numbers, got {worlds!r}")
    else:
        indices = list(range(count))
    try:
        load_barn(file, indices[0])
        load_barn(file, indices[-1])          # the range's ends exist: a bad range fails before any run
    except ValueError as exc:
        raise ConfigError(f"--nav: {exc}") from None
    return nav_jobs(file, indices, controllers, args.sensing, hacks)


def _cmd_sweep(args) -> int:
    controllers = check_batch_options(args)
    try:
        from ddmpc.evaluation.batch import BatchConfig, run_batch
        from ddmpc.evaluation.sweep import summarise, sweep_jobs
    except ImportError:
        raise ConfigError("sweep: needs the 'sweep' extra (pip install 'ddmpc[sweep]')") from None
    if args.nav:
        jobs = _nav_sweep_jobs(args, controllers)
    elif args.scenarios:
        jobs = sweep_jobs(args.scenarios, controllers, args.perturb, args.runs, args.seed, args.compensate_delay)
    else:
        raise ConfigError("sweep: give SCENARIO names or --nav FILE[:WORLDS]")
    if args.resume and not args.out:
        raise ConfigError("--resume: needs --out (the results to resume)")
    try:
        cfg = BatchConfig(workers=args.workers, scheduler=args.scheduler, time_limit_s=args.run_time_limit,
                          retries=args.retries, progress=not args.quiet)
        rows, batch = run_batch(jobs, args.out, cfg, resume=args.resume)
    except OSError as exc:
        raise ConfigError(f"--scheduler: cannot reach {args.scheduler!r} ({exc})") from None
    except ValueError as exc:           # --out with an unknown extension
        raise ConfigError(str(exc)) from None
    if not args.quiet:
        print("| scenario | controller | runs | success | RMS cross-track median / p95 / max (cm) | fallbacks | failed runs |")
        print("|---|---|---|---|---|---|---|")
        for r in summarise(rows):
            print(f"| {r['scenario']} | {r['controller']} | {r['runs']} | {r['success_rate']:.1%} | "
                  f"{r['cte_median_m'] * 100:.2f} / {r['cte_p95_m'] * 100:.2f} / {r['cte_max_m'] * 100:.2f} | "
                  f"{r['solver_failures']} | {r['failed_runs']} |")
        print(f"\n{len(jobs)} runs: {batch.skipped} already in the output, {batch.ok} ok, {batch.error} errors, "
              f"{batch.timeout} timeouts, {batch.worker_lost} lost workers; {batch.wall_s:.1f} s")
    if batch.interrupted:
        sys.stderr.write(f"ddmpc sweep: stopped; {len(rows)} rows kept" + (f" in {args.out}" if args.out else "")
                         + "; --resume goes on from there\n")
        return 130
    if args.plot:
        from ddmpc.adapters.plots import plot_sweep

        _ensure_parent(args.plot)
        plot_sweep([r for r in rows if r.get("status") == "ok"]).savefig(args.plot, dpi=120)
    return 0


def _cmd_tune(args) -> int:
    from ddmpc.evaluation.tuning import tune_weights

    check_batch_options(args)
    holdout = [h.strip() for h in args.holdout.split(",") if h.strip()]
    for name in holdout:
        load_scenario(name)
    try:
        result = tune_weights(args.scenarios, args.controller, args.evaluations, holdout=holdout,
                              workers=args.workers, scheduler=args.scheduler, seed=args.seed)
    except OSError as exc:
        raise ConfigError(f"--scheduler: cannot reach {args.scheduler!r} ({exc})") from None
    fmt = lambda w: f"q={[round(v, 4) for v in w['q']]} r={[round(v, 4) for v in w['r']]} " \
                    f"r_delta={[round(v, 5) for v in w['r_delta']]}"  # noqa: E731
    print(f"start: cost {result['start_cost']:.5f}  {fmt(result['start_weights'])}")
    print(f"best:  cost {result['best_cost']:.5f}  {fmt(result['best_weights'])}")
    print(f"improvement {result['improvement']:.1%} in {result['evaluations']} evaluations")
    if holdout:
        print(f"held out ({', '.join(holdout)}): cost {result['holdout_start_cost']:.5f} -> "
              f"{result['holdout_best_cost']:.5f} ({result['holdout_improvement']:.1%})")
    if args.json:
        _write(args.json, json.dumps(_json_ready(result), indent=2))
    return 0


def check_study_options(args) -> list[tuple[str, list[float]]]:
    """Validate the options of ``study`` before any run starts (a ConfigError naming the
    option); returns ``[(param, values), ...]``. The fuzz tests call this."""
    from ddmpc.evaluation.perturb import PERTURBATION_SETS
    from ddmpc.evaluation.study import STUDY_PARAMS, check_vary

    if len(args.vary) != len(args.values):
        raise ConfigError("--values: one --values for each --vary")
    vary = []
    for param, text in zip(args.vary, args.values):
        if param not in STUDY_PARAMS:
            raise ConfigError(f"--vary: must be one of {', '.join(STUDY_PARAMS)}, got {param!r}")
        try:
            vary.append((param, [float(v) for v in text.split(",") if v.strip()]))
        except ValueError:
            raise ConfigError(f"--values: a comma list of numbers, got {text!r}") from None
    check_vary(args.scenario, vary, args.controller)
    if args.perturb not in PERTURBATION_SETS:
        raise ConfigError(f"--perturb: must be one of {', '.join(PERTURBATION_SETS)}, got {args.perturb!r}")
    _check_scheduler(args.scheduler)
    return vary


def _cmd_study(args) -> int:
    from ddmpc.evaluation.study import MEASURES, study, summarise_study

    vary = check_study_options(args)
    try:
        rows = study(args.scenario, vary, args.controller, args.seeds, args.perturb, args.workers, args.scheduler,
                     progress=not args.quiet)
    except OSError as exc:
        raise ConfigError(f"--scheduler: cannot reach {args.scheduler!r} ({exc})") from None
    params = [p for p, _ in vary]
    summary = summarise_study(rows, params)
    if not args.quiet:
        cols = list(MEASURES)
        print("| " + " | ".join(params + ["runs"] + cols) + " |")
        print("|" + "---|" * (len(params) + 1 + len(cols)))
        for r in summary:
            cells = [f"{r[p]:g}" for p in params] + [str(r["runs"])] + [f"{r[c]:.4g}" for c in cols]
            print("| " + " | ".join(cells) + " |")
    if args.json:
        _write(args.json, json.dumps(_json_ready({"scenario": args.scenario, "vary": vary, "summary": summary,
                                                  "runs": rows}), indent=2))
    if args.plot:
        from ddmpc.adapters.plots import plot_study

        _ensure_parent(args.plot)
        plot_study(summary, params, f"{args.scenario}: " + " x ".join(params)).savefig(args.plot, dpi=120)
    return 0


def _cmd_bench(args) -> int:
    from ddmpc.bench import run_bench

    if args.sensing != "none" and args.suite != "nav":
        raise ConfigError("--sensing: only the nav suite has a sensing variant")
    if args.workers != 1 and args.suite != "nav":
        raise ConfigError("--workers: only the nav suite runs on the batch engine")
    if args.plant != "kinematic" and args.suite != "nav":
        raise ConfigError("--plant: only the nav suite has a physics variant")
    if args.plant == "mujoco":
        import importlib.util

        if importlib.util.find_spec("mujoco") is None:
            raise ConfigError("--plant: mujoco needs the 'mujoco' extra (pip install 'ddmpc[mujoco]')")
    results = run_bench(args.suite, sensing=args.sensing, workers=args.workers, plant=args.plant)
    if args.json:
        _write(args.json, json.dumps(_json_ready(results), indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        return {"run": _cmd_run, "list": _cmd_list, "bench": _cmd_bench,
                "navigate": _cmd_navigate, "sweep": _cmd_sweep, "tune": _cmd_tune,
                "study": _cmd_study}[args.command](args)
    except ConfigError as exc:
        sys.stderr.write(f"ddmpc: error: {exc}\n")
        return 2
    except OSError as exc:
        sys.stderr.write(f"ddmpc: error: {getattr(exc, 'filename', '') or ''}: {exc.strerror or exc}\n")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
