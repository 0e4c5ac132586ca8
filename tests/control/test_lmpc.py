import math

import numpy as np
import pytest

from ddmpc.control.base import SolveStatus, as_moving_circles
from ddmpc.control.lmpc import LinearMpc, LmpcConfig, error_dynamics, lifted_matrices
from ddmpc.control.weights import MpcWeights
from ddmpc.metrics import compute_metrics
from ddmpc.model import preset
from ddmpc.reference import CircleReference, RefWindow, SineReference, TrajectoryTracking
from ddmpc.sim import ClosedLoop

BURGER = preset("burger")
W = MpcWeights(q=(10, 10, 1), r=(0.1, 0.1))


def make(constrained=True, solver="daqp", horizon=20, control_horizon=0, weights=W):
    return LinearMpc(BURGER, LmpcConfig(horizon=horizon, dt_s=0.1, control_horizon=control_horizon,
                                        weights=weights, constrained=constrained, qp_solver=solver))


def sine_loop(controller, duration=30.0):
    ref = SineReference(0.15, 0.5, 1.0, duration)
    return ClosedLoop(BURGER, controller, TrajectoryTracking(ref, BURGER.wheel_base_m), [0, -0.2, 0], duration)


@pytest.mark.parametrize("v", [1, 4, 10])
def test_lifted_prediction_matches_a_rollout_of_the_linear_model(v):
    rng = np.random.default_rng(1)
    f = 10
    a = np.eye(3) + 0.1 * rng.normal(size=(f, 3, 3))
    b = rng.normal(size=(f, 3, 2))
    c = rng.normal(size=(f, 3))
    x0 = rng.normal(size=3)
    u = rng.normal(size=(v, 2))
    o, m, w = lifted_matrices(a, b, v, c)
    x, rollout = x0, []
    for k in range(f):
        x = a[k] @ x + b[k] @ u[min(k, v - 1)] + c[k]
        rollout.append(x)
    np.testing.assert_allclose(o @ x0 + m @ u.reshape(-1) + w, np.concatenate(rollout), atol=1e-10)


def test_closed_form_equals_qp_when_no_bound_is_active():
    window = TrajectoryTracking(SineReference(0.15, 0.5, 1.0, 30.0), BURGER.wheel_base_m).window(
        5.0, np.array([0.76, 0.34, 0.4]), 20, 0.1)
    state = np.array([0.76, 0.34, 0.4])
    free, qp, osqp = make(False), make(True, "daqp"), make(True, "osqp")
    for c in (free, qp, osqp):   # same previous command for the input-change term
        c._last_u = window.wheels[0].copy()
    u_free, _ = free.step(state, window)
    u_qp, rec = qp.step(state, window)
    u_osqp, _ = osqp.step(state, window)
    assert np.all(np.abs(free._plan) < BURGER.max_wheel_speed_mps)   # really unconstrained
    np.testing.assert_allclose(u_free, u_qp, atol=1e-8)
    np.testing.assert_allclose(u_free, u_osqp, atol=1e-5)


def test_osqp_agrees_with_the_cvxpy_reference_formulation():
    pytest.importorskip("cvxpy")
    from ddmpc.control.cvxpy_reference import solve_lmpc_with_cvxpy

    weights = MpcWeights(q=(10, 10, 1), r=(0.1, 0.1), r_delta=(1.0, 1.0))
    mpc = make(True, "osqp", horizon=15, control_horizon=8, weights=weights)
    ref = TrajectoryTracking(SineReference(0.2, 0.5, 1.5, 30.0), BURGER.wheel_base_m)
    state = np.array([0.0, -0.4, 0.6])            # far off: bounds become active
    window = ref.window(0.0, state, 15, 0.1)
    plan_cvx = solve_lmpc_with_cvxpy(mpc, state, window)
    u, rec = mpc.step(state, window)
    plan = np.vstack([u, mpc._plan])
    assert np.any(np.abs(np.abs(plan) - BURGER.max_wheel_speed_mps) < 1e-6), "a bound should be active"
    np.testing.assert_allclose(plan, plan_cvx, atol=2e-4)


