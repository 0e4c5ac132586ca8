"""The ``ddmpc`` command line. Parses, loads, runs, writes: no control logic lives here."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ddmpc.config import ConfigError, builtin_scenarios, load_scenario, scenario_from_dict
from ddmpc.model import PRESETS

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse that reports errors as one line and exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        sys.stderr.write(f"ddmpc: error: {message}\n")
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
    run.add_argument("--plot", metavar="FILE", help="write the summary figure (PNG, PDF, SVG)")
    run.add_argument("--animate", metavar="FILE", help="write an animated GIF of the run")
    run.add_argument("--json", metavar="FILE", help="write the metrics as JSON ('-' for stdout)")
    run.add_argument("--quiet", action="store_true", help="no table, no progress bar")

    sub.add_parser("list", help="list scenarios, controllers and robots")

    bench = sub.add_parser("bench", help="benchmarks")
    bench.add_argument("suite", choices=["tracking", "lmpc"], help="benchmark suite")
    bench.add_argument("--json", metavar="FILE", help="write the results as JSON")
    return parser


def _scenario_with_overrides(args):
    scenario = load_scenario(args.scenario)
    if not any(getattr(args, k) is not None for k in ("controller", "robot", "horizon", "dt", "duration", "seed")):
        return scenario
    # Re-validate the merged mapping so overrides meet the same checks as the file.
    import yaml

    path = builtin_scenarios().get(args.scenario, Path(args.scenario))
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    data.setdefault("controller", {})
    if not isinstance(data["controller"], dict):
        raise ConfigError("controller: must be a mapping")
    if args.controller is not None:
        data["controller"]["type"] = args.controller
    if args.horizon is not None:
        data["controller"]["horizon"] = args.horizon
    if args.robot is not None:
        data["robot"] = args.robot
    if args.dt is not None:
        data["dt_s"] = args.dt
    if args.duration is not None:
        data["duration_s"] = args.duration
    if args.seed is not None:
        data["seed"] = args.seed
    ref = data.get("reference")
    if isinstance(ref, dict) and ref.get("type") == "csv" and isinstance(ref.get("file"), str):
        ref["file"] = str((path.parent / ref["file"]).resolve())
    return scenario_from_dict(data, source=str(path))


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
    rows.append(("wheel bound violations", metrics["wheel_speed_violations"]))
    st = metrics["step_time_ms"]
    rows.append(("step time median/p95/max", f"{st['median']:.3f} / {st['p95']:.3f} / {st['max']:.3f} ms"))
    rows.append(("solver failures (fallbacks)", metrics["solver_failures"]))
    width = max(len(r[0]) for r in rows)
    for label, value in rows:
        print(f"  {label:<{width}}  {value}")


def _cmd_run(args) -> int:
    from tqdm import tqdm

    from ddmpc.metrics import compute_metrics
    from ddmpc.runner import build_loop

    scenario = _scenario_with_overrides(args)
    loop = build_loop(scenario)
    # tqdm's delay keeps short runs silent: the bar appears only after 2 s.
    with tqdm(total=loop.n_steps, desc=scenario.name, unit="step", delay=2.0, leave=False,
              disable=args.quiet, file=sys.stderr) as bar:
        result = loop.run(seed=scenario.seed, progress=bar.update)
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


def _cmd_bench(args) -> int:
    from ddmpc.bench import run_bench

    results = run_bench(args.suite)
    if args.json:
        _write(args.json, json.dumps(_json_ready(results), indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        return {"run": _cmd_run, "list": _cmd_list, "bench": _cmd_bench}[args.command](args)
    except ConfigError as exc:
        sys.stderr.write(f"ddmpc: error: {exc}\n")
        return 2
    except OSError as exc:
        sys.stderr.write(f"ddmpc: error: {getattr(exc, 'filename', '') or ''}: {exc.strerror or exc}\n")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
