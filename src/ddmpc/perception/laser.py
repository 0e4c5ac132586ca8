"""A simulated planar laser (2-D LiDAR): ray casting against the true world.

The world is what the simulator knows and the robot does not: exact circles (BARN cylinders
and added obstacles), the occupied cells of a grid map (when it has no exact circles), and
the map's border. A beam returns the distance to the first surface it meets, or ``inf``
when nothing lies within ``range_max_m`` (the ROS ``sensor_msgs/LaserScan`` convention for
"no return"); a dropped beam, and one whose surface is nearer than ``range_min_m`` (the
laser's blind zone: REP 117's invalid measurement), is ``nan``.

The cast is one compiled pass: each circle within range is projected to the beams its
angular interval covers (so a cylinder costs a few exact intersections, not one per beam),
and the grid is walked cell by cell (Amanatides-Woo) only when it is the world's obstacle
description. A 720-beam scan of a BARN world costs tens of microseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numba as nb
import numpy as np

__all__ = ["LaserConfig", "LASER_PRESETS", "Scan", "LaserWorld", "cast_scan", "laser_from_options",
           "planar_ranges", "measured_ranges", "MAX_BEAMS"]

#: the most beams a laser may have (a 0.05 degree, 360 degree scanner has 7200)
MAX_BEAMS = 20_000
#: the longest range a laser may have (m)
MAX_RANGE_M = 1000.0


@dataclass(frozen=True)
class LaserConfig:
    """A planar laser. Angles are in the laser's frame, which sits ``mount_m`` ``(x, y)``
    ahead of / left of the robot's centre, facing forward.

    fov_rad : field of view, centred on the laser's heading; ``2 pi`` for a full turn.
    beams : number of beams, evenly spread (a full turn does not repeat its first beam).
    range_min_m, range_max_m : a return nearer than ``range_min_m`` is invalid (``nan``: it
        says nothing, as a real driver's); none within ``range_max_m`` is ``inf`` (no return).
    rate_hz : scans per second.
    noise_std_m : Gaussian range noise (seeded by the caller's generator).
    dropout : probability that a beam returns nothing (``nan``).
    """

    name: str = "custom"
    fov_rad: float = 2.0 * math.pi
    beams: int = 360
    range_min_m: float = 0.12
    range_max_m: float = 3.5
    rate_hz: float = 5.0
    noise_std_m: float = 0.0
    dropout: float = 0.0
    mount_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        checks = (
            ("laser.fov", 0.0 < self.fov_rad <= 2.0 * math.pi + 1e-9, "must be in (0, 360] degrees"),
            ("laser.beams", isinstance(self.beams, (int, np.integer)) and 2 <= self.beams <= MAX_BEAMS,
             f"must be an integer in [2, {MAX_BEAMS}]"),
            ("laser.range_max_m", 0.0 <= self.range_min_m < self.range_max_m <= MAX_RANGE_M,
             f"must be > the minimum range {self.range_min_m:g} m and <= {MAX_RANGE_M:g} m"),
            ("laser.rate_hz", 0.1 <= self.rate_hz <= 1000.0, "must be in [0.1, 1000] Hz"),
            ("laser.noise_std_m", 0.0 <= self.noise_std_m <= 1.0, "must be in [0, 1] m"),
            ("laser.dropout", 0.0 <= self.dropout < 1.0, "must be in [0, 1)"),
        )
        for name, ok, why in checks:
            if not ok:
                raise ValueError(f"{name}: {why}")

    @property
    def full_turn(self) -> bool:
        return self.fov_rad >= 2.0 * math.pi - 1e-9

    def angles_rad(self) -> np.ndarray:
        """Beam angles in the laser frame, first to last, counter-clockwise."""
        if self.full_turn:
            return -math.pi + np.arange(self.beams) * (2.0 * math.pi / self.beams)
        return np.linspace(-0.5 * self.fov_rad, 0.5 * self.fov_rad, self.beams)


#: Each robot's own laser, by the robot preset's name (``RobotParams.laser``): the Jackal's (as
#: in the BARN Challenge: a 270 degree, 720 beam laser to 10 m at 20 Hz, 12 cm ahead of the
#: centre) and the TurtleBot3s' LDS-01 (360 degrees, 1 degree, 0.12-3.5 m, 5 Hz, about 1 cm
#: noise), mounted where ROBOTIS' descriptions put it: 3.2 cm behind the burger's centre,
#: 6.4 cm behind the waffle's.
LASER_PRESETS = {
    "jackal": LaserConfig("jackal", math.radians(270.0), 720, 0.1, 10.0, 20.0, 0.01, 0.0, (0.12, 0.0)),
    "burger": LaserConfig("burger", 2.0 * math.pi, 360, 0.12, 3.5, 5.0, 0.01, 0.005, (-0.032, 0.0)),
    "waffle": LaserConfig("waffle", 2.0 * math.pi, 360, 0.12, 3.5, 5.0, 0.01, 0.005, (-0.064, 0.0)),
}


def laser_from_options(preset: str, range_m: float | None = None, beams: int | None = None,
                       fov_deg: float | None = None, rate_hz: float | None = None) -> LaserConfig:
    """A preset with the given overrides; errors name the field (``laser.beams``, ``laser.preset``)."""
    if preset not in LASER_PRESETS:
        raise ValueError(f"laser.preset: unknown preset {preset!r}; allowed: {', '.join(LASER_PRESETS)}")
    cfg = LASER_PRESETS[preset]
    changes = {}
    if range_m is not None:
        changes["range_max_m"] = float(range_m)
    if beams is not None:
        changes["beams"] = int(beams)
    if fov_deg is not None:
        changes["fov_rad"] = math.radians(float(fov_deg))
    if rate_hz is not None:
        changes["rate_hz"] = float(rate_hz)
    return replace(cfg, name=preset, **changes)


@dataclass(frozen=True)
class LaserWorld:
    """What a laser can hit: ``circles`` ``(k, 3)`` ``[x, y, r]`` (m), and optionally the
    occupied cells of a grid (``occupied`` ``(nx, ny)``, ``origin_m``, ``cell_size_m``) and a
    rectangular border ``extent_m`` ``(x0, x1, y0, y1)``; ``movers``: cylinders that move (an
    object with ``circles_at(t_s) -> (n, 3)``, a :class:`~ddmpc.planning.Movers`), cast where
    they are at the scan's time (:meth:`at`)."""

    circles: np.ndarray
    occupied: np.ndarray | None = None
    origin_m: np.ndarray = field(default_factory=lambda: np.zeros(2))
    cell_size_m: float = 1.0
    extent_m: tuple[float, float, float, float] | None = None
    movers: object = None

    @property
    def moving(self) -> bool:
        return self.movers is not None and len(self.movers) > 0

    def at(self, t_s: float) -> LaserWorld:
        """The world as it stands at ``t_s``: the movers as circles where they are then."""
        if not self.moving:
            return self
        return LaserWorld(np.vstack([self.circles, self.movers.circles_at(t_s)]), self.occupied, self.origin_m,
                          self.cell_size_m, self.extent_m)

    @classmethod
    def from_grid(cls, grid, extra_circles=None, movers=None) -> LaserWorld:
        """The world of an :class:`~ddmpc.planning.OccupancyGrid` (its exact circles when it has
        them, else its cells; its border) plus ``extra_circles`` ``(k, 3)`` and ``movers``."""
        extra = np.zeros((0, 3)) if extra_circles is None else np.asarray(extra_circles, dtype=float).reshape(-1, 3)
        if grid.circles is not None:
            return cls(np.vstack([grid.circles, extra]), None, grid.origin_m, grid.cell_size_m, grid.extent_m, movers)
        return cls(extra, grid.occupied, grid.origin_m, grid.cell_size_m, grid.extent_m, movers)


@dataclass
class Scan:
    """One scan: ``ranges_m`` ``(n,)`` (``inf`` no return, ``nan`` dropped or blind) at ``angles_rad``
    in the laser frame, taken from robot pose ``pose`` ``(3,)`` at ``time_s``, and the laser
    that took it."""

    ranges_m: np.ndarray
    angles_rad: np.ndarray
    pose: np.ndarray
    time_s: float
    laser: LaserConfig

    def origin(self) -> np.ndarray:
        """World position ``(2,)`` of the laser."""
        c, s = math.cos(self.pose[2]), math.sin(self.pose[2])
        mx, my = self.laser.mount_m
        return np.array([self.pose[0] + c * mx - s * my, self.pose[1] + s * mx + c * my])

    def points(self) -> np.ndarray:
        """World positions ``(m, 2)`` of the returns (finite ranges only)."""
        ok = np.isfinite(self.ranges_m)
        a = self.angles_rad[ok] + self.pose[2]
        o = self.origin()
        r = self.ranges_m[ok]
        return np.column_stack([o[0] + r * np.cos(a), o[1] + r * np.sin(a)])

    def closest_m(self) -> float:
        """The nearest return (m), ``inf`` if none."""
        r = self.ranges_m[np.isfinite(self.ranges_m)]
        return float(r.min()) if len(r) else math.inf


def cast_scan(world: LaserWorld, pose, laser: LaserConfig, time_s: float = 0.0,
              rng: np.random.Generator | None = None) -> Scan:
    """Cast ``laser`` from robot ``pose`` ``(3,)`` into ``world`` as it stands at ``time_s``;
    noise and dropouts are drawn from ``rng`` (none without one: the exact ranges)."""
    pose = np.asarray(pose, dtype=float)
    world = world.at(time_s)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    mx, my = laser.mount_m
    ranges = planar_ranges(world, (pose[0] + c * mx - s * my, pose[1] + s * mx + c * my), float(pose[2]), laser)
    return Scan(measured_ranges(ranges, laser, rng), laser.angles_rad(), pose.copy(), float(time_s), laser)


def planar_ranges(world: LaserWorld, origin_xy, heading_rad: float, laser: LaserConfig) -> np.ndarray:
    """Exact ranges ``(beams,)`` (m, ``inf``: nothing within range) of ``laser``'s beams in the
    plane, from ``origin_xy`` with the laser facing ``heading_rad``."""
    angles = laser.angles_rad()
    ranges = np.empty(laser.beams)
    occ = world.occupied if world.occupied is not None else np.zeros((0, 0), dtype=np.bool_)
    ext = world.extent_m if world.extent_m is not None else (-np.inf, np.inf, -np.inf, np.inf)
    _cast(float(origin_xy[0]), float(origin_xy[1]), float(heading_rad), float(angles[0]), float(angles[1] - angles[0]),
          laser.full_turn, laser.range_max_m, np.ascontiguousarray(world.circles, dtype=float).reshape(-1, 3), occ,
          float(world.origin_m[0]), float(world.origin_m[1]), float(world.cell_size_m),
          float(ext[0]), float(ext[1]), float(ext[2]), float(ext[3]), ranges)
    return ranges


def measured_ranges(ranges: np.ndarray, laser: LaserConfig, rng: np.random.Generator | None = None) -> np.ndarray:
    """What the laser reports for exact ``ranges`` (m): Gaussian noise, ``inf`` beyond
    ``range_max_m`` (no return), ``nan`` nearer than ``range_min_m`` (an invalid beam: it says
    nothing) and for dropped beams (noise and dropouts from ``rng``; none without one)."""
    ranges = np.array(ranges, dtype=float)
    if rng is not None and laser.noise_std_m > 0:
        ranges += rng.normal(0.0, laser.noise_std_m, laser.beams)
    # nearer than range_min a real driver reports an invalid beam (REP 117; Nav2's costmap
    # ignores it), not "nothing there": read as a no-return it would be traced as free space
    # through the obstacle the robot has come close to, erasing it from the map
    ranges[ranges < laser.range_min_m] = np.nan
    ranges[ranges > laser.range_max_m] = np.inf
    if rng is not None and laser.dropout > 0:
        ranges[rng.random(laser.beams) < laser.dropout] = np.nan
    return ranges


@nb.njit(cache=True, inline="always")
def dda_start(px, py, dx, dy):
    """The start of an Amanatides-Woo grid walk from ``(px, py)`` (in cells) along the unit
    direction ``(dx, dy)``: ``(i, j, step_i, step_j, t_max_i, t_max_j, t_di, t_dj)``, the
    cell, the step signs, the ray length (in cells) to the first crossing of each axis and
    between crossings."""
    i, j = int(math.floor(px)), int(math.floor(py))
    step_i = 1 if dx > 0 else -1
    step_j = 1 if dy > 0 else -1
    t_max_i = ((i + (step_i > 0)) - px) / dx if abs(dx) > 1e-12 else np.inf
    t_max_j = ((j + (step_j > 0)) - py) / dy if abs(dy) > 1e-12 else np.inf
    t_di = 1.0 / abs(dx) if abs(dx) > 1e-12 else np.inf
    t_dj = 1.0 / abs(dy) if abs(dy) > 1e-12 else np.inf
    return i, j, step_i, step_j, t_max_i, t_max_j, t_di, t_dj


@nb.njit(cache=True, inline="always")
def dda_step(i, j, step_i, step_j, t_max_i, t_max_j, t_di, t_dj):
    """One cell of an Amanatides-Woo grid walk: into the neighbour the ray reaches first.
    Returns ``(t at that crossing, i, j, t_max_i, t_max_j)``."""
    if t_max_i < t_max_j:
        return t_max_i, i + step_i, j, t_max_i + t_di, t_max_j
    return t_max_j, i, j + step_j, t_max_i, t_max_j + t_dj


@nb.njit(cache=True)
def _cast(ox, oy, heading, a0, da, full, rmax, circles, occ, gx, gy, cell, x0, x1, y0, y1, out):
    n = out.shape[0]
    for k in range(n):
        out[k] = np.inf
    # the border: a ray from inside leaves through one of the four sides
    if math.isfinite(x0):
        for k in range(n):
            a = heading + a0 + k * da
            dx, dy = math.cos(a), math.sin(a)
            t = np.inf
            if dx > 1e-12:
                t = min(t, (x1 - ox) / dx)
            elif dx < -1e-12:
                t = min(t, (x0 - ox) / dx)
            if dy > 1e-12:
                t = min(t, (y1 - oy) / dy)
            elif dy < -1e-12:
                t = min(t, (y0 - oy) / dy)
            if 0.0 <= t <= rmax:
                out[k] = t
    # circles: only the beams inside each circle's angular interval
    for c in range(circles.shape[0]):
        cx, cy, r = circles[c, 0] - ox, circles[c, 1] - oy, circles[c, 2]
        dist = math.sqrt(cx * cx + cy * cy)
        if dist - r > rmax:
            continue
        if dist <= r:            # the laser is inside: every beam hits at once
            for k in range(n):
                out[k] = 0.0
            continue
        half = math.asin(r / dist)
        # the circle's bearing from the first beam, in [0, 2 pi); with a partial field of view
        # an interval that straddles the first beam is also looked for one turn lower
        rel = math.atan2(cy, cx) - heading - a0
        rel = rel - 2.0 * math.pi * math.floor(rel / (2.0 * math.pi))
        for turn in range(1 if full else 2):
            centre = rel - 2.0 * math.pi * turn
            for kk in range(int(math.ceil((centre - half) / da)), int(math.floor((centre + half) / da)) + 1):
                k = kk % n if full else kk
                if k < 0 or k >= n:
                    continue
                a = heading + a0 + k * da
                dx, dy = math.cos(a), math.sin(a)
                b = dx * cx + dy * cy
                disc = b * b - (dist * dist - r * r)
                if disc < 0.0:
                    continue
                t = b - math.sqrt(disc)
                if 0.0 <= t < out[k]:
                    out[k] = t
    # grid cells: walk each beam through the cells (Amanatides-Woo) to its current range
    if occ.shape[0] > 0:
        nx, ny = occ.shape
        for k in range(n):
            a = heading + a0 + k * da
            dx, dy = math.cos(a), math.sin(a)
            limit = min(out[k], rmax) / cell           # the walk runs in cells
            i, j, step_i, step_j, t_max_i, t_max_j, t_di, t_dj = dda_start((ox - gx) / cell, (oy - gy) / cell, dx, dy)
            t = 0.0
            while t <= limit:
                if 0 <= i < nx and 0 <= j < ny:
                    if occ[i, j]:
                        out[k] = min(out[k], t * cell)
                        break
                elif (i < 0 and step_i < 0) or (i >= nx and step_i > 0) or (j < 0 and step_j < 0) or \
                        (j >= ny and step_j > 0):
                    break          # outside and leaving the grid
                t, i, j, t_max_i, t_max_j = dda_step(i, j, step_i, step_j, t_max_i, t_max_j, t_di, t_dj)
