"""``ddmpc bench``: the benchmark suites."""

from __future__ import annotations

import json

from ddmpc.adapters.cli.options import _int_in, _json_ready, _write
from ddmpc.config import ConfigError


def add_parser(sub) -> None:
    bench = sub.add_parser("bench", help="benchmarks")
    bench.add_argument("suite", choices=["tracking", "lmpc", "nav", "physics", "soak", "ipopt", "loop", "batch"],
                       help="benchmark suite")
    bench.add_argument("--json", metavar="FILE", help="write the results as JSON")
    bench.add_argument("--sensing", default="none", choices=["none", "lidar"],
                       help="nav: also run BARN with the Jackal's laser and no map, beside the known map")
    bench.add_argument("--workers", type=_int_in(1, 256), default=1,
                       help="nav: run the BARN worlds on the batch engine with this many worker processes "
                            "(default 1: in this process, so that the step timings are not shared with other runs)")
    bench.add_argument("--plant", default="kinematic", choices=["kinematic", "mujoco"],
                       help="nav: also run BARN on the MuJoCo Jackal (skid-steer, solid cylinders), beside the "
                            "kinematic plant, and compare them world by world")


def run(args) -> int:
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
