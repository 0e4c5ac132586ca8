"""``ddmpc run`` (a scenario in closed loop, its metrics, plots, GIF and bag) and ``ddmpc list``."""

from __future__ import annotations

import json
import math
import sys

from ddmpc.adapters.cli.options import (
    CONTROLLER_NAMES,
    ROBOT_NAMES,
    _end_startup,
    _ensure_parent,
    _json_ready,
    _live_options,
    _live_view,
    _positive_float,
    _positive_int,
    _seed,
    _write,
)
from ddmpc.config import ConfigError, builtin_scenarios, load_scenario


def add_parser(sub) -> None:
    run = sub.add_parser("run", help="run a scenario in closed loop and report metrics")
    run.add_argument("scenario", help="built-in scenario name (see 'ddmpc list') or a YAML file")
    run.add_argument("--controller", choices=list(CONTROLLER_NAMES), help="controller name (overrides the file)")
    run.add_argument("--robot", choices=list(ROBOT_NAMES), help="robot preset (overrides the file)")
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


def run(args) -> int:
    return _cmd_list(args) if args.command == "list" else _cmd_run(args)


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
    _end_startup()                    # imported, built and warmed up: the collector back on (options.py)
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


def _cmd_list(_args) -> int:
    from ddmpc.control.registry import controller_descriptions
    from ddmpc.model import PRESETS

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
