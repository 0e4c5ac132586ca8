"""The MuJoCo Jackal with its laser on BARN at stated MPC margins and seeds, with a stated 10 ms
latency (the runs then do not depend on the machine's load): one JSON row per run, and a
summary per (margin, seed, controller's wheel acceleration bound, delay, turn-rate bound). docs/results/barn-physics.md
quotes it.

    python examples/barn_physics_variants.py ../shared/datasets/barn/barn_0-149.json 0.04,0.06 0,1 out/variants.jsonl
    # the MPC's wheel acceleration bound (m/s^2)
    python examples/barn_physics_variants.py BARN.json 0.04 0,1 out/accel.jsonl 4,2.5
    python examples/barn_physics_variants.py BARN.json 0.04 0,1 out/delay.jsonl "" 0,0.01   # delay compensation (s)
    python examples/barn_physics_variants.py BARN.json 0.04 0 out/turn.jsonl "" "" 4,2   # the MPC's turn-rate bound (rad/s)

Every world of the file is run (``ddmpc worlds`` writes BARN-like ones).
``PLANT=kinematic`` runs the kinematic plant instead. Two worker processes."""

import dataclasses
import json
import os
import sys
from collections import defaultdict
from multiprocessing import Pool

from ddmpc.navigation.simulate import navigate
from ddmpc.navigation.tasks import barn_run
from ddmpc.planning import load_barn
from ddmpc.planning.grid import barn_world_indices
from ddmpc.sim.latency import LatencyConfig


def one(job):
    barn, margin, seed, accel, delay, turn, world = job
    b = load_barn(barn, world)
    run = barn_run(b, "lidar", os.environ.get("PLANT", "mujoco"), latency=LatencyConfig("fixed", 0.01))
    cfg = dataclasses.replace(run.cfg, safety_margin_m=margin,
                              model_wheel_accel_mps2=accel if accel is not None else run.cfg.model_wheel_accel_mps2,
                              command_delay_s=delay if delay is not None else run.cfg.command_delay_s,
                              model_max_turn_rate_radps=turn if turn is not None else run.cfg.model_max_turn_rate_radps)
    m = navigate(b.grid, b.start_pose, b.goal_xy, run.robot, cfg, optimal_path_m=run.optimal_path_m, seed=seed).metrics
    return {"margin": margin, "seed": seed, "accel": accel, "delay": delay, "turn": turn, "world": world,
            "success": m["success"], "collided": m["collided"], "timed_out": m["timed_out"], "score": m["barn_score"],
            "contact": m["contact"]}


def main(barn: str, margins: str, seeds: str, out: str, accels: str = "", delays: str = "", turns: str = "") -> None:
    accel_values = [float(a) for a in accels.split(",")] if accels else [None]
    delay_values = [float(d) for d in delays.split(",")] if delays else [None]
    turn_values = [float(t) for t in turns.split(",")] if turns else [None]
    jobs = [(barn, float(m), int(s), a, d, t, w) for m in margins.split(",") for s in seeds.split(",")
            for a in accel_values for d in delay_values for t in turn_values for w in barn_world_indices(barn)]
    rows = defaultdict(list)
    with Pool(2) as pool, open(out, "w") as f:
        for row in pool.imap_unordered(one, jobs):
            f.write(json.dumps(row) + "\n")
            rows[(row["margin"], row["seed"], row["accel"] or 0.0, row["delay"] or 0.0, row["turn"] or 0.0)].append(row)
    for (margin, seed, accel, delay, turn), rs in sorted(rows.items()):
        print(f"margin {margin} seed {seed} accel {accel or 'robot'} delay {delay} turn {turn or 'default'}: "
              f"{len(rs)} worlds, collisions {sorted(r['world'] for r in rs if r['collided'])}, "
              f"timeouts {sorted(r['world'] for r in rs if r['timed_out'])}, "
              f"mean score {sum(r['score'] for r in rs) / len(rs):.3f}")


if __name__ == "__main__":
    main(*sys.argv[1:8])
