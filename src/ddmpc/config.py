"""Scenario files: load, validate and build the objects of a run.

A scenario is a mapping (YAML file or a built-in name). Every key is documented in the
README; unknown keys are errors. Every error is a :class:`ConfigError` whose message
names the dotted field and what is allowed, e.g.
``reference.amplitude_m: must be > 0, got -1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ddmpc.inputs import check_document, read_input

# The model, the simulator (numpy, numba), yaml and importlib.resources are imported where they are
# used, not here: every ``ddmpc`` command imports this module for ConfigError, and most never load a
# scenario.
if TYPE_CHECKING:
    from ddmpc.model import RobotParams
    from ddmpc.sim.plant import PlantConfig

__all__ = ["ConfigError", "Scenario", "load_scenario", "scenario_from_dict", "builtin_scenarios",
           "REFERENCE_TYPES", "TRACKING_MODES"]


class ConfigError(ValueError):
    """A scenario or option is invalid; the message names the field."""


# --- small typed readers: each names the field it reads --------------------------------

def _number(value: Any, where: str, *, lo: float | None = None, hi: float | None = None,
            lo_open: bool = False, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{where}: must be {kind}, got {value!r}")
    if integer and not float(value).is_integer():
        raise ConfigError(f"{where}: must be an integer, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{where}: must be finite, got {value!r}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise ConfigError(f"{where}: must be {'>' if lo_open else '>='} {lo:g}, got {value!r}")
    if hi is not None and value > hi:
        raise ConfigError(f"{where}: must be <= {hi:g}, got {value!r}")
    return int(value) if integer else float(value)


def _vector(value: Any, where: str, size: int | None = None, *, nonneg: bool = False) -> list[float]:
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{where}: must be a list of {size or 'some'} numbers, got {value!r}")
    if size is not None and len(value) != size:
        raise ConfigError(f"{where}: must have {size} numbers, got {len(value)}")
    return [_number(v, f"{where}[{i}]", lo=0.0 if nonneg else None) for i, v in enumerate(value)]


def _initial_state(value: Any) -> list[float]:
    state = _vector(value, "initial_state", 3)
    _within(state[:2], "initial_state", 1e6)        # as a reference's points
    if abs(state[2]) > 1e4:
        raise ConfigError(f"initial_state[2]: the heading must be within +-1e4 rad, got {state[2]!r}")
    return state


def _within(values: list[float], where: str, bound: float) -> None:
    if any(abs(v) > bound for v in values):
        raise ConfigError(f"{where}: coordinates must be within +-{bound:g} m, got {values!r}")


def _mapping(value: Any, where: str, allowed: set[str]) -> dict:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: must be a mapping, got {type(value).__name__}")
    for key in value:
        if not isinstance(key, str) or key not in allowed:
            raise ConfigError(f"{where}.{key}: unknown key; allowed: {', '.join(sorted(allowed))}")
    return value


def _choice(value: Any, where: str, allowed) -> str:
    if value not in allowed:
        raise ConfigError(f"{where}: must be one of {', '.join(allowed)}, got {value!r}")
    return value


#: the most control steps a scenario may ask for (the predicted poses have their own bound)
MAX_STEPS = 1e6
#: a scenario file's size (the built-ins are under 2 kB) and its name's and description's length
MAX_SCENARIO_BYTES = 1_000_000
MAX_TEXT_CHARS = 10_000


# --- schema -----------------------------------------------------------------------------

REFERENCE_TYPES: dict[str, dict[str, Any]] = {
    # type: {key: default or REQUIRED}
    "sine": {"speed_mps": 0.15, "amplitude_m": 0.5, "frequency_rad_per_m": 1.0, "origin": [0.0, 0.0]},
    "circle": {"center": [0.0, 0.0], "radius_m": 1.0, "speed_mps": 0.15, "laps": 1.0,
               "start_angle_rad": -math.pi / 2, "clockwise": False},
    "figure8": {"size_m": 1.0, "period_s": 60.0, "laps": 1.0, "center": [0.0, 0.0]},
    "line": {"start": [0.0, 0.0], "heading_rad": 0.0, "speed_mps": 0.15, "length_m": 3.0},
    "waypoints": {"points": None, "speed_mps": 0.15},
    "csv": {"file": None},
}
#: upper bounds of reference numbers (others: 1e4, in their unit), so that no file can ask
#: for a path longer than the sample bound (10 km) or a frequency no robot could follow
_REFERENCE_LIMITS = {"speed_mps": 100.0, "laps": 1000.0, "period_s": 1e6, "frequency_rad_per_m": 1e3}
TRACKING_MODES = ("trajectory", "path", "point")
_TOP_KEYS = {"name", "description", "robot", "dt_s", "duration_s", "initial_state", "reference",
             "tracking", "controller", "plant", "seed"}
_ROBOT_KEYS = {"preset", "wheel_base_m", "wheel_radius_m", "max_wheel_speed_mps", "max_wheel_accel_mps2",
               "max_linear_speed_mps", "max_angular_speed_radps", "footprint_radius_m", "max_reverse_speed_mps"}
#: each robot field's range: from a toy's to a truck's (1e-300 m wheels broke the physics scene,
#: 1e300 m ones every metric)
ROBOT_BOUNDS = {"wheel_base_m": (0.01, 10.0), "wheel_radius_m": (0.005, 2.0), "max_wheel_speed_mps": (0.001, 50.0),
                "max_wheel_accel_mps2": (0.001, 100.0), "max_linear_speed_mps": (0.001, 50.0),
                "max_angular_speed_radps": (0.001, 100.0), "footprint_radius_m": (0.005, 10.0),
                "max_reverse_speed_mps": (0.001, 50.0)}
_TRACKING_KEYS = {"mode", "speed_mps", "goal", "position_tolerance_m", "heading_tolerance_rad"}
_CONTROLLER_KEYS = {"type", "horizon", "control_horizon", "weights", "qp_solver", "integrator",
                    "time_budget_s", "lookahead_m", "max_iter", "warm_start", "delay_compensation_steps",
                    "compiled_step"}
_WEIGHT_KEYS = {"q", "r", "r_delta", "q_e"}
_PLANT_KEYS = {"substeps", "measurement_noise_std", "process_noise_std", "delay_steps",
               "wheel_base_scale", "wheel_radius_scale", "accel_limit", "model",
               "wheel_slip_std", "stuck_wheel", "stuck_from_s", "stuck_until_s"}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: everything needed to build and run a closed loop."""

    name: str
    robot: RobotParams
    dt_s: float
    duration_s: float
    initial_state: tuple[float, float, float]
    reference: dict
    tracking: dict
    controller: dict
    plant: PlantConfig
    seed: int = 0
    description: str = ""
    source: str = field(default="", compare=False)