@pytest.mark.parametrize("solver", ["daqp", "osqp", "riccati"])
def test_constrained_runs_never_exceed_the_wheel_bounds(solver):
    """Checked on the solver's own plan (``run.planned``), before the controller's safety clip."""
    ref = SineReference(0.2, 0.5, 1.5, 25.0)   # faster than the wheels allow at the crests
    c = make(True, solver)
    run = ClosedLoop(BURGER, c, TrajectoryTracking(ref, BURGER.wheel_base_m), [0, -0.2, 0], 25.0).run()
    bound, rate = BURGER.max_wheel_speed_mps, BURGER.max_wheel_accel_mps2 * 0.1
    assert np.max(np.abs(run.planned)) <= bound + 1e-6
    assert np.max(np.abs(run.planned[1:] - run.commands[:-1])) <= rate + 1e-6
    # and the bound is actually reached, so the test would notice a missing constraint
    assert np.max(np.abs(run.planned)) > bound - 1e-3
    m = compute_metrics(run)
    assert m["solver_failures"] == 0 and m["wheel_speed_violations"] == 0 and m["safety_clips"] == 0


def test_the_metrics_count_what_the_solver_asked_beyond_the_bound():
    """The closed form has no bounds: its plan exceeds them, the clip catches it, both are counted."""
    ref = SineReference(0.2, 0.5, 1.5, 25.0)
    run = ClosedLoop(BURGER, make(False), TrajectoryTracking(ref, BURGER.wheel_base_m), [0, -0.2, 0], 25.0).run()
    m = compute_metrics(run)
    assert np.max(np.abs(run.commands)) <= BURGER.max_wheel_speed_mps + 1e-12       # the safety net
    assert m["max_abs_planned_wheel_speed_mps"] > BURGER.max_wheel_speed_mps + 0.01
    assert m["wheel_speed_violations"] > 0 and m["safety_clips"] == m["wheel_speed_violations"]


@pytest.mark.parametrize("constrained", [True, False])
def test_sine_is_tracked_below_1cm_after_20s(constrained):
    run = sine_loop(make(constrained)).run()
    err = np.hypot(*(run.states[:-1, :2] - run.reference_time[:, :2]).T)
    assert err[0] == pytest.approx(0.2, abs=1e-9)
    assert err[run.t_s >= 20.0].max() < 0.01


def test_three_lap_circle_without_heading_spin():
    ref = CircleReference([0, 0], 1.0, 0.15, laps=3)
    run = ClosedLoop(BURGER, make(True), TrajectoryTracking(ref, BURGER.wheel_base_m), [0, -1.1, 0.0],
                     ref.duration_s).run()
    heading = np.unwrap(run.states[:, 2])
    # three laps counter-clockwise: about +6 pi, and never a turn the other way
    assert heading[-1] - heading[0] == pytest.approx(6 * math.pi, abs=0.3)
    assert np.min(np.diff(heading)) > -0.05
    m = compute_metrics(run)
    assert m["rms_cross_track_error_m"] < 0.02


def test_control_horizon_shorter_than_prediction_still_tracks():
    run = sine_loop(make(True, control_horizon=5)).run()
    assert compute_metrics(run)["rms_cross_track_error_m"] < 0.06


