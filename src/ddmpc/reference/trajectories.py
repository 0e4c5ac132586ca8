"""Reference trajectories: time-parameterised paths with heading and twist feed-forward.

Every reference maps times ``t_s`` ``(n,)`` to states ``(n, 3)`` of
``[x_m, y_m, theta_rad]`` (heading along the tangent, unwrapped) and the twist
feed-forward ``(n, 2)`` of ``[v_mps, omega_radps]`` that drives the unicycle
exactly along it. Wheel feed-forward follows from the twist and the robot's wheel
base (:func:`ddmpc.model.twist_to_wheels`).
"""

from __future__ import annotations

import csv
import io
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ddmpc.inputs import read_input

__all__ = [
    "Reference",
    "SineReference",
    "CircleReference",
    "FigureEightReference",
    "LineReference",
    "WaypointReference",
    "CsvTrajectory",
    "PathTable",
    "TrackedWaypoints",
]


@dataclass(frozen=True)
class TrackedWaypoints:
    """The waypoints a path is tracked through (the variable-resolution hack's waypoint form).

    ``s_m`` ``(m,)`` their arc lengths along the path, increasing, from 0 to its length;
    ``reach_m`` how far along the path either side a waypoint pins the reference (the dense
    spacing: waypoints that close together pin every point between them);
    ``free_weight`` the position weight, as a fraction of the full one, farther than that
    from every waypoint. See :meth:`stage_position_weights`.
    """

    s_m: np.ndarray
    reach_m: float
    free_weight: float = 0.0

    def __post_init__(self) -> None:
        s = np.asarray(self.s_m, dtype=float)
        if s.ndim != 1 or len(s) < 2 or not np.all(np.diff(s) > 0):
            raise ValueError("waypoints.s_m: must be at least two increasing arc lengths")
        if not (math.isfinite(self.reach_m) and self.reach_m > 0):
            raise ValueError(f"waypoints.reach_m: must be > 0, got {self.reach_m!r}")
        if not 0.0 <= self.free_weight <= 1.0:
            raise ValueError(f"waypoints.free_weight: must be in [0, 1], got {self.free_weight!r}")
        object.__setattr__(self, "s_m", np.ascontiguousarray(s))

    def stage_position_weights(self, s_m: np.ndarray) -> np.ndarray:
        """The position weight (a fraction of the full one) of reference points at arc lengths
        ``s_m``: 1 at a waypoint, falling linearly to ``free_weight`` at ``reach_m`` from it (a
        hat round each waypoint; the hats of two waypoints ``reach_m`` apart sum to 1 everywhere
        between them, so dense waypoints pin the whole stretch, whatever the phase of the
        control grid, and a waypoint on a sparse straight pulls about one stage's worth)."""
        s = np.asarray(s_m, dtype=float)
        k = self.s_m
        j = np.clip(np.searchsorted(k, s), 1, len(k) - 1)
        lo, hi = k[j - 1], k[j]
        pin = (np.maximum(0.0, 1.0 - np.abs(s - lo) / self.reach_m)
               + np.maximum(0.0, 1.0 - np.abs(hi - s) / self.reach_m))
        return self.free_weight + (1.0 - self.free_weight) * np.minimum(pin, 1.0)


