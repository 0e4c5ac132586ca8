"""Route planning with the hacks of Sood et al. 2022: A* on the inflated grid, then the
reference (waypoint resolution, corrective arcs, the speed profile) that the MPC tracks.
See :mod:`ddmpc.navigation.navigator` for what each hack does."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ddmpc.model import RobotParams
from ddmpc.navigation.config import NavConfig, footprint_of
from ddmpc.planning import (
    OccupancyGrid,
    PlanningError,
    astar,
    corners,
    polyline_path,
    rounded_path,
    shortcut,
    speed_profile,
    turn_angles,
    uniform_resolution,
    variable_resolution,
)
from ddmpc.planning.clearance import live_clearance
from ddmpc.planning.corner_fit import corner_radii as fitted_corner_radii
from ddmpc.planning.waypoints import waypoints_along
from ddmpc.reference import TrackedWaypoints

__all__ = ["NavPlan", "plan_route", "corner_radii"]

@dataclass
class NavPlan:
    """The planned route: ``cells`` from A*, ``vertices`` (corners), ``waypoints`` kept,
    ``path`` the reference, ``speed_mps`` along it, ``corner_radii_m`` of the corrective turns."""

    cells: list
    vertices: np.ndarray
    waypoints: np.ndarray
    path: object
    speed_mps: np.ndarray
    corner_radii_m: np.ndarray


def _near_start(grid: OccupancyGrid, start_xy, radius_m: float) -> tuple[tuple[slice, slice], np.ndarray]:
    """The free cells whose centre lies within ``radius_m`` of ``start_xy`` (m): the index box
    round the start (slices into the grid) and a bool mask of that box. Only the box is
    measured: a re-plan is not to pay for the whole map."""
    lo = np.floor((np.asarray(start_xy[:2], dtype=float) - radius_m - grid.origin_m) / grid.cell_size_m).astype(int) - 1
    hi = np.floor((np.asarray(start_xy[:2], dtype=float) + radius_m - grid.origin_m) / grid.cell_size_m).astype(int) + 2
    lo, hi = np.clip(lo, 0, grid.shape), np.clip(hi, 0, grid.shape)
    box = (slice(lo[0], hi[0]), slice(lo[1], hi[1]))
    ij = np.indices((hi[0] - lo[0], hi[1] - lo[1])).transpose(1, 2, 0) + lo
    near = np.hypot(*(grid.cell_center(ij) - np.asarray(start_xy[:2])).transpose(2, 0, 1)) <= radius_m
    return box, near & ~grid.occupied[box]


def plan_route(grid: OccupancyGrid, start_xy, goal_xy, robot: RobotParams, cfg: NavConfig,
               free_start_m: float = 0.0, cached: bool = True) -> NavPlan:
    """A* on the grid inflated by the footprint's inscribed radius and the margin (the MPC keeps
    the whole footprint clear, so a long robot may still plan through a gap it fits through
    lengthwise), then the reference. ``free_start_m``: inflated (not occupied) cells this
    close to the start are passable, so a re-plan from beside an obstacle can leave it.
    ``cached``: a grid without exact circles (the live map's) takes its clearance from
    :func:`~ddmpc.planning.clearance.live_clearance`, updated from the cells changed since the
    last plan on its geometry (the same route; False: computed afresh, for comparison)."""
    fp = footprint_of(robot, cfg)
    inflate_m = fp.inscribed_radius_m + cfg.inflation_margin_m
    if cached and (grid.circles is None or not len(grid.circles)):
        # the live map changes a little between re-plans: its clearance, updated from the changed
        # cells, exact as far as this plan reads it (the inflation and the start's half cell
        # more), and beyond the corner search's keep-clear distance (most of its points settled
        # by the grid's bound)
        keep_clear_m = fp.bounding_radius_m + cfg.safety_margin_m
        live_clearance(grid, max(inflate_m + grid.cell_size_m, keep_clear_m + 2.0 * grid.cell_size_m))
    blocked = grid.inflated(inflate_m)
    start_cell, goal_cell = grid.cell_of(start_xy), grid.cell_of(goal_xy)
    for name, c in (("start", start_cell), ("goal", goal_cell)):
        if not grid.inside(c):
            x, y = (start_xy if name == "start" else goal_xy)[:2]
            raise PlanningError(f"{name}: ({x:g}, {y:g}) is outside the map")
        if grid.occupied[c]:
            raise PlanningError(f"{name}: cell {c} is an obstacle")
    blocked = blocked.copy()
    blocked[start_cell] = blocked[goal_cell] = False   # the robot is there already / must get there
    if free_start_m > 0:
        box, near = _near_start(grid, start_xy, free_start_m)
        # leave, never approach: of the inflated cells near the start only those at least as clear
        # as the robot's own (within half a cell) are passable. Freeing them all let a route run
        # along a wall within the MPC's margin, which the MPC would not follow: a stall. Where no
        # route leaves that way (boxed in), every free cell near the start is passable, as before.
        # (exact up to the inflation and half a cell: a clearer start frees none of the inflated cells)
        clear = grid.clearance_grid(exact_below_m=inflate_m + 0.5 * grid.cell_size_m)
        try:
            blocked_leaving = blocked.copy()
            blocked_leaving[box] &= ~(near & (clear[box] >= clear[start_cell] - 0.5 * grid.cell_size_m))
            cells = astar(blocked_leaving, start_cell, goal_cell, connectivity=cfg.connectivity)
            blocked = blocked_leaving
        except PlanningError:
            blocked[box] &= ~near
            cells = astar(blocked, start_cell, goal_cell, connectivity=cfg.connectivity)
    else:
        cells = astar(blocked, start_cell, goal_cell, connectivity=cfg.connectivity)
    if cfg.shortcut:
        cells = shortcut(blocked, cells)
    pts = grid.cell_center(np.array(cells, dtype=float))
    pts[0], pts[-1] = start_xy, goal_xy
    vertices = corners(pts)
    if "resolution" in cfg.hacks:
        waypoints, _ = variable_resolution(vertices, cfg.dense_spacing_m, cfg.sparse_spacing_m, cfg.turn_zone_m)
    else:
        waypoints = uniform_resolution(vertices, cfg.uniform_spacing_m)
    angles = turn_angles(vertices)
    radii = np.zeros(len(vertices))
    if "corrective" in cfg.hacks:
        radii = corner_radii(grid, vertices, angles, fp.bounding_radius_m + cfg.safety_margin_m,
                             cfg.corner_radius_m, cfg.corner_depth_m)
        path = rounded_path(vertices, radii)
    else:
        path = polyline_path(waypoints)
    if "resolution" in cfg.hacks and cfg.resolution_form == "waypoints":
        path, waypoints = _tracked_through_waypoints(path, vertices, angles, cfg)
    vmax = robot.max_wheel_speed_mps
    accel = cfg.accel_fraction * robot.max_wheel_accel_mps2
    clearance = None
    if "adaptive" in cfg.hacks:
        clearance = grid.clearance_at(path.xy_m) - fp.bounding_radius_m
    slow = cfg.slow_clearance_m if clearance is not None else 0.0
    turning = angles > math.radians(10)
    corner_s = _arc_length_of(path, vertices[turning])
    if clearance is not None and cfg.slow_in_turns_only:
        # on a straight the MPC holds the line at speed; tight places cost time only in turns
        near_turn = np.zeros(len(path.s_m), dtype=bool)
        for sc in corner_s:
            near_turn |= np.abs(path.s_m - sc) <= cfg.turn_zone_m
        clearance = np.where(near_turn, clearance, np.inf)
    corner_v = np.full(len(corner_s), np.inf)
    omega = None
    if "resolution" in cfg.hacks:
        # dense waypoints mark the turns: the reference slows there and runs on the straights
        top = cfg.straight_fraction * vmax
        corner_v[:] = cfg.corner_fraction * vmax
    else:
        top = cfg.cruise_fraction * vmax
    if "corrective" in cfg.hacks:
        # Slow into each corner so that the turn rate stays within the cap on its arc. Where no
        # arc fits, the turn is sized as half the nominal arc for its angle (a slight jog still
        # needs no slowing, a right angle does); the MPC's obstacle constraints keep the cut safe.
        omega = cfg.turn_rate_fraction * robot.max_angular_speed_radps
        phi = angles[turning]
        nominal = np.minimum(cfg.corner_radius_m, cfg.corner_depth_m / (1.0 / np.cos(0.5 * phi) - 1.0))
        corner_v = np.minimum(corner_v, omega * np.maximum(radii[turning], np.maximum(0.5 * nominal, 0.1)))
    speed = speed_profile(path, top, accel, corner_s_m=corner_s, corner_speed_mps=corner_v,
                          clearance_m=clearance, slow_clearance_m=slow, max_omega_radps=omega)
    return NavPlan(cells, vertices, waypoints, path, speed, radii)


def _tracked_through_waypoints(path, vertices: np.ndarray, angles: np.ndarray, cfg: NavConfig):
    """The waypoint form of the 'resolution' hack: ``path`` with the waypoints it is tracked
    through attached, and those waypoints ``(m, 2)``.

    Sood et al. 2022 hand the MPC the waypoints themselves (one waypoint a stage), so sparse
    waypoints on a straight leave it free between them and dense ones in a turn pin it. A
    time-indexed reference here keeps its stages ``v(s) dt`` apart (the speed profile), so
    the waypoints act on the cost instead: the reference states stay the path's (which runs
    through every waypoint), and each stage's position weight is full where it passes a
    waypoint and falls to ``cfg.free_waypoint_weight`` within ``cfg.dense_spacing_m`` of it
    (:class:`~ddmpc.reference.TrackedWaypoints`): through a turn, where the waypoints are
    ``dense_spacing_m`` apart, every stage is pinned; on a straight only the stages near its
    sparse waypoints are, and between them the heading weight alone holds the robot's course.
    This is the smallest change that makes the waypoints' density the thing the MPC tracks;
    dropping the path between waypoints (a reference interpolated between waypoint poses)
    would change nothing more, since they lie on it.

    The waypoints are laid along the path that is tracked (:func:`waypoints_along`): with
    corrective turns on, dense through each arc and ``turn_zone_m`` either side of its
    midpoint, so rounding the corners and pinning them compose.
    """
    turns = vertices[angles > math.radians(1.0)]
    knots = waypoints_along(path, _arc_length_of(path, turns), cfg.dense_spacing_m, cfg.sparse_spacing_m,
                            cfg.turn_zone_m)
    tracked = dataclasses.replace(path, waypoints=TrackedWaypoints(knots, cfg.dense_spacing_m, cfg.free_waypoint_weight))
    return tracked, path.at(knots)[0]


def _arc_length_of(path, points: np.ndarray) -> np.ndarray:
    """Arc length of the path sample nearest to each point (the arcs' midpoints for rounded corners)."""
    if not len(points):
        return np.zeros(0)
    d = np.hypot(path.xy_m[None, :, 0] - points[:, None, 0], path.xy_m[None, :, 1] - points[:, None, 1])
    return path.s_m[np.argmin(d, axis=1)]


def corner_radii(grid: OccupancyGrid, vertices: np.ndarray, angles: np.ndarray, keep_clear_m: float,
                 max_radius_m: float, max_depth_m: float) -> np.ndarray:
    """Arc radius at each vertex: the largest whose midpoint, ``R (1/cos(phi/2) - 1)`` inside
    the vertex, is at most ``max_depth_m`` deep (so a slight jog gets a wide, fast arc and a
    right angle a tight one), at most ``max_radius_m``, and whose whole arc keeps
    ``keep_clear_m`` from every obstacle (checked against the map, halving R until it fits).
    Compiled in :func:`ddmpc.planning.corner_fit.corner_radii` (the same radii as laying each
    try down with ``rounded_path`` and asking ``grid.clears``, tested against that)."""
    return fitted_corner_radii(grid, vertices, angles, keep_clear_m, max_radius_m, max_depth_m)


