"""The simulated robot: a plant deliberately separate from any controller's model.

The plant integrates the unicycle with RK4 substeps and adds what a real robot does to
a command: a delay of k control steps, a wheel acceleration limit, saturation, a wheel
geometry that differs from the nominal one, process noise on the motion and noise on
the pose measurement. Every random draw comes from the generator seeded in :meth:`reset`.

It also keeps the robot's odometry (:mod:`ddmpc.sim.odometry`): wheel encoders and a gyro,
integrated, drifting as a real robot's do. What :meth:`Plant.measure` returns is the plant's
``localisation``: that odometry, or the true pose (an oracle; the default for tracking runs).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass

import numpy as np

from ddmpc.model import RobotParams, wrap_angle
from ddmpc.sim.kernels import advance_unicycle, travel_and_turn
from ddmpc.sim.odometry import LOCALISATIONS, ODOMETRY_HEADINGS, Odometry

__all__ = ["PlantConfig", "Plant", "KinematicPlant", "PLANT_MODELS"]

PLANT_MODELS = ("kinematic", "mujoco")


def _triple(name: str, values) -> tuple[float, float, float]:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > 10.0):
        raise ValueError(f"plant.{name}: must be three numbers in [0, 10] [x_m, y_m, theta_rad], got {values!r}")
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
    accel_limit : apply the robot's wheel acceleration limit to the wheels (kinematic plant;
        in the physics plant the motors' torque limit does this).
    model : 'kinematic' (RK4 unicycle) or 'mujoco' (rigid-body physics, needs the mujoco extra).
    wheel_slip_std : per step and wheel, the rim speed loses ``|N(0, std)|`` of itself (slip), >= 0.
    stuck_wheel : fault injection: 'none', 'left' or 'right' wheel stuck at zero ...
    stuck_from_s, stuck_until_s : ... between these times (s).
    odometry_heading : where the odometry's heading comes from: 'gyro' (an IMU's yaw rate, as
        the Jackal's and the TurtleBot3's EKFs fuse it) or 'wheels' (the encoders alone).
    gyro_bias_std_rad_s : each run draws the gyro's bias from N(0, this), rad/s, in [0, 0.1]: what
        is left after the power-on calibration a TurtleBot3 or a Jackal does standing still
        (3.5e-4 rad/s = 0.02 deg/s: an ICM-20648's noise averaged over 2 s and its bias stability;
        2 deg of heading in 100 s).
    gyro_noise_rad_s_rthz : the gyro's white rate noise density, rad/s/sqrt(Hz), in [0, 0.1]
        (2.6e-4 = 0.015 deg/s/sqrt(Hz), the TurtleBot3's ICM-20648).
    """

    substeps: int = 4
    measurement_noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    process_noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    delay_steps: int = 0
    wheel_base_scale: float = 1.0
    wheel_radius_scale: float = 1.0
    accel_limit: bool = True
    model: str = "kinematic"
    wheel_slip_std: float = 0.0
    stuck_wheel: str = "none"
    stuck_from_s: float = 0.0
    stuck_until_s: float = 0.0
    odometry_heading: str = "gyro"
    gyro_bias_std_rad_s: float = 3.5e-4
    gyro_noise_rad_s_rthz: float = 2.6e-4

    def __post_init__(self) -> None:
        if self.odometry_heading not in ODOMETRY_HEADINGS:
            raise ValueError(f"plant.odometry_heading: must be one of {', '.join(ODOMETRY_HEADINGS)}, "
                             f"got {self.odometry_heading!r}")
        for name in ("gyro_bias_std_rad_s", "gyro_noise_rad_s_rthz"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and 0.0 <= value <= 0.1):
                raise ValueError(f"plant.{name}: must be in [0, 0.1], got {value!r}")
        for name in ("stuck_from_s", "stuck_until_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1e6:
                raise ValueError(f"plant.{name}: must be a time in [0, 1e6] s, got {value!r}")
        if self.stuck_until_s < self.stuck_from_s:
            raise ValueError(f"plant.stuck_until_s: must not be before stuck_from_s ({self.stuck_from_s:g} s), "
                             f"got {self.stuck_until_s!r}")
        if self.stuck_wheel not in ("none", "left", "right"):
            raise ValueError(f"plant.stuck_wheel: must be none, left or right, got {self.stuck_wheel!r}")
        if not (isinstance(self.wheel_slip_std, (int, float)) and 0 <= self.wheel_slip_std <= 1):
            raise ValueError(f"plant.wheel_slip_std: must be in [0, 1], got {self.wheel_slip_std!r}")
        if self.model not in PLANT_MODELS:
            raise ValueError(f"plant.model: must be one of {', '.join(PLANT_MODELS)}, got {self.model!r}")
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


class Plant(ABC):
    """What every simulated robot shares: the command delay, saturation, the wheel-radius
    mismatch, process and measurement noise, and the reset/apply/measure life cycle.
    Subclasses integrate the motion (:meth:`_advance`).

    ``reset(state, seed)`` then ``apply(command)`` once per control step; ``measure()``
    returns the (noisy) pose the controller sees, ``state`` the true one. ``localisation``
    (:data:`~ddmpc.sim.odometry.LOCALISATIONS`): what that pose is, the robot's odometry
    (:attr:`odometry`, always kept) or the true pose.
    """

    def __init__(self, robot: RobotParams, config: PlantConfig, dt_s: float, localisation: str = "truth") -> None:
        if localisation not in LOCALISATIONS:
            raise ValueError(f"localisation: must be one of {', '.join(LOCALISATIONS)}, got {localisation!r}")
        self.localisation = localisation
        #: the robot's dead reckoning; its encoders assume the nominal track
        self.odometry = Odometry(robot.wheel_base_m, config.odometry_heading, config.gyro_bias_std_rad_s,
                                 config.gyro_noise_rad_s_rthz)
        self._slip = np.ones(2)
        self.robot = robot
        self.config = config
        self.dt_s = dt_s
        self.wheel_base_m = robot.wheel_base_m * config.wheel_base_scale
        self._rng = np.random.default_rng(0)
        self.wheels = np.zeros(2)
        self._queue: deque[list] = deque()   # each step's schedule, delayed by whole steps
        self._step = 0
        #: True while an injected plant fault (a stuck wheel) acts in the last step
        self.fault_active = False
        #: true poses ``(k, 3)`` within the last step (integration substeps, the last one the
        #: step's end): collisions are checked on these, not only at control steps
        self.substep_states = np.zeros((0, 3))

    @property
    @abstractmethod
    def state(self) -> np.ndarray:
        """True pose ``(3,)`` ``[x_m, y_m, theta_rad]``."""

    @abstractmethod
    def _place(self, state: np.ndarray) -> None:
        """Put the robot at ``state``, at rest."""

    @abstractmethod
    def _advance(self, targets: list[tuple[float, np.ndarray]]) -> np.ndarray:
        """Drive the wheels for one control period towards rim speeds (m/s) that change within
        it: ``targets`` ``[(duration_s, target (2,)), ...]``, durations summing to the period;
        return the rim speeds achieved at its end."""

    def _wheel_travel_m(self, start: np.ndarray) -> np.ndarray:
        """What each wheel's encoder counted in the last period ``(2,)`` (m, left and right, read
        for the nominal radius), the robot having gone from ``start`` through
        ``substep_states``: here the ground each wheel of the true track rolled, divided by the
        radius scale and the step's slip (a slipping wheel turns more than the ground moves). A
        physics plant reads its wheel joints instead."""
        left, right, _ = travel_and_turn(start, self.substep_states, self.wheel_base_m)
        ground = np.array([left, right])
        # a wheel that lost (nearly) all its grip: its ground is its ramp down, read at most 10 x
        return ground / (self.config.wheel_radius_scale * np.maximum(self._slip, 0.1))

    @abstractmethod
    def _perturb(self, delta: np.ndarray) -> None:
        """Add ``delta`` ``(3,)`` to the true pose (process noise)."""

    def scan(self, world, laser, time_s: float, rng=None):
        """A :class:`~ddmpc.perception.Scan` of ``laser`` (mounted on the robot) into ``world``
        (a :class:`~ddmpc.perception.LaserWorld`) from the true pose: here the planar pose;
        a physics plant casts from the laser's pose in its scene."""
        from ddmpc.perception import cast_scan

        return cast_scan(world, self.state, laser, time_s, rng)

    def reset(self, state, seed: int | None = 0) -> np.ndarray:
        """Place the robot at ``state`` ``(3,)`` at rest; returns the first measurement."""
        self._rng = np.random.default_rng(seed)
        self.wheels = np.zeros(2)
        self._queue = deque([(0.0, np.zeros(2))] for _ in range(self.config.delay_steps))
        self._step = 0
        self._place(np.array(state, dtype=float))
        self.substep_states = self.state.reshape(1, 3).copy()
        # the odometry's own stream, so that choosing it changes no other draw
        self.odometry.reset(self.state, np.random.default_rng(None if seed is None else [int(seed), 1]))
        return self.measure()

    def measure(self) -> np.ndarray:
        """The pose the robot's software is given ``(3,)``: its odometry or the true pose (the
        ``localisation``), with the measurement noise added."""
        pose = self.odometry.pose.copy() if self.localisation == "odometry" else self.state.copy()
        std = self.config.measurement_noise_std
        if any(std):
            pose = pose + self._rng.normal(0.0, std)
            pose[2] = wrap_angle(pose[2])
        return pose

    @property
    def odometry_drift(self) -> tuple[float, float]:
        """How far the odometry is from the truth now: ``(position_m, heading_rad)``."""
        d = self.odometry.pose - self.state
        return float(math.hypot(d[0], d[1])), float(abs(wrap_angle(d[2])))

    def apply(self, command) -> np.ndarray:
        """Advance one control step with wheel-speed ``command`` ``(2,)`` (m/s); returns the
        wheel speeds actually achieved at the end of the step."""
        return self.apply_segments([(0.0, command)])

    def apply_segments(self, segments) -> np.ndarray:
        """Advance one control step whose command changes within it: ``segments``
        ``[(offset_s, command (2,)), ...]``, offsets from 0 increasing and below the period, each
        wheel-speed command (m/s) in effect until the next offset (a command that took time to
        compute; see :class:`~ddmpc.sim.latency.CommandSchedule`). Returns the wheel speeds
        achieved at the end of the step."""
        offsets = [float(o) for o, _ in segments]
        if not segments or offsets[0] != 0.0 or any(b <= a for a, b in zip(offsets, offsets[1:])) \
                or offsets[-1] >= self.dt_s:
            raise ValueError(f"segments: offsets must start at 0, increase and stay below {self.dt_s} s, got {offsets}")
        # the plant's own delay (whole steps) delays the step's schedule as a whole
        self._queue.append([(o, self._finite(c)) for o, c in segments])
        schedule = self._queue.popleft()
        cfg = self.config
        limit = self.robot.max_wheel_speed_mps * cfg.wheel_radius_scale
        # one slip draw per step whatever the segments (the random stream stays that of one command)
        slip = (1.0 - np.minimum(np.abs(self._rng.normal(0.0, cfg.wheel_slip_std, 2)), 1.0)) if cfg.wheel_slip_std else None
        self._slip = slip if slip is not None else np.ones(2)
        t_s = self._step * self.dt_s + 1e-9        # counted, so 80 x 0.1 s is 8 s, not 7.99999
        self.fault_active = cfg.stuck_wheel != "none" and cfg.stuck_from_s <= t_s < cfg.stuck_until_s
        stuck = 0 if cfg.stuck_wheel == "left" else 1
        ends = [o for o, _ in schedule[1:]] + [self.dt_s]
        targets = []
        for (offset, cmd), end in zip(schedule, ends):
            target = np.clip(cmd * cfg.wheel_radius_scale, -limit, limit)
            if slip is not None:
                target = target * slip
            if self.fault_active:
                target[stuck] = 0.0
            targets.append((end - offset, target))
        if self.fault_active:
            self.wheels[stuck] = 0.0
        start = self.state.copy()
        self.wheels = self._advance(targets)
        travel = self._wheel_travel_m(start)     # the encoders count the wheels, not a push
        self._step += 1
        std = self.config.process_noise_std
        if any(std):
            self._perturb(self._rng.normal(0.0, std))
            self.substep_states[-1] = self.state
        self.odometry.update(travel, travel_and_turn(start, self.substep_states, self.wheel_base_m)[2], self.dt_s)
        return self.wheels.copy()

    @staticmethod
    def _finite(command) -> np.ndarray:
        cmd = np.asarray(command, dtype=float)
        # a broken command stops the wheels rather than poisoning the state
        return cmd if np.all(np.isfinite(cmd)) else np.zeros(2)


class KinematicPlant(Plant):
    """Kinematic differential-drive plant: RK4 substeps, the wheel acceleration limit."""

    def __init__(self, robot: RobotParams, config: PlantConfig, dt_s: float, localisation: str = "truth") -> None:
        super().__init__(robot, config, dt_s, localisation)
        self._state = np.zeros(3)
        # load the compiled kernel now, not in the first control step
        advance_unicycle(np.zeros(3), np.zeros(2), np.zeros(2), 1, 0.01, 0.0, True, 1.0, np.empty((1, 3)))
        travel_and_turn(np.zeros(3), np.zeros((1, 3)), 1.0)

    @property
    def state(self) -> np.ndarray:
        return self._state

    def _place(self, state):
        self._state = state

    def _perturb(self, delta):
        self._state = self._state + delta
        self._state[2] = wrap_angle(self._state[2])

    def _advance(self, targets):
        n = self.config.substeps
        h = self.dt_s / n
        wheels = np.array(self.wheels, dtype=float)
        state = np.array(self._state, dtype=float)
        paths = []
        for duration_s, target in targets:
            # a part of the period gets its share of the substeps, at least one, each no longer than
            # the period's own (one part: the period's substeps exactly)
            m = max(1, math.ceil(duration_s / h - 1e-9))
            hm = duration_s / m
            max_change = self.robot.max_wheel_accel_mps2 * hm * self.config.wheel_radius_scale
            path = np.empty((m, 3))
            # compiled: the same RK4 substeps as rk4_step, at a hundredth of numpy's per-call cost
            advance_unicycle(state, wheels, np.asarray(target, dtype=float), m, hm, max_change,
                             self.config.accel_limit, self.wheel_base_m, path)
            paths.append(path)
        path = paths[0] if len(paths) == 1 else np.vstack(paths)
        state[2] = wrap_angle(state[2])
        path[-1, 2] = state[2]
        self._state = state
        self.substep_states = path
        return wheels