@dataclass(frozen=True)
class PathTable:
    """A densely sampled path, parameterised by arc length.

    ``s_m`` ``(n,)`` arc length from the start; ``xy_m`` ``(n, 2)``; ``theta_rad`` ``(n,)``
    unwrapped tangent heading; ``curvature_inv_m`` ``(n,)`` signed curvature.
    ``waypoints``, optional: the :class:`TrackedWaypoints` that path tracking weights the
    position error by (None: every point of the path counts in full).
    """

    s_m: np.ndarray
    xy_m: np.ndarray
    theta_rad: np.ndarray
    curvature_inv_m: np.ndarray
    waypoints: TrackedWaypoints | None = None
    #: ``xy_m``'s columns, C-contiguous: what the window kernels take every tick (two column
    #: views cost more than the arithmetic they feed)
    x_m: np.ndarray = field(init=False, repr=False, compare=False)
    y_m: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy_m, dtype=float)
        # (a table of another shape keeps it whole: the columns are for the window kernels only)
        x, y = (xy[:, 0], xy[:, 1]) if xy.ndim == 2 and xy.shape[1] == 2 else (xy, xy)
        object.__setattr__(self, "x_m", np.ascontiguousarray(x))
        object.__setattr__(self, "y_m", np.ascontiguousarray(y))

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    def at(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interpolated (xy ``(k, 2)``, theta ``(k,)``, curvature ``(k,)``) at arc lengths ``s_m``
        (clamped to the path)."""
        s = np.clip(s_m, 0.0, self.s_m[-1])
        x = np.interp(s, self.s_m, self.xy_m[:, 0])
        y = np.interp(s, self.s_m, self.xy_m[:, 1])
        th = np.interp(s, self.s_m, self.theta_rad)
        k = np.interp(s, self.s_m, self.curvature_inv_m)
        return np.stack([x, y], axis=1), th, k


#: the most samples a reference's path table may hold (10 km at the default 5 mm spacing)
MAX_PATH_SAMPLES = 2_000_000
#: the default spacing (m) of a reference's path table
PATH_SPACING_M = 0.005


class Reference(ABC):
    """A reference trajectory over ``[0, duration_s]``."""

    #: nominal time to traverse the reference (s)
    duration_s: float

    @abstractmethod
    def _derivatives(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration ``(n, 2)`` each at times ``t_s``."""

    def sample(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """States ``(n, 3)`` and twist feed-forward ``(n, 2)`` at times ``t_s`` ``(n,)`` (s)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        p, pd, pdd = self._derivatives(t)
        speed = np.hypot(pd[:, 0], pd[:, 1])
        theta = np.unwrap(np.arctan2(pd[:, 1], pd[:, 0]))
        with np.errstate(invalid="ignore", divide="ignore"):
            omega = np.where(speed > 1e-9,
                             (pd[:, 0] * pdd[:, 1] - pd[:, 1] * pdd[:, 0]) / np.maximum(speed, 1e-9) ** 2,
                             0.0)
        states = np.column_stack([p, theta])
        twist = np.column_stack([speed, omega])
        return states, twist

    def to_path(self, spacing_m: float = PATH_SPACING_M) -> PathTable:
        """The geometric path of the whole reference, resampled every ``spacing_m``."""
        # Both sample counts are bounded: a file may set a length or duration that would
        # otherwise ask for terabytes (an amplitude of 1e12 m once tried 633 TiB).
        n_probe = min(MAX_PATH_SAMPLES, max(200, int(math.ceil(self.duration_s / 0.01)) + 1))
        t = np.linspace(0.0, self.duration_s, n_probe)
        states, twist = self.sample(t)
        seg = np.hypot(np.diff(states[:, 0]), np.diff(states[:, 1]))
        s = np.concatenate([[0.0], np.cumsum(seg)])
        keep = np.concatenate([[True], seg > 1e-12])
        s, states, twist = s[keep], states[keep], twist[keep]
        # (a relative slack: a 10 km line, the schema's longest, measures 10 km plus round-off)
        if not math.isfinite(s[-1]) or s[-1] / spacing_m > MAX_PATH_SAMPLES * (1.0 + 1e-9):
            raise ValueError(f"reference: the path is {s[-1]:.3g} m long; at most "
                             f"{MAX_PATH_SAMPLES * spacing_m:g} m ({MAX_PATH_SAMPLES} samples of {spacing_m} m)")
        n = max(2, int(math.ceil(s[-1] / spacing_m)) + 1)
        s_new = np.linspace(0.0, s[-1], n)
        curvature = np.where(twist[:, 0] > 1e-9, twist[:, 1] / np.maximum(twist[:, 0], 1e-9), 0.0)
        xy = np.column_stack([np.interp(s_new, s, states[:, 0]), np.interp(s_new, s, states[:, 1])])
        return PathTable(s_new, xy, np.interp(s_new, s, states[:, 2]), np.interp(s_new, s, curvature))


#: a CSV reference's size (100 000 rows of t, x, y, theta)
MAX_CSV_BYTES = 10_000_000


def _positive(name: str, value: float) -> float:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"reference.{name}: must be a finite number > 0, got {value!r}")
    return float(value)


class SineReference(Reference):
    """The MPC tutorial's sinusoid: ``x = x0 + v t``, ``y = y0 + A sin(w (x - x0))``.

    ``speed_mps`` is the rate of advance along x; ``amplitude_m`` is A and
    ``frequency_rad_per_m`` is w.
    """

    def __init__(self, speed_mps: float, amplitude_m: float, frequency_rad_per_m: float,
                 duration_s: float, origin_m=(0.0, 0.0)) -> None:
        self.speed_mps = _positive("speed_mps", speed_mps)
        self.amplitude_m = _positive("amplitude_m", amplitude_m)
        self.frequency_rad_per_m = _positive("frequency_rad_per_m", frequency_rad_per_m)
        self.duration_s = _positive("duration_s", duration_s)
        self.origin_m = np.asarray(origin_m, dtype=float)

    def _derivatives(self, t):
        v, a, w = self.speed_mps, self.amplitude_m, self.frequency_rad_per_m
        xr = v * t
        p = np.column_stack([self.origin_m[0] + xr, self.origin_m[1] + a * np.sin(w * xr)])
        pd = np.column_stack([np.full_like(t, v), a * w * v * np.cos(w * xr)])
        pdd = np.column_stack([np.zeros_like(t), -a * w * w * v * v * np.sin(w * xr)])
        return p, pd, pdd


class CircleReference(Reference):
    """Counter-clockwise circle (clockwise with ``clockwise=True``) starting at ``start_angle_rad``."""

    def __init__(self, center_m, radius_m: float, speed_mps: float, laps: float = 1.0,
                 start_angle_rad: float = -math.pi / 2, clockwise: bool = False) -> None:
        self.center_m = np.asarray(center_m, dtype=float)
        if self.center_m.shape != (2,) or not np.all(np.isfinite(self.center_m)):
            raise ValueError(f"reference.center: must be two finite numbers [x, y], got {center_m!r}")
        self.radius_m = _positive("radius_m", radius_m)
        self.speed_mps = _positive("speed_mps", speed_mps)
        self.laps = _positive("laps", laps)
        self.start_angle_rad = float(start_angle_rad)
        self.direction = -1.0 if clockwise else 1.0
        self.duration_s = 2 * math.pi * self.radius_m * self.laps / self.speed_mps

    def _derivatives(self, t):
        r, w = self.radius_m, self.direction * self.speed_mps / self.radius_m
        phi = self.start_angle_rad + w * t
        c, s = np.cos(phi), np.sin(phi)
        p = self.center_m + r * np.column_stack([c, s])
        pd = r * w * np.column_stack([-s, c])
        pdd = -r * w * w * np.column_stack([c, s])
        return p, pd, pdd


class FigureEightReference(Reference):
    """Lemniscate of Gerono: ``x = a sin(phi)``, ``y = (a/2) sin(2 phi)`` with ``phi = w t``.

    ``period_s`` is the time for one full eight; ``size_m`` is ``a`` (half the width).
    """

    def __init__(self, size_m: float, period_s: float, laps: float = 1.0, center_m=(0.0, 0.0)) -> None:
        self.size_m = _positive("size_m", size_m)
        self.period_s = _positive("period_s", period_s)
        self.laps = _positive("laps", laps)
        self.center_m = np.asarray(center_m, dtype=float)
        self.duration_s = self.period_s * self.laps

    def _derivatives(self, t):
        a, w = self.size_m, 2 * math.pi / self.period_s
        phi = w * t
        p = self.center_m + np.column_stack([a * np.sin(phi), 0.5 * a * np.sin(2 * phi)])
        pd = np.column_stack([a * w * np.cos(phi), a * w * np.cos(2 * phi)])
        pdd = np.column_stack([-a * w * w * np.sin(phi), -2 * a * w * w * np.sin(2 * phi)])
        return p, pd, pdd


class LineReference(Reference):
    """Straight line from ``start_m`` along ``heading_rad`` at ``speed_mps`` for ``length_m``."""

    def __init__(self, start_m, heading_rad: float, speed_mps: float, length_m: float) -> None:
        self.start_m = np.asarray(start_m, dtype=float)
        self.heading_rad = float(heading_rad)
        self.speed_mps = _positive("speed_mps", speed_mps)
        self.length_m = _positive("length_m", length_m)
        self.duration_s = self.length_m / self.speed_mps

    def _derivatives(self, t):
        d = np.array([math.cos(self.heading_rad), math.sin(self.heading_rad)])
        p = self.start_m + np.outer(self.speed_mps * t, d)
        pd = np.tile(self.speed_mps * d, (len(t), 1))
        return p, pd, np.zeros_like(pd)


class _SplineReference(Reference):
    """A reference given by cubic splines x(t), y(t)."""

    def __init__(self, t_s: np.ndarray, xy_m: np.ndarray) -> None:
        from scipy.interpolate import CubicSpline  # here: scipy.interpolate takes 0.4 s to import

        self._sx = CubicSpline(t_s, xy_m[:, 0], bc_type="natural")
        self._sy = CubicSpline(t_s, xy_m[:, 1], bc_type="natural")
        self._t0 = float(t_s[0])
        self.duration_s = float(t_s[-1] - t_s[0])

    def _derivatives(self, t):
        tt = np.clip(t, 0.0, self.duration_s) + self._t0
        p = np.column_stack([self._sx(tt), self._sy(tt)])
        pd = np.column_stack([self._sx(tt, 1), self._sy(tt, 1)])
        pdd = np.column_stack([self._sx(tt, 2), self._sy(tt, 2)])
        return p, pd, pdd


class WaypointReference(_SplineReference):
    """A path through ``points_m`` ``(k, 2)`` driven at constant ``speed_mps``.

    The points are joined by a natural cubic spline in chord length, which is then
    resampled by arc length so the speed along the path is constant; heading and
    curvature feed-forward come from the spline's derivatives.
    """

    def __init__(self, points_m, speed_mps: float) -> None:
        pts = np.asarray(points_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.all(np.isfinite(pts)):
            raise ValueError("reference.points: must be a list of at least two finite [x, y] pairs")
        chord = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(chord <= 1e-9):
            raise ValueError("reference.points: consecutive points must differ")
        self.speed_mps = _positive("speed_mps", speed_mps)
        u = np.concatenate([[0.0], np.cumsum(chord)])
        if u[-1] > MAX_PATH_SAMPLES * PATH_SPACING_M:
            # the path is at least as long as its chords: refused before its 1 cm samples are made
            # (points 2800 km apart asked for 4.5 GB)
            raise ValueError(f"reference.points: the path is at least {u[-1]:.3g} m long; at most "
                             f"{MAX_PATH_SAMPLES * PATH_SPACING_M:g} m")
        from scipy.interpolate import CubicSpline  # here: scipy.interpolate takes 0.4 s to import

        sx = CubicSpline(u, pts[:, 0], bc_type="natural")
        sy = CubicSpline(u, pts[:, 1], bc_type="natural")
        uu = np.linspace(0.0, u[-1], max(200, int(u[-1] / 0.01)))
        dense = np.column_stack([sx(uu), sy(uu)])
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(dense, axis=0).T))])
        # Resample so that spline time is proportional to arc length: constant speed.
        step = max(1, len(s) // 400)
        idx = np.unique(np.concatenate([np.arange(0, len(s), step), [len(s) - 1]]))
        # a path that doubles back ([0, 0], [1, 0], [0, 0]) stands still at its cusp: the samples
        # there share an arc length, which a spline in arc length cannot take; one of each is kept
        idx = idx[np.concatenate([[True], np.diff(s[idx]) > 1e-12])]
        super().__init__(s[idx] / self.speed_mps, dense[idx])
        self.points_m = pts


class CsvTrajectory(_SplineReference):
    """A time-stamped trajectory from a CSV file with columns ``t, x, y[, theta]``.

    A header row is optional. Heading is taken from the tangent of the spline through
    the positions (a theta column is accepted and checked for finiteness, but the
    tangent is what the unicycle can follow).
    """

    def __init__(self, path: str | Path) -> None:
        rows: list[list[float]] = []
        text = read_input(path, "reference.file", MAX_CSV_BYTES)
        try:
            parsed = list(csv.reader(io.StringIO(text, newline="")))
        except csv.Error as exc:
            raise ValueError(f"reference.file: not a CSV file of numbers ({exc})") from None
        for lineno, row in enumerate(parsed, start=1):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                values = [float(c) for c in row]
            except ValueError:
                if lineno == 1:
                    continue  # header
                raise ValueError(f"reference.file: line {lineno}: expected numbers t, x, y[, theta]") from None
            if len(values) not in (3, 4) or not all(math.isfinite(v) for v in values):
                raise ValueError(f"reference.file: line {lineno}: expected 3 or 4 finite numbers")
            if abs(values[0]) > 1e7 or abs(values[1]) > 1e6 or abs(values[2]) > 1e6:
                raise ValueError(f"reference.file: line {lineno}: t within +-1e7 s, x and y within +-1e6 m")
            rows.append(values)
        if len(rows) < 2:
            raise ValueError("reference.file: needs at least two rows of t, x, y")
        data = np.array([r[:3] for r in rows])
        if np.any(np.diff(data[:, 0]) <= 0):
            raise ValueError("reference.file: t must be strictly increasing")
        super().__init__(data[:, 0], data[:, 1:3])
