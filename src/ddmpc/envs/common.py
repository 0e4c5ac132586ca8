"""What the environments share: a controller stand-in that applies the agent's command, and
the frames and bounds of the observations.

Nothing here computes what the robot computes: in the ``params`` / ``weights`` modes the
:class:`~ddmpc.navigation.Navigator` or the scenario's MPC does, and in the ``cmd`` / ``wheels``
modes the agent does; :class:`ActionController` only hands its command to the
:class:`~ddmpc.sim.ClosedLoop` as a controller's output.
"""

from __future__ import annotations

import math

import numpy as np

from ddmpc.control.base import SolveStatus, StepRecord
from ddmpc.model import RobotParams
from ddmpc.reference import RefWindow

__all__ = ["ActionController", "to_robot_frame", "wrap_rad"]


class ActionController:
    """The agent's wheel-speed command as a controller of :class:`~ddmpc.sim.ClosedLoop`: the
    loop asks it for a command each tick and gets ``command_mps`` (set by the environment
    before the tick), clipped to the wheels' limit. ``horizon``: the reference window the loop
    asks the tracking mode for (the observation's preview)."""

    def __init__(self, robot: RobotParams, dt_s: float, horizon: int = 1) -> None:
        self.robot = robot
        self.dt_s = float(dt_s)
        self.horizon = int(horizon)
        self.name = "agent"
        self.command_mps = np.zeros(2)

    def reset(self) -> None:
        self.command_mps = np.zeros(2)

    def prepare(self, state, ref: RefWindow | None = None) -> float:
        """Nothing to prepare: the agent computes the command (the loop's preparation phase)."""
        return 0.0

    def step(self, state, ref: RefWindow | None = None) -> tuple[np.ndarray, StepRecord]:
        limit = self.robot.max_wheel_speed_mps
        u = np.clip(np.asarray(self.command_mps, dtype=float), -limit, limit)
        return u, StepRecord(SolveStatus.OK, 0.0, 0, None, planned=u.copy())


def wrap_rad(angle: float) -> float:
    """``angle`` wrapped into ``[-pi, pi)``."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def to_robot_frame(pose, points) -> np.ndarray:
    """``points`` ``(n, 2)`` (world, m) in the frame of the robot at ``pose`` ``(3,)``: x ahead, y left."""
    pose = np.asarray(pose, dtype=float)
    d = np.asarray(points, dtype=float).reshape(-1, 2) - pose[:2]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
