"""Task presets, in one place: how a benchmark (BARN, the Sood et al. 2022 grid worlds) or a
map file sets up the robot and the navigation stack. The ``navigate`` command, the
benchmarks, the sweeps and the ROS 2 controller node (``task:=barn``) all take them from here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ddmpc.model import RobotParams, preset
from ddmpc.navigation.config import HACKS, NavConfig, for_physics
from ddmpc.navigation.footprint import Footprint
from ddmpc.navigation.sensing import SensingConfig
from ddmpc.planning import BarnWorld, load_barn, random_grid
from ddmpc.sim.latency import LatencyConfig
from ddmpc.sim.plant import PlantConfig

__all__ = ["TASKS", "BARN_DT_S", "barn_config", "dynabarn_config", "moving_world_fields", "dynabarn_world_row",
           "default_dynabarn_file", "barn_world_row", "default_barn_file", "flat_metrics", "task_config", "sood_config",
           "sood_worlds", "SOOD_START", "SOOD_GOAL", "BarnRun", "barn_run"]

TASKS = ("default", "barn", "dynabarn", "sood")
#: BARN's control period (s): the Jackal at 2 m/s moves 10 cm per tick
BARN_DT_S = 0.05
#: the Sood setting's start pose and goal (m, rad)
SOOD_START = (-4.5, -4.5, 0.0)
SOOD_GOAL = (4.5, 4.5)


#: where the robot's own arrival lies, as a share of a benchmark's goal radius: its odometry
#: drifts (BARN with the laser, 2026-12-21: median 0.2 cm kinematic, 3 cm in physics, up to 26
#: cm on the skid-steer), and a robot that stops where it believes the referee's line is stands
#: outside it half the time; a BARN entrant drives to the goal itself, the referee ends the run
ARRIVAL_SHARE_OF_JUDGE = 0.5


def barn_config(sensing: str | SensingConfig = "none", plant: str | PlantConfig = "kinematic", controller: str = "nmpc-rti",
                hacks: tuple[str, ...] = HACKS, dt_s: float = BARN_DT_S, calibrated: bool = True,
                goal_tolerance_m: float = 1.0, time_limit_s: float = 100.0, **overrides) -> NavConfig:
    """The BARN set-up for the Jackal: its box footprint, 2 cm margins (the fields' gaps are
    narrow), the benchmark's referee (its true pose within ``goal_tolerance_m`` of the goal, 1 m;
    the robot's own arrival at :data:`ARRIVAL_SHARE_OF_JUDGE` of it), the time
    limit, the robot's own laser when ``sensing='lidar'`` (or the :class:`SensingConfig` given); ``overrides``:
    any other :class:`NavConfig` field (another robot's footprint, say); on the physics plant (``calibrated``) the
    effective track and the physics margin of :func:`~ddmpc.navigation.for_physics`."""
    robot = preset("jackal")
    # the referee judges the true pose within goal_tolerance_m; the robot itself arrives a little
    # inside it, on its odometry, so that its drift does not leave it standing on the line
    arrive_m = ARRIVAL_SHARE_OF_JUDGE * goal_tolerance_m
    cfg = NavConfig(controller=controller, dt_s=dt_s, footprint=Footprint.for_robot(robot), time_limit_s=time_limit_s,
                    inflation_margin_m=0.02, safety_margin_m=0.02, hacks=tuple(hacks),
                    goal_tolerance_m=arrive_m, arrival_radius_m=arrive_m, goal_judge_m=goal_tolerance_m,
                    sensing=sensing if isinstance(sensing, SensingConfig) else SensingConfig(mode=sensing),
                    plant=plant if isinstance(plant, PlantConfig) else PlantConfig(model=plant))
    cfg = dataclasses.replace(cfg, **overrides) if overrides else cfg
    return for_physics(cfg, robot) if calibrated else cfg


def sood_config(controller: str = "nmpc-rti", hacks: tuple[str, ...] = HACKS, dt_s: float = 0.1, **overrides) -> NavConfig:
    """The Sood et al. 2022 set-up (TIAGo base): 4-connected A*, a 200 s limit."""
    return NavConfig(**{"controller": controller, "hacks": tuple(hacks), "connectivity": 4, "dt_s": dt_s,
                        "time_limit_s": 200.0, **overrides})


def task_config(task: str, robot: RobotParams, **fields) -> NavConfig:
    """The navigation config of ``task`` (:data:`TASKS`) for ``robot``, with ``fields`` on top;
    'default' (a map file) is :class:`NavConfig`'s defaults with the robot's own footprint and
    a control period of 0.05 s for a robot faster than 1 m/s, else 0.1 s."""
    if task == "barn":
        return barn_config(**{"footprint": Footprint.for_robot(robot), **fields})
    if task == "dynabarn":
        return dynabarn_config(**{"footprint": Footprint.for_robot(robot), **fields})
    if task == "sood":
        return sood_config(**fields)
    if task == "default":
        dt_s = 0.05 if robot.max_wheel_speed_mps > 1.0 else 0.1
        return for_physics(NavConfig(**{"footprint": Footprint.for_robot(robot), "dt_s": dt_s, **fields}), robot)
    raise ValueError(f"task: must be one of {', '.join(TASKS)}, got {task!r}")


def sood_worlds(n_worlds: int = 10, seed0: int = 0):
    """The Sood setting: 10 x 10 cells of 1 m centred on the origin, 25-35 random obstacle
    cells (seeded), start cell (0, 0) facing +x, goal cell (9, 9), connected 4-way."""
    worlds = []
    for seed in range(seed0, seed0 + n_worlds):
        rng = np.random.default_rng(seed)
        grid = random_grid(10, int(rng.integers(25, 36)), seed=seed, connectivity=4)
        grid.origin_m = np.array([-5.0, -5.0])
        worlds.append((seed, grid))
    return worlds


def _shared_dataset(*parts: str) -> Path | None:
    """``../shared/datasets/<parts>`` beside the working folder or the project, if present."""
    here = Path(__file__).resolve()
    for root in [Path.cwd(), *here.parents]:
        candidate = root.parent.joinpath("shared", "datasets", *parts)
        if candidate.exists():
            return candidate
    return None


def default_barn_file() -> Path | None:
    """``../shared/datasets/barn/barn_0-149.json`` next to the project, if present."""
    return _shared_dataset("barn", "barn_0-149.json")


@dataclass(frozen=True)
class BarnRun:
    """One BARN world set up to drive: the world, the robot, the config, the optimal path length."""

    world: BarnWorld
    robot: RobotParams
    cfg: NavConfig
    optimal_path_m: float


def barn_run(world: BarnWorld, sensing: str | SensingConfig = "none", plant: str = "kinematic", **fields) -> BarnRun:
    """``world`` with the BARN set-up (its goal tolerance and time limit) for the Jackal, with
    its laser when sensing."""
    cfg = barn_config(sensing, plant, goal_tolerance_m=world.goal_tolerance_m, time_limit_s=world.time_limit_s,
                      **fields)
    optimal = float(np.sum(np.hypot(*np.diff(world.path_xy, axis=0).T)))
    robot = preset("jackal")
    return BarnRun(world, robot, dataclasses.replace(cfg, sensing=cfg.sensing.for_robot(robot)), optimal)


def barn_world_row(barn_file: str, world: int, controller: str = "nmpc-rti", sensing: str = "none",
                   hacks: tuple[str, ...] = HACKS, dt_s: float = BARN_DT_S, seed: int = 0, plant: str = "kinematic",
                   calibrated: bool = True, latency: str = "measured", latency_s: float = 0.0,
                   localisation: str = "odometry") -> dict:
    """One BARN world with the Jackal as the benchmark runs it: success within the file's goal
    tolerance (1 m) of the goal, without a collision, within the time limit; ``sensing``
    'none' (the known map) or 'lidar' (the Jackal's laser and no map); ``plant``
    'kinematic' or 'mujoco' (``calibrated``: set up for physics as
    :func:`~ddmpc.navigation.for_physics` does, else the kinematic plant's settings); ``latency``
    and ``latency_s``: a :class:`~ddmpc.sim.LatencyConfig`'s mode and fixed latency (s);
    ``localisation``: the pose the robot is given (:attr:`NavConfig.localisation`). A flat
    row of the navigation metrics (timing statistics as ``*_median`` / ``*_p95`` / ``*_max``);
    a job of the batch engine (:mod:`ddmpc.evaluation.batch`). A DynaBARN file is run as
    :func:`dynabarn_world_row` runs it, the movers tracked."""
    from ddmpc.navigation.simulate import navigate
    from ddmpc.planning.movers import is_dynabarn_file

    if is_dynabarn_file(barn_file):     # a world that moves: DynaBARN's rules (the laser) and set-up
        if sensing != "lidar":
            raise ValueError("sensing: a DynaBARN world is driven with the laser ('lidar')")
        return dynabarn_world_row(barn_file, world, controller, tracking=True, seed=seed, latency=latency,
                                  latency_s=latency_s, localisation=localisation)
    b = load_barn(barn_file, int(world))
    run = barn_run(b, sensing, plant, controller=controller, hacks=tuple(hacks), dt_s=dt_s, calibrated=calibrated,
                   latency=LatencyConfig(latency, latency_s), localisation=localisation)
    m = navigate(b.grid, b.start_pose, b.goal_xy, run.robot, run.cfg, optimal_path_m=run.optimal_path_m,
                 seed=seed).metrics
    return flat_metrics(m)


def flat_metrics(m: dict, prefix: str = "") -> dict:
    """A metrics dict with nested statistics flattened (``step_time_ms`` -> ``step_time_ms_median``
    ..., at any depth) and lists joined, so that it is one row of a table."""
    row = {}
    for key, value in m.items():
        if isinstance(value, dict):
            row.update(flat_metrics(value, f"{prefix}{key}_"))
        elif isinstance(value, (list, tuple)):
            row[prefix + key] = ",".join(map(str, value))
        else:
            row[prefix + key] = value
    return row


def default_dynabarn_file() -> Path | None:
    """``../shared/datasets/dynabarn/dynabarn_dev.json`` next to the project, if present."""
    return _shared_dataset("dynabarn", "dynabarn_dev.json")


#: DynaBARN's horizon (steps of BARN_DT_S): 1.5 s, to see a crossing mover coming; BARN's 1 s
#: saw a 1.7 m/s cylinder only 1.7 m ahead
DYNABARN_HORIZON = 30


def moving_world_fields(robot: RobotParams) -> dict:
    """The control period and horizon for a world that moves: the Jackal's DynaBARN set-up
    (:data:`DYNABARN_HORIZON` steps of :data:`BARN_DT_S`, 1.5 s), a slower robot (at most 1 m/s)
    0.1 s and 20 steps: 2 s, to see a person coming at 1.4 m/s 3 m off."""
    if robot.max_wheel_speed_mps > 1.0:
        return {"dt_s": BARN_DT_S, "horizon": DYNABARN_HORIZON}
    return {"dt_s": 0.1, "horizon": 20}


def dynabarn_config(tracking: bool = True, controller: str = "nmpc-rti", plant: str = "kinematic",
                    **overrides) -> NavConfig:
    """The DynaBARN set-up: BARN's (the Jackal, its laser, no map, 1 m arrival, 100 s) with the
    movers tracked (``tracking``; off: every return static, the ablation) and a longer horizon."""
    sensing = SensingConfig(mode="lidar", tracking=tracking)
    return barn_config(sensing, plant, controller, **{"horizon": DYNABARN_HORIZON, **overrides})


def dynabarn_world_row(dynabarn_file: str, world: int, controller: str = "nmpc-rti", tracking: bool = True,
                       seed: int = 0, latency: str = "measured", latency_s: float = 0.0,
                       localisation: str = "odometry", overrides: dict | None = None) -> dict:
    """One DynaBARN world as the challenge runs it (goal only, the laser, 1 m arrival, 100 s,
    any contact a collision, scored against 20 m): a flat row of the navigation metrics, with
    ``level`` (easy, medium, hard) and the tracker's errors; a job of the batch engine.
    ``overrides``: :class:`NavConfig` fields (a variant's), over the world's and the arguments'."""
    from ddmpc.navigation.simulate import navigate
    from ddmpc.planning.movers import DYNABARN_PATH_M, dynabarn_level, load_dynabarn

    w = load_dynabarn(dynabarn_file, int(world))
    robot = preset("jackal")
    fields = {"goal_tolerance_m": w.goal_tolerance_m, "time_limit_s": w.time_limit_s,
              "latency": LatencyConfig(latency, latency_s), "localisation": localisation, **(overrides or {})}
    cfg = dynabarn_config(tracking, controller, **fields)
    m = navigate(w.grid, w.start_pose, w.goal_xy, robot, cfg, seed=seed, optimal_path_m=DYNABARN_PATH_M,
                 movers=w.movers).metrics
    return {"level": dynabarn_level(int(world)), **flat_metrics(m)}
