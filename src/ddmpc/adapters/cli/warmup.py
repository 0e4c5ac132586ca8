"""``ddmpc warmup``: compile the numerical kernels into numba's on-disk cache now.

ddmpc's kernels (condensing, the reference window, the laser, the map, the planner, the tracker,
the localiser) are numba functions cached on disk, next to their modules. A fresh install has no
cache: each kernel compiles on its first use, so the first run of each command pays for every
kernel it meets (the first laser navigation of ``rooms.txt`` took 21 s here, the next one 1.7 s).
This command drives tiny runs through each path once, so that the first real run is as fast
as the others; ``make`` runs it as part of the set-up."""

from __future__ import annotations

import time

#: a 7 x 4.5 m room of 0.5 m cells with a wall across most of it: a route round its end, wide
#: enough for the Jackal
_ROOM = "\n".join(["##############",
                   "#............#",
                   "#............#",
                   "#............#",
                   "##########...#",
                   "#............#",
                   "#............#",
                   "#............#",
                   "##############"])


def add_parser(sub) -> None:
    sub.add_parser("warmup", help="compile the numerical kernels now, not on a first run (about a minute, once)",
                   description=__doc__.split("\n\n")[1])


def _jobs():
    """``(label, callable)``: each a few simulated seconds through one path of the library."""
    from dataclasses import replace

    import numpy as np

    from ddmpc.config import load_scenario
    from ddmpc.model import preset
    from ddmpc.navigation import Footprint, NavConfig, SensingConfig, for_physics, navigate
    from ddmpc.planning import Movers, from_ascii
    from ddmpc.runner import run_scenario

    grid = from_ascii(_ROOM, 0.5)
    start, goal = np.array([1.25, 3.25, 0.0]), np.array([1.25, 1.25])
    burger = preset("burger")

    def tracking(**controller):
        return lambda: run_scenario(load_scenario("sine", {"duration_s": 0.5, "controller": controller}))

    def navigation(prior=None, movers=None, plant="kinematic", robot=burger, **sensing):
        cfg = NavConfig(time_limit_s=1.0, footprint=Footprint.for_robot(robot),
                        sensing=SensingConfig(mode="lidar", **sensing) if sensing else SensingConfig())
        if plant != "kinematic":
            cfg = for_physics(replace(cfg, plant=replace(cfg.plant, model=plant)), robot)
        return lambda: navigate(grid, start, goal, robot, cfg, prior=prior, movers=movers)

    jobs = [(f"tracking with {c}", tracking(type=c)) for c in ("lmpc", "nmpc-rti", "pure-pursuit")]
    jobs += [("tracking with the LMPC's Riccati solver", tracking(type="lmpc", qp_solver="riccati")),
             ("navigation on a known map", navigation()),
             ("navigation with the laser", navigation(replan=True)),
             ("the laser on a prior map, a mover tracked", navigation(prior=grid, tracking=True,
                                                                     movers=Movers.constant_velocity(
                                                                         [[3.0, 3.0, -0.3, 0.0, 0.2]])))]
    import importlib.util

    if importlib.util.find_spec("mujoco") is not None:
        jobs.append(("physics with the laser", navigation(plant="mujoco", replan=True)))
    return jobs


def run(args) -> int:
    total = time.perf_counter()
    for label, job in _jobs():
        t0 = time.perf_counter()
        job()
        print(f"{label}: {time.perf_counter() - t0:.1f} s")
    print(f"kernels compiled and cached in {time.perf_counter() - total:.1f} s")
    return 0