@pytest.mark.parametrize("constrained", [False, True])
def test_control_horizon_holds_the_input_as_the_tutorial_defines_it(constrained):
    """u_k = u_{v-1} after v (not u - u_ref), and the controller's plan equals the least-squares
    solution built from the lifted matrices O, M (unconstrained) or stays feasible (bounded)."""
    f, v = 15, 4
    weights = MpcWeights(q=(10, 10, 1), r=(0.1, 0.1), r_delta=(0.5, 0.5))
    mpc = make(constrained, horizon=f, control_horizon=v, weights=weights)
    ref = TrajectoryTracking(SineReference(0.15, 0.5, 1.0, 30.0), BURGER.wheel_base_m)
    state = np.array([0.6, 0.45, 0.5])
    window = ref.window(4.0, state, f, 0.1)
    assert np.ptp(window.wheels[v:], axis=0).max() > 1e-3      # the feed-forward changes after v
    mpc._last_u = window.wheels[0].copy()
    u, _ = mpc.step(state, window)
    plan = np.vstack([u, mpc._plan])
    np.testing.assert_allclose(plan[v:], np.tile(plan[v - 1], (f - v, 1)), atol=1e-9)
    if constrained:
        return
    # Independent: stack weighted residuals of E = O e0 + M dU + w over the input-held plan
    # U = [u_0 .. u_{v-1}, u_{v-1}, ...] and solve the least-squares problem for u_0 .. u_{v-1}.
    a, b, c = error_dynamics(window, 0.1, BURGER.wheel_base_m)
    o, m, w = lifted_matrices(a, b, f, c)
    e0 = state - window.states[0]
    hold = np.zeros((2 * f, 2 * v))
    for k in range(f):
        hold[2 * k:2 * k + 2, 2 * min(k, v - 1):2 * min(k, v - 1) + 2] = np.eye(2)
    ur = window.wheels.reshape(-1)
    w4 = np.sqrt(np.concatenate([np.tile(weights.q, f - 1), weights.q_e]))
    d = np.eye(2 * f) - np.eye(2 * f, k=-2)
    prev = np.zeros(2 * f)
    prev[:2] = window.wheels[0]                 # the previous command set above
    w3, rr = np.sqrt(np.tile(weights.r_delta, f)), np.sqrt(np.tile(weights.r, f))
    lhs = np.vstack([w4[:, None] * (m @ hold), w3[:, None] * (d @ hold), rr[:, None] * hold])
    rhs = -np.concatenate([w4 * (o @ e0 + w - m @ ur), w3 * (-prev), rr * (-ur)])
    u_v = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    np.testing.assert_allclose(plan, (hold @ u_v).reshape(f, 2), atol=1e-8)


def test_error_dynamics_residual_is_small_on_a_consistent_reference():
    window = TrajectoryTracking(SineReference(0.15, 0.5, 1.0, 30.0), 0.16).window(3.0, np.zeros(3), 20, 0.1)
    _, _, c = error_dynamics(window, 0.1, 0.16)
    assert np.abs(c).max() < 1e-3


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="controller.horizon"):
        LmpcConfig(horizon=0, dt_s=0.1)
    with pytest.raises(ValueError, match="controller.control_horizon"):
        LmpcConfig(horizon=5, dt_s=0.1, control_horizon=9)
    with pytest.raises(ValueError, match="controller.weights.q"):
        MpcWeights(q=(1, -1, 1))
    with pytest.raises(ValueError, match="controller.qp_solver"):
        LinearMpc(BURGER, LmpcConfig(horizon=5, dt_s=0.1, qp_solver="gurobi"))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -1.0])
