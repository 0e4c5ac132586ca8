"""Navigation benchmarks: the Sood et al. 2022 grid worlds (ablation of the hacks) and BARN.

Both read their data from ``../shared`` where needed and skip with a message where it is
absent; the Sood worlds are generated here (seeded), so that suite always runs.
"""

from __future__ import annotations

import itertools
import sys
import time
from pathlib import Path

import numpy as np

from ddmpc.bench.tables import success_interval
from ddmpc.model import preset
from ddmpc.navigation import HACKS, navigate
from ddmpc.navigation.config import RESOLUTION_FORMS
from ddmpc.navigation.tasks import SOOD_GOAL, SOOD_START, barn_world_row, default_barn_file, sood_config, sood_worlds
from ddmpc.planning.grid import barn_world_indices
from ddmpc.sim import LatencyConfig

__all__ = ["bench_sood", "bench_resolution_forms", "bench_barn", "bench_dynabarn", "run_nav_bench", "bench_batch"]

#: the batch engine's job: one BARN world (the task preset's, not a copy)
BARN_JOB = "ddmpc.navigation.tasks:barn_world_row"

SHORT = {"resolution": "AR", "corrective": "TC", "adaptive": "AW"}


def _row(label, results):
    keys = ("rms_cross_track_error_m", "rms_linear_jerk", "rms_angular_jerk", "control_frequency_hz",
            "min_clearance_m")
    ok = [m for m in results if m["success"]]
    row = {"hacks": label, "runs": len(results), "success": len(ok), "collisions": sum(m["collided"] for m in results),
           "timeouts": sum(m["timed_out"] for m in results)}
    for k in keys:
        vals = [m[k] for m in results]
        row[k] = float(np.min(vals)) if k == "min_clearance_m" else float(np.mean(vals))
    row["traversal_time_s"] = float(np.mean([m["time_to_goal_s"] for m in ok])) if ok else float("nan")
    row["step_time_ms_median"] = float(np.median([m["step_time_ms"]["median"] for m in results]))
    return row


#: the Sood ablation's sparse spacings (m) for the waypoint density rows (all hacks, the waypoint
#: form; the default 0.5 m is the ablation's own row)
SOOD_SPARSE_SPACINGS_M = (0.25, 1.0, 2.0)


def bench_sood(controller: str = "nmpc-rti", n_worlds: int = 10, dt_s: float = 0.1,
               latency: LatencyConfig | None = None, sparse_spacings_m=SOOD_SPARSE_SPACINGS_M, **fields) -> dict:
    """Ablation over every combination of the three hacks on the Sood worlds (TIAGo base);
    ``latency``: the simulator's (default: navigation's, the measured computation time).

    Each combination with AR runs in both forms of the hack (:data:`RESOLUTION_FORMS`): the
    MPC tracks the kept waypoints ('waypoints', labelled AR) or only the speed profile follows
    them ('profile', labelled AR(p)); and all three hacks in the waypoint form again with the
    sparse spacing at each of ``sparse_spacings_m`` (labelled AR@1.0m+TC+AW, say): what the
    waypoints' density itself changes. ``fields``: any other :class:`~ddmpc.navigation.NavConfig`
    field for every run (``localisation='truth'``, say)."""
    robot = preset("tiago")
    worlds = sood_worlds(n_worlds)
    extra = {**fields, **({"latency": latency} if latency is not None else {})}
    runs = []
    for n in range(len(HACKS) + 1):
        for combo in itertools.combinations(HACKS, n):
            forms = RESOLUTION_FORMS if "resolution" in combo else (RESOLUTION_FORMS[0],)
            for form in forms:
                ar = "AR" if form == "waypoints" else "AR(p)"
                label = "+".join(ar if h == "resolution" else SHORT[h] for h in combo) or "none"
                runs.append((label, combo, {"resolution_form": form}))
    for spacing in sparse_spacings_m:
        runs.append((f"AR@{spacing:g}m+TC+AW", HACKS, {"resolution_form": "waypoints", "sparse_spacing_m": spacing}))
    rows = []
    for label, combo, fields in runs:
        cfg = sood_config(controller, combo, dt_s, **fields, **extra)
        results = [navigate(grid, SOOD_START, SOOD_GOAL, robot, cfg, seed=seed).metrics for seed, grid in worlds]
        rows.append(_row(label, results))
        print(f"  sood {label:<16} done", file=sys.stderr, flush=True)
    print("\n### Sood et al. 2022 setting: 10 worlds, TIAGo base, "
          f"{controller}, dt {dt_s} s, N 20 (AR variable resolution, the MPC tracking the waypoints; AR(p) its "
          "speed-profile form; AR@x m: sparse waypoints x m apart (default 0.5); TC corrective turns, AW adaptive "
          "weights)\n")
    print("| hacks | success | collisions | RMS cross-track (m) | traversal time (s) | RMS lin. jerk (m/s^3) "
          "| RMS ang. jerk (rad/s^3) | min clearance (m) | control rate (Hz) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['hacks']} | {r['success']}/{r['runs']} | {r['collisions']} | {r['rms_cross_track_error_m']:.4f} | "
              f"{r['traversal_time_s']:.1f} | {r['rms_linear_jerk']:.2f} | {r['rms_angular_jerk']:.2f} | "
              f"{r['min_clearance_m']:.3f} | {r['control_frequency_hz']:.0f} |")
    return {"sood": rows}


