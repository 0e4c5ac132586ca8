"""The C replay of the compiled step (``ddmpc.bench.replay``): the same steps in C give the same
plans, statuses and QP iterations, through what changes a controller's warm starts between
steps (a reset, the preparation phase holding the plan back, obstacles coming and going)."""

import numpy as np
import pytest

from ddmpc.bench.replay import Recorder, replay_in_scratch, replay_unavailable
from ddmpc.control.lmpc import LinearMpc, LmpcConfig
from ddmpc.control.rti import RealTimeNmpc
from ddmpc.model import preset, rollout
from ddmpc.reference import SineReference, TrajectoryTracking

pytestmark = pytest.mark.skipif(bool(replay_unavailable()), reason=replay_unavailable() or "")
JACKAL = preset("jackal")


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
@pytest.mark.parametrize("speed_mps", [2.4, 0.9])
@pytest.mark.parametrize("cls", [RealTimeNmpc, LinearMpc])
def test_the_replay_gives_the_compiled_steps_plans_through_resets_and_preparation(cls, speed_mps, integrator):
    """At 2.4 m/s the reference is faster than the Jackal can follow: its wheel bounds are active
    over the horizon, a working set that a cold start must rebuild (the reset matters); at 0.9 m/s
    the plan is not pinned to the bounds, so holding it back a period (the preparation) and the
    first step's feed-forward guess change it."""
    horizon = 12
    c = cls(JACKAL, LmpcConfig(horizon=horizon, dt_s=0.1, qp_solver="daqp", compiled_step=True, obstacle_rows=True,
                               footprint_offsets_m=((0.1, 0.0), (-0.1, 0.0)), obstacles_per_circle=2,
                               integrator=integrator))
    recorder = Recorder(c._compiled)
    tracking = TrajectoryTracking(SineReference(speed_mps, 0.8, 1.0, 20.0), JACKAL.wheel_base_m)
    x = np.array([0.0, -0.3, 0.2])
    active = 0
    for k in range(60):
        if k == 30:
            c.reset()                                  # DAQP set up anew, the RTI's plan forgotten
        if k == 45:
            c.prepare(x, tracking.window(k * 0.1, x, horizon, 0.1))   # the plan held back a period
        # a post crossing just ahead of the robot (both its velocities matter), one beside the path
        ahead = x[:2] + 0.9 * np.array([np.cos(x[2]), np.sin(x[2])])
        posts = np.array([[ahead[0] + 0.4, ahead[1] - 0.3, 0.25, -0.8, 1.5, 0.0],
                          [x[0] + 0.5, x[1] + 0.6, 0.2, 0.0, 0.0, 0.02]])
        c.set_obstacles(posts if k % 15 < 10 else np.zeros((0, 6)))
        u, rec = c.step(x, tracking.window(k * 0.1, x, horizon, 0.1))
        active += rec.iterations > 1
        x = rollout(x, u[None], 0.1, JACKAL.wheel_base_m)[1]
    assert active >= 10                                # the working sets are not empty
    out = replay_in_scratch(recorder)
    assert len(out["times_s"]) == len(recorder.calls) >= 61 and np.all(out["times_s"] > 0)
    assert out["statuses_agree"], (out["statuses"], recorder.results)
    assert out["max_plan_difference_mps"] < 1e-9
    assert np.any(np.abs(np.diff(np.stack(recorder.plans), axis=0)) > 1e-3)     # the plans do change


def test_the_replay_refuses_what_it_cannot_replay():
    """No recorded step, or fixed inputs (footprint, twist rows, parameters) that changed between
    steps (the replay takes them once): an error, not a silently different replay."""
    c = RealTimeNmpc(JACKAL, LmpcConfig(horizon=8, dt_s=0.1, qp_solver="daqp", compiled_step=True))
    recorder = Recorder(c._compiled)
    with pytest.raises(ValueError, match="no steps"):
        replay_in_scratch(recorder)
    tracking = TrajectoryTracking(SineReference(0.5, 0.5, 1.0, 5.0), JACKAL.wheel_base_m)
    x = np.array([0.0, 0.0, 0.0])
    for k in range(3):
        c.step(x, tracking.window(k * 0.1, x, 8, 0.1))
    args, before = recorder.calls[2]
    args = list(args)
    args[11] = args[11] * 1.5                          # the parameters (dt, bounds, ...) of one step
    recorder.calls[2] = (tuple(args), before)
    with pytest.raises(ValueError, match="changed between the recorded steps"):
        replay_in_scratch(recorder)


def test_the_replay_keeps_an_asymmetric_twist_row_as_the_compiled_step_does():
    """A Jackal bounded at 0.4 m/s backwards (its v row [-0.4, 2.0], not symmetric) driven by a
    reference backing at 1.5 m/s: the bound is active in the plans, and the C replay's plans are
    the compiled step's (a replay that took the row's limits as +-highest backs at 1.5)."""
    import dataclasses

    from ddmpc.model import wheels_to_twist
    from ddmpc.reference import RefWindow

    robot = dataclasses.replace(JACKAL, max_reverse_speed_mps=0.4)
    horizon, dt = 12, 0.1
    c = RealTimeNmpc(robot, LmpcConfig(horizon=horizon, dt_s=dt, qp_solver="daqp", compiled_step=True))
    recorder = Recorder(c._compiled)
    x = np.zeros(3)
    for k in range(30):
        t = dt * np.arange(horizon + 1)
        window = RefWindow(np.column_stack([x[0] - 1.5 * t, 0 * t, 0 * t]), np.full((horizon, 2), -1.5))
        u, _ = c.step(x, window)
        x = rollout(x, u[None], dt, robot.wheel_base_m)[1]
    v = wheels_to_twist(np.stack(recorder.plans).reshape(-1, 2), robot.wheel_base_m)[:, 0]
    assert v.min() == pytest.approx(-0.4, abs=1e-6)            # the lower bound binds
    out = replay_in_scratch(recorder)
    assert out["statuses_agree"] and out["max_plan_difference_mps"] < 1e-9, out["max_plan_difference_mps"]
