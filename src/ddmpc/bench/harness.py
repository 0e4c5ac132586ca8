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

from ddmpc.bench.tables import print_table
from ddmpc.config import load_scenario
from ddmpc.control.registry import build_controller
from ddmpc.control.weights import MpcWeights
from ddmpc.metrics import compute_metrics
from ddmpc.runner import build_loop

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
    run = build_loop(scenario, controller).run(seed=scenario.seed)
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
    print_table("Tracking, N = 20 (full controller step per control step)", rows, TRACKING_COLUMNS)
    scaling = []
    for n in horizons:
        for name in names:
            row = _run_case("sine", name, n, duration_s=scaling_duration_s)
            if row is not None:
                scaling.append(row)
                print(f"  N={n:<4} {name:<20} {row['median_ms']:8.3f} ms", file=sys.stderr, flush=True)
    _ratio_rows(scaling)
    print_table(f"Horizon scaling, sine task ({scaling_duration_s:g} s)", scaling, SCALING_COLUMNS)
    skipped = [n for n in ("cvxpy-ltv", "do-mpc") if not any(r["controller"] == n for r in rows + scaling)]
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
    print_table("LMPC step, sine task", rows, cols)
    condensing = _bench_condensing(horizons)
    return {"machine": machine_info(), "lmpc": rows, "condensing": condensing}


def _bench_condensing(horizons, repeats: int = 300) -> list[dict]:
    """The compiled condensing against the same H and g built with numpy from the tutorial's
    lifted matrices (O, M), in the same run."""
    from ddmpc.control.lmpc import LinearMpc, LmpcConfig, error_dynamics, lifted_matrices
    from ddmpc.model import preset
    from ddmpc.reference import SineReference, TrajectoryTracking

    robot = preset("burger")
    out = []
    for n in horizons:
        mpc = LinearMpc(robot, LmpcConfig(horizon=n, dt_s=0.1))
        state = np.array([0.1, -0.1, 0.1])
        window = TrajectoryTracking(SineReference(0.15, 0.5, 1.0, 60.0), robot.wheel_base_m).window(1.0, state, n, 0.1)
        w4 = mpc.stage_weights.q.reshape(-1)

        def numpy_form():
            a, b, c = error_dynamics(window, 0.1, robot.wheel_base_m)
            o, m, w = lifted_matrices(a, b, n, c)
            mw = m.T * w4
            return mw @ m, mw @ (o @ (state - window.states[0]) + w)

        timings = {}
        for label, fn in (("compiled", lambda: mpc.condensed_qp(state, window)), ("numpy", numpy_form)):
            fn()
            t0 = time.perf_counter()
            for _ in range(repeats):
                fn()
            timings[label] = (time.perf_counter() - t0) / repeats * 1e3
        out.append({"horizon": n, "compiled_ms": timings["compiled"], "numpy_ms": timings["numpy"],
                    "ratio": timings["numpy"] / timings["compiled"]})
    print("\n### Condensing (linearise + lifted prediction + H, g), compiled vs numpy lifted form\n")
    print("| N | compiled (ms) | numpy O, M form (ms) | ratio |")
    print("|---|---|---|---|")
    for r in out:
        print(f"| {r['horizon']} | {r['compiled_ms']:.4f} | {r['numpy_ms']:.4f} | {r['ratio']:.1f}x |")
    return out