@pytest.mark.parametrize("name", ["q", "r", "r_delta"])
def test_stage_weights_set_at_run_time_refuse_what_is_not_finite_and_non_negative(name, bad):
    """The adaptive weights reach the controller every tick through ``set_weights``."""
    from ddmpc.control.weights import StageWeights

    mpc = LinearMpc(BURGER, LmpcConfig(horizon=4, dt_s=0.1))
    good = {"q": np.ones((4, 3)), "r": np.ones((4, 2)), "r_delta": np.zeros((4, 2))}
    mpc.set_weights(StageWeights(**good))
    good[name][2, 1] = bad
    with pytest.raises(ValueError, match=f"^controller.weights.{name}: must be"):
        mpc.set_weights(StageWeights(**good))


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_compiled_condensing_equals_the_lifted_form(integrator):
    """The numba condensing gives exactly the H and g of the tutorial's O, M construction."""
    f = 12
    weights = MpcWeights(q=(10, 20, 1), r=(0.1, 0.2), r_delta=(0.3, 0.5), q_e=(30, 30, 3))
    mpc = LinearMpc(BURGER, LmpcConfig(horizon=f, dt_s=0.1, weights=weights, integrator=integrator))
    window = TrajectoryTracking(CircleReference([0, 0], 1.0, 0.2, laps=2), 0.16).window(3.0, np.zeros(3), f, 0.1)
    rng = np.random.default_rng(2)
    xl = window.states + rng.normal(scale=0.02, size=(f + 1, 3))      # linearise off the reference
    ul = window.wheels + rng.normal(scale=0.02, size=(f, 2))
    state = xl[0] + [0.01, -0.02, 0.03]
    mpc._last_u = np.array([0.1, 0.12])
    h, g = mpc.condensed_qp(state, window, xl, ul)

    a, b, c = error_dynamics(RefWindow(xl, ul), 0.1, 0.16, integrator)
    o, m, w = lifted_matrices(a, b, f, c)
    dx0 = state - xl[0]
    lin_err = xl[1:] - window.states[1:]
    r0 = lin_err.reshape(-1) + o @ dx0 + w               # stage errors at z = 0
    w4 = np.concatenate([np.tile(weights.q, f - 1), weights.q_e])
    d = np.eye(2 * f) - np.eye(2 * f, k=-2)
    w3, rr = np.tile(weights.r_delta, f), np.tile(weights.r, f)
    delta0 = d @ ul.reshape(-1)
    delta0[:2] -= mpc.last_command
    h_ref = 2 * (m.T @ (w4[:, None] * m) + d.T @ (w3[:, None] * d) + np.diag(rr))
    g_ref = 2 * (m.T @ (w4 * r0) + d.T @ (w3 * delta0) + rr * (ul - window.wheels).reshape(-1))
    np.testing.assert_allclose(h, h_ref, atol=1e-10)
    np.testing.assert_allclose(g, g_ref, atol=1e-10)


@pytest.mark.parametrize("horizon", [5, 20, 45])
@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_riccati_interior_point_agrees_with_the_dense_qp(horizon, integrator):
    weights = MpcWeights(q=(10, 10, 1), r=(0.1, 0.1), r_delta=(0.05, 0.05))
    ref = TrajectoryTracking(SineReference(0.2, 0.5, 1.5, 30.0), BURGER.wheel_base_m)
    state = np.array([0.0, -0.4, 0.6])              # far off: wheel and rate bounds active
    plans = {}
    for solver in ("daqp", "riccati"):
        mpc = LinearMpc(BURGER, LmpcConfig(horizon=horizon, dt_s=0.1, weights=weights, qp_solver=solver,
                                           integrator=integrator))
        assert mpc.qp_solver == solver
        mpc._last_u = np.array([0.05, 0.1])
        u, rec = mpc.step(state, ref.window(0.0, state, horizon, 0.1))
        assert rec.status == SolveStatus.OK
        plans[solver] = (np.vstack([u, mpc._plan]), rec.predicted)
    plan = plans["daqp"][0]
    assert np.any(np.abs(np.abs(plan) - BURGER.max_wheel_speed_mps) < 1e-6), "a wheel bound should be active"
    np.testing.assert_allclose(plans["riccati"][0], plan, atol=1e-6)
    np.testing.assert_allclose(plans["riccati"][1], plans["daqp"][1], atol=1e-6)


def test_auto_solver_picks_by_horizon_and_riccati_runs_closed_loop():
    assert make(True, "auto", horizon=20).qp_solver == "daqp"
    long = make(True, "auto", horizon=60)
    assert long.qp_solver == "riccati"
    run = ClosedLoop(BURGER, long, TrajectoryTracking(SineReference(0.2, 0.5, 1.5, 10.0), BURGER.wheel_base_m),
                     [0, -0.2, 0], 10.0).run()
    assert np.max(np.abs(run.commands)) <= BURGER.max_wheel_speed_mps + 1e-6
    assert np.max(np.abs(np.diff(run.commands, axis=0))) <= BURGER.max_wheel_accel_mps2 * 0.1 + 1e-6
    assert compute_metrics(run)["solver_failures"] == 0
    with pytest.raises(ValueError, match="controller.qp_solver"):
        make(True, "riccati", horizon=20, control_horizon=5)


