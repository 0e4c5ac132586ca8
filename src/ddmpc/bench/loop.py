"""``ddmpc bench loop``: what a user waits for, tick by tick and run by run.

For each tracking mode and a navigation world: the median, p95 and max of the whole simulated
tick and of each part (reference window, supervisors, controller, plant, checks), the robot's
tick (window + supervisors + controller, what a real robot computes) beside the controller's
step and their ratio, the max tick over the median, the first tick (beside the first tick of
the same run again, and its QP iterations beside the median's), the controller's preparation
before the first tick (:meth:`~ddmpc.control.base.Controller.prepare`), the wall time of the whole
run, and the start-up of fresh processes (:func:`bench_startup`, also ``ddmpc bench startup``
alone). All ratios come from one run.
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

from ddmpc.bench.tables import print_table

__all__ = ["bench_loop", "bench_startup"]

PARTS = (("window_time_s", "window"), ("supervise_time_s", "supervisors"), ("solve_time_s", "controller"),
         ("plant_time_s", "plant"), ("check_time_s", "checks"))


def _stats_ms(x) -> tuple[float, float, float]:
    ms = np.asarray(x) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 95)), float(ms.max())


def _tracking_task(name: str, overrides: dict):
    from ddmpc.config import load_scenario, scenario_from_dict
    from ddmpc.runner import build_loop

    if name == "point":
        scenario = scenario_from_dict({"robot": "burger", "duration_s": 20.0, "tracking": {"mode": "point",
                                       "goal": [1.0, 0.5, 1.57]}, "controller": overrides})
    else:
        scenario = load_scenario(name, {"controller": overrides})
    t0 = time.perf_counter()
    loop = build_loop(scenario)
    t_build = time.perf_counter() - t0
    run = loop.run(seed=scenario.seed)
    wall = time.perf_counter() - t0
    # the same run again in this warm process: its first tick is the first tick's own work, without
    # what is cold the first time (the difference is what a warm-up could still move)
    again = loop.run(seed=scenario.seed)
    return run, t_build, wall, float(again.tick_time_s[0])


def _navigation_task(controller: str):
    from ddmpc.model import preset
    from ddmpc.navigation import NavConfig, navigate
    from ddmpc.navigation.tasks import barn_run, default_barn_file
    from ddmpc.planning import load_barn, load_map

    t0 = time.perf_counter()
    barn = default_barn_file()
    if barn is not None:
        b = load_barn(barn, 0)
        run = barn_run(b, controller=controller)
        label = "BARN world 0 (jackal)"
        result = navigate(b.grid, b.start_pose, b.goal_xy, run.robot, run.cfg)
    else:
        from pathlib import Path

        grid = load_map(Path(__file__).resolve().parents[3] / "examples" / "maps" / "rooms.txt")
        robot = preset("burger")
        label = "rooms map (burger)"
        result = navigate(grid, [*grid.cell_center(grid.start_cell), 0.0], grid.cell_center(grid.goal_cell), robot,
                          NavConfig(controller=controller))
    return label, result.run, time.perf_counter() - t0


#: what ``bench startup`` starts: the command of issue 28's start-up target, as a user types it
#: (``python -m ddmpc`` is the console script's ``main()``; the table goes to a pipe)
START_UP_COMMAND = ("run", "sine", "--duration", "1")
#: and one BARN world through the CLI, start-up, planning and the whole simulated run (after ``--map FILE``)
BARN_WORLD_COMMAND = ("--world", "0", "--robot", "jackal")


def _wall_s(argv: list[str], runs: int) -> list[float]:
    """Wall time (s) of ``runs`` fresh processes ``argv``, each started and waited for in turn."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True, timeout=120)
        times.append(time.perf_counter() - t0)
    return times


