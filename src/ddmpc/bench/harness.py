"""Benchmark harness: ``ddmpc bench tracking`` and ``ddmpc bench lmpc``.

Every controller runs the same closed loop on the same task in this one process; the
time reported is the full controller step (``Controller.step``, fallback logic included)
per control step, the first step (solver warm-up) excluded. Ratios are to CasADi multiple
shooting + IPOPT (``nmpc-ms``) measured in the same run, so machine speed cancels out.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import platform
import sys
import time

import numpy as np

from ddmpc.config import load_scenario
from ddmpc.control.registry import build_controller
from ddmpc.control.weights import MpcWeights
from ddmpc.metrics import compute_metrics
from ddmpc.runner import build_tracking
from ddmpc.sim import ClosedLoop

__all__ = ["run_bench", "machine_info"]

TASKS = ("sine", "sine-fast", "circle")
DDMPC_CONTROLLERS = ("nmpc-ms", "nmpc-ss", "nmpc-rti", "lmpc", "lmpc-unconstrained", "pure-pursuit")
HORIZONS = (10, 20, 40, 80)


def machine_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import casadi
    import numpy

    return {"cpu": cpu, "python": sys.version.split()[0], "numpy": numpy.__version__,
            "casadi": casadi.__version__, "platform": platform.platform()}


def _external(name: str, robot, horizon: int, dt_s: float, weights: MpcWeights):
    from ddmpc.bench.baselines import CvxpyLtvMpc, DoMpcController

    if name == "cvxpy-ltv" and importlib.util.find_spec("cvxpy"):
        return CvxpyLtvMpc(robot, horizon, dt_s, weights)
    if name == "do-mpc" and importlib.util.find_spec("do_mpc"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return DoMpcController(robot, horizon, dt_s, weights)
    return None


def _run_case(task: str, name: str, horizon: int, duration_s: float | None = None) -> dict | None:
    scenario = load_scenario(task)
    if duration_s is not None:
        scenario = dataclasses.replace(scenario, duration_s=duration_s)
    spec = {**scenario.controller, "type": name, "horizon": horizon}
    weights = MpcWeights(**spec.get("weights", {}))
    if name in DDMPC_CONTROLLERS:
        controller = build_controller(spec, scenario.robot, scenario.dt_s)
    else:
        controller = _external(name, scenario.robot, horizon, scenario.dt_s, weights)
        if controller is None:
            return None
    loop = ClosedLoop(scenario.robot, controller, build_tracking(scenario), np.array(scenario.initial_state),
                      scenario.duration_s, scenario.plant)
    run = loop.run(seed=scenario.seed)
    m = compute_metrics(run)
    times_ms = run.solve_time_s[1:] * 1e3
    return {"task": task, "controller": name, "horizon": horizon,
            "median_ms": float(np.median(times_ms)), "p95_ms": float(np.percentile(times_ms, 95)),
            "rms_tracking_error_m": m.get("rms_tracking_error_m", float("nan")),
            "rms_cross_track_error_m": m["rms_cross_track_error_m"],
            "solver_failures": m["solver_failures"], "max_abs_wheel_speed_mps": m["max_abs_wheel_speed_mps"]}


def _ratio_rows(rows: list[dict]) -> None:
    by_key = {(r["task"], r["horizon"]): r["median_ms"] for r in rows if r["controller"] == "nmpc-ms"}
    for r in rows:
        base = by_key.get((r["task"], r["horizon"]))
        r["speedup_vs_nmpc_ms"] = base / r["median_ms"] if base else float("nan")


def _print_table(title: str, rows: list[dict], columns) -> None:
    print(f"\n### {title}\n")
    print("| " + " | ".join(c[0] for c in columns) + " |")
    print("|" + "|".join("---" for _ in columns) + "|")
    for r in rows:
        print("| " + " | ".join(fmt(r) for _, fmt in columns) + " |")
    sys.stdout.flush()


TRACKING_COLUMNS = [
    ("task", lambda r: r["task"]),
    ("controller", lambda r: r["controller"]),
    ("median ms", lambda r: f"{r['median_ms']:.3f}"),
    ("p95 ms", lambda r: f"{r['p95_ms']:.3f}"),
    ("x faster than nmpc-ms", lambda r: f"{r['speedup_vs_nmpc_ms']:.1f}"),
    ("RMS tracking error (m)", lambda r: f"{r['rms_tracking_error_m']:.4f}"),
    ("RMS cross-track (m)", lambda r: f"{r['rms_cross_track_error_m']:.4f}"),
    ("fallbacks", lambda r: str(r["solver_failures"])),
]
SCALING_COLUMNS = [
    ("N", lambda r: str(r["horizon"])),
    ("controller", lambda r: r["controller"]),
    ("median ms", lambda r: f"{r['median_ms']:.3f}"),
    ("p95 ms", lambda r: f"{r['p95_ms']:.3f}"),
    ("x faster than nmpc-ms", lambda r: f"{r['speedup_vs_nmpc_ms']:.1f}"),
    ("RMS tracking error (m)", lambda r: f"{r['rms_tracking_error_m']:.4f}"),
]


def bench_tracking(horizons=HORIZONS, tasks=TASKS, scaling_duration_s: float = 10.0) -> dict:
    """Every controller on every task at N = 20, then horizon scaling on the sine task."""
    names = list(DDMPC_CONTROLLERS) + ["cvxpy-ltv", "do-mpc"]
    rows = []
    for task in tasks:
        for name in names:
            row = _run_case(task, name, 20)
            if row is not None:
                rows.append(row)
                print(f"  {task:<10} {name:<20} {row['median_ms']:8.3f} ms", file=sys.stderr, flush=True)
    _ratio_rows(rows)
    _print_table("Tracking, N = 20 (full controller step per control step)", rows, TRACKING_COLUMNS)
    scaling = []
    for n in horizons:
        for name in names:
            row = _run_case("sine", name, n, duration_s=scaling_duration_s)
            if row is not None:
                scaling.append(row)
                print(f"  N={n:<4} {name:<20} {row['median_ms']:8.3f} ms", file=sys.stderr, flush=True)
    _ratio_rows(scaling)
    _print_table(f"Horizon scaling, sine task ({scaling_duration_s:g} s)", scaling, SCALING_COLUMNS)
    skipped = [n for n in ("cvxpy-ltv", "do-mpc") if not any(r["controller"] == n for r in rows)]
    if skipped:
        print(f"\n(not installed, skipped: {', '.join(skipped)}; `make bench` installs them)")
    return {"machine": machine_info(), "tracking": rows, "scaling": scaling, "skipped": skipped}


def bench_lmpc(horizons=HORIZONS, duration_s: float = 30.0) -> dict:
    """The LMPC step on the sine task at each horizon, beside CVXPY solving the same QP."""
    rows = []
    for n in horizons:
        for name in ("lmpc", "nmpc-rti", "cvxpy-ltv", "nmpc-ms"):
            row = _run_case("sine", name, n, duration_s=duration_s)
            if row is not None:
                rows.append(row)
    _ratio_rows(rows)
    by = {(r["horizon"], r["controller"]): r for r in rows}
    for r in rows:
        cvx = by.get((r["horizon"], "cvxpy-ltv"))
        r["speedup_vs_cvxpy"] = cvx["median_ms"] / r["median_ms"] if cvx else float("nan")
    cols = SCALING_COLUMNS[:4] + [("x faster than CVXPY", lambda r: f"{r['speedup_vs_cvxpy']:.1f}")] + SCALING_COLUMNS[4:]
    _print_table("LMPC step, sine task", rows, cols)
    return {"machine": machine_info(), "lmpc": rows}


def run_bench(suite: str) -> dict:
    """Run the named suite ('tracking', 'lmpc' or 'nav'), print its tables, return the results."""
    start = time.perf_counter()
    info = machine_info()
    print(f"machine: {info['cpu']}, Python {info['python']}, numpy {info['numpy']}, CasADi {info['casadi']}")
    if suite == "tracking":
        results = bench_tracking()
    elif suite == "lmpc":
        results = bench_lmpc()
    elif suite == "nav":
        from ddmpc.bench.nav import run_nav_bench

        results = run_nav_bench()
    else:
        raise ValueError(f"bench: unknown suite {suite!r}")
    print(f"\n({time.perf_counter() - start:.0f} s)")
    return results