def _robot(spec: Any) -> RobotParams:
    from ddmpc.model import PRESETS, RobotParams, preset

    if isinstance(spec, str):
        try:
            return preset(spec)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    spec = _mapping(spec, "robot", _ROBOT_KEYS)
    base = preset(_choice(spec.get("preset", "burger"), "robot.preset", list(PRESETS)))
    values = {k: _number(v, f"robot.{k}", lo=ROBOT_BOUNDS[k][0], hi=ROBOT_BOUNDS[k][1]) for k, v in spec.items()
              if k != "preset"}
    try:
        return RobotParams(**{**base.__dict__, **values, "name": spec.get("preset", "custom")})
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _reference(spec: Any, needed: bool) -> dict:
    if spec is None:
        if needed:
            raise ConfigError("reference: required for trajectory and path tracking")
        return {}
    if not isinstance(spec, dict):
        raise ConfigError(f"reference: must be a mapping with a 'type', got {type(spec).__name__}")
    rtype = _choice(spec.get("type"), "reference.type", list(REFERENCE_TYPES))
    schema = REFERENCE_TYPES[rtype]
    _mapping(spec, "reference", set(schema) | {"type"})
    out: dict[str, Any] = {"type": rtype}
    for key, default in schema.items():
        value = spec.get(key, default)
        where = f"reference.{key}"
        if value is None:
            raise ConfigError(f"{where}: required for reference type {rtype!r}")
        if key in ("center", "origin", "start"):
            out[key] = _vector(value, where, 2)
            _within(out[key], where, 1e6)
        elif key == "points":
            if not isinstance(value, list) or len(value) < 2:
                raise ConfigError(f"{where}: must be a list of at least two [x, y] pairs")
            if len(value) > 100_000:
                raise ConfigError(f"{where}: at most 100000 points, got {len(value)}")
            out[key] = [_vector(p, f"{where}[{i}]", 2) for i, p in enumerate(value)]
            for i, p in enumerate(out[key]):
                _within(p, f"{where}[{i}]", 1e6)
        elif key == "clockwise":
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: must be true or false, got {value!r}")
            out[key] = value
        elif key == "file":
            if not isinstance(value, str):
                raise ConfigError(f"{where}: must be a file path, got {value!r}")
            out[key] = value
        elif key in ("start_angle_rad", "heading_rad"):
            out[key] = _number(value, where, lo=-1e3, hi=1e3)
        else:
            out[key] = _number(value, where, lo=0.0, lo_open=True, hi=_REFERENCE_LIMITS.get(key, 1e4))
    return out