def test_obstacle_rows_are_the_linearised_distance_of_every_footprint_circle():
    """Row ``(i c + m) k`` of the compiled obstacle rows, at any ``z``, is the first-order distance
    of footprint circle ``m`` at stage ``i + 1`` (predicted by ``predict``) to its nearest
    obstacle, minus that obstacle's radius; rows beyond the reach are inactive."""
    from ddmpc.control.condensing import predict
    from ddmpc.control.lmpc import OBSTACLE_REACH_M

    f = 10
    offsets = [(-0.15, 0.0), (0.0, 0.0), (0.2, 0.05)]
    mpc = LinearMpc(BURGER, LmpcConfig(horizon=f, dt_s=0.1, qp_solver="daqp", obstacle_rows=True,
                                       footprint_offsets_m=offsets))
    window = TrajectoryTracking(CircleReference([0, 0], 1.0, 0.2, laps=2), 0.16).window(3.0, np.zeros(3), f, 0.1)
    rng = np.random.default_rng(4)
    xl = window.states + rng.normal(scale=0.02, size=(f + 1, 3))
    ul = window.wheels + rng.normal(scale=0.02, size=(f, 2))
    state = xl[0] + [0.01, -0.02, 0.03]
    obstacles = np.array([[0.3, 1.2, 0.3], [-0.4, 0.6, 0.2], [9.0, 9.0, 0.5]])
    mpc.set_obstacles(obstacles)
    mpc.condensed_qp(state, window, xl, ul)
    rows, lb = mpc._obstacle_rows(xl)
    ws = mpc.ws
    z = rng.normal(scale=0.01, size=2 * f)
    pred = np.zeros((f + 1, 3))
    predict(z, state, xl, ws.p_mat, ws.b2, ws.d_vec, ws.f_vec, pred)
    active = 0
    for i in range(f):
        th = xl[i + 1, 2]
        rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        for m, o in enumerate(np.array(offsets)):
            centre = xl[i + 1, :2] + rot @ o                    # at the linearisation point
            dist = np.hypot(*(centre - obstacles[:, :2]).T) - obstacles[:, 2]
            k = int(np.argmin(dist))
            n = (centre - obstacles[k, :2]) / np.hypot(*(centre - obstacles[k, :2]))
            jac = np.array([-math.sin(th) * o[0] - math.cos(th) * o[1], math.cos(th) * o[0] - math.sin(th) * o[1]])
            moved = pred[i + 1, :2] + rot @ o + jac * (pred[i + 1, 2] - th)   # first order in theta
            row = (i * len(offsets) + m) * mpc.config.obstacles_per_circle      # its first row: the nearest
            if dist[k] < OBSTACLE_REACH_M:
                active += 1
                assert rows[row] @ z - lb[row] == pytest.approx(n @ (moved - obstacles[k, :2]) - obstacles[k, 2], abs=1e-10)
            else:
                assert lb[row] == -1e20
    assert 0 < active < f * len(offsets)


@pytest.mark.parametrize("per_circle, expected_lb", [(1, [0.1 - 0.5]), (2, [0.1 - 0.5, 0.1 - 0.7])])
def test_obstacle_rows_take_the_nearest_obstacle_in_each_direction(per_circle, expected_lb):
    """Beside a wall (two pieces to the left) with a post ahead: one row per footprint circle
    faces the nearest wall piece; a second faces the post, not the wall's next piece (22 degrees
    from the first: the same direction)."""
    from ddmpc.control.condensing import Workspace, obstacle_rows

    ws = Workspace(1)
    xl = np.zeros((2, 3))                                         # the circle at the origin, heading +x
    obstacles = as_moving_circles([[0.0, 0.5, 0.1], [0.2, 0.5, 0.1], [0.7, 0.0, 0.1]])
    rows, lb = np.zeros((per_circle, 2)), np.zeros(per_circle)
    obstacle_rows(xl, np.zeros((1, 2)), obstacles, ws.p_mat, ws.b2, ws.d_vec, ws.f_vec, 1.5, rows, lb,
                  per_circle, 0.5)
    np.testing.assert_allclose(lb, expected_lb)                   # lb = r - d of the obstacle taken
    # the kernel reads velocities at columns 3-5: (k, 3) circles were read past their end (a
    # result that depended on the memory beside the array, flaky in CI), now refused
    with pytest.raises(ValueError, match=r"obstacles: must be \(k, 6\)"):
        obstacle_rows(xl, np.zeros((1, 2)), obstacles[:, :3].copy(), ws.p_mat, ws.b2, ws.d_vec, ws.f_vec, 1.5,
                      rows, lb, per_circle, 0.5)


