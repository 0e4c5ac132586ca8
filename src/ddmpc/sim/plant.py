"""The simulated robot: a plant deliberately separate from any controller's model.

The plant integrates the unicycle with RK4 substeps and adds what a real robot does to
a command: a delay of k control steps, a wheel acceleration limit, saturation, a wheel
geometry that differs from the nominal one, process noise on the motion and noise on
the pose measurement. Every random draw comes from the generator seeded in :meth:`reset`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ddmpc.model import RobotParams, rk4_step, wrap_angle

__all__ = ["PlantConfig", "KinematicPlant"]


def _triple(name: str, values) -> tuple[float, float, float]:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"plant.{name}: must be three finite numbers >= 0 [x_m, y_m, theta_rad], got {values!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class PlantConfig:
    """Disturbances and imperfections of the simulated robot.

    substeps : RK4 substeps per control step, >= 1.
    measurement_noise_std : ``(3,)`` std of the pose measurement noise ``[m, m, rad]``.
    process_noise_std : ``(3,)`` std of the pose noise added per control step ``[m, m, rad]``.
    delay_steps : commands reach the wheels this many control steps late, >= 0.
    wheel_base_scale : plant wheel base = nominal x this (geometry mismatch), > 0.
    wheel_radius_scale : plant wheel radius = nominal x this; a wheel speed command is a
        wheel rate for the nominal radius, so the achieved rim speed scales with it, > 0.
    accel_limit : apply the robot's wheel acceleration limit to the wheels.
    """

    substeps: int = 4
    measurement_noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    process_noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    delay_steps: int = 0
    wheel_base_scale: float = 1.0
    wheel_radius_scale: float = 1.0
    accel_limit: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.substeps, int) and 1 <= self.substeps <= 1000):
            raise ValueError(f"plant.substeps: must be an integer in [1, 1000], got {self.substeps!r}")
        if not (isinstance(self.delay_steps, int) and 0 <= self.delay_steps <= 100):
            raise ValueError(f"plant.delay_steps: must be an integer in [0, 100], got {self.delay_steps!r}")
        for name in ("wheel_base_scale", "wheel_radius_scale"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.1 <= value <= 10):
                raise ValueError(f"plant.{name}: must be in [0.1, 10], got {value!r}")
        object.__setattr__(self, "measurement_noise_std", _triple("measurement_noise_std", self.measurement_noise_std))
        object.__setattr__(self, "process_noise_std", _triple("process_noise_std", self.process_noise_std))


class KinematicPlant:
    """Kinematic differential-drive plant.

    ``reset(state, seed)`` then ``apply(command)`` once per control step; ``measure()``
    returns the (noisy) pose the controller sees, ``state`` the true one.
    """

    def __init__(self, robot: RobotParams, config: PlantConfig, dt_s: float) -> None:
        self.robot = robot
        self.config = config
        self.dt_s = dt_s
        self.wheel_base_m = robot.wheel_base_m * config.wheel_base_scale
        self._rng = np.random.default_rng(0)
        self.state = np.zeros(3)
        self.wheels = np.zeros(2)
        self._queue: deque[np.ndarray] = deque()

    def reset(self, state, seed: int | None = 0) -> np.ndarray:
        """Place the robot at ``state`` ``(3,)`` at rest; returns the first measurement."""
        self._rng = np.random.default_rng(seed)
        self.state = np.array(state, dtype=float)
        self.wheels = np.zeros(2)
        self._queue = deque(np.zeros(2) for _ in range(self.config.delay_steps))
        return self.measure()

    def measure(self) -> np.ndarray:
        std = self.config.measurement_noise_std
        if any(std):
            noisy = self.state + self._rng.normal(0.0, std)
            noisy[2] = wrap_angle(noisy[2])
            return noisy
        return self.state.copy()

    def apply(self, command) -> np.ndarray:
        """Advance one control step with wheel-speed ``command`` ``(2,)`` (m/s); returns the
        wheel speeds actually achieved at the end of the step."""
        cmd = np.asarray(command, dtype=float)
        if not np.all(np.isfinite(cmd)):
            cmd = np.zeros(2)  # a broken command stops the wheels rather than poisoning the state
        self._queue.append(cmd)
        target = self._queue.popleft()
        target = target * self.config.wheel_radius_scale
        limit = self.robot.max_wheel_speed_mps * self.config.wheel_radius_scale
        target = np.clip(target, -limit, limit)
        n = self.config.substeps
        h = self.dt_s / n
        max_change = self.robot.max_wheel_accel_mps2 * h * self.config.wheel_radius_scale
        for _ in range(n):
            if self.config.accel_limit:
                self.wheels = self.wheels + np.clip(target - self.wheels, -max_change, max_change)
            else:
                self.wheels = target
            self.state = rk4_step(self.state, self.wheels, h, self.wheel_base_m)
        std = self.config.process_noise_std
        if any(std):
            self.state = self.state + self._rng.normal(0.0, std)
        self.state[2] = wrap_angle(self.state[2])
        return self.wheels.copy()