def _tracking(spec: Any, reference: dict) -> dict:
    spec = _mapping(spec if spec is not None else {}, "tracking", _TRACKING_KEYS)
    mode = _choice(spec.get("mode", "trajectory"), "tracking.mode", TRACKING_MODES)
    out: dict[str, Any] = {"mode": mode}
    if mode == "path":
        default_speed = reference.get("speed_mps", 0.15)
        out["speed_mps"] = _number(spec.get("speed_mps", default_speed), "tracking.speed_mps", lo=0.0, lo_open=True)
    if mode == "point":
        if "goal" not in spec:
            raise ConfigError("tracking.goal: required for point tracking, as [x_m, y_m, theta_rad]")
        out["goal"] = _vector(spec["goal"], "tracking.goal", 3)
    for key in ("position_tolerance_m", "heading_tolerance_rad"):
        if key in spec:
            out[key] = _number(spec[key], f"tracking.{key}", lo=0.0, lo_open=True)
    return out


def _controller(spec: Any) -> dict:
    from ddmpc.control.registry import CASADI_CONTROLLERS, CONTROLLERS, MAX_CASADI_HORIZON

    spec = _mapping(spec if spec is not None else {}, "controller", _CONTROLLER_KEYS)
    out: dict[str, Any] = {"type": _choice(spec.get("type", "lmpc"), "controller.type", list(CONTROLLERS))}
    casadi = out["type"] in CASADI_CONTROLLERS          # their NLP's symbolic build bounds the horizon
    out["horizon"] = _number(spec.get("horizon", 20), "controller.horizon", lo=1, hi=MAX_CASADI_HORIZON if casadi else 1000,
                             integer=True)
    if "control_horizon" in spec:
        out["control_horizon"] = _number(spec["control_horizon"], "controller.control_horizon", lo=1,
                                         hi=out["horizon"], integer=True)
    if "weights" in spec:
        w = _mapping(spec["weights"], "controller.weights", _WEIGHT_KEYS)
        sizes = {"q": 3, "r": 2, "r_delta": 2, "q_e": 3}
        out["weights"] = {k: _vector(v, f"controller.weights.{k}", sizes[k], nonneg=True) for k, v in w.items()}
    if "qp_solver" in spec:
        out["qp_solver"] = _choice(spec["qp_solver"], "controller.qp_solver", ["auto", "daqp", "osqp", "riccati"])
    if "integrator" in spec:
        out["integrator"] = _choice(spec["integrator"], "controller.integrator", ["rk4", "euler"])
    if "time_budget_s" in spec:
        out["time_budget_s"] = _number(spec["time_budget_s"], "controller.time_budget_s", lo=0.0, lo_open=True)
    if "delay_compensation_steps" in spec:
        out["delay_compensation_steps"] = _number(spec["delay_compensation_steps"],
                                                  "controller.delay_compensation_steps", lo=0, hi=100, integer=True)
    if "lookahead_m" in spec:
        out["lookahead_m"] = _number(spec["lookahead_m"], "controller.lookahead_m", lo=0.0, lo_open=True)
    if "max_iter" in spec:
        out["max_iter"] = _number(spec["max_iter"], "controller.max_iter", lo=1, hi=100000, integer=True)
    if "warm_start" in spec:
        if not isinstance(spec["warm_start"], bool):
            raise ConfigError(f"controller.warm_start: must be true or false, got {spec['warm_start']!r}")
        out["warm_start"] = spec["warm_start"]
    if "compiled_step" in spec:       # null: where it can (the default); true: required; false: the Python path
        if spec["compiled_step"] is not None and not isinstance(spec["compiled_step"], bool):
            raise ConfigError(f"controller.compiled_step: must be true, false or null, got {spec['compiled_step']!r}")
        out["compiled_step"] = spec["compiled_step"]
    return out