def bench_resolution_forms(worlds, controller: str = "nmpc-rti", sensing: str = "lidar", barn_file: Path | None = None,
                           latency: LatencyConfig | None = None, forms=RESOLUTION_FORMS, **fields) -> dict:
    """BARN ``worlds`` (indices) with the Jackal, all hacks, once per form of the resolution hack
    (:data:`RESOLUTION_FORMS`), in this process: success, collisions, timeouts, the mean BARN
    score and time per form, and the worlds whose score differs most between the first two;
    ``fields``: any other :class:`~ddmpc.navigation.NavConfig` field for every run."""
    from ddmpc.navigation.tasks import barn_run, flat_metrics
    from ddmpc.planning import load_barn

    latency = latency or LatencyConfig("measured")
    path = barn_file or default_barn_file()
    if path is None:
        print("\n(BARN forms skipped: ../shared/datasets/barn/barn_0-149.json not found)")
        return {"barn_forms": None}
    indices = list(worlds)
    out = {}
    for form in forms:
        rows = []
        for w in indices:
            b = load_barn(str(path), int(w))
            run = barn_run(b, sensing, controller=controller, latency=latency, resolution_form=form, **fields)
            m = navigate(b.grid, b.start_pose, b.goal_xy, run.robot, run.cfg, optimal_path_m=run.optimal_path_m).metrics
            rows.append({"world": w, **flat_metrics(m)})
        ok = [r for r in rows if r["success"]]
        out[form] = {"runs": rows, "success": len(ok), "collisions": sum(bool(r["collided"]) for r in rows),
                     "timeouts": sum(bool(r["timed_out"]) for r in rows),
                     "mean_barn_score": float(np.mean([r["barn_score"] for r in rows])),
                     "mean_time_s": float(np.mean([r["time_to_goal_s"] for r in ok])) if ok else float("nan"),
                     "min_clearance_m": float(np.min([r["min_clearance_m"] for r in rows]))}
        print(f"  barn form {form} done", file=sys.stderr, flush=True)
    what = "known map" if sensing == "none" else "Jackal laser, no map"
    print(f"\n### BARN worlds {_ranges(indices)}: the resolution hack's forms, Jackal, {what}, {controller}, "
          f"all hacks, latency {latency.mode}\n")
    print("| form | worlds | success | collisions | timeouts | mean BARN score | mean time (s) | min clearance (m) |")
    print("|---|---|---|---|---|---|---|---|")
    for form in forms:
        r = out[form]
        print(f"| {form} | {len(indices)} | {r['success']} | {r['collisions']} | {r['timeouts']} | "
              f"{r['mean_barn_score']:.3f} | {r['mean_time_s']:.2f} | {r['min_clearance_m']:.3f} |")
    if len(forms) >= 2:
        a, b = (out[f]["runs"] for f in forms[:2])
        diffs = sorted(((rb["barn_score"] - ra["barn_score"], ra["world"]) for ra, rb in zip(a, b)), key=lambda d: -abs(d[0]))
        print(f"\nscore {forms[1]} - {forms[0]}, largest first: " + ", ".join(f"world {w}: {d:+.3f}" for d, w in diffs[:5]))
    return {"barn_forms": out}


