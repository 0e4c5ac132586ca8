"""Odometry: how a simulated robot knows where it is without being told.

A real Jackal or TurtleBot3 navigates on dead reckoning in its ``odom`` frame: the wheel
encoders give the distance each side rolled, and the IMU's gyro the heading change (their
EKFs fuse exactly these two; the wheels' own heading is poor on a skid-steer, which scrubs
40 % of its turn). Both drift: the encoders count the wheel's rotation, not the ground's (a
wheel radius that differs from the nominal one, slip), and the gyro has a bias left after its
power-on calibration and white rate noise. :class:`Odometry` integrates those readings.

The plant (:class:`~ddmpc.sim.plant.Plant`) feeds it each control period the encoder travel
of each wheel (what its plant rolled, read as a nominal-radius wheel would count it) and the
body's true heading change (which the gyro measures, with its bias and noise added here).
"""

from __future__ import annotations

import math

import numpy as np

from ddmpc.model import wrap_angle

__all__ = ["Odometry", "ODOMETRY_HEADINGS", "LOCALISATIONS", "wheel_travel_from_poses", "heading_change_rad"]

#: where the odometry's heading comes from: the gyro (the default, as the robots' EKFs do) or
#: the wheel speed difference over the nominal track (encoders alone)
ODOMETRY_HEADINGS = ("gyro", "wheels")

#: what a simulated robot is given as its pose: its odometry, or the simulator's true pose
#: (an oracle no robot has: it flatters)
LOCALISATIONS = ("odometry", "truth")


class Odometry:
    """Dead reckoning from wheel encoders and a gyro, one update per control period.

    ``wheel_base_m``: the track the encoders' heading assumes (the nominal one: the robot's
    driver does not know the plant's). ``heading``: one of :data:`ODOMETRY_HEADINGS`.
    ``gyro_bias_std_rad_s``: each :meth:`reset` draws the gyro's bias from ``N(0, this)``;
    ``gyro_noise_rad_s_rthz``: its white rate noise density, rad/s/sqrt(Hz) (over a period of
    ``dt`` the heading's error grows by ``N(0, density sqrt(dt))``, the angle random walk).
    """

    def __init__(self, wheel_base_m: float, heading: str = "gyro", gyro_bias_std_rad_s: float = 0.0,
                 gyro_noise_rad_s_rthz: float = 0.0) -> None:
        if heading not in ODOMETRY_HEADINGS:
            raise ValueError(f"odometry.heading: must be one of {', '.join(ODOMETRY_HEADINGS)}, got {heading!r}")
        self.wheel_base_m = float(wheel_base_m)
        self.heading = heading
        self.gyro_bias_std_rad_s = float(gyro_bias_std_rad_s)
        self.gyro_noise_rad_s_rthz = float(gyro_noise_rad_s_rthz)
        self.pose = np.zeros(3)
        self.bias_rad_s = 0.0               #: this run's gyro bias (rad/s)
        self.distance_m = 0.0               #: the path length the encoders counted
        self._rng = np.random.default_rng(0)

    def reset(self, pose, rng: np.random.Generator) -> None:
        """Start at ``pose`` ``(3,)`` (the odom frame's origin is where the robot starts: the
        goal of a run is given in it), with a new gyro bias drawn from ``rng``."""
        self.pose = np.array(pose, dtype=float)
        self._rng = rng
        self.bias_rad_s = float(rng.normal(0.0, self.gyro_bias_std_rad_s)) if self.gyro_bias_std_rad_s else 0.0
        self.distance_m = 0.0

    def update(self, travel_m, true_turn_rad: float, dt_s: float) -> np.ndarray:
        """One period: the encoders' travel of the left and right wheel ``(2,)`` (m) and the
        body's true heading change ``true_turn_rad`` over ``dt_s`` (what the gyro senses);
        returns the new pose. The step is integrated at its mid heading (exact on an arc's
        chord direction)."""
        left, right = float(travel_m[0]), float(travel_m[1])
        ds = 0.5 * (left + right)
        if self.heading == "gyro":
            turn = true_turn_rad + self.bias_rad_s * dt_s
            if self.gyro_noise_rad_s_rthz:
                turn += self._rng.normal(0.0, self.gyro_noise_rad_s_rthz * math.sqrt(dt_s))
        else:
            turn = (right - left) / self.wheel_base_m
        mid = self.pose[2] + 0.5 * turn
        self.pose = np.array([self.pose[0] + ds * math.cos(mid), self.pose[1] + ds * math.sin(mid),
                              float(wrap_angle(self.pose[2] + turn))])
        self.distance_m += abs(ds)
        return self.pose


def wheel_travel_from_poses(start, poses, wheel_base_m: float) -> np.ndarray:
    """How far each wheel of a unicycle with track ``wheel_base_m`` rolled on the ground ``(2,)``
    (m, left and right) as it went from ``start`` ``(3,)`` through ``poses`` ``(k, 3)``:
    per piece, the travel along the mid heading -+ half the track times the turn."""
    p = np.vstack([np.asarray(start, dtype=float).reshape(1, 3), np.asarray(poses, dtype=float).reshape(-1, 3)])
    d = np.diff(p, axis=0)
    turn = wrap_angle(d[:, 2])
    mid = p[:-1, 2] + 0.5 * turn
    ds = d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid)
    half = 0.5 * wheel_base_m * turn
    return np.array([np.sum(ds - half), np.sum(ds + half)])


def heading_change_rad(start, poses) -> float:
    """The body's heading change (rad) from ``start`` ``(3,)`` through ``poses`` ``(k, 3)``,
    unwrapped (a full turn in one period counts: what a gyro integrates)."""
    h = np.concatenate([[float(np.asarray(start)[2])], np.asarray(poses, dtype=float).reshape(-1, 3)[:, 2]])
    return float(np.sum(wrap_angle(np.diff(h))))
