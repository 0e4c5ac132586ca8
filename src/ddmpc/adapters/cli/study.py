"""``ddmpc study``: what one or two MPC settings do to tracking, effort and cost."""

from __future__ import annotations

import json

from ddmpc.adapters.cli.options import (
    CONTROLLER_NAMES,
    _check_scheduler,
    _ensure_parent,
    _flag_error,
    _int_in,
    _json_ready,
    _write,
)
from ddmpc.config import ConfigError


def add_parser(sub) -> None:
    st = sub.add_parser("study", help="what one or two MPC settings do to tracking, effort and cost")
    st.add_argument("scenario", metavar="SCENARIO", help="built-in name or YAML file")
    st.add_argument("--vary", action="append", required=True, metavar="PARAM",
                    help="w4, w3, r (weight scales), horizon, control-horizon or dt; once or twice")
    st.add_argument("--values", action="append", required=True, metavar="LIST",
                    help="comma list of values, one --values per --vary")
    st.add_argument("--controller", choices=list(CONTROLLER_NAMES), help="controller name (overrides the file)")
    st.add_argument("--seeds", type=_int_in(1, 100), default=1, help="seeded runs per value")
    st.add_argument("--perturb", default="none", metavar="SET", help="perturbations drawn per seed (as sweep)")
    st.add_argument("--workers", type=_int_in(1, 256), default=2, help="LocalCluster worker processes")
    st.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler (default: a LocalCluster)")
    st.add_argument("--plot", metavar="FILE")
    st.add_argument("--json", metavar="FILE")
    st.add_argument("--quiet", action="store_true")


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
    try:
        check_vary(args.scenario, vary, args.controller)
    except ConfigError as exc:      # study.values: ... as --values: ...
        raise ConfigError(_flag_error(exc)) from None
    if args.perturb not in PERTURBATION_SETS:
        raise ConfigError(f"--perturb: must be one of {', '.join(PERTURBATION_SETS)}, got {args.perturb!r}")
    _check_scheduler(args.scheduler)
    return vary


def run(args) -> int:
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