def _ranges(indices) -> str:
    """``[0, 1, 2, 5]`` -> ``'0-2,5'``."""
    out, run = [], []
    for i in indices:
        if run and i == run[-1] + 1:
            run.append(i)
            continue
        if run:
            out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
        run = [i]
    if run:
        out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ",".join(out)


def bench_barn(controller: str = "nmpc-rti", worlds=None, barn_file: Path | None = None, dt_s: float = 0.05,
               sensing: str = "none", workers: int = 1, plant: str = "kinematic",
               latency: LatencyConfig | None = None, localisation: str = "odometry") -> dict:
    """Every BARN world with the Jackal: the known map (``sensing='none'``), or the Jackal's
    laser and no map (``'lidar'``). Success is the benchmark's rule: within the file's goal
    tolerance (1 m) of the goal, without a collision, within the time limit. ``workers`` > 1:
    the worlds run on the batch engine (a Dask LocalCluster of that many processes). ``latency``:
    the simulator's (default: navigation's, the measured computation time); the table shows
    the latency the commands were applied with. ``localisation``: the pose the robot is given
    (its odometry by default; 'truth' for the old, flattering runs); the table shows its drift."""
    latency = latency or LatencyConfig("measured")
    lat = {"latency": latency.mode, "latency_s": latency.fixed_s, "localisation": localisation}
    path = barn_file or default_barn_file()
    if path is None:
        print("\n(BARN skipped: ../shared/datasets/barn/barn_0-149.json not found)")
        return {"barn": None}
    indices = barn_world_indices(path) if worlds is None else list(worlds)
    start = time.perf_counter()
    if workers > 1:
        from ddmpc.evaluation.batch import BatchConfig, Job, run_batch

        jobs = [Job({"world": w}, BARN_JOB,
                    {"barn_file": str(path), "world": w, "controller": controller, "sensing": sensing, "dt_s": dt_s,
                     "plant": plant, **lat})
                for w in indices]
        results, batch = run_batch(jobs, None, BatchConfig(workers=workers, progress=False))
        if batch.failed or batch.interrupted:
            bad = [r for r in results if r["status"] != "ok"]
            raise RuntimeError(f"BARN: {batch.failed} runs failed: {bad[:1]}")
    else:
        results = [{"world": w, **barn_world_row(str(path), w, controller, sensing, dt_s=dt_s, plant=plant, **lat)}
                   for w in indices]
    wall = time.perf_counter() - start
    n = len(results)
    summary = {
        "sensing": sensing, "worlds": n, "success_rate": sum(m["success"] for m in results) / n,
        "collisions": sum(m["collided"] for m in results), "timeouts": sum(m["timed_out"] for m in results),
        "mean_barn_score": float(np.mean([m["barn_score"] for m in results])),
        "mean_time_s": float(np.mean([m["time_to_goal_s"] for m in results if m["success"]] or [np.nan])),
        "min_clearance_m": float(np.min([m["min_clearance_m"] for m in results])),
        "step_time_ms_median": float(np.median([m["step_time_ms_median"] for m in results])),
        "replans_mean": float(np.mean([m["replans"] for m in results])),
        "localisation": localisation, "off_goal": sum(m["off_goal"] for m in results),
        "odometry_drift_m_median": float(np.median([m["odometry_drift_m"] for m in results])),
        "odometry_drift_m_max": float(np.max([m["odometry_drift_m"] for m in results])),
        "wall_time_s": wall, "plant": plant, "latency": results[0]["latency"] if results else latency.mode,
        # the latency the commands were applied with, over every tick of every run (ms)
        "latency_ms_median": float(np.median([m["latency_ms_median"] for m in results])),
        "latency_ms_p95": float(np.median([m["latency_ms_p95"] for m in results])),
        "latency_ms_max": float(np.max([m["latency_ms_max"] for m in results])),
        # the simulator's own cost (the plant's physics and the laser's casts) per simulated second
        "simulation_per_simulated_s": float(sum(m["plant_time_total_s"] + m["scan_time_total_s"] for m in results)
                                            / sum(m["simulated_s"] for m in results)),
    }
    if sensing != "none":
        for key in ("scan_time_ms", "map_update_time_ms", "replan_time_ms"):
            summary[f"{key}_median"] = float(np.median([m[f"{key}_median"] for m in results]))
        # a run reports its re-plans' median, p95 and max: the median and the largest of the
        # runs' p95 (over the runs that re-planned)
        p95s = [m["replan_time_ms_p95"] for m in results if m["replans"]]
        summary["replan_time_ms_p95_median"] = float(np.median(p95s)) if p95s else 0.0
        summary["replan_time_ms_p95_max"] = float(np.max(p95s)) if p95s else 0.0
    what = "known map" if sensing == "none" else "Jackal laser (270 deg, 720 beams, 10 m, 20 Hz), no map"
    body = "kinematic plant" if plant == "kinematic" else "MuJoCo skid-steer plant, solid cylinders"
    print(f"\n### BARN: {n} worlds of {Path(path).name}, Jackal (0.508 x 0.430 m, 2 m/s), {what}, {body}, "
          f"{controller}, dt {dt_s} s\n")
    print("| worlds | success | collisions | timeouts | mean BARN score (max 0.5) | mean time (s) | min clearance (m) "
          "| step median (ms) | re-plans per run | wall time (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    print(f"| {n} | {summary['success_rate']:.1%} | {summary['collisions']} | {summary['timeouts']} | "
          f"{summary['mean_barn_score']:.3f} | {summary['mean_time_s']:.1f} | {summary['min_clearance_m']:.3f} | "
          f"{summary['step_time_ms_median']:.2f} | {summary['replans_mean']:.1f} | {wall:.0f} |")
    failed = [m["world"] for m in results if not m["success"]]
    if failed:
        print(f"\nfailed worlds: {failed}")
    print(f"\nlatency ({summary['latency']}): median {summary['latency_ms_median']:.1f} ms, p95 "
          f"{summary['latency_ms_p95']:.1f} ms (medians over the runs), max {summary['latency_ms_max']:.1f} ms")
    print(f"\nlocalisation ({localisation}): odometry drift at the end median "
          f"{summary['odometry_drift_m_median'] * 100:.1f} cm, max {summary['odometry_drift_m_max'] * 100:.1f} cm; "
          f"{summary['off_goal']} runs ended believing they arrived, truly outside the 1 m")
    if sensing != "none":
        print(f"re-plans: median {summary['replan_time_ms_median']:.1f} ms (the median of the runs' medians); "
              f"p95 {summary['replan_time_ms_p95_median']:.1f} ms (the median of the runs' p95), "
              f"{summary['replan_time_ms_p95_max']:.1f} ms (the largest)")
    print(f"\nsimulation (plant + laser) per simulated second: {summary['simulation_per_simulated_s'] * 1e3:.1f} ms "
          f"({1.0 / summary['simulation_per_simulated_s']:.0f}x real time)")
    return {"barn": summary, "barn_runs": results}


