"""``ddmpc sweep``: a Monte Carlo robustness sweep, or navigation worlds, on the batch engine."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

from ddmpc.adapters.cli.options import (
    _check_scheduler,
    _ensure_parent,
    _flag_error,
    _float_in,
    _int_in,
    _positive_int,
    _seed,
)
from ddmpc.config import ConfigError, load_scenario


def add_parser(sub) -> None:
    sw = sub.add_parser("sweep", help="Monte Carlo robustness sweep, or navigation worlds, on Dask")
    sw.add_argument("scenarios", nargs="*", metavar="SCENARIO", help="built-in names or YAML files")
    sw.add_argument("--nav", metavar="FILE[:WORLDS]", help="sweep navigation worlds instead: a BARN file and a "
                    "range of its worlds, e.g. barn_0-149.json:0-149 (default: all)")
    sw.add_argument("--sensing", default="none", choices=["none", "lidar"], help="with --nav: the known map or the laser")
    sw.add_argument("--hacks", default="all", help="with --nav: all, none or a comma list")
    sw.add_argument("--controllers", default="nmpc-rti", metavar="LIST", help="comma list of controller names")
    sw.add_argument("--perturb", default="default", metavar="SET",
                    help="default, noise, slip, mismatch, delay, offset or none (see the docs: how-to, sweeps)")
    sw.add_argument("--runs", type=_positive_int, default=20, help="seeded runs per scenario and controller")
    sw.add_argument("--seed", type=_seed, default=0, help="first perturbation seed")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler, e.g. tcp://127.0.0.1:8786 "
                    "(default: a LocalCluster)")
    sw.add_argument("--scheduler-timeout", type=_float_in(1.0, 3600.0), default=20.0, metavar="S",
                    help="with --scheduler: give up reaching it after this long (default 20 s)")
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
    from ddmpc.planning import load_map
    from ddmpc.planning.grid import load_world_file
    from ddmpc.planning.movers import is_dynabarn_file

    dynabarn = is_dynabarn_file(file)
    if dynabarn and args.sensing != "lidar":
        raise ConfigError("--sensing: a DynaBARN file is driven as the challenge does, with the laser (--sensing lidar)")
    try:
        # read as the loaders read (a regular file, bounded, not nested too deep)
        listed = load_world_file(file)["worlds"]
        # a DynaBARN file lists its worlds by index (300-359, some held out), a BARN file maps 0..n-1
        all_worlds = [int(w["index"]) for w in listed] if dynabarn else list(range(len(listed)))
    except (OSError, ValueError, KeyError, TypeError, OverflowError):
        raise ConfigError(f"--nav: {file!r} is not a readable BARN file") from None
    if worlds:
        try:
            lo, _, hi = worlds.partition("-")
            lo, hi = int(lo), int(hi or lo)
        except ValueError:
            raise ConfigError(f"--nav: WORLDS must be N or N-M, got {worlds!r}") from None
        if not 0 <= lo <= hi or hi - lo >= 100_000:        # checked before the list is made
            raise ConfigError(f"--nav: WORLDS must be an increasing range of at most 100000 world numbers, got {worlds!r}")
        indices = list(range(lo, hi + 1))
        if dynabarn:          # the range's worlds the file holds (DynaBARN's development set has gaps)
            indices = [i for i in indices if i in set(all_worlds)] or indices
    else:
        indices = all_worlds
    try:
        load_map(file, world=indices[0])
        load_map(file, world=indices[-1])          # the range's ends exist: a bad range fails before any run
    except ValueError as exc:
        raise ConfigError(f"--nav: {_flag_error(exc)}") from None
    return nav_jobs(file, indices, controllers, args.sensing, hacks)


@contextlib.contextmanager
def _sigterm_stops_like_ctrl_c():
    """While the batch runs, SIGTERM (what ``timeout``, ``kill`` and batch schedulers such as
    SLURM send first) stops it as Ctrl-C does: the rows so far kept, the workers shut down, the
    same exit status. The handler only sets the event the engine watches (``run_batch(stop=)``):
    raising from it could cut a row's write or the cluster's close short. The previous handler is
    back afterwards. Here in the front end, not in the engine: a library must not take over a
    process's signals. Python lets only the main thread set handlers: elsewhere (``main`` called
    from a thread) SIGTERM keeps its handler, and the event is never set."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: stop.set())
    try:
        yield stop
    finally:
        # None: a handler set outside Python, which cannot be put back; the default is the closest
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def run(args) -> int:
    controllers = check_batch_options(args)
    try:
        from ddmpc.evaluation.batch import BatchConfig, SchedulerError, run_batch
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
                          retries=args.retries, progress=not args.quiet, connect_timeout_s=args.scheduler_timeout)
        with _sigterm_stops_like_ctrl_c() as stop:
            rows, batch = run_batch(jobs, args.out, cfg, resume=args.resume, stop=stop)
    except SchedulerError as exc:       # malformed, refused, no such host, no answer in time
        raise ConfigError(f"--scheduler: {exc.detail}") from None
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
