"""``ddmpc bench step``: the real-time NMPC's controller step, the Python path against the one
compiled call (:mod:`ddmpc.control.compiled_step`), that call alone, and the same steps replayed
in C (:mod:`ddmpc.bench.replay`).

Both controllers (DAQP, same config otherwise) are stepped in lockstep on the sine task, on the
same state and window each step (the state moved by the Python path's command), with and without
moving obstacle rows. Reported per case: the median ``Controller.step`` time of each path (its
``solve_time_s``), the median of the compiled call alone inside the compiled path's steps, the
median of the C replay's steps (the limit of what a controller step can cost; where a C compiler
is present), their ratios, and the largest differences between the paths' plans over the run.
Medians in one process, the first step (set-up) left out.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from ddmpc.bench.replay import Recorder, replay_in_scratch, replay_unavailable
from ddmpc.bench.tables import print_table
from ddmpc.control.lmpc import LmpcConfig
from ddmpc.control.qp import daqp_build
from ddmpc.control.rti import RealTimeNmpc
from ddmpc.model import preset, rollout
from ddmpc.reference import SineReference, TrajectoryTracking

__all__ = ["bench_step", "STEP_HORIZONS"]

STEP_HORIZONS = (20, 40, 80)


def _posts(t_s: float) -> np.ndarray:
    """Posts beside the sine, two moving across it: rows within reach on most steps."""
    posts = np.array([[1.0, 0.45, 0.15, 0.0, 0.0, 0.0], [2.0, -0.4, 0.2, 0.0, 0.0, 0.0],
                      [3.0, 1.2, 0.15, 0.0, -0.25, 0.01], [4.5, -1.0, 0.2, -0.05, 0.2, 0.0]])
    posts[:, :2] += posts[:, 3:5] * t_s
    return posts


def _timed_kernel(compiled, times_s: list) -> None:
    """Time every call of the compiled step inside the controller's own steps."""
    call = compiled.step

    def timed(*args):
        t0 = time.perf_counter()
        out = call(*args)
        times_s.append(time.perf_counter() - t0)
        return out

    compiled.step = timed


def _case(horizon: int, obstacles: bool, steps: int, with_replay: bool) -> dict:
    robot = preset("burger")
    kw = dict(obstacle_rows=True, footprint_offsets_m=((0.05, 0.0), (-0.05, 0.0))) if obstacles else {}
    paths = (False, True, True) if with_replay else (False, True)
    # with the replay, a third controller, the same as the timed compiled one, records its steps
    # for it (recording in the timed one would time the copies)
    controllers = [RealTimeNmpc(robot, LmpcConfig(horizon=horizon, dt_s=0.1, qp_solver="daqp", compiled_step=c, **kw))
                   for c in paths]
    old, new = controllers[:2]
    kernel_s: list = []
    _timed_kernel(new._compiled, kernel_s)
    recorder = Recorder(controllers[2]._compiled) if with_replay else None
    tracking = TrajectoryTracking(SineReference(0.15, 0.5, 1.0, steps * 0.1 + 10.0), robot.wheel_base_m)
    x = np.array([0.0, -0.2, 0.0])
    old_s, new_s, diff, agree = [], [], 0.0, True
    for k in range(steps):
        if obstacles:
            for c in controllers:
                c.set_obstacles(_posts(k * 0.1))
        window = tracking.window(k * 0.1, x, horizon, 0.1)
        u0, r0 = old.step(x, window)
        u1, r1 = new.step(x, window)
        if recorder is not None:
            controllers[2].step(x, window)
        old_s.append(r0.solve_time_s)
        new_s.append(r1.solve_time_s)
        agree &= (r0.status, r0.iterations) == (r1.status, r1.iterations)
        diff = max(diff, float(np.max(np.abs(u0 - u1))),
                   float(np.max(np.abs(old._plan - new._plan))) if old._plan.shape == new._plan.shape else np.inf)
        x = rollout(x, u0[None], 0.1, robot.wheel_base_m)[1]
    old_ms, new_ms, kernel_ms = (float(np.median(np.array(t[1:]))) * 1e3 for t in (old_s, new_s, kernel_s))
    row = {"horizon": horizon, "obstacles": obstacles, "steps": steps, "python_step_ms": old_ms,
           "compiled_step_ms": new_ms, "kernel_ms": kernel_ms, "speedup": old_ms / new_ms,
           "step_over_kernel": new_ms / kernel_ms, "max_plan_difference_mps": diff, "statuses_agree": bool(agree),
           "replay_ms": None, "step_over_replay": None, "replay_max_plan_difference_mps": None,
           "replay_statuses_agree": None}
    if with_replay:
        out = replay_in_scratch(recorder)
        replay_ms = float(np.median(out["times_s"][1:])) * 1e3
        row.update(replay_ms=replay_ms, step_over_replay=new_ms / replay_ms,
                   replay_max_plan_difference_mps=out["max_plan_difference_mps"],
                   replay_statuses_agree=out["statuses_agree"])
    return row


def _opt(fmt: str, key: str):
    return lambda r: "-" if r[key] is None else fmt.format(r[key])


COLUMNS = [("N", lambda r: str(r["horizon"])), ("obstacle rows", lambda r: "yes" if r["obstacles"] else "no"),
           ("Python path ms", lambda r: f"{r['python_step_ms']:.4f}"),
           ("compiled step ms", lambda r: f"{r['compiled_step_ms']:.4f}"),
           ("compiled call ms", lambda r: f"{r['kernel_ms']:.4f}"),
           ("C replay ms", _opt("{:.4f}", "replay_ms")),
           ("x faster", lambda r: f"{r['speedup']:.2f}"),
           ("step / call", lambda r: f"{r['step_over_kernel']:.2f}"),
           ("step / C replay", _opt("{:.2f}", "step_over_replay")),
           ("max plan diff (m/s)", lambda r: f"{r['max_plan_difference_mps']:.1e}"),
           ("C replay plan diff", _opt("{:.1e}", "replay_max_plan_difference_mps")),
           ("statuses agree", lambda r: "yes" if r["statuses_agree"] and r["replay_statuses_agree"] is not False
            else "NO")]


def bench_step(horizons=STEP_HORIZONS, steps: int = 300) -> dict:
    """Every horizon with and without obstacle rows, ``steps`` steps of the sine each."""
    unavailable = replay_unavailable()
    rows = []
    for horizon in horizons:
        for obstacles in (False, True):
            rows.append(_case(horizon, obstacles, steps, not unavailable))
            print(f"  N={horizon:<3} obstacles={obstacles!s:<5} {rows[-1]['compiled_step_ms']:.4f} ms",
                  file=sys.stderr, flush=True)
    build = daqp_build()
    print_table("The real-time NMPC's step: Python path, one compiled call (Controller.step), the call alone",
                rows, COLUMNS)
    print(f"\nDAQP: {build}" + (f"; no C replay: {unavailable}" if unavailable else ""))
    return {"step": rows, "daqp_build": build, "replay_unavailable": unavailable}