def test_a_post_ahead_beside_a_wall_is_kept_clear_with_two_rows_per_circle():
    """The LMPC between a wall and a post just ahead, the reference between them: with two rows
    per footprint circle the predicted path keeps clear of the post; with one (the wall nearer
    at the linearisation point) it cuts into the post. (This test built the LMPC while it said
    the real-time NMPC, its spec's key misspelt; the RTI, linearised about its own settled plan,
    keeps clear of the post with either here.)"""
    from ddmpc.control.registry import build_controller
    from ddmpc.reference import RefWindow

    robot = preset("burger")
    wall = np.column_stack([np.arange(-0.5, 2.0, 0.05), np.full(50, 0.2), np.full(50, 0.03)])
    post = np.array([0.35, -0.15, 0.05])
    grow = robot.footprint_radius_m + 0.02
    obstacles = np.vstack([wall, post])
    obstacles[:, 2] += grow
    window = RefWindow(np.column_stack([np.linspace(0, 0.8, 21), np.full(21, -0.05), np.zeros(21)]),
                       np.full((20, 2), 0.2))
    gaps = {}
    for k in (1, 2):
        mpc = build_controller({"type": "lmpc", "horizon": 20, "obstacle_rows": True, "qp_solver": "daqp",
                                "obstacles_per_circle": k}, robot, 0.1)
        mpc.set_obstacles(obstacles)
        for _ in range(10):                                      # let the real-time iteration settle
            _, rec = mpc.step(np.zeros(3), window)
        pred = rec.predicted[:, :2]
        gaps[k] = float(np.min(np.hypot(pred[:, 0] - post[0], pred[:, 1] - post[1]) - post[2] - grow))
    assert gaps[2] > 0.005 and gaps[1] < 0.0, gaps