def bench_startup(runs: int = 6) -> dict:
    """Start-up of fresh processes: ``ddmpc run sine --duration 1`` (imports, scenario,
    controller build and warm-up, 10 steps, the table, the interpreter's exit), one BARN world
    through ``ddmpc navigate`` where the BARN file is found (the plan and the whole run),
    importing the CLI alone, and the bare interpreter beside them. Each is started ``runs + 1`` times; the
    first is discarded: it may fill caches (numba's on-disk kernels, the OS's file cache), so
    the numbers are those of a warm machine, not of the first run after an install."""
    from ddmpc.navigation.tasks import default_barn_file

    python = sys.executable
    cases = [("ddmpc " + " ".join(START_UP_COMMAND), [python, "-m", "ddmpc", *START_UP_COMMAND])]
    barn = default_barn_file()
    if barn is not None:      # the second target: one BARN world through the CLI, the whole run
        world = ["navigate", "--map", str(barn), *BARN_WORLD_COMMAND]
        cases.append((f"ddmpc navigate --map {barn.name} {' '.join(BARN_WORLD_COMMAND)}", [python, "-m", "ddmpc", *world]))
    cases += [("python -c 'import ddmpc.adapters.cli'", [python, "-c", "import ddmpc.adapters.cli"]),
              ("python -c pass (the interpreter alone)", [python, "-c", "pass"])]
    results = {"runs": runs, "discarded_warm_up_runs": 1, "cases": []}
    print(f"\n### Start-up of a fresh process (wall s; {runs} runs each after 1 discarded warm-up run)\n")
    print("| command | median | min | max |")
    print("|---|---|---|---|")
    for label, argv in cases:
        times = _wall_s(argv, runs + 1)[1:]
        entry = {"command": label, "median_s": float(np.median(times)), "min_s": min(times), "max_s": max(times),
                 "times_s": times}
        results["cases"].append(entry)
        print(f"| `{label}` | {entry['median_s']:.3f} | {entry['min_s']:.3f} | {entry['max_s']:.3f} |")
    return results


def _spread(d: dict) -> str:
    return f"{d['median']:.3f} / {d['p95']:.3f} / {d['max']:.3f}"


def _ms_or_dash(ms: float | None) -> str:
    return "-" if ms is None else f"{ms:.2f}"


#: ``bench loop``'s table: (header, format(entry))
LOOP_COLUMNS = [
    ("task", lambda e: e["task"]), ("steps", lambda e: str(e["steps"])),
    ("controller step", lambda e: _spread(e["controller_ms"])),
    ("robot tick (window + supervisors + controller)", lambda e: _spread(e["robot_tick_ms"])),
    ("ratio of medians", lambda e: f"{e['ratio_robot_tick_to_controller']:.2f}"),
    *[(name, lambda e, name=name: f"{e[name + '_ms']['median']:.3f}") for _, name in PARTS if name != "controller"],
    ("whole simulated tick", lambda e: _spread(e["whole_tick_ms"])),
    ("max / median tick", lambda e: f"{e['ratio_max_to_median_tick']:.1f}"),
    ("first tick", lambda e: f"{e['first_tick_ms']:.2f}"),
    ("first tick, run again", lambda e: _ms_or_dash(e["first_tick_again_ms"])),
    ("QP iterations first / median", lambda e: f"{e['first_tick_iterations']} / {e['median_iterations']:g}"),
    ("preparation", lambda e: _ms_or_dash(e["prepare_ms"])),
    ("run wall time (s)", lambda e: f"{e['run_wall_s']:.2f}"),
]


def bench_loop(controller: str = "nmpc-rti") -> dict:
    rows = []
    tasks = [("trajectory (sine)", lambda: _tracking_task("sine", {"type": controller})),
             ("path (figure8)", lambda: _tracking_task("figure8", {"type": controller})),
             ("point (goal 1, 0.5, 1.57)", lambda: _tracking_task("point", {"type": controller}))]
    for label, task in tasks:
        run, _, wall, again_s = task()
        rows.append((label, run, wall, again_s))
    label, run, wall = _navigation_task(controller)
    rows.append((f"navigation, {label}", run, wall, None))
    results = {"controller": controller, "tasks": []}
    for label, run, wall, again_s in rows:
        entry = {"task": label, "steps": run.steps, "run_wall_s": wall, "first_tick_ms": float(run.tick_time_s[0] * 1e3),
                 "first_tick_again_ms": None if again_s is None else again_s * 1e3,
                 "prepare_ms": float(run.prepare_time_s * 1e3) if run.prepare_time_s else None}
        for key, name in PARTS + (("step_time_s", "robot_tick"), ("tick_time_s", "whole_tick")):
            entry[name + "_ms"] = dict(zip(("median", "p95", "max"), _stats_ms(getattr(run, key))))
        entry["ratio_robot_tick_to_controller"] = entry["robot_tick_ms"]["median"] / entry["controller_ms"]["median"]
        entry["ratio_max_to_median_tick"] = entry["whole_tick_ms"]["max"] / entry["whole_tick_ms"]["median"]
        # the first tick's solver work beside a typical tick's: a first tick that is long for its
        # iterations is a cold start (kernels, caches); one that iterates more is the problem itself
        entry["first_tick_iterations"] = int(run.iterations[0])
        entry["median_iterations"] = float(np.median(run.iterations))
        results["tasks"].append(entry)
    print_table(f"Whole tick against the controller step ({controller}; ms: median / p95 / max)", results["tasks"],
                LOOP_COLUMNS)
    results["start_up"] = bench_startup()
    return results