def bench_steady_state(robots=("burger", "jackal")) -> list[dict]:
    """What the physics robots do with the wheel speeds of a unicycle command: steady-state speed
    and turn rate over the commanded ones (2 s settled, 2 s measured), and the effective track
    a unicycle model needs to turn as they do."""
    from ddmpc.model import preset
    from ddmpc.sim.mujoco_plant import effective_track_m, steady_state

    rows = []
    print("\n### Physics robots: steady state against the commanded wheel speeds\n")
    print("| robot | drive | v cmd (m/s) | omega cmd (rad/s) | speed / cmd | turn rate / cmd | scrub (1 - turn ratio) |")
    print("|---|---|---|---|---|---|---|")
    for name in robots:
        robot = preset(name)
        vmax, wmax = robot.max_linear_speed_mps, robot.max_angular_speed_radps
        for v, w in ((0.75 * vmax, 0.0), (0.0, 0.25 * wmax), (0.0, 0.5 * wmax), (0.5 * vmax, 0.25 * wmax)):
            speed, rate = steady_state(robot, v, w)
            row = {"robot": name, "v_mps": v, "omega_radps": w, "speed_ratio": speed / v if v else None,
                   "turn_ratio": rate / w if w else None}
            rows.append(row)
            drive = "skid-steer" if name == "jackal" else "two-wheel"
            sr = f"{row['speed_ratio']:.3f}" if v else "-"
            tr = f"{row['turn_ratio']:.3f}" if w else "-"
            sc = f"{1 - row['turn_ratio']:.0%}" if w else "-"
            print(f"| {name} | {drive} | {v:.2f} | {w:.2f} | {sr} | {tr} | {sc} |")
        track = effective_track_m(robot)
        rows.append({"robot": name, "effective_track_m": track, "track_m": robot.wheel_base_m})
        print(f"| {name} | effective track {track:.3f} m | | | (nominal {robot.wheel_base_m:.3f} m: "
              f"{track / robot.wheel_base_m:.2f}x) | | |")
    return rows


def bench_physics_laser(scans: int = 200) -> dict:
    """The physics laser: the compiled cast against ``mj_multiRay`` on the same scene (BARN world 0
    where ``../shared`` is present, else 40 seeded cylinders in a 10 m square), the Jackal's
    720 beams, timed in the same run; and, with the body pitched 1.5 degrees, the fraction of
    beams on which the two agree within 0.5 mm."""
    import math
    import time

    from ddmpc.model import preset
    from ddmpc.navigation.tasks import default_barn_file
    from ddmpc.perception import LASER_PRESETS, LaserWorld
    from ddmpc.planning import load_barn
    from ddmpc.sim import PlantConfig
    from ddmpc.sim.mujoco_plant import MujocoPlant

    robot = preset("jackal")
    laser = LASER_PRESETS[robot.laser]          # its own
    barn = default_barn_file()
    if barn is not None:
        b = load_barn(barn, 0)
        world, pose, where = LaserWorld.from_grid(b.grid), b.start_pose, "BARN world 0"
    else:
        rng = np.random.default_rng(0)
        xy = rng.uniform(-5, 5, (40, 2))
        xy = xy[np.hypot(*xy.T) > 1.0]
        world = LaserWorld(np.column_stack([xy, np.full(len(xy), 0.1)]), extent_m=(-5.0, 5.0, -5.0, 5.0))
        pose, where = np.zeros(3), "40 seeded cylinders"
    plant = MujocoPlant(robot, PlantConfig(model="mujoco"), 0.05, world=world, laser_mount_m=laser.mount_m)
    plant.reset(pose)
    times = {}
    for exact in (False, True):
        plant.scan(world, laser, 0.0, exact=exact)            # load the compiled code first
        t0 = time.perf_counter()
        for _ in range(scans):
            plant.scan(world, laser, 0.0, exact=exact)
        times[exact] = (time.perf_counter() - t0) / scans
    half = 0.5 * math.radians(1.5)                            # pitch the body nose-down
    w, x, y, z = plant.data.qpos[3:7].copy()
    c, s_ = math.cos(half), math.sin(half)
    plant.data.qpos[3:7] = [w * c - y * s_, x * c - z * s_, w * s_ + y * c, x * s_ + z * c]
    a, b_ = plant.scan(world, laser, 0.0).ranges_m, plant.scan(world, laser, 0.0, exact=True).ranges_m
    both = np.isfinite(a) & np.isfinite(b_)
    agree = float(np.mean(np.abs(a[both] - b_[both]) < 5e-4))
    print(f"\n### Physics laser ({where}, 720 beams, {scans} scans each)\n")
    print("| cast | ms per scan |\n|---|---|")
    print(f"| compiled (default) | {times[False] * 1e3:.3f} |\n| mj_multiRay (exact=True) | {times[True] * 1e3:.3f} |")
    print(f"\nmj_multiRay / compiled: {times[True] / times[False]:.1f}x; pitched 1.5 degrees, {agree:.0%} of the "
          f"beams agree within 0.5 mm")
    return {"scene": where, "compiled_ms": times[False] * 1e3, "mj_multiray_ms": times[True] * 1e3,
            "pitched_agree_fraction": agree}


