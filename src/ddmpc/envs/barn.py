"""``ddmpc/BARN-v0``: the Jackal with its laser in a BARN world, as a Gymnasium environment.

One more front end of the navigation stack: the world, the robot and the
:class:`~ddmpc.navigation.NavConfig` come from :func:`~ddmpc.navigation.tasks.barn_run` (BARN's
set-up, as the benchmark and the ``navigate`` command use it), the loop is
:class:`~ddmpc.sim.ClosedLoop` on the plant of ``plant``, and in the ``params`` mode the robot's
side of a tick is :class:`~ddmpc.navigation.simulate.SimulatedRobot` driving the
:class:`~ddmpc.navigation.Navigator`, wired as :func:`~ddmpc.navigation.navigate` wires them.

Observation (``Dict``, all float32):

* ``scan`` ``(720,)``: the Jackal's laser (270 degrees) from the robot's true pose after the
  step, in metres, no return and dropped beams as the range ``10`` m, clipped to ``[0, 10]``.
* ``goal`` ``(2,)``: the goal in the robot's frame (x ahead, y left), m.
* ``velocity`` ``(2,)``: the achieved linear (m/s) and angular (rad/s) velocity.

Actions (``action_mode``):

* ``"cmd"``: ``[v_mps, omega_radps]`` within the Jackal's limits (+-2 m/s, +-4 rad/s), turned into
  wheel speeds (each clipped to the wheels' 2 m/s), held for ``hold_ticks`` (default 1) control
  ticks of 0.05 s. The end-to-end learners' form.
* ``"params"``: ``[weights_scale, speed_mps, safety_margin_m]`` held for ``hold_ticks`` (default
  10, 0.5 s) while the Navigator drives: the MPC's state weights ``q`` (and ``q_e``) x
  ``weights_scale``, a speed limit, the margin the MPC keeps from obstacles. The APPLR form;
  :data:`DEFAULT_PARAMS` is the stack's own set-up.

Reward per step (:class:`BarnRewards`, each term in ``info["reward_terms"]``): progress (the
decrease of the straight-line distance to the goal x ``progress_per_m``), a time penalty per
simulated second, a collision penalty and a success bonus, as the BARN learners (APPLR, the
challenge's ``e2e``) shape theirs. ``terminated`` on arrival within the world's goal tolerance
(BARN: 1 m) or a collision (the footprint touching an obstacle; on MuJoCo a contact),
``truncated`` at the time limit (BARN: 100 s).

Reproducible: ``reset(seed=s)`` draws the world (from a set) and the simulator's seed (laser
noise) from the environment's generator; computation latency is off (``latency='none'``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ddmpc.control.weights import MpcWeights
from ddmpc.envs.common import ActionController, to_robot_frame
from ddmpc.envs.worlds import barn_world, resolve_barn_file, small_world
from ddmpc.model import preset, twist_to_wheels
from ddmpc.navigation import Command, NavConfig, Navigator, NavRecord, SensingConfig, SimulatedRobot
from ddmpc.navigation.config import footprint_of
from ddmpc.navigation.simulate import CollisionCheck
from ddmpc.navigation.tasks import BarnRun, barn_run, moving_world_fields
from ddmpc.perception import LASER_PRESETS, LaserWorld
from ddmpc.planning import BarnWorld
from ddmpc.sim import ClosedLoop, LatencyConfig

__all__ = ["BarnEnv", "BarnEnvConfig", "BarnRewards", "ACTION_MODES", "DEFAULT_PARAMS", "PARAMS_LOW", "PARAMS_HIGH"]

ACTION_MODES = ("cmd", "params")
#: the ``params`` action's bounds and the stack's own set-up: [weights_scale, speed_mps, safety_margin_m]
PARAMS_LOW = np.array([0.1, 0.2, 0.0], dtype=np.float32)
PARAMS_HIGH = np.array([10.0, 2.0, 0.3], dtype=np.float32)
DEFAULT_PARAMS = np.array([1.0, 2.0, 0.02], dtype=np.float32)
#: the goal observation's bound (m): BARN-format coordinates lie within 1000 m of the origin
GOAL_BOUND_M = 3000.0


@dataclass(frozen=True)
class BarnRewards:
    """The reward's terms (each one reported in ``info["reward_terms"]`` under its name).

    progress_per_m : x the decrease of the distance to the goal over the step (``progress``).
    time_penalty_per_s : subtracted per simulated second (``time``).
    collision_penalty : subtracted on a collision (``collision``).
    success_bonus : added on arrival (``success``).
    """

    progress_per_m: float = 1.0
    time_penalty_per_s: float = 1.0
    collision_penalty: float = 20.0
    success_bonus: float = 20.0


@dataclass(frozen=True)
class BarnEnvConfig:
    """How ``ddmpc/BARN-v0`` is set up (the keyword arguments of ``gymnasium.make``).

    world : an index of the BARN file, a sequence of them (one drawn per reset with the reset's
        generator), ``'small'`` / ``'small-open'`` (the built-in world with or without its
        block, :func:`~ddmpc.envs.worlds.small_world`), a :class:`~ddmpc.planning.BarnWorld` or a
        sequence of those; None: BARN world 0 when the BARN file is there, else ``'small'``.
    barn_file : the BARN file (default: :func:`~ddmpc.navigation.tasks.default_barn_file`).
    plant : ``'kinematic'`` or ``'mujoco'``.
    action_mode : ``'cmd'`` or ``'params'`` (:data:`ACTION_MODES`).
    sensing : the Navigator's (``params``): ``'none'`` (it knows the map) or ``'lidar'`` (its laser only);
        in a DynaBARN world (indices 300-359) always the laser, the movers tracked.
    controller : the Navigator's controller (``params``).
    hold_ticks : control ticks (0.05 s) per step; None: 1 for ``cmd``, 10 for ``params``.
    time_limit_s : None: the world's (BARN: 100 s).
    rewards : the reward's weights.
    latency : the simulator's computation latency mode (``'none'``: reproducible; ``'measured'``
        pays the wall time, machine-dependent).
    """

    world: object = None
    barn_file: str | None = None
    plant: str = "kinematic"
    action_mode: str = "cmd"
    sensing: str = "none"
    controller: str = "nmpc-rti"
    hold_ticks: int | None = None
    time_limit_s: float | None = None
    rewards: BarnRewards = field(default_factory=BarnRewards)
    latency: str = "none"

    def __post_init__(self) -> None:
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode: must be one of {', '.join(ACTION_MODES)}, got {self.action_mode!r}")
        if self.plant not in ("kinematic", "mujoco"):
            raise ValueError(f"plant: must be 'kinematic' or 'mujoco', got {self.plant!r}")
        if self.sensing not in ("none", "lidar"):
            raise ValueError(f"sensing: must be 'none' or 'lidar', got {self.sensing!r}")
        if self.hold_ticks is not None and not (isinstance(self.hold_ticks, int) and 1 <= self.hold_ticks <= 10_000):
            raise ValueError(f"hold_ticks: must be a whole number in [1, 10000], got {self.hold_ticks!r}")
        if self.time_limit_s is not None and not (math.isfinite(self.time_limit_s) and self.time_limit_s > 0):
            raise ValueError(f"time_limit_s: must be > 0 s, got {self.time_limit_s!r}")
        if self.latency not in ("none", "measured"):
            raise ValueError(f"latency: must be 'none' or 'measured', got {self.latency!r}")

    @property
    def ticks_per_step(self) -> int:
        return self.hold_ticks or (1 if self.action_mode == "cmd" else 10)


def _world_sources(spec, barn_file) -> list:
    """``spec`` as a list of worlds: BarnWorld objects, or BARN indices (read on first use)."""
    if spec is None:
        try:
            resolve_barn_file(barn_file)
            return [0]
        except FileNotFoundError:
            return ["small"]
    if isinstance(spec, (str, int, np.integer, BarnWorld)):
        spec = [spec]
    if not isinstance(spec, Sequence) or not spec:
        raise ValueError(f"world: an index, 'small', 'small-open', a BarnWorld or a non-empty sequence of them, got {spec!r}")
    out = []
    for w in spec:
        if isinstance(w, str):
            if w not in ("small", "small-open"):
                raise ValueError(f"world: a name must be 'small' or 'small-open', got {w!r}")
        elif isinstance(w, (int, np.integer)) and not isinstance(w, bool):
            w = int(w)
        elif not isinstance(w, BarnWorld):
            raise ValueError(f"world: an index, 'small', 'small-open' or a BarnWorld, got {w!r}")
        out.append(w)
    if barn_file is not None or any(isinstance(w, int) and not 300 <= w <= 359 for w in out):
        resolve_barn_file(barn_file)         # a clear error now, naming the missing file
    return out


class _AgentPolicy:
    """The robot's side of a tick in the ``cmd`` mode: the agent's command, and the BARN rule
    of arrival (within ``radius_m`` of the goal). No route, no Navigator."""

    def __init__(self, controller: ActionController, goal_xy, radius_m: float) -> None:
        self.controller = controller
        self.tracking = None
        self.goal_xy = np.asarray(goal_xy, dtype=float)
        self.radius_m = float(radius_m)

    def finished(self, stamp_s: float, pose) -> bool:
        return math.hypot(pose[0] - self.goal_xy[0], pose[1] - self.goal_xy[1]) <= self.radius_m

    def compute_velocity_commands(self, pose, velocity, stamp_s: float):
        u, _ = self.controller.step(pose)
        b = self.controller.robot.wheel_base_m
        return Command(float(0.5 * (u[0] + u[1])), float((u[1] - u[0]) / b), u), NavRecord("following")


class BarnEnv(gym.Env):
    """``ddmpc/BARN-v0`` (see the module's doc); keyword arguments are :class:`BarnEnvConfig`'s."""

    metadata = {"render_modes": []}

    def __init__(self, **kwargs) -> None:
        self.config = BarnEnvConfig(**kwargs)
        self._sources = _world_sources(self.config.world, self.config.barn_file)
        # the file given, else each index's own (BARN's beside the project, DynaBARN's for 300-359)
        self._barn_file = Path(self.config.barn_file) if self.config.barn_file is not None else None
        self.robot = preset("jackal")
        self.laser = LASER_PRESETS[self.robot.laser]
        v_max = self.robot.max_wheel_speed_mps
        w_max = 2.0 * v_max / self.robot.wheel_base_m
        self.observation_space = spaces.Dict({
            "scan": spaces.Box(0.0, self.laser.range_max_m, (self.laser.beams,), np.float32),
            "goal": spaces.Box(-GOAL_BOUND_M, GOAL_BOUND_M, (2,), np.float32),
            "velocity": spaces.Box(np.array([-v_max, -w_max], np.float32), np.array([v_max, w_max], np.float32),
                                   dtype=np.float32),
        })
        if self.config.action_mode == "cmd":
            v, w = self.robot.max_linear_speed_mps, self.robot.max_angular_speed_radps
            self.action_space = spaces.Box(np.array([-v, -w], np.float32), np.array([v, w], np.float32), dtype=np.float32)
        else:
            self.action_space = spaces.Box(PARAMS_LOW, PARAMS_HIGH, dtype=np.float32)
        self._nav: Navigator | None = None
        self._nav_cfg: NavConfig | None = None
        self._agent = None
        self.loop: ClosedLoop | None = None
        self.world: BarnWorld | None = None
        self.world_index: int | None = None
        self._params = None

    # --- Gymnasium ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: the world (``options['world']``: its position in the set, else
        drawn), the robot at the world's start, the goal set (``params``: planned)."""
        super().reset(seed=seed)
        options = options or {}
        k = options.get("world")
        if k is None:
            k = int(self.np_random.integers(len(self._sources))) if len(self._sources) > 1 else 0
        if not 0 <= int(k) < len(self._sources):
            raise ValueError(f"options['world']: must be in [0, {len(self._sources)}), got {k!r}")
        self.world = self._world(self._sources[int(k)])
        self.world_index = self.world.index
        sim_seed = int(self.np_random.integers(2**31 - 1))
        self._scan_rng = np.random.default_rng(sim_seed + 1)
        run = self._barn_run(self.world)
        cfg = run.cfg
        grid = self.world.grid
        movers = self.world.movers if self.world.movers is not None and len(self.world.movers) else None
        self._laser_world = LaserWorld.from_grid(grid, movers=movers)
        physics = cfg.plant.model == "mujoco"
        fp = footprint_of(run.robot, cfg) if self.config.action_mode == "cmd" else self._navigator(run).footprint
        # contact judged as navigate() judges it (the same check, movers included)
        self._collision = CollisionCheck(grid, fp, movers=movers, physics=physics)

        start = np.asarray(self.world.start_pose, dtype=float)
        if self.config.action_mode == "cmd":
            controller = ActionController(run.robot, cfg.dt_s)
            policy = _AgentPolicy(controller, self.world.goal_xy, self.world.goal_tolerance_m)
            self._agent = controller
        else:
            nav = self._nav
            nav.reset()
            if not cfg.sensing.enabled:
                nav.observe_map(grid)
            policy = SimulatedRobot(nav, self._laser_world, cfg.sensing.laser if cfg.sensing.enabled else None,
                                    cfg.dt_s, sim_seed)
            self._params = None
            self._apply_params(DEFAULT_PARAMS)
            if cfg.sensing.enabled:
                policy.look(0.0, start, start)          # look before planning, as navigate() does
            nav.set_goal(self.world.goal_xy, pose=start)
            controller = nav.controller
        fp.clearance(start, grid)         # the compiled check loads now, not in the first step
        limit = self.config.time_limit_s or cfg.time_limit_s
        self.loop = ClosedLoop(run.robot, controller, None, start, limit, cfg.plant, collision=self._collision,
                               world=self._laser_world if physics else None, laser_mount_m=self.laser.mount_m,
                               policy=policy, latency=cfg.latency, localisation=cfg.localisation)
        self._collision.bind(self.loop)
        if isinstance(policy, SimulatedRobot):
            policy.bind(self.loop)
        pose, _ = self.loop.reset(seed=sim_seed)
        self._pose = pose
        self._distance = self._distance_to_goal(pose)
        self._done = False
        self._ticks = 0
        return self._observation(pose, 0.0), self._info(pose, {}, False)

    def step(self, action):
        if self.loop is None:
            raise RuntimeError("BarnEnv.step() called before reset()")
        if self._done:
            raise RuntimeError("BarnEnv.step() called after the episode ended; call reset()")
        a = np.clip(np.asarray(action, dtype=float).reshape(-1), self.action_space.low, self.action_space.high)
        if self.config.action_mode == "cmd":
            self._agent.command_mps = twist_to_wheels(a, self.robot.wheel_base_m)
        else:
            self._apply_params(a)
        terminated = truncated = False
        ticks = 0
        pose = self._pose
        for _ in range(self.config.ticks_per_step):
            pose, terminated, truncated, _ = self.loop.step()
            ticks += 1
            if terminated or truncated:
                break
        truncated = truncated and not terminated
        collided = self._collision.collided
        # judged on the true pose: the episode ends where the robot believes it arrived (its odometry)
        true_d = float(np.hypot(*(self.loop.plant.state[:2] - np.asarray(self.world.goal_xy, dtype=float))))
        success = bool(terminated and not collided and true_d <= self.world.goal_tolerance_m)
        d = self._distance_to_goal(pose)
        r = self.config.rewards
        terms = {"progress": r.progress_per_m * (self._distance - d),
                 "time": -r.time_penalty_per_s * ticks * self.loop.dt_s,
                 "collision": -r.collision_penalty if collided else 0.0,
                 "success": r.success_bonus if success else 0.0}
        self._distance, self._pose = d, pose
        self._done = terminated or truncated
        self._ticks += ticks
        t_s = self._ticks * self.loop.dt_s
        return (self._observation(pose, t_s), float(sum(terms.values())), bool(terminated), bool(truncated),
                self._info(pose, terms, success))

    # --- inside ---------------------------------------------------------------------------
    def _world(self, source) -> BarnWorld:
        if isinstance(source, BarnWorld):
            return source
        if isinstance(source, str):
            return small_world(block=source == "small")
        return barn_world(self._barn_file, source)

    def _barn_run(self, world: BarnWorld) -> BarnRun:
        fields = {}
        if world.movers is not None:
            # a DynaBARN world: its rules (the laser only) and set-up (the movers tracked, a horizon
            # to see them coming), whatever ``sensing`` says: no map shows what moves
            fields = {"sensing": SensingConfig(mode="lidar", tracking=True), **moving_world_fields(preset("jackal"))}
        return barn_run(world, fields.pop("sensing", self.config.sensing), self.config.plant,
                        controller=self.config.controller, latency=LatencyConfig(mode=self.config.latency), **fields)

    def _navigator(self, run: BarnRun) -> Navigator:
        """The stack, built once (its controller and solver) and reset per episode; built anew
        only when the world's set-up differs (another goal tolerance or time limit)."""
        if self._nav is None or self._nav_cfg != run.cfg:
            self._nav = Navigator(run.robot, run.cfg, prior=None)
            self._nav_cfg = run.cfg
        return self._nav

    def _apply_params(self, a) -> None:
        """``[weights_scale, speed_mps, safety_margin_m]`` onto the running stack (no rebuild)."""
        a = tuple(float(x) for x in a)
        if self._params is not None and a == self._params:
            return
        scale, speed, margin = a
        nav, base = self._nav, self._nav_cfg.weights
        if self._params is None or scale != self._params[0]:
            q_e = None if base.q_e is None else tuple(scale * x for x in base.q_e)
            nav.set_weights(MpcWeights(q=tuple(scale * x for x in base.q), r=base.r, r_delta=base.r_delta, q_e=q_e))
        nav.set_speed_limit(None if speed >= self.robot.max_wheel_speed_mps else speed)
        nav.set_safety_margin(margin)
        self._params = a

    def _distance_to_goal(self, pose) -> float:
        return math.hypot(pose[0] - self.world.goal_xy[0], pose[1] - self.world.goal_xy[1])

    def _observation(self, pose, t_s: float) -> dict:
        scan = self.loop.plant.scan(self._laser_world, self.laser, t_s, self._scan_rng)
        ranges = np.nan_to_num(scan.ranges_m, nan=self.laser.range_max_m, posinf=self.laser.range_max_m)
        ranges = np.clip(ranges, 0.0, self.laser.range_max_m).astype(np.float32)
        wheels = self.loop.plant.wheels
        vel = np.array([0.5 * (wheels[0] + wheels[1]), (wheels[1] - wheels[0]) / self.robot.wheel_base_m])
        box = self.observation_space["velocity"]
        return {"scan": ranges,
                "goal": np.clip(to_robot_frame(pose, self.world.goal_xy)[0], -GOAL_BOUND_M, GOAL_BOUND_M).astype(np.float32),
                "velocity": np.clip(vel, box.low, box.high).astype(np.float32)}

    def _info(self, pose, terms: dict, success: bool) -> dict:
        return {"world": self.world_index, "reward_terms": dict(terms), "success": success,
                "collision": self._collision.collided, "distance_to_goal_m": self._distance,
                "time_s": self._ticks * self.loop.dt_s, "pose": np.asarray(pose, dtype=float).copy()}
