"""``ddmpc tune``: search controller weights over scenarios (differential evolution on the batch engine)."""

from __future__ import annotations

import json

from ddmpc.adapters.cli.options import CONTROLLER_NAMES, _int_in, _json_ready, _seed, _write
from ddmpc.adapters.cli.sweep import check_batch_options
from ddmpc.config import ConfigError, load_scenario


def add_parser(sub) -> None:
    tune = sub.add_parser("tune", help="search controller weights over scenarios (SciPy differential evolution on Dask)")
    tune.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    tune.add_argument("--controller", default="nmpc-rti", choices=list(CONTROLLER_NAMES))
    tune.add_argument("--evaluations", type=_int_in(1, 100_000), default=60,
                      help="closed-loop evaluations (whole generations of 20)")
    tune.add_argument("--holdout", default="", metavar="LIST",
                      help="comma list of scenarios not tuned on, to report the weights on")
    tune.add_argument("--workers", type=_int_in(1, 256), default=2, help="LocalCluster worker processes")
    tune.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler (default: a LocalCluster)")
    tune.add_argument("--seed", type=_seed, default=0, help="seed of the search")
    tune.add_argument("--json", metavar="FILE")


def run(args) -> int:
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