@pytest.mark.parametrize("name", ["nmpc-rti", "lmpc", "nmpc-ms"])
def test_a_crossing_obstacle_is_kept_clear_of_where_it_will_be(name):
    """A cylinder crossing the reference ahead (from the right, at 0.9 m/s, in the way when the
    reference gets there): given its velocity, every stage of the predicted path keeps clear of
    where the cylinder is at that stage's time (the robot waits or passes behind); given it as
    standing where it is now, the predicted path runs through where it will be."""
    from ddmpc.control.registry import build_controller
    from ddmpc.reference import RefWindow

    robot = preset("jackal")
    f, dt = 30, 0.05
    grow = robot.footprint_radius_m + 0.02
    mover = np.array([0.9, -0.9, 0.2 + grow, 0.0, 0.9, 0.0])
    t = dt * np.arange(1, f + 1)
    window = RefWindow(np.column_stack([np.linspace(0, 1.5, f + 1), np.zeros(f + 1), np.zeros(f + 1)]),
                       np.full((f, 2), 1.0))
    spec = {"type": name, "horizon": f}
    spec.update({"n_obstacles": 1} if name == "nmpc-ms" else {"obstacle_rows": True, "qp_solver": "daqp"})
    gaps = {}
    for moving in (True, False):
        mpc = build_controller(spec, robot, dt)
        mpc.set_obstacles(mover[None, :] if moving else mover[None, :3])
        for _ in range(10):                                      # let a real-time iteration settle
            _, rec = mpc.step(np.zeros(3), window)
        pred = rec.predicted[1:, :2]
        where = mover[:2] + np.outer(t, mover[3:5])              # the cylinder at each stage's time
        gaps[moving] = float(np.min(np.hypot(*(pred - where).T) - mover[2]))
    assert gaps[True] > -0.02 and gaps[False] < -0.1, gaps


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("kind", ["lmpc", "nmpc-rti"])
def test_the_qp_itself_keeps_a_turn_rate_bound_tighter_than_the_wheels(kind, compiled):
    """A reference turning at 1.5 rad/s and a model bounded at 0.5 rad/s (the navigator's
    ``model_max_turn_rate_radps``): the plan the QP returns (``planned``, before the command's
    clip) keeps the bound at every stage; with the robot's own bound it turns faster."""
    import dataclasses

    from ddmpc.control.rti import RealTimeNmpc
    from ddmpc.model import wheels_to_twist

    jackal = preset("jackal")
    cls = RealTimeNmpc if kind == "nmpc-rti" else LinearMpc
    n, dt, v, omega = 20, 0.05, 0.4, 1.5
    t = dt * np.arange(n + 1)
    states = np.column_stack([v / omega * np.sin(omega * t), v / omega * (1 - np.cos(omega * t)), omega * t])
    half = 0.5 * jackal.wheel_base_m * omega
    window = RefWindow(states, np.tile([v - half, v + half], (n, 1)))
    fastest = {}
    for bound in (None, 0.5):
        robot = jackal if bound is None else dataclasses.replace(jackal, max_angular_speed_radps=bound)
        c = cls(robot, LmpcConfig(horizon=n, dt_s=dt, qp_solver="daqp", compiled_step=compiled))
        _, record = c.step(np.array([0.0, 0.0, 0.0]), window)
        assert record.status == SolveStatus.OK, record
        plan = np.vstack([record.planned, c._plan])
        fastest[bound] = float(np.abs(wheels_to_twist(plan, robot.wheel_base_m)[:, 1]).max())
    assert fastest[0.5] <= 0.5 + 1e-6, fastest
    assert fastest[None] > 1.0, fastest


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("kind", ["lmpc", "nmpc-rti"])
def test_the_qp_itself_keeps_a_reverse_speed_bound_tighter_than_forward(kind, compiled):
    """A reference backing straight at 1.5 m/s and a model whose reverse bound is 0.4 m/s (the
    navigator's ``max_reverse_speed_mps``): the plan the QP returns (``planned``, before the
    command's clip) never backs faster than 0.4 m/s; forward it still may reach 2; with the
    robot's own bound it backs at the reference's speed."""
    import dataclasses

    from ddmpc.control.rti import RealTimeNmpc
    from ddmpc.model import wheels_to_twist

    jackal = preset("jackal")
    cls = RealTimeNmpc if kind == "nmpc-rti" else LinearMpc
    n, dt = 20, 0.05
    slowest = {}
    for bound in (None, 0.4):
        robot = jackal if bound is None else dataclasses.replace(jackal, max_reverse_speed_mps=bound)
        assert robot.linear_speed_range_mps == (-(bound or 2.0), 2.0)
        for speed in (-1.5, 1.9):        # from rest: the acceleration bound reaches it in 8 of the 20 stages
            c = cls(robot, LmpcConfig(horizon=n, dt_s=dt, qp_solver="daqp", compiled_step=compiled))
            t = dt * np.arange(n + 1)
            window = RefWindow(np.column_stack([speed * t, 0 * t, 0 * t]), np.full((n, 2), speed))
            _, record = c.step(np.array([0.0, 0.0, 0.0]), window)
            assert record.status == SolveStatus.OK, record
            plan_v = wheels_to_twist(np.vstack([record.planned, c._plan]), robot.wheel_base_m)[:, 0]
            slowest[bound, speed] = float(plan_v.min() if speed < 0 else plan_v.max())
    assert slowest[0.4, -1.5] >= -0.4 - 1e-6, slowest
    assert slowest[None, -1.5] < -1.3, slowest
    assert slowest[0.4, 1.9] > 1.7 and slowest[None, 1.9] > 1.7, slowest
