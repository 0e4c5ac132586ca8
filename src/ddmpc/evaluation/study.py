"""Parameter studies: what one or two of the MPC's settings do to tracking, effort and cost.

The lifted-MPC tutorial ends with its observations (a higher tracking weight W4 tracks more
closely at more control effort; a higher input-change weight W3 gives smoother, slower
responses; a longer prediction horizon f tracks better at more computation). A study measures
them: for each value of the varied setting (each pair of values, for two), seeded closed-loop
runs of a scenario on the batch engine, and per value the measures of :data:`MEASURES`.

Settings (:data:`STUDY_PARAMS`): ``w4`` scales the state-error weight Q (the tutorial's W4),
``w3`` the input-change weight R_delta (W3; where the scenario has none, R_delta = value x R),
``r`` the input weight R, ``horizon`` is the
prediction horizon f (steps), ``control-horizon`` the control horizon v (steps, the lifted
MPC), ``dt`` the control period (s; the horizon in steps is kept, so the look-ahead in seconds
grows with it).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ddmpc.config import ConfigError, load_scenario

__all__ = ["STUDY_PARAMS", "MEASURES", "apply_setting", "check_vary", "study_row", "study", "summarise_study"]

STUDY_PARAMS = ("w4", "w3", "r", "horizon", "control-horizon", "dt")
#: measure -> (column, label with units)
MEASURES = {
    "rms_cross_track_error_m": "RMS cross-track error (m)",
    "rms_tracking_error_m": "RMS tracking error (m)",
    "late_rms_tracking_error_m": "RMS tracking error, second half (m)",
    "converge_time_s": "time to stay within 2 cm (s)",
    "control_effort": "control effort (sum u^2 dt, m^2/s)",
    "rms_input_change_mps": "RMS wheel-speed change per step (m/s)",
    "rms_angular_jerk": "RMS angular jerk (rad/s^3)",
    "peak_wheel_speed_fraction": "peak wheel speed / bound",
    "step_time_ms_median": "controller step median (ms)",
    "step_time_ms_p95": "controller step p95 (ms)",
}
#: the tracking error a run must stay within to have converged (m)
CONVERGED_M = 0.02


def _check_value(param: str, value: float) -> None:
    if param in ("horizon", "control-horizon"):
        if not (float(value).is_integer() and 1 <= value <= 500):
            raise ConfigError(f"study.values: {param} takes whole numbers of steps in [1, 500], got {value:g}")
    elif param == "dt":
        if not 0.005 <= value <= 1.0:
            raise ConfigError(f"study.values: dt takes periods in [0.005, 1] s, got {value:g}")
    elif not (math.isfinite(value) and 1e-4 <= value <= 1e4):
        raise ConfigError(f"study.values: {param} takes scale factors in [1e-4, 1e4], got {value:g}")


def apply_setting(scenario, param: str, value: float):
    """``scenario`` with the setting ``param`` at ``value`` (see the module's description)."""
    if param not in STUDY_PARAMS:
        raise ConfigError(f"study.vary: must be one of {', '.join(STUDY_PARAMS)}, got {param!r}")
    _check_value(param, value)
    ctrl = dict(scenario.controller)
    weights = dict(ctrl.get("weights", {}))
    from ddmpc.control.weights import MpcWeights

    default = MpcWeights()
    if param in ("w4", "w3", "r"):
        key, base = {"w4": ("q", default.q), "w3": ("r_delta", default.r_delta), "r": ("r", default.r)}[param]
        base = [float(w) for w in weights.get(key, base)]
        if param == "w3" and not any(base):
            # no input-change weight to scale: W3 = value x R, so that the value still means "how
            # much smoothness, relative to effort"
            base = [float(w) for w in weights.get("r", default.r)]
        weights[key] = [w * value for w in base]
        if param == "w4" and "q_e" in weights:
            weights["q_e"] = [float(w) * value for w in weights["q_e"]]
        ctrl["weights"] = weights
    elif param == "horizon":
        ctrl["horizon"] = int(value)
        if ctrl.get("control_horizon", 0) > int(value):
            ctrl["control_horizon"] = int(value)
    elif param == "control-horizon":
        if ctrl.get("type") not in ("lmpc", "lmpc-unconstrained"):
            raise ConfigError("study.vary: control-horizon is the lifted MPC's; use study.controller lmpc")
        if int(value) > ctrl.get("horizon", 20):
            raise ConfigError(f"study.values: control-horizon {int(value)} is longer than the horizon "
                              f"{ctrl.get('horizon', 20)}")
        ctrl["control_horizon"] = int(value)
    else:
        return dataclasses.replace(scenario, controller=ctrl, dt_s=float(value))
    return dataclasses.replace(scenario, controller=ctrl)


def study_row(scenario_name: str, settings: dict, controller: str | None = None, seed: int = 0,
              perturb_set: str = "none") -> dict:
    """One seeded run of ``scenario_name`` with ``settings`` ``{param: value}`` applied; the
    study's measures and the run's metrics as one flat row. A job of the batch engine."""
    from ddmpc.evaluation.perturb import perturb
    from ddmpc.metrics import compute_metrics
    from ddmpc.runner import run_scenario

    sc = load_scenario(scenario_name)
    if controller:
        sc = dataclasses.replace(sc, controller={**sc.controller, "type": controller})
    for param, value in settings.items():
        sc = apply_setting(sc, param, value)
    sc, _ = perturb(sc, perturb_set, seed)
    run = run_scenario(sc)
    m = compute_metrics(run)
    row = {k: v for k, v in m.items() if isinstance(v, (int, float, bool)) and not isinstance(v, dict)}
    for key in ("step_time_ms", "solve_time_ms"):
        for stat, v in m[key].items():
            row[f"{key}_{stat}"] = v
    # states[k] and reference_time[k] are both at time k dt (as compute_metrics pairs them)
    err = (np.hypot(*(run.states[:-1, :2] - run.reference_time[:, :2]).T) if run.reference_time is not None
           else None)
    row["late_rms_tracking_error_m"] = (float(np.sqrt(np.mean(err[len(err) // 2:] ** 2)))
                                        if err is not None and len(err) else math.nan)
    if err is not None and len(err):
        outside = np.flatnonzero(err > CONVERGED_M)
        row["converge_time_s"] = (0.0 if not len(outside) else
                                  (float((outside[-1] + 1) * run.dt_s) if outside[-1] < len(err) - 1 else math.nan))
    else:
        row["converge_time_s"] = math.nan
    du = np.diff(run.commands, axis=0)
    row["rms_input_change_mps"] = float(np.sqrt(np.mean(du ** 2))) if len(du) else 0.0
    row["peak_wheel_speed_fraction"] = m["max_abs_wheel_speed_mps"] / run.robot.max_wheel_speed_mps
    return row


def check_vary(scenario_name: str, vary: list[tuple[str, list[float]]], controller: str | None = None):
    """Check a study's settings and every value against the scenario (a ConfigError naming
    the field, ``study.vary`` or ``study.values``) before any run starts; returns the scenario
    with ``controller`` applied."""
    if not 1 <= len(vary) <= 2:
        raise ConfigError("study.vary: one or two settings")
    if len({p for p, _ in vary}) != len(vary):
        raise ConfigError("study.vary: the two settings must differ")
    base = load_scenario(scenario_name)
    if controller:
        base = dataclasses.replace(base, controller={**base.controller, "type": controller})
    for param, values in vary:
        if not values or len(values) > 50:
            raise ConfigError(f"study.values: 1 to 50 values for {param}, got {len(values)}")
        for v in values:
            apply_setting(base, param, v)
    return base


def study(scenario_name: str, vary: list[tuple[str, list[float]]], controller: str | None = None, seeds: int = 1,
          perturb_set: str = "none", workers: int = 2, scheduler: str | None = None, progress: bool = True) -> list[dict]:
    """Every combination of the values in ``vary`` (one or two ``(param, values)``) x ``seeds``,
    on the batch engine; returns one row per run (key columns ``p_<param>`` and ``seed``)."""
    import itertools

    from ddmpc.evaluation.batch import BatchConfig, Job, run_batch

    base = check_vary(scenario_name, vary, controller)
    jobs = []
    for combo in itertools.product(*[[(p, v) for v in vs] for p, vs in vary]):
        settings = dict(combo)
        for seed in range(seeds):
            key = {"task": "study", "scenario": scenario_name, "controller": controller or base.controller["type"],
                   **{f"p_{p}": v for p, v in settings.items()}, "seed": seed}
            jobs.append(Job(key, "ddmpc.evaluation.study:study_row",
                            {"scenario_name": scenario_name, "settings": settings, "controller": controller,
                             "seed": seed, "perturb_set": perturb_set}))
    rows, summary = run_batch(jobs, None, BatchConfig(workers=workers, scheduler=scheduler, progress=progress))
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        raise ConfigError(f"study: {len(failed)} runs failed, the first: {failed[0]['error']}")
    return rows


def summarise_study(rows: list[dict], params: list[str]) -> list[dict]:
    """The mean of each measure over the seeds, per value (pair of values)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault(tuple(r[f"p_{p}"] for p in params), []).append(r)
    out = []
    for values, rs in sorted(groups.items()):
        row = {p: v for p, v in zip(params, values)}
        row["runs"] = len(rs)
        for col in MEASURES:
            vals = np.array([r.get(col, math.nan) for r in rs], dtype=float)
            row[col] = float(np.nanmean(vals)) if np.isfinite(vals).any() else math.nan
        out.append(row)
    return out