def bench_physics(tasks=TASKS, controllers=("lmpc", "nmpc-rti", "nmpc-ms", "pure-pursuit"), n_worlds: int = 3) -> dict:
    """Every controller on the reference tasks and a few Sood grid worlds, on the kinematic
    plant and on the MuJoCo physics plant."""
    import importlib.util

    if importlib.util.find_spec("mujoco") is None:
        print("\n(physics skipped: mujoco not installed)")
        return {"physics": None}
    from ddmpc.model import preset
    from ddmpc.navigation import for_physics, navigate
    from ddmpc.navigation.tasks import SOOD_GOAL, SOOD_START, sood_config, sood_worlds
    from ddmpc.sim import PlantConfig

    steady = bench_steady_state()
    laser = bench_physics_laser()
    rows = []
    for task in tasks:
        for name in controllers:
            row = {"task": task, "controller": name}
            for model in ("kinematic", "mujoco"):
                scenario = load_scenario(task)
                scenario = dataclasses.replace(scenario, plant=PlantConfig(model=model),
                                               controller={**scenario.controller, "type": name})
                m = compute_metrics(build_loop(scenario).run(seed=scenario.seed))
                row[f"{model}_rms_m"] = m.get("rms_tracking_error_m", float("nan"))
                row[f"{model}_cte_m"] = m["rms_cross_track_error_m"]
            rows.append(row)
    robot = preset("tiago")
    for seed, grid in sood_worlds(n_worlds):
        for name in ("nmpc-rti", "nmpc-ms", "pure-pursuit"):
            row = {"task": f"sood world {seed}", "controller": name}
            for model in ("kinematic", "mujoco"):
                # as a robot's driver sets it up on that plant (the navigate command and the BARN bench do too)
                cfg = for_physics(sood_config(name, plant=PlantConfig(model=model)), robot)
                m = navigate(grid, SOOD_START, SOOD_GOAL, robot, cfg).metrics
                row[f"{model}_rms_m"] = m["time_to_goal_s"] if m["success"] else float("nan")
                row[f"{model}_cte_m"] = m["rms_cross_track_error_m"]
                row[f"{model}_ok"] = "ok" if m["success"] else ("collision" if m["collided"] else "timeout")
            rows.append(row)
    print("\n### Kinematic vs MuJoCo physics plant (same controllers, same tasks)\n")
    print("| task | controller | kinematic: RMS error (m) or time (s) | kinematic: RMS cross-track (m) "
          "| physics: RMS error (m) or time (s) | physics: RMS cross-track (m) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        k = f"{r['kinematic_rms_m']:.4f}" if not r["task"].startswith("sood") else \
            (f"{r['kinematic_rms_m']:.1f} s" if r["kinematic_ok"] == "ok" else r["kinematic_ok"])
        p = f"{r['mujoco_rms_m']:.4f}" if not r["task"].startswith("sood") else \
            (f"{r['mujoco_rms_m']:.1f} s" if r["mujoco_ok"] == "ok" else r["mujoco_ok"])
        print(f"| {r['task']} | {r['controller']} | {k} | {r['kinematic_cte_m']:.4f} | {p} | {r['mujoco_cte_m']:.4f} |")
    return {"machine": machine_info(), "physics": rows, "steady_state": steady, "laser": laser}


def bench_soak(steps: int = 100_000, controller: str = "nmpc-rti", block: int = 10_000) -> dict:
    """Run one controller and the plant for ``steps`` control steps (a circle of many laps,
    noise on) without recording the run; report, per block of steps, the median step time, the
    resident memory and the number of live Python objects, to show that none of them drifts.
    (No tracemalloc: tracing every allocation would slow the loop it measures tenfold.)"""
    import gc

    from ddmpc.model import preset
    from ddmpc.reference import CircleReference, TrajectoryTracking
    from ddmpc.sim import KinematicPlant, PlantConfig

    robot = preset("burger")
    dt = 0.1
    laps = steps * dt * 0.15 / (2 * np.pi * 1.0) + 1
    tracking = TrajectoryTracking(CircleReference([0, 0], 1.0, 0.15, laps=laps), robot.wheel_base_m)
    ctrl = build_controller({"type": controller, "horizon": 20,
                             "weights": {"q": [10, 10, 1], "r": [0.1, 0.1]}}, robot, dt)
    plant = KinematicPlant(robot, PlantConfig(measurement_noise_std=(0.002, 0.002, 0.005)), dt)
    obs = plant.reset([0.0, -1.0, 0.0], seed=1)
    rows = []
    times = np.empty(block)
    worst_error = 0.0
    for b in range(steps // block):
        for i in range(block):
            k = b * block + i
            t0 = time.perf_counter()
            window = tracking.window(k * dt, obs, ctrl.horizon, dt)
            u, _ = ctrl.step(obs, window)
            times[i] = time.perf_counter() - t0
            plant.apply(u)
            obs = plant.measure()
            if k > 200:
                worst_error = max(worst_error, float(np.hypot(*(plant.state[:2] - window.states[0, :2]))))
        gc.collect()
        with open("/proc/self/statm") as fh:
            rss_mb = int(fh.read().split()[1]) * 4096 / 2**20
        rows.append({"steps": (b + 1) * block, "median_ms": float(np.median(times) * 1e3),
                     "p99_ms": float(np.percentile(times, 99) * 1e3), "python_objects": len(gc.get_objects()),
                     "rss_mb": rss_mb})
    print(f"\n### Soak: {steps} steps of {controller} (circle, noise on)\n")
    print("| steps | median step (ms) | p99 (ms) | live Python objects | RSS (MB) |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['steps']} | {r['median_ms']:.3f} | {r['p99_ms']:.3f} | {r['python_objects']} | {r['rss_mb']:.1f} |")
    first, last = rows[0], rows[-1]
    print(f"\nRSS growth first->last block: {last['rss_mb'] - first['rss_mb']:+.2f} MB; "
          f"live objects: {last['python_objects'] - first['python_objects']:+d}; "
          f"median step drift: {last['median_ms'] / first['median_ms'] - 1:+.1%}; "
          f"worst tracking error after start-up: {worst_error * 100:.2f} cm")
    return {"soak": rows, "worst_error_m": worst_error}


def bench_ipopt(task: str = "sine", horizon: int = 20, duration_s: float | None = None) -> dict:
    """What each IPOPT setting of ``nmpc-ms`` buys on one task: cold start, warm primal only,
    warm primal and dual (the default), and a looser tolerance; ``duration_s`` shortens the
    task (its file's duration by default)."""
    from ddmpc.control.nmpc import NmpcConfig, NonlinearMpc

    scenario = load_scenario(task, {"duration_s": duration_s} if duration_s is not None else None)
    weights = MpcWeights(**scenario.controller.get("weights", {}))
    variants = {
        "cold start (tol 1e-8)": dict(warm_start=False),
        "warm primal only": dict(warm_start=True, warm_start_duals=False),
        "warm primal + dual (default)": dict(warm_start=True, warm_start_duals=True),
        "warm primal + dual, tol 1e-6": dict(warm_start=True, warm_start_duals=True, tol=1e-6),
    }
    rows = []
    for label, kw in variants.items():
        for shooting in ("multiple", "single"):
            ctrl = NonlinearMpc(scenario.robot, NmpcConfig(horizon=horizon, dt_s=scenario.dt_s, weights=weights,
                                                           shooting=shooting, **kw))
            run = build_loop(scenario, ctrl).run(seed=scenario.seed)
            m = compute_metrics(run)
            rows.append({"setting": label, "shooting": shooting, "median_ms": float(np.median(run.solve_time_s[1:]) * 1e3),
                         "mean_iterations": float(np.mean(run.iterations[1:])),
                         "rms_tracking_error_m": m["rms_tracking_error_m"]})
    print(f"\n### IPOPT settings, {task} task, N = {horizon}\n")
    print("| setting | shooting | median step (ms) | mean IPOPT iterations | RMS tracking error (m) |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['setting']} | {r['shooting']} | {r['median_ms']:.3f} | {r['mean_iterations']:.2f} | "
              f"{r['rms_tracking_error_m']:.5f} |")
    return {"machine": machine_info(), "ipopt": rows}


def run_bench(suite: str, sensing: str = "none", workers: int = 1, plant: str = "kinematic", latency=None,
              worlds=None, nav_suite: str = "barn", localisation: str = "odometry", barn_file=None, seeds=(0,)) -> dict:
    """Run the named suite (tracking, lmpc, ipopt, soak, physics, loop, startup, nav, batch or step), print its
    tables, return the results. ``latency`` (a :class:`~ddmpc.sim.LatencyConfig`) and
    ``worlds`` (BARN world indices, default all), ``nav_suite`` ('barn' or 'dynabarn') and
    ``localisation`` (odometry or truth), ``barn_file`` (a BARN-format file in place of the
    development worlds): the nav suite's; ``seeds``: the DynaBARN suite's (each world once per seed)."""
    start = time.perf_counter()
    info = machine_info()
    print(f"machine: {info['cpu']}, Python {info['python']}, numpy {info['numpy']}, CasADi {info['casadi']}")
    if suite == "tracking":
        results = bench_tracking()
    elif suite == "lmpc":
        results = bench_lmpc()
    elif suite == "ipopt":
        results = bench_ipopt()
    elif suite == "soak":
        results = bench_soak()
    elif suite == "physics":
        results = bench_physics()
    elif suite == "loop":
        from ddmpc.bench.loop import bench_loop

        results = bench_loop()
    elif suite == "startup":
        from ddmpc.bench.loop import bench_startup

        results = bench_startup()
    elif suite == "nav" and nav_suite == "dynabarn":
        from ddmpc.bench.nav import bench_dynabarn

        results = bench_dynabarn(worlds=worlds, workers=workers, latency=latency, localisation=localisation, seeds=seeds)
    elif suite == "nav":
        from ddmpc.bench.nav import run_nav_bench

        results = run_nav_bench(sensing=sensing, workers=workers, plant=plant, latency=latency, worlds=worlds,
                                localisation=localisation, barn_file=barn_file)
    elif suite == "batch":
        from ddmpc.bench.nav import bench_batch

        results = bench_batch()
    elif suite == "step":
        from ddmpc.bench.step import bench_step

        results = bench_step()
    else:
        raise ValueError(f"bench: unknown suite {suite!r}")
    wall = time.perf_counter() - start
    print(f"\n({wall:.0f} s)")
    # where and when it ran, beside the numbers: what a results page prints next to its tables
    results["meta"] = {"suite": suite, "date": time.strftime("%Y-%m-%d"), "machine": info, "wall_time_s": wall}
    return results
