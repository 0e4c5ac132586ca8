import math

import numpy as np
import pytest

from ddmpc.control.nmpc import NmpcConfig, NonlinearMpc
from ddmpc.control.registry import build_controller
from ddmpc.control.weights import MpcWeights, StageWeights
from ddmpc.metrics import compute_metrics
from ddmpc.model import preset, wheels_to_twist, wrap_angle
from ddmpc.reference import CircleReference, PointTracking, SineReference, TrajectoryTracking
from ddmpc.sim import ClosedLoop

BURGER = preset("burger")
W = MpcWeights(q=(10, 10, 1), r=(0.1, 0.1))
SPEC = {"horizon": 20, "weights": {"q": [10, 10, 1], "r": [0.1, 0.1]}}


def nmpc(shooting="multiple", **kw):
    return NonlinearMpc(BURGER, NmpcConfig(horizon=20, dt_s=0.1, weights=W, shooting=shooting, **kw))


def sine_window(state, t=0.0, speed=0.15, freq=1.0):
    return TrajectoryTracking(SineReference(speed, 0.5, freq, 30.0), BURGER.wheel_base_m).window(t, state, 20, 0.1)


def test_single_and_multiple_shooting_agree():
    state = np.array([0.0, -0.2, 0.3])
    w = sine_window(state)
    ms, ss = nmpc("multiple"), nmpc("single")
    u_ms, rec_ms = ms.step(state, w)
    u_ss, rec_ss = ss.step(state, w)
    np.testing.assert_allclose(u_ms, u_ss, atol=1e-5)
    np.testing.assert_allclose(rec_ms.predicted, rec_ss.predicted, atol=1e-4)


@pytest.mark.slow
def test_bounds_are_respected_on_the_fast_sine():
    """On the solver's own plan (``run.planned``), before the controller's safety clip."""
    c = nmpc()
    ref = SineReference(0.2, 0.5, 1.5, 15.0)
    run = ClosedLoop(BURGER, c, TrajectoryTracking(ref, BURGER.wheel_base_m), [0, -0.2, 0], 15.0).run()
    bound = BURGER.max_wheel_speed_mps
    assert np.max(np.abs(run.planned)) <= bound + 1e-6
    assert np.max(np.abs(run.planned)) > bound - 1e-3   # the bound binds
    assert np.max(np.abs(run.planned[1:] - run.commands[:-1])) <= BURGER.max_wheel_accel_mps2 * 0.1 + 1e-6
    assert compute_metrics(run)["safety_clips"] == 0


@pytest.mark.slow
def test_multiple_shooting_warm_start_survives_heading_wraps():
    """Two laps of a tight circle: the heading crosses +-pi once a lap. A warm start left a full
    turn off at each wrap took IPOPT 56-100 iterations there (and MAX_ITER)."""
    ref = CircleReference([0, 0], 0.5, 0.2, laps=2)
    run = ClosedLoop(BURGER, nmpc(), TrajectoryTracking(ref, BURGER.wheel_base_m), [0, -0.55, 0],
                     ref.duration_s).run()
    crossings = np.count_nonzero(np.abs(np.diff(run.states[:, 2])) > np.pi)
    assert crossings >= 2
    m = compute_metrics(run)
    assert m["solver_max_iter"] == 0 and m["solver_failures"] == 0
    assert run.iterations[5:].max() < 30, np.sort(run.iterations)[-5:]


@pytest.mark.parametrize("shooting", ["multiple", "single"])
def test_control_horizon_holds_the_input(shooting):
    c = nmpc(shooting, control_horizon=4)
    state = np.array([0.0, -0.2, 0.3])
    u, rec = c.step(state, sine_window(state))
    plan = np.vstack([u, c._plan])
    assert plan.shape == (20, 2)
    np.testing.assert_allclose(plan[3:], np.tile(plan[3], (17, 1)), atol=1e-9)
    assert np.ptp(plan[:4], axis=0).max() > 1e-4          # free before v
    with pytest.raises(ValueError, match="controller.control_horizon"):
        nmpc(shooting, control_horizon=21)


@pytest.mark.slow
def test_warm_start_lowers_iterations():
    iters = {}
    for warm in (True, False):
        c = nmpc(warm_start=warm)
        ref = SineReference(0.15, 0.5, 1.0, 10.0)
        run = ClosedLoop(BURGER, c, TrajectoryTracking(ref, BURGER.wheel_base_m), [0, -0.2, 0], 10.0).run()
        iters[warm] = run.iterations[1:].mean()
    assert iters[True] < 0.9 * iters[False]


def test_weights_change_at_run_time_without_rebuild():
    c = nmpc()
    solver = c.solver
    state = np.array([0.0, -0.2, 0.0])
    _, rec1 = c.step(state, sine_window(state))
    c.reset()
    c.set_weights(MpcWeights(q=(100, 100, 0.1), r=(0.01, 0.01)))
    _, rec2 = c.step(state, sine_window(state))
    sw = StageWeights.from_weights(W, 20)
    sw.q[:10] *= 0.1                                        # stage-wise
    c.set_weights(sw)
    c.step(state, sine_window(state))
    assert c.build_count == 1 and c.solver is solver
    assert np.abs(rec1.predicted - rec2.predicted).max() > 1e-3   # and the new weights took effect
    with pytest.raises(ValueError, match="controller.weights.q"):
        c.set_weights(StageWeights(np.ones((5, 3)), np.ones((20, 2)), np.ones((20, 2))))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["nmpc-ms", "nmpc-rti"])