def compare_plants(kinematic: list[dict], physics: list[dict], top: int = 10) -> list[dict]:
    """World by world, the BARN score on the kinematic plant minus that on the physics plant,
    largest drops first, each with what ended the physics run and where it touched."""
    by_world = {r["world"]: r for r in kinematic}
    drops = []
    for p in physics:
        k = by_world.get(p["world"])
        if k is None:
            continue
        cause = ("collision" if p["collided"] else "timeout" if p["timed_out"]
                 else "slower" if p["barn_score"] < k["barn_score"] else "-")
        drops.append({"world": p["world"], "kinematic": k["barn_score"], "physics": p["barn_score"],
                      "drop": k["barn_score"] - p["barn_score"], "cause": cause,
                      "contact_time_s": p.get("contact_time_s"), "contact_obstacle": p.get("contact_obstacle")})
    drops.sort(key=lambda d: -d["drop"])
    print(f"\n### BARN, kinematic -> physics: the {min(top, len(drops))} largest drops in score\n")
    print("| world | kinematic | physics | drop | cause | contact at (s) |\n|---|---|---|---|---|---|")
    for d in drops[:top]:
        at = f"{d['contact_time_s']:.2f}" if d["contact_time_s"] is not None else ""
        print(f"| {d['world']} | {d['kinematic']:.3f} | {d['physics']:.3f} | {d['drop']:.3f} | {d['cause']} | {at} |")
    causes = {c: sum(d["cause"] == c for d in drops) for c in ("collision", "timeout", "slower")}
    print(f"\nworlds worse in physics: {causes['collision']} collisions, {causes['timeout']} timeouts, "
          f"{causes['slower']} slower; mean drop {np.mean([d['drop'] for d in drops]):.3f}")
    return drops


