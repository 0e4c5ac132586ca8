"""``ddmpc bench``: the benchmark suites."""

from __future__ import annotations

import json

from ddmpc.adapters.cli.options import _int_in, _json_ready, _latency_config, _latency_options, _write
from ddmpc.config import ConfigError


def add_parser(sub) -> None:
    bench = sub.add_parser("bench", help="benchmarks")
    bench.add_argument("suite", choices=["tracking", "lmpc", "nav", "physics", "soak", "ipopt", "loop", "startup",
                                         "batch", "step"], help="benchmark suite")
    bench.add_argument("--json", metavar="FILE", help="write the results as JSON")
    bench.add_argument("--sensing", default="none", choices=["none", "lidar"],
                       help="nav: also run BARN with the Jackal's laser and no map, beside the known map")
    bench.add_argument("--workers", type=_int_in(1, 256), default=1,
                       help="nav: run the BARN worlds on the batch engine with this many worker processes "
                            "(default 1: in this process, so that the step timings are not shared with other runs)")
    bench.add_argument("--plant", default="kinematic", choices=["kinematic", "mujoco"],
                       help="nav: also run BARN on the MuJoCo Jackal (skid-steer, solid cylinders), beside the "
                            "kinematic plant, and compare them world by world")
    bench.add_argument("--worlds", type=_worlds, metavar="LIST",
                       help="nav: only these BARN worlds (and no Sood ablation), a comma list of indices and ranges "
                            "(0-29,40); default all 150")
    bench.add_argument("--suite", dest="nav_suite", default="barn", choices=["barn", "dynabarn"],
                       help="nav: barn (the Sood ablation and the static BARN worlds, default) or dynabarn (the "
                            "DynaBARN worlds with moving cylinders, tracking and prediction on and off)")
    bench.add_argument("--map", metavar="FILE",
                       help="nav: a BARN-format file in place of the development worlds (ddmpc worlds writes "
                            "BARN-like ones); no Sood ablation")
    bench.add_argument("--seeds", type=_seeds, metavar="LIST",
                       help="nav --suite dynabarn: run each world once per seed (the laser's noise and the gyro's), a "
                            "comma list of at most 100 seeds in [0, 2^31) such as 0,1,2 (default 0); success is "
                            "printed with its 95 %% interval")
    _latency_options(bench, "measured")
    bench.add_argument("--localisation", default="odometry", choices=["odometry", "truth"],
                       help="nav: the pose the robot navigates on, its odometry (default) or the simulator's truth "
                            "(the old, flattering runs)")


def _worlds(text: str) -> list[int]:
    """``0-29,40``: world indices, each range inclusive."""
    import argparse

    out = []
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be indices and ranges like 0-29,40, got {text!r}") from None
        if not 0 <= a <= b <= 9999:
            raise argparse.ArgumentTypeError(f"a range must run upwards within [0, 9999], got {part!r}")
        out.extend(range(a, b + 1))
    return sorted(set(out))


#: the most seeds one bench run takes (each multiplies the DynaBARN suite's runs)
MAX_SEEDS = 100


def _seeds(text: str) -> list[int]:
    """``0,1,2``: distinct seeds, in order."""
    import argparse

    try:
        seeds = [int(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be whole numbers like 0,1,2, got {text!r}") from None
    if not 1 <= len(seeds) <= MAX_SEEDS or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"must be 1 to {MAX_SEEDS} distinct seeds, got {text!r}")
    if not all(0 <= s < 2 ** 31 for s in seeds):
        raise argparse.ArgumentTypeError(f"each seed must be in [0, 2^31), got {text!r}")
    return seeds


def check_barn_file(path: str, worlds: list[int] | None) -> None:
    """``--map`` and ``--worlds`` before the bench starts: every selected world of the file read
    (a bad one is this one line, not a failed run later). Raises ConfigError naming the option."""
    from ddmpc.planning.grid import MapError, barn_world_indices, check_barn_worlds

    try:
        missing = sorted(set(worlds or ()) - set(barn_world_indices(path)))
        if missing:
            raise ConfigError(f"--worlds: {path} has no world {missing[0]}")
        check_barn_worlds(path, worlds or None)
    except MapError as exc:
        raise ConfigError(f"--map: {exc}") from None


def run(args) -> int:
    from ddmpc.bench import run_bench

    if args.sensing != "none" and args.suite != "nav":
        raise ConfigError("--sensing: only the nav suite has a sensing variant")
    if args.workers != 1 and args.suite != "nav":
        raise ConfigError("--workers: only the nav suite runs on the batch engine")
    if args.plant != "kinematic" and args.suite != "nav":
        raise ConfigError("--plant: only the nav suite has a physics variant")
    if args.suite != "nav" and (args.worlds is not None or args.latency != "measured" or args.latency_s is not None
                                or args.nav_suite != "barn" or args.localisation != "odometry" or args.map):
        raise ConfigError("--worlds, --latency, --suite, --localisation, --map: only the nav suite has them")
    if args.seeds is not None and (args.suite != "nav" or args.nav_suite != "dynabarn"):
        raise ConfigError("--seeds: only the dynabarn suite repeats its worlds over seeds")
    if args.map and args.nav_suite != "barn":
        raise ConfigError("--map: only the barn suite takes a file of worlds")
    if args.map:
        check_barn_file(args.map, args.worlds)
    if args.nav_suite == "dynabarn" and (args.sensing != "none" or args.plant != "kinematic"):
        raise ConfigError("--suite: dynabarn always runs the laser on the kinematic plant (no --sensing, --plant)")
    latency = _latency_config(args)
    if args.plant == "mujoco":
        import importlib.util

        if importlib.util.find_spec("mujoco") is None:
            raise ConfigError("--plant: mujoco needs the 'mujoco' extra (pip install 'ddmpc[mujoco]')")
    results = run_bench(args.suite, sensing=args.sensing, workers=args.workers, plant=args.plant,
                        latency=latency, worlds=args.worlds, nav_suite=args.nav_suite, localisation=args.localisation,
                        barn_file=args.map, seeds=args.seeds or (0,))
    if args.json:
        import sys

        results.setdefault("meta", {})["command"] = "ddmpc " + " ".join(sys.argv[1:])
        _write(args.json, json.dumps(_json_ready(results), indent=2))
    return 0
