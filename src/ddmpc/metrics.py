"""Run metrics: pure functions over the arrays of a :class:`~ddmpc.sim.RunResult`."""

from __future__ import annotations

import numpy as np

from ddmpc.control.base import SolveStatus
from ddmpc.model import wheels_to_twist, wrap_angle

__all__ = ["cross_track_errors_m", "jerk", "summary_stats_ms", "compute_metrics"]


def cross_track_errors_m(xy_m: np.ndarray, path_xy_m: np.ndarray) -> np.ndarray:
    """True distance ``(n,)`` (m) from each point of ``xy_m`` ``(n, 2)`` to the polyline ``path_xy_m``.

    The distance to a segment is at most the distance ``r`` to the nearest vertex, so only
    segments with an end within ``r + L`` (``L`` the longest segment) can be nearer; those are
    found with a KD-tree and measured exactly. Dense paths give a few candidates per point,
    sparse polylines (a handful of long segments) fall back to all of them. Small problems
    (up to a million point-segment pairs) measure every segment directly.
    """
    xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    path = np.asarray(path_xy_m, dtype=float).reshape(-1, 2)
    if len(path) == 1 or len(xy) == 0:
        return np.hypot(*(xy - path[0]).T)
    a_all, b_all = path[:-1], path[1:]
    if len(xy) * len(a_all) <= 1_000_000:
        # small enough to measure every segment directly (no KD-tree, no scipy.spatial import)
        return _segment_distances(xy[:, None, :], a_all[None], (b_all - a_all)[None]).min(axis=1)
    longest = float(np.max(np.hypot(*(b_all - a_all).T)))
    from scipy.spatial import cKDTree  # here: scipy.spatial adds 0.1 s to every process start

    tree = cKDTree(path)
    r, _ = tree.query(xy)
    best = r.copy()
    # candidate (point, segment) pairs, processed in bounded chunks of points
    chunk = max(1, 2_000_000 // max(1, len(path)))
    for lo in range(0, len(xy), chunk):
        pts = xy[lo:lo + chunk]
        near = tree.query_ball_point(pts, r[lo:lo + chunk] + longest + 1e-12)
        counts = np.fromiter((len(n) for n in near), dtype=int, count=len(near))
        if not counts.sum():
            continue
        p_idx = np.repeat(np.arange(len(pts)), counts)
        v_idx = np.concatenate([np.asarray(n, dtype=int) for n in near if len(n)])
        # a vertex belongs to the segments before and after it
        seg = np.concatenate([v_idx - 1, v_idx])
        p_idx = np.concatenate([p_idx, p_idx])
        keep = (seg >= 0) & (seg < len(path) - 1)
        seg, p_idx = seg[keep], p_idx[keep]
        d = _segment_distances(pts[p_idx], a_all[seg], b_all[seg] - a_all[seg])
        np.minimum.at(best, lo + p_idx, d)
    return best


def _segment_distances(q: np.ndarray, a: np.ndarray, ab: np.ndarray) -> np.ndarray:
    """Distance from points ``q`` to the segments ``a -> a + ab`` (broadcast over leading axes)."""
    s = np.clip(np.sum((q - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-18), 0.0, 1.0)
    d = a + s[..., None] * ab - q
    return np.hypot(d[..., 0], d[..., 1])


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
    # null (JSON) when the goal was never reached, never the run length
    metrics["time_to_goal_s"] = (None if run.finished_step is None
                                 else (run.finished_step + 1) * run.dt_s)
    twist = wheels_to_twist(run.commands, run.robot.wheel_base_m)
    metrics["control_effort"] = float(np.sum(run.commands**2) * run.dt_s)
    metrics["rms_linear_jerk"] = _rms(jerk(twist[:, 0], run.dt_s))
    metrics["rms_angular_jerk"] = _rms(jerk(twist[:, 1], run.dt_s))
    metrics["max_abs_wheel_speed_mps"] = float(np.max(np.abs(run.commands))) if run.steps else 0.0
    # What the solver asked for, before the controller's safety clip: a bound missing from the
    # optimisation shows here (the commands themselves are clipped and cannot exceed it).
    bound = run.robot.max_wheel_speed_mps + bound_tolerance_mps
    metrics["max_abs_planned_wheel_speed_mps"] = float(np.max(np.abs(run.planned))) if run.steps else 0.0
    metrics["wheel_speed_violations"] = int(np.count_nonzero(np.any(np.abs(run.planned) > bound, axis=1)))
    metrics["safety_clips"] = int(np.count_nonzero(run.clipped))
    metrics["step_time_ms"] = summary_stats_ms(run.step_time_s)
    metrics["solve_time_ms"] = summary_stats_ms(run.solve_time_s)
    metrics["solver_failures"] = int(sum(SolveStatus(s).is_fallback for s in run.status))
    # iteration limit reached: the plan was applied, but the solver did not converge
    metrics["solver_max_iter"] = int(np.count_nonzero(run.status == int(SolveStatus.MAX_ITER)))
    counts: dict[str, int] = {}
    for s in run.status:
        name = SolveStatus(s).name
        counts[name] = counts.get(name, 0) + 1
    metrics["status_counts"] = counts
    if run.plant_fault is not None:
        metrics["plant_fault_steps"] = int(np.count_nonzero(run.plant_fault))
    return metrics