@pytest.mark.parametrize("goal", [[1.0, 0.5, 1.57], [0.5, -0.5, 3.0], [-0.5, 0.3, 0.0], [0.0, 0.6, 0.0]])
def test_point_goal_approach_is_smooth_and_does_not_overshoot(name, goal):
    """The approach itself, with the loop's stop and its hold at the goal switched off: the
    controller keeps driving after arrival, so nothing forces the commands to zero."""
    c = build_controller({"type": name, **SPEC}, BURGER, 0.1)
    run = ClosedLoop(BURGER, c, PointTracking.for_robot(goal, BURGER), [0, 0, 0], 30.0,
                     stop_when_finished=False, hold_at_goal=False).run()
    assert run.finished
    k = run.finished_step + 1                                # states[k]: the pose at arrival
    for pose in (run.states[k], run.states[-1]):             # at arrival, and 30 s later: it stays
        assert np.hypot(*(pose[:2] - goal[:2])) < 0.02
        assert abs(wrap_angle(pose[2] - goal[2])) < math.radians(3)
    # no omega reversal in the last 1.5 s before arrival (a deadband of 0.01 rad/s for round-off)
    omega = wheels_to_twist(run.commands[max(0, k - 15):k], BURGER.wheel_base_m)[:, 1]
    signs = np.sign(omega[np.abs(omega) > 0.01])
    assert np.count_nonzero(np.diff(signs)) == 0, np.round(omega, 3)
    # no overshoot: along the direction of arrival the robot never passes the goal by > 1 cm
    arrival = run.states[k, :2] - run.states[max(0, k - 10), :2]
    arrival /= max(np.linalg.norm(arrival), 1e-9)
    assert np.max((run.states[max(0, k - 15):, :2] - goal[:2]) @ arrival) < 0.01


def test_the_loop_holds_still_once_the_goal_is_reached():
    c = build_controller({"type": "nmpc-rti", **SPEC}, BURGER, 0.1)
    run = ClosedLoop(BURGER, c, PointTracking.for_robot([0.5, 0.2, 0.5], BURGER), [0, 0, 0], 20.0,
                     stop_when_finished=False).run()
    assert run.finished and np.all(run.commands[run.finished_step + 1:] == 0)


TASKS = {
    "sine": (SineReference(0.15, 0.5, 1.0, 30.0), [0, -0.2, 0], 30.0),
    "sine-fast": (SineReference(0.2, 0.5, 1.5, 25.0), [0, -0.2, 0], 25.0),
    "circle": (CircleReference([0, 0], 1.0, 0.15, laps=3), [0, -1.1, 0], 125.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("task", sorted(TASKS))
def test_real_time_nmpc_keeps_the_converged_accuracy(task):
    ref, x0, duration = TASKS[task]
    rms = {}
    for name in ("nmpc-ms", "nmpc-rti"):
        c = build_controller({"type": name, **SPEC}, BURGER, 0.1)
        run = ClosedLoop(BURGER, c, TrajectoryTracking(ref, BURGER.wheel_base_m), x0, duration).run()
        m = compute_metrics(run)
        assert m["solver_failures"] == 0
        rms[name] = m["rms_tracking_error_m"]
    assert rms["nmpc-rti"] <= 1.02 * rms["nmpc-ms"], rms


FAR_OFF = {
    "sine, 0.5 m off": (SineReference(0.15, 0.5, 1.0, 30.0), [0, -0.5, 0], 30.0),
    "sine, off and turned away": (SineReference(0.15, 0.5, 1.0, 30.0), [-0.3, 0.4, -1.5], 30.0),
    "circle, from its centre": (CircleReference([0, 0], 1.0, 0.15, laps=1), [0, 0, 0], 45.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("task", sorted(FAR_OFF))
def test_real_time_nmpc_keeps_the_converged_accuracy_from_far_off(task):
    """Far from the path one linearisation is far from the solution: the real-time iteration then
    iterates (while the step is large and the nonlinear cost falls) and stays within 2 %."""
    ref, x0, duration = FAR_OFF[task]
    m = {}
    for name in ("nmpc-ms", "nmpc-rti"):
        c = build_controller({"type": name, **SPEC}, BURGER, 0.1)
        m[name] = compute_metrics(ClosedLoop(BURGER, c, TrajectoryTracking(ref, BURGER.wheel_base_m), x0,
                                             duration).run())
    for key in ("rms_cross_track_error_m", "rms_tracking_error_m"):
        assert m["nmpc-rti"][key] <= 1.02 * m["nmpc-ms"][key], (key, m["nmpc-rti"][key], m["nmpc-ms"][key])


@pytest.mark.slow
def test_the_solver_itself_keeps_a_reverse_speed_bound():
    """A goal 2 m straight behind the Jackal is approached backwards (at 1.2 m/s); with a reverse
    bound of 0.3 m/s in the model, IPOPT's own plan (``run.planned``, before the clip) never
    backs faster, and the goal is still reached; with the robot's own bound it backs faster."""
    import dataclasses

    jackal = preset("jackal")
    fastest_back = {}
    for bound in (None, 0.3):
        robot = jackal if bound is None else dataclasses.replace(jackal, max_reverse_speed_mps=bound)
        c = NonlinearMpc(robot, NmpcConfig(horizon=20, dt_s=0.1, weights=W))
        tracking = PointTracking.for_robot([-2.0, 0.0, 0.0], robot)
        run = ClosedLoop(robot, c, tracking, [0.0, 0.0, 0.0], 12.0).run()
        fastest_back[bound] = float(wheels_to_twist(run.planned, robot.wheel_base_m)[:, 0].min())
        assert np.hypot(*run.states[-1, :2] - [-2.0, 0.0]) < 0.05, run.states[-1]
    assert fastest_back[0.3] >= -0.3 - 1e-6, fastest_back
    assert fastest_back[None] < -0.8, fastest_back
