"""Every registered controller passes the same contract checks (in the spirit of check_env)."""


import numpy as np
import pytest

from ddmpc.control.base import SolveStatus
from ddmpc.control.registry import CONTROLLERS, build_controller
from ddmpc.model import preset
from ddmpc.reference import LineReference, SineReference, TrajectoryTracking

BURGER = preset("burger")
NAMES = sorted(CONTROLLERS)


def window(horizon, state=np.array([0.0, -0.1, 0.0])):
    return TrajectoryTracking(SineReference(0.15, 0.5, 1.0, 30.0), BURGER.wheel_base_m).window(0.0, state, horizon, 0.1)


@pytest.fixture(params=NAMES)
def controller(request):
    return build_controller({"type": request.param, "horizon": 10}, BURGER, 0.1)


def demanding_window(kind, horizon, state):
    """A window the wheels cannot follow: the fast sine at a crest with the robot 0.3 m off
    (demanding for the tracking MPCs), or a straight line at 0.5 m/s, faster than the wheels
    (demanding for pure pursuit, which follows the path's speed, not its timing)."""
    if kind == "line":
        return TrajectoryTracking(LineReference([0.0, -0.3], 0.0, 0.5, 5.0), BURGER.wheel_base_m).window(
            0.2, state, horizon, 0.1)
    ref = TrajectoryTracking(SineReference(0.25, 0.5, 2.0, 30.0), BURGER.wheel_base_m)
    return ref.window(0.5, state, horizon, 0.1)


def test_step_returns_a_command_and_a_record(controller):
    u, rec = controller.step(np.array([0.0, -0.1, 0.0]), window(10))
    assert u.shape == (2,) and np.all(np.isfinite(u))
    assert rec.status in (SolveStatus.OK, SolveStatus.MAX_ITER)
    assert rec.solve_time_s > 0
    assert rec.planned is not None and rec.planned.shape == (2,)
    if rec.predicted is not None:
        assert rec.predicted.shape == (11, 3)


@pytest.mark.parametrize("kind", ["sine", "line"])
@pytest.mark.parametrize("name", [n for n in NAMES if n != "lmpc-unconstrained"])
def test_the_controller_itself_keeps_the_wheel_bound(name, kind):
    """On the solver's plan before the safety clip, in windows that ask for more than the wheels
    give (the unconstrained closed form, below, does exceed the bound there)."""
    c = build_controller({"type": name, "horizon": 10}, BURGER, 0.1)
    state = np.array([0.1, -0.3, 0.0])
    c._last_u = np.array([0.2, 0.2])
    for _ in range(3):
        u, rec = c.step(state, demanding_window(kind, 10, state))
        assert np.all(np.abs(rec.planned) <= BURGER.max_wheel_speed_mps + 1e-6), rec.planned
        assert not rec.clipped


@pytest.mark.parametrize("kind", ["sine", "line"])
def test_the_demanding_window_exceeds_the_bound_without_constraints(kind):
    c = build_controller({"type": "lmpc-unconstrained", "horizon": 10}, BURGER, 0.1)
    state = np.array([0.1, -0.3, 0.0])
    c._last_u = np.array([0.2, 0.2])
    u, rec = c.step(state, demanding_window(kind, 10, state))
    assert np.max(np.abs(rec.planned)) > BURGER.max_wheel_speed_mps + 0.01 and rec.clipped
    assert np.all(np.abs(u) <= BURGER.max_wheel_speed_mps + 1e-12)      # the safety net acted


def test_wrong_shapes_raise(controller):
    with pytest.raises(ValueError, match="state"):
        controller.step(np.zeros(2), window(10))
    with pytest.raises(ValueError, match="ref"):
        controller.step(np.zeros(3), window(5))


def test_solver_exception_gives_a_safe_command_and_a_status(controller, monkeypatch):
    controller.step(np.array([0.0, -0.1, 0.0]), window(10))          # builds a previous plan

    def boom(*_a, **_k):
        raise RuntimeError("injected")

    monkeypatch.setattr(controller, "_solve", boom)
    u, rec = controller.step(np.array([0.0, -0.1, 0.0]), window(10))
    assert rec.status == SolveStatus.FAILED and "injected" in rec.message
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= BURGER.max_wheel_speed_mps)


def test_nan_solution_gives_fallback(controller, monkeypatch):
    real = controller._solve

    def nan_solve(state, ref):
        sol = real(state, ref)
        sol.inputs = sol.inputs * np.nan
        return sol

    monkeypatch.setattr(controller, "_solve", nan_solve)
    u, rec = controller.step(np.array([0.0, -0.1, 0.0]), window(10))
    assert rec.status == SolveStatus.NAN
    assert np.all(np.isfinite(u))


def test_a_finite_plan_with_a_non_finite_prediction_gives_fallback(controller, monkeypatch):
    real = controller._solve

    def nan_prediction(state, ref):
        sol = real(state, ref)
        if sol.predicted is None:
            pytest.skip(f"{controller.name} predicts no states")
        sol.predicted = sol.predicted.copy()
        sol.predicted[len(sol.predicted) // 2, 1] = np.inf
        return sol

    monkeypatch.setattr(controller, "_solve", nan_prediction)
    u, rec = controller.step(np.array([0.0, -0.1, 0.0]), window(10))
    assert rec.status == SolveStatus.NAN
    assert np.all(np.isfinite(u))


def test_non_finite_state_gives_fallback(controller):
    u, rec = controller.step(np.array([np.nan, 0.0, 0.0]), window(10))
    assert rec.status.is_fallback and np.all(np.isfinite(u))


def test_impossible_time_budget_gives_timeout(controller):
    c = build_controller({"type": controller.name, "horizon": 10, "time_budget_s": 1e-9}, BURGER, 0.1)
    # Repeated fallbacks without a plan ramp to a stop within the acceleration limit.
    c._last_u = np.array([0.2, 0.2])
    u, rec = c.step(np.array([0.0, -0.1, 0.0]), window(10))
    assert rec.status == SolveStatus.TIMEOUT
    assert np.all(np.abs(u) < 0.2) and np.all(np.abs(u - 0.2) <= BURGER.max_wheel_accel_mps2 * 0.1 + 1e-12)


#: controllers that hold a solver object (a QP workspace or an NLP), which must be built once
WITH_SOLVER = {"lmpc": "qp", "nmpc-ms": "solver", "nmpc-ss": "solver", "nmpc-rti": "qp"}


@pytest.mark.parametrize("name", sorted(WITH_SOLVER))
def test_step_reuses_the_solver(name):
    c = build_controller({"type": name, "horizon": 10}, BURGER, 0.1)
    solver = getattr(c, WITH_SOLVER[name])
    assert solver is not None
    for k in range(30):
        c.step(np.array([0.01 * k, -0.1, 0.0]), window(10, np.array([0.01 * k, -0.1, 0.0])))
    assert getattr(c, WITH_SOLVER[name]) is solver


def test_reset_clears_the_plan_and_the_last_command(controller):
    for k in range(5):
        controller.step(np.array([0.01 * k, -0.1, 0.0]), window(10, np.array([0.01 * k, -0.1, 0.0])))
    assert np.any(controller.last_command != 0)
    controller.reset()
    assert np.all(controller.last_command == 0) and len(controller._plan) == 0
