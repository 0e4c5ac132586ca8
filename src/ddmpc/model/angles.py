"""Angle helpers. Every heading comparison in ddmpc goes through :func:`wrap_angle`."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["wrap_angle", "align_angles"]


def wrap_angle(angle_rad):
    """Wrap an angle (scalar or array, rad) to the half-open interval [-pi, pi); a float for a
    float (numpy's float64 included), an array otherwise."""
    if isinstance(angle_rad, float):
        # one heading, many times a tick (the plant, the odometry, the windows): Python's % is
        # numpy's remainder, so the same number, without numpy's 0.9 us per call
        return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi


def align_angles(angles_rad: np.ndarray, to_rad: float) -> np.ndarray:
    """Unwrap a heading sequence and shift it by a multiple of 2 pi so its first
    element lies within pi of ``to_rad``.

    Controllers that predict absolute headings compare them against a reference
    window; aligning the window to the measured heading keeps the error small
    where the reference crosses +-pi (a three-lap circle, for example).
    """
    unwrapped = np.unwrap(np.asarray(angles_rad, dtype=float))
    return unwrapped + (to_rad + wrap_angle(unwrapped[0] - to_rad) - unwrapped[0])
