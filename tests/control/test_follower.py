import numpy as np
import pytest

from ddmpc.control.follower import PathFollower
from ddmpc.control.registry import build_controller
from ddmpc.model import preset, rk4_step, twist_to_wheels

BURGER = preset("burger")


def drive(follower, pose, steps):
    for _ in range(steps):
        v, w, record, _ = follower.compute_velocity_commands(pose)
        pose = rk4_step(pose, twist_to_wheels([v, w], BURGER.wheel_base_m), 0.1, BURGER.wheel_base_m)
    return pose


@pytest.mark.parametrize("name", ["nmpc-rti", "lmpc", "pure-pursuit"])
def test_any_controller_follows_a_plan_through_the_facade(name):
    follower = PathFollower(build_controller({"type": name, "horizon": 20}, BURGER, 0.1), speed_mps=0.15)
    assert follower.compute_velocity_commands([0, 0, 0])[:2] == (0.0, 0.0)     # nothing to follow
    follower.set_plan(np.array([[0, 0], [1.0, 0], [1.0, 1.0]]))
    pose = drive(follower, np.array([0.0, 0.05, 0.0]), 250)
    assert follower.goal_reached
    assert np.hypot(pose[0] - 1.0, pose[1] - 1.0) < 0.06


def test_goal_and_bad_plans():
    follower = PathFollower(build_controller({"type": "nmpc-rti", "horizon": 20}, BURGER, 0.1), 0.15)
    follower.set_goal([0.5, 0.2, 1.0])
    pose = drive(follower, np.zeros(3), 200)
    assert follower.goal_reached and np.hypot(pose[0] - 0.5, pose[1] - 0.2) < 0.02
    with pytest.raises(ValueError, match="plan: needs at least two"):
        follower.set_plan(np.array([[0.0, 0.0]]))
    with pytest.raises(ValueError, match="plan: all points coincide"):
        follower.set_plan(np.array([[1.0, 1.0], [1.0, 1.0]]))
