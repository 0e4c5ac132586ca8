"""Controllers by name: the one place that maps a name and a spec mapping to a controller."""

from __future__ import annotations

from collections.abc import Callable

from ddmpc.control.base import Controller
from ddmpc.control.lmpc import LinearMpc, LmpcConfig
from ddmpc.control.weights import MpcWeights
from ddmpc.model import RobotParams

__all__ = ["CONTROLLERS", "build_controller", "controller_descriptions"]


def _weights(spec: dict) -> MpcWeights:
    return MpcWeights(**spec.get("weights", {}))


def _lmpc(spec: dict, robot: RobotParams, dt_s: float, constrained: bool) -> Controller:
    cfg = LmpcConfig(horizon=spec.get("horizon", 20), dt_s=dt_s,
                     control_horizon=spec.get("control_horizon", 0), weights=_weights(spec),
                     constrained=constrained, qp_solver=spec.get("qp_solver", "daqp"),
                     integrator=spec.get("integrator", "rk4"),
                     time_budget_s=spec.get("time_budget_s", float("inf")))
    return LinearMpc(robot, cfg)


#: name -> (description, factory(spec, robot, dt_s))
CONTROLLERS: dict[str, tuple[str, Callable[[dict, RobotParams, float], Controller]]] = {
    "lmpc": ("lifted linear MPC, constrained QP (wheel speed and acceleration bounds)",
             lambda spec, robot, dt: _lmpc(spec, robot, dt, constrained=True)),
    "lmpc-unconstrained": ("lifted linear MPC, closed-form solution, output clipped",
                           lambda spec, robot, dt: _lmpc(spec, robot, dt, constrained=False)),
}


def build_controller(spec: dict, robot: RobotParams, dt_s: float) -> Controller:
    """Build the controller ``spec['type']`` from a validated controller spec."""
    name = spec.get("type", "lmpc")
    try:
        _, factory = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"controller.type: must be one of {', '.join(CONTROLLERS)}, got {name!r}") from None
    return factory(spec, robot, dt_s)


def controller_descriptions() -> dict[str, str]:
    return {name: desc for name, (desc, _) in CONTROLLERS.items()}
