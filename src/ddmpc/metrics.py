"""Run metrics: pure functions over the arrays of a :class:`~ddmpc.sim.RunResult`."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ddmpc.control.base import SolveStatus
from ddmpc.model import wheels_to_twist, wrap_angle

__all__ = ["cross_track_errors_m", "jerk", "summary_stats_ms", "compute_metrics"]


def cross_track_errors_m(xy_m: np.ndarray, path_xy_m: np.ndarray) -> np.ndarray:
    """Distance ``(n,)`` (m) from each point of ``xy_m`` ``(n, 2)`` to the polyline ``path_xy_m``.

    The nearest vertex is found with a KD-tree; the distance is then taken to the two
    segments that meet there, so it is exact for a polyline, not only vertex-accurate.
    """
    xy = np.asarray(xy_m, dtype=float)
    path = np.asarray(path_xy_m, dtype=float)
    if len(path) == 1:
        return np.hypot(*(xy - path[0]).T)
    _, idx = cKDTree(path).query(xy)
    best = np.full(len(xy), np.inf)
    for lo in (idx - 1, idx):
        lo = np.clip(lo, 0, len(path) - 2)
        a, b = path[lo], path[lo + 1]
        ab = b - a
        denom = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
        s = np.clip(np.sum((xy - a) * ab, axis=1) / denom, 0.0, 1.0)
        d = np.hypot(*(a + s[:, None] * ab - xy).T)
        best = np.minimum(best, d)
    return best


def jerk(signal: np.ndarray, dt_s: float) -> np.ndarray:
    """Second difference of a commanded signal divided by dt^2 (the benchmark's 'jerk')."""
    signal = np.asarray(signal, dtype=float)
    if len(signal) < 3:
        return np.zeros(0)
    return np.diff(signal, n=2) / dt_s**2


def summary_stats_ms(times_s: np.ndarray) -> dict[str, float]:
    """Median, p95 and max of ``times_s`` in milliseconds."""
    if len(times_s) == 0:
        return {"median": 0.0, "p95": 0.0, "max": 0.0}
    ms = np.asarray(times_s) * 1e3
    return {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95)), "max": float(ms.max())}


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x**2))) if x.size else 0.0


def compute_metrics(run, bound_tolerance_mps: float = 1e-6) -> dict:
    """The standard metrics of a run, as a flat JSON-ready dict (keys carry units)."""
    xy = run.states[1:, :2]
    metrics: dict = {"controller": run.controller, "steps": run.steps, "duration_s": run.steps * run.dt_s}
    if run.path is not None:
        cte = cross_track_errors_m(xy, run.path.xy_m)
        metrics["rms_cross_track_error_m"] = _rms(cte)
        metrics["max_cross_track_error_m"] = float(cte.max()) if cte.size else 0.0
        final_target = run.path.xy_m[-1]
    else:
        final_target = run.reference[-1, :2]
    if run.reference_time is not None:
        # states[k] and reference_time[k] are both at time k dt
        err = run.states[:-1, :2] - run.reference_time[:, :2]
        metrics["rms_tracking_error_m"] = _rms(np.hypot(*err.T))
    heading_err = wrap_angle(run.states[:-1, 2] - run.reference[:, 2])
    metrics["rms_heading_error_rad"] = _rms(heading_err)
    if run.goal is not None:
        final_target = run.goal[:2]
        metrics["final_heading_error_rad"] = float(abs(wrap_angle(run.states[-1, 2] - run.goal[2])))
    metrics["final_position_error_m"] = float(np.hypot(*(run.states[-1, :2] - final_target)))
    metrics["finished"] = bool(run.finished)
    metrics["time_to_goal_s"] = run.steps * run.dt_s if run.finished else math.nan
    twist = wheels_to_twist(run.commands, run.robot.wheel_base_m)
    metrics["control_effort"] = float(np.sum(run.commands**2) * run.dt_s)
    metrics["rms_linear_jerk"] = _rms(jerk(twist[:, 0], run.dt_s))
    metrics["rms_angular_jerk"] = _rms(jerk(twist[:, 1], run.dt_s))
    metrics["max_abs_wheel_speed_mps"] = float(np.max(np.abs(run.commands))) if run.steps else 0.0
    metrics["wheel_speed_violations"] = int(np.sum(np.abs(run.commands) > run.robot.max_wheel_speed_mps
                                                   + bound_tolerance_mps))
    metrics["step_time_ms"] = summary_stats_ms(run.step_time_s)
    metrics["solve_time_ms"] = summary_stats_ms(run.solve_time_s)
    metrics["solver_failures"] = int(sum(SolveStatus(s).is_fallback for s in run.status))
    counts: dict[str, int] = {}
    for s in run.status:
        name = SolveStatus(s).name
        counts[name] = counts.get(name, 0) + 1
    metrics["status_counts"] = counts
    if run.plant_fault is not None:
        metrics["plant_fault_steps"] = int(np.count_nonzero(run.plant_fault))
    return metrics
