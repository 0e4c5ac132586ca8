"""Step cost of the environments: steps per second of one environment, resets excluded.

``python -m ddmpc.envs.steprate [--steps N] [--world small|INDEX] [--mujoco]`` prints one line per
set-up: the environment, its action mode and plant, steps per second and control ticks per
second (a ``params`` step holds its action for 10 ticks). Actions are seeded random draws from
the action space (``cmd``: a crash ends episodes early, as it would in learning).
"""

from __future__ import annotations

import argparse
import time

import gymnasium

import ddmpc.envs  # noqa: F401  (registers the environments)

__all__ = ["step_rate", "main"]


def step_rate(env_id: str, steps: int, seed: int = 0, **kwargs) -> dict:
    """Steps and control ticks per second of one ``env_id`` over ``steps`` steps (resets not timed)."""
    env = gymnasium.make(env_id, **kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    spent, done = 0.0, 0
    ticks = getattr(env.unwrapped.config, "ticks_per_step", None) or getattr(env.unwrapped.config, "hold_ticks", 1)
    while done < steps:
        a = env.action_space.sample()
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(a)
        spent += time.perf_counter() - t0
        done += 1
        if terminated or truncated:
            env.reset()
    env.close()
    return {"env": env_id, **kwargs, "steps": steps, "steps_per_s": steps / spent, "ticks_per_s": steps * ticks / spent}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--world", default="small")
    p.add_argument("--mujoco", action="store_true", help="also the MuJoCo plant")
    args = p.parse_args(argv)
    world = int(args.world) if args.world.isdigit() else args.world
    plants = ["kinematic", "mujoco"] if args.mujoco else ["kinematic"]
    rows = []
    for plant in plants:
        rows.append(step_rate("ddmpc/BARN-v0", args.steps, world=world, plant=plant, action_mode="cmd"))
        rows.append(step_rate("ddmpc/BARN-v0", max(1, args.steps // 10), world=world, plant=plant, action_mode="params"))
    rows.append(step_rate("ddmpc/Track-v0", args.steps, scenario="sine", action_mode="wheels"))
    rows.append(step_rate("ddmpc/Track-v0", args.steps, scenario="sine", action_mode="weights"))
    for r in rows:
        extra = {k: v for k, v in r.items() if k not in ("env", "steps", "steps_per_s", "ticks_per_s")}
        print(f"{r['env']:15s} {extra}  {r['steps']:5d} steps  {r['steps_per_s']:8.1f} steps/s  "
              f"{r['ticks_per_s']:8.1f} ticks/s")


if __name__ == "__main__":
    main()
