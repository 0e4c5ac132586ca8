"""DynaBARN worlds with the movers tracked and predicted (the bench's tracked arm only), over
several seeds (the laser's noise and the gyro's bias), with a stated 10 ms latency so that the
runs do not depend on the machine's load: one line per failed run, then each level's success
count with its 95 % interval and mean score. docs/results/dynabarn.md quotes it. ``ddmpc bench
nav --suite dynabarn --seeds`` runs the same with the ablation beside it; this script runs the
tracked arm alone and takes a variant's NavConfig fields.

    python examples/dynabarn_seeds.py ../shared/datasets/dynabarn/dynabarn_dev.json 340-349 0,1
    python examples/dynabarn_seeds.py ../shared/datasets/dynabarn/dynabarn_dev.json 300-309,320-329 0 out/dyn.json
    # a variant: NavConfig fields after the output file (numbers, or none)
    python examples/dynabarn_seeds.py DYNABARN.json 340-349 0,1 out/b.json max_reverse_speed_mps=0.5

Two worker processes."""

import json
import sys
import time
from multiprocessing import get_context

from ddmpc.bench.tables import success_interval
from ddmpc.navigation.tasks import dynabarn_world_row


def parse_index_list(text: str) -> list[int]:
    """``300-309,345``: world indices, each range inclusive."""
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def fail(message: str) -> None:
    print(f"dynabarn_seeds: {message}", file=sys.stderr)
    sys.exit(2)


def parse_fields(texts: list[str]) -> dict:
    """``name=value`` pairs: NavConfig fields, each a whole number, a number or ``none``; checked
    against NavConfig here, before any run (one line naming the field, exit 2)."""
    import dataclasses

    from ddmpc.navigation import NavConfig
    from ddmpc.navigation.tasks import dynabarn_config

    names = {f.name for f in dataclasses.fields(NavConfig)}
    out = {}
    for text in texts:
        name, eq, value = text.partition("=")
        if not eq or name not in names:
            fail(f"{text!r}: expected name=value with a NavConfig field's name")
        try:
            out[name] = None if value == "none" else int(value) if value.lstrip("-").isdigit() else float(value)
        except ValueError:
            fail(f"{name}: not a number: {value!r}")
    try:
        dataclasses.replace(dynabarn_config(), **out)
    except (TypeError, ValueError) as exc:
        fail(str(exc))
    return out


def one(job):
    path, world, seed, fields = job
    r = dynabarn_world_row(path, world, tracking=True, seed=seed, latency="fixed", latency_s=0.01, overrides=fields)
    return {"world": world, "seed": seed, "level": r["level"], "success": r["success"], "collided": r["collided"],
            "timed_out": r["timed_out"], "contact_time_s": r.get("movers_contact_time_s"),
            "contact": r.get("movers_contact_obstacle"), "robot_at_fault": r.get("movers_contact_robot_at_fault"),
            "time_to_goal_s": r["time_to_goal_s"], "score": r["barn_score"]}


def main() -> None:
    path, worlds, seeds = sys.argv[1], parse_index_list(sys.argv[2]), [int(s) for s in sys.argv[3].split(",")]
    fields = parse_fields(sys.argv[5:])
    start = time.perf_counter()
    with get_context("spawn").Pool(2) as pool:
        rows = pool.map(one, [(path, w, s, fields) for s in seeds for w in worlds], chunksize=1)
    for r in rows:
        if not r["success"]:
            print(r)
    for level in ("easy", "medium", "hard"):
        mine = [r for r in rows if r["level"] == level]
        if mine:
            ok = sum(r["success"] for r in mine)
            lo, hi = success_interval(ok, len(mine))       # as the bench prints it
            print(f"{level}: {ok}/{len(mine)} (95 % interval {lo:.0%}-{hi:.0%}), mean score "
                  f"{sum(r['score'] for r in mine) / len(mine):.3f}")
    print(f"({time.perf_counter() - start:.0f} s)")
    if len(sys.argv) > 4:
        with open(sys.argv[4], "w", encoding="utf-8") as f:
            json.dump(rows, f)


if __name__ == "__main__":
    main()