def run_nav_bench(controller: str = "nmpc-rti", sensing: str = "none", workers: int = 1,
                  plant: str = "kinematic", latency: LatencyConfig | None = None, worlds=None,
                  localisation: str = "odometry", barn_file: Path | None = None) -> dict:
    """The Sood ablation and BARN with the known map; with ``sensing='lidar'`` BARN with the
    laser and no map too, in the same run, and the ratio of their mean scores. ``workers`` > 1:
    the BARN worlds on the batch engine. ``plant='mujoco'``: BARN (with ``sensing``) on the
    kinematic plant and on the MuJoCo Jackal in the same run, compared world by world.
    ``latency``: the simulator's (default: the measured computation time); ``worlds``: only
    these BARN worlds (default all), and then no Sood ablation (a subset is a BARN question);
    ``barn_file``: a BARN-format file in place of the development worlds (``ddmpc worlds`` writes
    BARN-like ones), and no Sood ablation either."""
    start = time.perf_counter()
    kw = {"workers": workers, "latency": latency, "worlds": worlds, "localisation": localisation,
          "barn_file": barn_file}
    if plant == "mujoco":
        out = bench_barn(controller, sensing=sensing, **kw)
        if out.get("barn"):
            phys = bench_barn(controller, sensing=sensing, plant="mujoco", **kw)
            out["barn_physics"], out["barn_physics_runs"] = phys["barn"], phys["barn_runs"]
            out["physics_drops"] = compare_plants(out["barn_runs"], phys["barn_runs"])
        print(f"\n({time.perf_counter() - start:.0f} s)")
        return out
    sood = sensing == "none" and worlds is None and barn_file is None
    out = bench_sood(controller, latency=latency, localisation=localisation) if sood else {}
    out.update(bench_barn(controller, **kw))
    if sensing != "none" and out.get("barn"):
        lidar = bench_barn(controller, sensing=sensing, **kw)
        out["barn_lidar"], out["barn_lidar_runs"] = lidar["barn"], lidar["barn_runs"]
        ratio = out["barn_lidar"]["mean_barn_score"] / out["barn"]["mean_barn_score"]
        out["lidar_to_known_score_ratio"] = ratio
        print(f"\nlaser / known map, mean BARN score: {ratio:.3f}")
    print(f"\n({time.perf_counter() - start:.0f} s)")
    return out


#: the batch engine's job: one DynaBARN world
DYNABARN_JOB = "ddmpc.navigation.tasks:dynabarn_world_row"


