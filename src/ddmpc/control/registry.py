"""Controllers by name: the one place that maps a name and a spec mapping to a controller.

A spec is a mapping: ``type``, ``horizon``, ``control_horizon``, ``weights`` (``q``, ``r``,
``r_delta``, ``q_e``), ``qp_solver``, ``integrator``, ``time_budget_s``, ``max_iter``,
``warm_start``, ``lookahead_m``, ``compiled_step`` (LMPC / RTI); and, composed by navigation rather
than written in scenario files, ``obstacle_rows`` and ``obstacles_per_circle`` (LMPC / RTI), ``n_obstacles``
(NMPC) and ``footprint_offsets_m``."""

from __future__ import annotations

from collections.abc import Callable

from ddmpc.control.base import Controller
from ddmpc.control.lmpc import LinearMpc, LmpcConfig
from ddmpc.control.nmpc import NmpcConfig, NonlinearMpc
from ddmpc.control.pure_pursuit import PurePursuitConfig, RegulatedPurePursuit
from ddmpc.control.rti import RealTimeNmpc
from ddmpc.control.weights import MpcWeights
from ddmpc.model import RobotParams

__all__ = ["CONTROLLERS", "CASADI_CONTROLLERS", "MAX_CASADI_HORIZON", "build_controller", "controller_descriptions"]


def _weights(spec: dict) -> MpcWeights:
    return MpcWeights(**spec.get("weights", {}))


def _lmpc_config(spec: dict, dt_s: float, constrained: bool = True) -> LmpcConfig:
    return LmpcConfig(horizon=spec.get("horizon", 20), dt_s=dt_s,
                      control_horizon=spec.get("control_horizon", 0), weights=_weights(spec),
                      constrained=constrained, qp_solver=spec.get("qp_solver", "auto"),
                      integrator=spec.get("integrator", "rk4"),
                      time_budget_s=spec.get("time_budget_s", float("inf")),
                      obstacle_rows=spec.get("obstacle_rows", False),
                      obstacles_per_circle=spec.get("obstacles_per_circle", 2),
                      footprint_offsets_m=tuple(map(tuple, spec.get("footprint_offsets_m", ((0.0, 0.0),)))),
                      compiled_step=spec.get("compiled_step"))


def _nmpc(spec: dict, robot: RobotParams, dt_s: float, shooting: str) -> Controller:
    cfg = NmpcConfig(horizon=spec.get("horizon", 20), dt_s=dt_s, weights=_weights(spec), shooting=shooting,
                     control_horizon=spec.get("control_horizon", 0),
                     integrator=spec.get("integrator", "rk4"), max_iter=spec.get("max_iter", 100),
                     warm_start=spec.get("warm_start", True),
                     time_budget_s=spec.get("time_budget_s", float("inf")),
                     n_obstacles=spec.get("n_obstacles", 0),
                     footprint_offsets_m=tuple(map(tuple, spec.get("footprint_offsets_m", ((0.0, 0.0),)))))
    return NonlinearMpc(robot, cfg)


#: name -> (description, factory(spec, robot, dt_s))
CONTROLLERS: dict[str, tuple[str, Callable[[dict, RobotParams, float], Controller]]] = {
    "lmpc": ("lifted linear MPC, constrained QP (wheel speed and acceleration bounds)",
             lambda spec, robot, dt: LinearMpc(robot, _lmpc_config(spec, dt))),
    "lmpc-unconstrained": ("lifted linear MPC, closed-form solution, output clipped",
                           lambda spec, robot, dt: LinearMpc(robot, _lmpc_config(spec, dt, constrained=False))),
    "nmpc-ms": ("nonlinear MPC, CasADi multiple shooting + IPOPT, warm-started",
                lambda spec, robot, dt: _nmpc(spec, robot, dt, "multiple")),
    "nmpc-ss": ("nonlinear MPC, CasADi single shooting + IPOPT, warm-started",
                lambda spec, robot, dt: _nmpc(spec, robot, dt, "single")),
    "nmpc-rti": ("real-time NMPC: one linearisation + one dense QP per step (real-time iteration)",
                 lambda spec, robot, dt: RealTimeNmpc(robot, _lmpc_config(spec, dt))),
    "pure-pursuit": ("regulated pure pursuit (Nav2-style), the non-MPC baseline",
                     lambda spec, robot, dt: RegulatedPurePursuit(robot, PurePursuitConfig(
                         horizon=spec.get("horizon", 20), dt_s=dt,
                         time_budget_s=spec.get("time_budget_s", float("inf")),
                         **({"max_lookahead_m": spec["lookahead_m"], "min_lookahead_m": min(0.15, spec["lookahead_m"])}
                            if "lookahead_m" in spec else {})))),
}

#: the controllers whose NLP CasADi builds symbolically, once a run, and the longest horizon they
#: take (at N = 200 the build takes 11 s, at 1000 it did not end; the condensed QPs of the others
#: take N = 1000 in a second or two a step)
CASADI_CONTROLLERS = ("nmpc-ms", "nmpc-ss")
MAX_CASADI_HORIZON = 200


def build_controller(spec: dict, robot: RobotParams, dt_s: float) -> Controller:
    """Build the controller ``spec['type']`` from a validated controller spec, warmed up
    (:meth:`~ddmpc.control.base.Controller.warm_up`)."""
    name = spec.get("type", "lmpc")
    try:
        _, factory = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"controller.type: must be one of {', '.join(CONTROLLERS)}, got {name!r}") from None
    controller = factory(spec, robot, dt_s)
    controller.warm_up()        # ready before the first tick: kernels loaded, workspaces touched
    return controller


def controller_descriptions() -> dict[str, str]:
    return {name: desc for name, (desc, _) in CONTROLLERS.items()}