def _plant(spec: Any) -> PlantConfig:
    if isinstance(spec, str):          # the documented shorthand: ``plant: mujoco``
        spec = {"model": spec}
    spec = _mapping(spec if spec is not None else {}, "plant", _PLANT_KEYS)
    kw: dict[str, Any] = {}
    if "substeps" in spec:
        kw["substeps"] = _number(spec["substeps"], "plant.substeps", lo=1, hi=1000, integer=True)
    if "delay_steps" in spec:
        kw["delay_steps"] = _number(spec["delay_steps"], "plant.delay_steps", lo=0, hi=100, integer=True)
    for key in ("measurement_noise_std", "process_noise_std"):
        if key in spec:
            kw[key] = tuple(_vector(spec[key], f"plant.{key}", 3, nonneg=True))
    for key in ("wheel_base_scale", "wheel_radius_scale"):
        if key in spec:
            kw[key] = _number(spec[key], f"plant.{key}", lo=0.1, hi=10.0)
    if "wheel_slip_std" in spec:
        kw["wheel_slip_std"] = _number(spec["wheel_slip_std"], "plant.wheel_slip_std", lo=0.0, hi=1.0)
    if "stuck_wheel" in spec:
        kw["stuck_wheel"] = _choice(spec["stuck_wheel"], "plant.stuck_wheel", ["none", "left", "right"])
    for key in ("stuck_from_s", "stuck_until_s"):
        if key in spec:
            kw[key] = _number(spec[key], f"plant.{key}", lo=0.0)
    if "model" in spec:
        from ddmpc.sim.plant import PLANT_MODELS

        kw["model"] = _choice(spec["model"], "plant.model", list(PLANT_MODELS))
    if "accel_limit" in spec:
        if not isinstance(spec["accel_limit"], bool):
            raise ConfigError(f"plant.accel_limit: must be true or false, got {spec['accel_limit']!r}")
        kw["accel_limit"] = spec["accel_limit"]
    from ddmpc.sim.plant import PlantConfig

    return PlantConfig(**kw)


