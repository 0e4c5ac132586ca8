"""Monte Carlo sweeps: scenarios x controllers x seeded perturbations, and navigation worlds x
controllers, as jobs of the batch engine (:mod:`ddmpc.evaluation.batch`: Dask, rows streamed
as they finish, resumable, failures as rows). One row per run: its key (scenario or world,
controller, perturbation set and seed), the drawn values and the metrics.

A run succeeds when, in its second half (after the start-up transient), it has no solver
failure and its cross-track error stays below 0.05 m, and its final position error is below
0.15 m (for point tracking: the goal is reached).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ddmpc.config import load_scenario
from ddmpc.evaluation.perturb import perturb

__all__ = ["run_one", "sweep", "sweep_jobs", "nav_jobs", "summarise", "SUCCESS_RULE"]

SUCCESS_RULE = ("second half: no fallback and cross-track < 0.05 m throughout; final position error < 0.15 m")


def run_one(scenario_name: str, controller: str, perturb_set: str, seed: int, compensate_delay: int = 1) -> dict:
    """One run; returns a flat row. Runs in a worker process: imports stay inside.

    ``compensate_delay`` steps of actuator delay are compensated by the loop (the nominal
    value of the 1-2 step delay perturbation; the true delay is drawn per run)."""
    from ddmpc.control.base import SolveStatus
    from ddmpc.metrics import compute_metrics, cross_track_errors_m
    from ddmpc.runner import run_scenario

    base = load_scenario(scenario_name)
    base = dataclasses.replace(base, controller={**base.controller, "type": controller,
                                                 "delay_compensation_steps": compensate_delay})
    scenario, drawn = perturb(base, perturb_set, seed)
    run = run_scenario(scenario)
    m = compute_metrics(run)
    half = len(run.status) // 2
    late_failures = int(sum(SolveStatus(s).is_fallback for s in run.status[half:]))
    late_cte = (float(cross_track_errors_m(run.states[1 + half:, :2], run.path.xy_m).max())
                if run.path is not None and run.steps > 1 else math.nan)
    if base.tracking["mode"] == "point":
        success = bool(run.finished)
    else:
        success = late_failures == 0 and late_cte < 0.05 and m["final_position_error_m"] < 0.15
    row = {"scenario": scenario_name, "controller": controller, "perturbation": perturb_set, "seed": seed,
           "success": bool(success), "late_solver_failures": late_failures,
           "late_max_cross_track_error_m": late_cte, **drawn}
    for key, value in m.items():
        if isinstance(value, dict):
            if key.endswith("_ms"):
                for stat, v in value.items():
                    row[f"{key}_{stat}"] = v
        elif isinstance(value, (int, float, bool)):
            row[key] = value
    return row


def sweep_jobs(scenarios, controllers, perturb_set: str = "default", runs: int = 10, seed0: int = 0,
               compensate_delay: int = 1) -> list:
    """The batch jobs of a sweep: every (scenario, controller, seed), keyed by them and the
    perturbation set."""
    from ddmpc.evaluation.batch import Job

    for name in scenarios:
        load_scenario(name)            # fail fast on a bad scenario, before any worker starts
    perturb(load_scenario(scenarios[0]), perturb_set, 0)
    return [Job({"task": "track", "scenario": s, "controller": c, "perturbation": perturb_set,
                 "compensate_delay": compensate_delay, "seed": seed0 + k},
                "ddmpc.evaluation.sweep:run_one",
                {"scenario_name": s, "controller": c, "perturb_set": perturb_set, "seed": seed0 + k,
                 "compensate_delay": compensate_delay})
            for s in scenarios for c in controllers for k in range(runs)]


def nav_jobs(barn_file: str, worlds, controllers, sensing: str = "none", hacks=None) -> list:
    """The batch jobs of a navigation sweep: every (BARN world, controller), keyed by them,
    the sensing and the hacks."""
    from ddmpc.evaluation.batch import Job
    from ddmpc.navigation import HACKS

    hacks = tuple(HACKS if hacks is None else hacks)
    # the key keeps the path as given (what --resume matches); the workers get it absolute, as a
    # relative path would be read from each worker's own working folder (a `dask worker` started
    # elsewhere, on this machine or another, then fails every run with a missing file)
    where = str(Path(barn_file).resolve())
    return [Job({"task": "navigate", "map": str(barn_file), "world": int(w), "controller": c, "sensing": sensing,
                 "hacks": ",".join(hacks) or "none", "seed": 0},
                "ddmpc.navigation.tasks:barn_world_row",
                {"barn_file": where, "world": int(w), "controller": c, "sensing": sensing, "hacks": hacks})
            for w in worlds for c in controllers]


def sweep(scenarios, controllers, perturb_set: str = "default", runs: int = 10, scheduler: str | None = None,
          workers: int = 2, progress: bool = True, seed0: int = 0, compensate_delay: int = 1, out=None,
          resume: bool = False, time_limit_s: float = 600.0) -> list[dict]:
    """Run every (scenario, controller, seed) on the batch engine; returns the rows (error rows
    included, with their ``status``), streaming them to ``out`` when given."""
    from ddmpc.evaluation.batch import BatchConfig, run_batch

    jobs = sweep_jobs(scenarios, controllers, perturb_set, runs, seed0, compensate_delay)
    rows, _ = run_batch(jobs, out, BatchConfig(workers=workers, scheduler=scheduler, time_limit_s=time_limit_s,
                                               progress=progress), resume=resume)
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    """Success rate and error distribution per (scenario or world set, controller); runs that
    failed (error, timeout, lost worker) are counted, and count as unsuccessful."""
    groups: dict = {}
    for r in rows:
        what = r.get("scenario") or (f"{Path(str(r.get('map', ''))).name} ({r.get('sensing', 'none')})")
        groups.setdefault((what, r["controller"]), []).append(r)
    out = []
    for (scenario, controller), rs in sorted(groups.items()):
        ok = [r for r in rs if r.get("status", "ok") == "ok"]
        cte = np.array([r.get("rms_cross_track_error_m", np.nan) for r in ok] or [np.nan], dtype=float)
        row = {"scenario": scenario, "controller": controller, "runs": len(rs),
               "success_rate": float(np.mean([bool(r.get("success")) for r in rs])),
               "cte_median_m": float(np.nanmedian(cte)) if np.isfinite(cte).any() else math.nan,
               "cte_p95_m": float(np.nanpercentile(cte, 95)) if np.isfinite(cte).any() else math.nan,
               "cte_max_m": float(np.nanmax(cte)) if np.isfinite(cte).any() else math.nan,
               "solver_failures": int(sum(r.get("solver_failures") or 0 for r in ok)),
               "failed_runs": len(rs) - len(ok)}
        if any("barn_score" in r for r in ok):
            row["mean_barn_score"] = float(np.mean([r.get("barn_score") or 0.0 for r in rs]))
        out.append(row)
    return out
