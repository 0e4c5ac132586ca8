"""Monte Carlo sweeps: scenarios x controllers x seeded perturbations, on Dask distributed.

By default a LocalCluster (worker processes on this machine, loopback only, no dashboard) is
started and closed; ``scheduler`` connects to an existing cluster instead. Results come back
as one row per run (scenario, controller, perturbation set and seed, the drawn values and the
metrics) and are written as CSV or Parquet.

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

__all__ = ["run_one", "sweep", "summarise", "write_results", "SUCCESS_RULE"]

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


def sweep(scenarios, controllers, perturb_set: str = "default", runs: int = 10, scheduler: str | None = None,
          workers: int = 2, progress: bool = True, seed0: int = 0, compensate_delay: int = 1) -> list[dict]:
    """Run every (scenario, controller, seed) on Dask; returns the rows."""
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    for name in scenarios:
        load_scenario(name)            # fail fast on a bad scenario, before any worker starts
    perturb(load_scenario(scenarios[0]), perturb_set, 0)
    cluster = None
    if scheduler:
        client = Client(scheduler, timeout="20s")
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        client = Client(cluster)
    try:
        futures = [client.submit(run_one, s, c, perturb_set, seed0 + k, compensate_delay, pure=False)
                   for s in scenarios for c in controllers for k in range(runs)]
        rows = []
        with tqdm(total=len(futures), desc="sweep", unit="run", disable=not progress) as bar:
            for fut in as_completed(futures):
                rows.append(fut.result())
                bar.update()
        rows.sort(key=lambda r: (r["scenario"], r["controller"], r["seed"]))
        return rows
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def summarise(rows: list[dict]) -> list[dict]:
    """Success rate and error distribution per (scenario, controller)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["controller"]), []).append(r)
    out = []
    for (scenario, controller), rs in sorted(groups.items()):
        cte = np.array([r.get("rms_cross_track_error_m", np.nan) for r in rs], dtype=float)
        out.append({"scenario": scenario, "controller": controller, "runs": len(rs),
                    "success_rate": float(np.mean([r["success"] for r in rs])),
                    "cte_median_m": float(np.nanmedian(cte)), "cte_p95_m": float(np.nanpercentile(cte, 95)),
                    "cte_max_m": float(np.nanmax(cte)),
                    "solver_failures": int(sum(r["solver_failures"] for r in rs))})
    return out


def write_results(rows: list[dict], path: str) -> None:
    """CSV, or Parquet when ``path`` ends in ``.parquet``."""
    import pandas as pd

    frame = pd.DataFrame(rows)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if str(path).endswith(".parquet"):
        frame.to_parquet(path, index=False)
    else:
        frame.to_csv(path, index=False)