def scenario_from_dict(data: Any, source: str = "") -> Scenario:
    """Validate a scenario mapping and return a :class:`Scenario`."""
    from ddmpc.sim.closed_loop import MAX_PREDICTED_POSES

    if not isinstance(data, dict):
        raise ConfigError(f"scenario: must be a mapping of keys, got {type(data).__name__}")
    _mapping(data, "scenario", _TOP_KEYS)
    dt = _number(data.get("dt_s", 0.1), "dt_s", lo=0.0, lo_open=True, hi=10.0)
    duration = _number(data.get("duration_s", 30.0), "duration_s", lo=0.0, lo_open=True, hi=1e5)
    if duration < dt:
        raise ConfigError(f"duration_s: must be at least dt_s = {dt:g}, got {duration:g}")
    if duration / dt > MAX_STEPS:
        raise ConfigError(f"duration_s: at most {MAX_STEPS:g} control steps (duration_s / dt_s), "
                          f"got {duration / dt:.3g}")
    tracking_spec = data.get("tracking")
    mode = tracking_spec.get("mode", "trajectory") if isinstance(tracking_spec, dict) else "trajectory"
    reference = _reference(data.get("reference"), needed=mode != "point")
    name = data.get("name", Path(source).stem if source else "scenario")
    description = data.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str) or len(value) > MAX_TEXT_CHARS:
            # a str() of a YAML alias bomb is gigabytes
            raise ConfigError(f"{key}: must be text of at most {MAX_TEXT_CHARS} characters")
    seed = _number(data.get("seed", 0), "seed", lo=0, hi=2**63 - 1, integer=True)
    controller = _controller(data.get("controller"))
    if duration / dt * (controller["horizon"] + 1) > MAX_PREDICTED_POSES:
        raise ConfigError(f"duration_s: {duration / dt:.3g} steps x horizon {controller['horizon']} would record "
                          f"{duration / dt * (controller['horizon'] + 1):.3g} predicted poses; at most "
                          f"{MAX_PREDICTED_POSES:g} (shorten the run or the horizon)")
    return Scenario(
        name=str(name), robot=_robot(data.get("robot", "burger")), dt_s=dt, duration_s=duration,
        initial_state=tuple(_initial_state(data.get("initial_state", [0.0, 0.0, 0.0]))),
        reference=reference, tracking=_tracking(tracking_spec, reference),
        controller=controller, plant=_plant(data.get("plant")),
        seed=seed, description=description, source=source)


def builtin_scenarios() -> dict[str, Path]:
    """Built-in scenario names and their files."""
    from importlib import resources  # 15-25 ms of imports (zipfile, tempfile): not for every command

    root = resources.files("ddmpc") / "scenarios"
    return {Path(str(p)).stem: Path(str(p)) for p in root.iterdir() if str(p).endswith(".yaml")}


def load_scenario(name_or_path: str, overrides: dict | None = None) -> Scenario:
    """Load a built-in scenario by name, or a YAML file by path.

    ``overrides`` (e.g. from the command line) are merged into the file's mapping before it is
    validated, so they meet the same checks: top-level keys replace the file's, and the
    ``controller`` and ``plant`` mappings are merged key by key."""
    builtins = builtin_scenarios()
    path = builtins.get(name_or_path, Path(name_or_path))
    if not path.exists():
        raise ConfigError(f"scenario: {name_or_path!r} is neither a built-in ({', '.join(sorted(builtins))}) "
                          "nor an existing file")
    text = read_input(path, "scenario", MAX_SCENARIO_BYTES, ConfigError)
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ConfigError(f"scenario: not valid YAML{where}") from None
    except RecursionError:
        raise ConfigError("scenario: nested too deeply to be a scenario") from None
    if data is None:
        raise ConfigError(f"scenario: {str(path)!r} is empty")
    check_document(data, "scenario", ConfigError, prefix=False)
    if isinstance(data, dict) and "reference" in data and isinstance(data["reference"], dict):
        ref = data["reference"]
        if ref.get("type") == "csv" and isinstance(ref.get("file"), str) and not Path(ref["file"]).is_absolute():
            ref["file"] = str((path.parent / ref["file"]).resolve())
    for key, value in (overrides or {}).items():
        if key in ("controller", "plant") and isinstance(value, dict):
            section = data.get(key, {}) if isinstance(data, dict) else {}
            if not isinstance(section, dict):
                raise ConfigError(f"{key}: must be a mapping")
            value = {**section, **value}
        if isinstance(data, dict):
            data[key] = value
    return scenario_from_dict(data, source=str(path))