def bench_dynabarn(controller: str = "nmpc-rti", worlds=None, dynabarn_file: Path | None = None, workers: int = 1,
                   latency: LatencyConfig | None = None, localisation: str = "odometry", seeds=(0,)) -> dict:
    """The DynaBARN worlds (moving cylinders; the challenge's rules), the Jackal with its laser,
    twice in one run: with the movers tracked and predicted in the MPC, and the ablation with
    tracking off (every return static, as in a static world), each world once per seed of
    ``seeds`` (the laser's noise and the gyro's). Per difficulty level: success with its 95 %
    interval, collisions, timeouts, mean score; the tracker's errors against the true movers;
    the sensing tick (map update, with the tracker in it) of both."""
    from ddmpc.navigation.tasks import default_dynabarn_file, dynabarn_world_row

    latency = latency or LatencyConfig("measured")
    path = dynabarn_file or default_dynabarn_file()
    if path is None:
        print("\n(DynaBARN skipped: ../shared/datasets/dynabarn/dynabarn_dev.json not found)")
        return {"dynabarn": None}
    if worlds is None:
        import json

        worlds = [w["index"] for w in json.loads(Path(path).read_text(encoding="utf-8"))["worlds"]]
    indices = list(worlds)
    seeds = list(seeds)
    runs = [(w, s) for s in seeds for w in indices]
    out: dict = {}
    for tracking in (True, False):
        kw = {"controller": controller, "tracking": tracking, "latency": latency.mode, "latency_s": latency.fixed_s,
              "localisation": localisation}
        start = time.perf_counter()
        if workers > 1:
            from ddmpc.evaluation.batch import BatchConfig, Job, run_batch

            jobs = [Job({"world": w, "seed": s}, DYNABARN_JOB, {"dynabarn_file": str(path), "world": w, "seed": s, **kw})
                    for w, s in runs]
            rows, batch = run_batch(jobs, None, BatchConfig(workers=workers, progress=False))
            if batch.failed or batch.interrupted:
                raise RuntimeError(f"DynaBARN: {batch.failed} runs failed: {[r for r in rows if r['status'] != 'ok'][:1]}")
        else:
            rows = [{"world": w, "seed": s, **dynabarn_world_row(str(path), w, seed=s, **kw)} for w, s in runs]
        key = "tracked" if tracking else "static"
        out[key] = {"runs": rows, "levels": _dynabarn_levels(rows), "wall_time_s": time.perf_counter() - start}
    print(f"\n### DynaBARN: {len(indices)} worlds x {len(seeds)} seed(s), Jackal with its laser, no map, {controller}, "
          f"dt 0.05 s, latency {latency.mode}\n")
    print("| movers | level | runs | success (95 % interval) | collisions | timeouts | mean score (max 0.5) | mean time (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for key, label in (("tracked", "tracked, predicted"), ("static", "static returns (ablation)")):
        for level, r in out[key]["levels"].items():
            lo, hi = r["success_interval"]
            print(f"| {label} | {level} | {r['runs']} | {r['success_rate']:.0%} ({lo:.0%}-{hi:.0%}) | {r['collisions']} | "
                  f"{r['timeouts']} | {r['mean_score']:.3f} | {r['mean_time_s']:.1f} |")
    t = out["tracked"]["runs"]
    pos = [r["movers_position_error_m_median"] for r in t if r.get("movers_position_error_m_median") is not None]
    pos95 = [r["movers_position_error_m_p95"] for r in t if r.get("movers_position_error_m_p95") is not None]
    vel = [r["movers_velocity_error_mps_median"] for r in t if r.get("movers_velocity_error_mps_median") is not None]
    vel95 = [r["movers_velocity_error_mps_p95"] for r in t if r.get("movers_velocity_error_mps_p95") is not None]
    tick_t = float(np.median([r["map_update_time_ms_median"] for r in t]))
    tick_s = float(np.median([r["map_update_time_ms_median"] for r in out["static"]["runs"]]))
    # the tracker's cost on the same scans (each tracked run's whole map update over its fold
    # alone): the ablation's runs are other drives (most end in a collision near the start, where
    # the rays are short), so their ratio measures the drives as much as the tracker
    same_scans = [r["map_update_time_ms_median"] / r["map_fold_time_ms_median"] for r in t
                  if r.get("map_fold_time_ms_median")]
    summary = {"position_error_m_median": float(np.median(pos)) if pos else None,
               "position_error_m_p95": float(np.median(pos95)) if pos95 else None,
               "velocity_error_mps_median": float(np.median(vel)) if vel else None,
               "velocity_error_mps_p95": float(np.median(vel95)) if vel95 else None,
               "map_update_ms_tracked": tick_t, "map_update_ms_static": tick_s,
               "sensing_tick_ratio": tick_t / tick_s if tick_s > 0 else None,
               "sensing_tick_ratio_same_scans": float(np.median(same_scans)) if same_scans else None}
    out["tracker"] = summary
    if pos:
        print(f"\ntracker against the true movers (medians over the worlds): position error median "
              f"{summary['position_error_m_median']:.3f} m, p95 {summary['position_error_m_p95']:.3f} m; velocity error "
              f"median {summary['velocity_error_mps_median']:.3f} m/s, p95 {summary['velocity_error_mps_p95']:.3f} m/s")
    if same_scans:
        print(f"\nsensing tick with the tracker against the map's fold alone, on the same scans (median over the "
              f"tracked runs): {summary['sensing_tick_ratio_same_scans']:.2f}x")
    print(f"sensing tick (map update, median of the runs' medians): tracked {tick_t:.2f} ms, static returns' runs "
          f"{tick_s:.2f} ms ({summary['sensing_tick_ratio']:.2f}x; other drives)")
    failed = [r["world"] if len(seeds) == 1 else f"{r['world']} (seed {r['seed']})" for r in t if not r["success"]]
    if failed:
        print(f"\nfailed runs (tracked): {', '.join(map(str, failed))}")
    return {"dynabarn": out}


def _dynabarn_levels(rows: list[dict]) -> dict:
    """Success (with its 95 % interval), collisions, timeouts and the mean score of ``rows`` per
    level, and over all; ``worlds`` the distinct worlds, ``runs`` the runs (a world per seed)."""
    out = {}
    for level in ("easy", "medium", "hard", "all"):
        sel = [r for r in rows if level == "all" or r["level"] == level]
        if not sel:
            continue
        ok = [r for r in sel if r["success"]]
        out[level] = {"worlds": len({r["world"] for r in sel}), "runs": len(sel), "success_rate": len(ok) / len(sel),
                      "success_interval": list(success_interval(len(ok), len(sel))),
                      "collisions": sum(bool(r["collided"]) for r in sel), "timeouts": sum(bool(r["timed_out"]) for r in sel),
                      "mean_score": float(np.mean([r["barn_score"] for r in sel])),
                      "mean_time_s": float(np.mean([r["time_to_goal_s"] for r in ok])) if ok else float("nan")}
    return out


def bench_batch(controller: str = "nmpc-rti", worlds=None, barn_file: Path | None = None) -> dict:
    """BARN with the known map through the batch engine, first with 1 worker process, then with
    2, in one invocation: the wall time of each (cluster start-up included, what the user
    waits for) and their ratio; the rows of the two must agree."""
    from ddmpc.evaluation.batch import BatchConfig, Job, run_batch

    path = barn_file or default_barn_file()
    if path is None:
        print("\n(batch bench skipped: ../shared/datasets/barn/barn_0-149.json not found)")
        return {"batch": None}
    indices = list(range(150)) if worlds is None else list(worlds)
    # the rows of 1 and 2 workers must agree: the computation's wall time (which differs with the
    # load) must not enter them, so no latency here
    jobs = [Job({"world": w}, BARN_JOB, {"barn_file": str(path), "world": w, "controller": controller,
                                         "latency": "none"}) for w in indices]
    out = {}
    scores = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        rows, summary = run_batch(jobs, None, BatchConfig(workers=workers, progress=False))
        out[workers] = time.perf_counter() - t0
        scores[workers] = [r.get("barn_score") for r in rows]
        if summary.failed:
            raise RuntimeError(f"batch bench: {summary.failed} runs failed with {workers} workers")
    ratio = out[2] / out[1]
    same = scores[1] == scores[2]
    print(f"\n### Batch engine: {len(jobs)} BARN worlds (known map, {controller}) on a LocalCluster\n")
    print("| workers | wall time (s) |\n|---|---|")
    print(f"| 1 | {out[1]:.1f} |\n| 2 | {out[2]:.1f} |")
    print(f"\n2 workers / 1 worker, wall time: {ratio:.2f}; the rows' scores are {'equal' if same else 'DIFFERENT'}")
    return {"batch": {"worlds": len(jobs), "wall_1_worker_s": out[1], "wall_2_workers_s": out[2], "ratio": ratio,
                      "scores_equal": same}}
