"""``ddmpc/Track-v0``: a tracking scenario (``src/ddmpc/scenarios/*.yaml``) as a Gymnasium
environment.

The scenario is loaded and built as ``ddmpc run`` builds it (:func:`~ddmpc.config.load_scenario`,
:func:`~ddmpc.runner.build_loop` / :func:`~ddmpc.runner.build_tracking`): its robot, reference,
tracking mode, plant, control period and duration.

Observation (``Dict``, float32):

* ``error`` ``(3,)``: the reference's current pose in the robot's frame ``[x_m, y_m, theta_rad]``
  (what the robot must still close).
* ``preview`` ``(preview_steps, 3)``: the next reference poses (one control period apart) in the
  robot's frame.
* ``velocity`` ``(2,)``: the achieved wheel speeds ``[left, right]`` (m/s).

Actions (``action_mode``):

* ``"wheels"``: the wheel speeds ``[left_mps, right_mps]`` within the robot's limit.
* ``"weights"``: the scenario's MPC weights ``[q_x, q_y, q_theta, r_left, r_right]`` (each in
  ``[0.01, 100]``) set at run time (``set_weights``, no rebuild) while the MPC drives;
  :meth:`TrackEnv.default_action` is the scenario's own.

Reward per step (:class:`TrackRewards`, terms in ``info["reward_terms"]``): minus the position
error (m) and the heading error (rad) to the reference after the step, minus the effort (the
squared wheel speeds as fractions of the limit). ``terminated`` when the tracking mode is
finished (the reference's end reached) or the error exceeds ``max_error_m``; ``truncated`` at the
scenario's duration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ddmpc.config import load_scenario
from ddmpc.control.weights import MpcWeights
from ddmpc.envs.common import ActionController, to_robot_frame, wrap_rad
from ddmpc.runner import build_loop, build_tracking
from ddmpc.sim import ClosedLoop

__all__ = ["TrackEnv", "TrackEnvConfig", "TrackRewards", "TRACK_ACTION_MODES", "TRACK_SCENARIOS", "WEIGHT_BOUNDS"]

TRACK_ACTION_MODES = ("wheels", "weights")
#: the tracking scenarios of the issue (any built-in name or YAML path is accepted)
TRACK_SCENARIOS = ("sine", "circle", "figure8", "tutorial")
#: bounds of each weight of the ``weights`` action
WEIGHT_BOUNDS = (0.01, 100.0)
#: the bounds of a pose in the robot's frame: [x_m, y_m, theta_rad]
_POSE_BOUND = np.array([1e4, 1e4, np.pi], dtype=np.float32)


@dataclass(frozen=True)
class TrackRewards:
    """The reward's weights: ``tracking`` = -(``position_per_m`` x position error +
    ``heading_per_rad`` x heading error), ``effort`` = -``effort`` x mean squared wheel speed
    (as a fraction of the limit)."""

    position_per_m: float = 1.0
    heading_per_rad: float = 0.1
    effort: float = 0.01


@dataclass(frozen=True)
class TrackEnvConfig:
    """How ``ddmpc/Track-v0`` is set up (the keyword arguments of ``gymnasium.make``).

    scenario : a built-in scenario's name (:data:`TRACK_SCENARIOS`, or any other) or a YAML path.
    action_mode : ``'wheels'`` or ``'weights'``.
    plant : None: the scenario's; else ``'kinematic'`` or ``'mujoco'``.
    hold_ticks : control ticks per step.
    preview_steps : reference poses ahead in the observation.
    max_error_m : a position error beyond this ends the episode (``terminated``).
    rewards : the reward's weights.
    """

    scenario: str = "sine"
    action_mode: str = "wheels"
    plant: str | None = None
    hold_ticks: int = 1
    preview_steps: int = 5
    max_error_m: float = 2.0
    rewards: TrackRewards = field(default_factory=TrackRewards)

    def __post_init__(self) -> None:
        if self.action_mode not in TRACK_ACTION_MODES:
            raise ValueError(f"action_mode: must be one of {', '.join(TRACK_ACTION_MODES)}, got {self.action_mode!r}")
        if not (isinstance(self.hold_ticks, int) and 1 <= self.hold_ticks <= 10_000):
            raise ValueError(f"hold_ticks: must be a whole number in [1, 10000], got {self.hold_ticks!r}")
        if not (isinstance(self.preview_steps, int) and 1 <= self.preview_steps <= 100):
            raise ValueError(f"preview_steps: must be a whole number in [1, 100], got {self.preview_steps!r}")
        if not (math.isfinite(self.max_error_m) and self.max_error_m > 0):
            raise ValueError(f"max_error_m: must be > 0 m, got {self.max_error_m!r}")


class TrackEnv(gym.Env):
    """``ddmpc/Track-v0`` (see the module's doc); keyword arguments are :class:`TrackEnvConfig`'s."""

    metadata = {"render_modes": []}

    def __init__(self, **kwargs) -> None:
        self.config = TrackEnvConfig(**kwargs)
        overrides = {"plant": {"model": self.config.plant}} if self.config.plant else None
        self.scenario = load_scenario(self.config.scenario, overrides)
        self.robot = self.scenario.robot
        v = self.robot.max_wheel_speed_mps
        p = self.config.preview_steps
        self.observation_space = spaces.Dict({
            "error": spaces.Box(-_POSE_BOUND, _POSE_BOUND, dtype=np.float32),
            "preview": spaces.Box(np.tile(-_POSE_BOUND, (p, 1)), np.tile(_POSE_BOUND, (p, 1)), dtype=np.float32),
            "velocity": spaces.Box(-v, v, (2,), np.float32),
        })
        w = self.scenario.controller.get("weights", {})
        self.base_weights = MpcWeights(**w)
        if self.config.action_mode == "wheels":
            self.action_space = spaces.Box(-v, v, (2,), np.float32)
            self._agent = ActionController(self.robot, self.scenario.dt_s, horizon=p)
            self.loop = ClosedLoop(self.robot, self._agent, build_tracking(self.scenario),
                                   np.array(self.scenario.initial_state), self.scenario.duration_s, self.scenario.plant)
        else:
            lo, hi = WEIGHT_BOUNDS
            self.action_space = spaces.Box(lo, hi, (5,), np.float32)
            self._agent = None
            self.loop = build_loop(self.scenario)
            if not hasattr(self.loop.controller, "set_weights"):
                raise ValueError(f"action_mode: 'weights' needs an MPC; the scenario's controller is "
                                 f"{self.loop.controller.name!r}")
        self._started = False

    def default_action(self) -> np.ndarray:
        """``weights``: the scenario's own weights; ``wheels``: standing still."""
        if self.config.action_mode == "wheels":
            return np.zeros(2, dtype=np.float32)
        w = self.base_weights
        return np.clip(np.array([*w.q, *w.r], dtype=np.float32), *WEIGHT_BOUNDS)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start the scenario from its initial state; the plant's seed is drawn from the reset's
        generator (the scenario's own seed when none was ever given)."""
        super().reset(seed=seed)
        sim_seed = int(self.np_random.integers(2**31 - 1))
        if self.config.action_mode == "weights":
            self._weights = None
            self._apply_weights(self.default_action())
        pose, _ = self.loop.reset(seed=sim_seed)
        self._pose, self._t_s, self._done = pose, 0.0, False
        self._started = True
        obs, _ = self._observation(pose, 0.0)
        return obs, {"reward_terms": {}, "position_error_m": float(np.hypot(*obs["error"][:2])), "time_s": 0.0}

    def step(self, action):
        if not self._started:
            raise RuntimeError("TrackEnv.step() called before reset()")
        if self._done:
            raise RuntimeError("TrackEnv.step() called after the episode ended; call reset()")
        a = np.clip(np.asarray(action, dtype=float).reshape(-1), self.action_space.low, self.action_space.high)
        if self._agent is not None:
            self._agent.command_mps = a
        else:
            self._apply_weights(a)
        terminated = truncated = False
        pose = self._pose
        for _ in range(self.config.hold_ticks):
            pose, terminated, truncated, _ = self.loop.step()
            self._t_s += self.loop.dt_s
            if terminated or truncated:
                break
        obs, e_heading = self._observation(pose, self._t_s)
        e_pos = float(np.hypot(*obs["error"][:2]))
        diverged = e_pos > self.config.max_error_m
        terminated = bool(terminated or diverged)
        truncated = bool(truncated and not terminated)
        r = self.config.rewards
        v = self.robot.max_wheel_speed_mps
        terms = {"tracking": -(r.position_per_m * e_pos + r.heading_per_rad * abs(e_heading)),
                 "effort": -r.effort * float(np.mean((self.loop.plant.wheels / v) ** 2))}
        self._pose, self._done = pose, terminated or truncated
        info = {"reward_terms": terms, "position_error_m": e_pos, "diverged": diverged, "time_s": self._t_s}
        return obs, float(sum(terms.values())), terminated, truncated, info

    def _apply_weights(self, a) -> None:
        a = tuple(float(x) for x in a)
        if a != self._weights:
            b = self.base_weights
            self.loop.controller.set_weights(MpcWeights(q=a[:3], r=a[3:], r_delta=b.r_delta))
            self._weights = a

    def _observation(self, pose, t_s: float) -> tuple[dict, float]:
        p = self.config.preview_steps
        window = self.loop.tracking.window(t_s, np.asarray(pose, dtype=float), p, self.loop.dt_s)
        ref = window.states
        xy = to_robot_frame(pose, ref[:, :2])
        heading = np.array([wrap_rad(h - pose[2]) for h in ref[:, 2]])
        rel = np.clip(np.column_stack([xy, heading]), -_POSE_BOUND, _POSE_BOUND).astype(np.float32)
        v = self.robot.max_wheel_speed_mps
        obs = {"error": rel[0], "preview": rel[1:p + 1], "velocity": np.clip(self.loop.plant.wheels, -v, v).astype(np.float32)}
        return obs, float(heading[0])
