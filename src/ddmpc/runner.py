"""Build and run a :class:`~ddmpc.config.Scenario`: the glue between config and simulation."""

from __future__ import annotations

import numpy as np

from ddmpc.config import ConfigError, Scenario
from ddmpc.control.registry import build_controller
from ddmpc.reference import (
    CircleReference,
    CsvTrajectory,
    FigureEightReference,
    LineReference,
    PathTracking,
    PointTracking,
    Reference,
    SineReference,
    TrackingMode,
    TrajectoryTracking,
    WaypointReference,
)
from ddmpc.sim import ClosedLoop, RunResult

__all__ = ["build_reference", "build_tracking", "build_loop", "run_scenario"]


def build_reference(spec: dict, duration_s: float) -> Reference:
    """The reference described by a validated ``reference`` mapping."""
    kind = spec["type"]
    try:
        if kind == "sine":
            return SineReference(spec["speed_mps"], spec["amplitude_m"], spec["frequency_rad_per_m"],
                                 duration_s, origin_m=spec["origin"])
        if kind == "circle":
            return CircleReference(spec["center"], spec["radius_m"], spec["speed_mps"], spec["laps"],
                                   spec["start_angle_rad"], spec["clockwise"])
        if kind == "figure8":
            return FigureEightReference(spec["size_m"], spec["period_s"], spec["laps"], spec["center"])
        if kind == "line":
            return LineReference(spec["start"], spec["heading_rad"], spec["speed_mps"], spec["length_m"])
        if kind == "waypoints":
            return WaypointReference(spec["points"], spec["speed_mps"])
        if kind == "csv":
            return CsvTrajectory(spec["file"])
    except OSError as exc:
        raise ConfigError(f"reference.file: cannot read {spec.get('file')!r} ({exc.strerror})") from None
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    raise ConfigError(f"reference.type: unknown {kind!r}")


def build_tracking(scenario: Scenario) -> TrackingMode:
    """The tracking mode of ``scenario``."""
    spec, robot = scenario.tracking, scenario.robot
    tol = {k: spec[k] for k in ("position_tolerance_m", "heading_tolerance_rad") if k in spec}
    if spec["mode"] == "point":
        return PointTracking.for_robot(spec["goal"], robot, **tol)
    reference = build_reference(scenario.reference, scenario.duration_s)
    if spec["mode"] == "path":
        kw = {"goal_tolerance_m": tol["position_tolerance_m"]} if "position_tolerance_m" in tol else {}
        return PathTracking(reference, spec["speed_mps"], robot.wheel_base_m, **kw)
    return TrajectoryTracking(reference, robot.wheel_base_m)


def build_loop(scenario: Scenario, controller=None) -> ClosedLoop:
    """Controller, tracking mode and plant of ``scenario``, ready to ``run``; ``controller``
    replaces the scenario's own (benchmarks pass external baselines this way)."""
    try:
        tracking = build_tracking(scenario)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if controller is None:
        try:
            controller = build_controller(scenario.controller, scenario.robot, scenario.dt_s)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    if isinstance(tracking, PointTracking) and not getattr(controller, "supports_point_tracking", True):
        raise ConfigError(f"tracking.mode: 'point' needs a nonlinear controller; {controller.name!r} linearises "
                          "about the reference, which is uncontrollable at rest")
    try:
        return ClosedLoop(scenario.robot, controller, tracking, np.array(scenario.initial_state),
                          scenario.duration_s, scenario.plant,
                          delay_compensation_steps=scenario.controller.get("delay_compensation_steps", 0))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def run_scenario(scenario: Scenario, progress=None) -> RunResult:
    """Build and run ``scenario`` with its seed."""
    return build_loop(scenario).run(seed=scenario.seed, progress=progress)

