"""The Navigator on its own, as a Nav2 controller is driven: goals, plans, cancel, reset, the
robot's growing map, the bounds of what it is given."""

import math

import numpy as np
import pytest

from ddmpc.model import preset
from ddmpc.navigation import Navigator, SensingConfig
from ddmpc.navigation.tasks import task_config
from ddmpc.perception import LASER_PRESETS, LaserWorld, LogOddsMap, cast_scan
from ddmpc.planning import from_ascii

BURGER = preset("burger")
WORLD = from_ascii("\n".join(["." * 40] * 8 + ["." * 15 + "#" * 10 + "." * 15] * 4 + ["." * 40] * 8), 0.1)


def _drive(nav, pose, steps, dt=0.1):
    """Unicycle integration of the navigator's commands; returns the last pose and records."""
    pose = np.array(pose, dtype=float)
    records = []
    for k in range(steps):
        c, rec = nav.compute_velocity_commands(pose, None, k * dt)
        records.append(rec)
        pose = pose + dt * np.array([c.v_mps * math.cos(pose[2]), c.v_mps * math.sin(pose[2]), c.omega_radps])
        if rec.state == "arrived":
            break
    return pose, records


def test_a_goal_at_the_robot_turns_it_onto_the_goal_heading():
    """A turn-in-place goal (same x, y) is a docking, not a zero-length route (which was refused)."""
    nav = Navigator(BURGER, task_config("default", BURGER, goal_tolerance_m=0.02), prior=WORLD)
    nav.set_goal([1.0, 0.3, 1.2], pose=[1.0, 0.3, 0.0])
    pose, records = _drive(nav, [1.0, 0.3, 0.0], 300)
    assert records[-1].state == "arrived"
    assert abs(math.remainder(pose[2] - 1.2, 2 * math.pi)) < 0.06 and math.hypot(pose[0] - 1.0, pose[1] - 0.3) < 0.03


def test_a_goal_with_a_heading_is_docked_onto_at_the_route_s_end():
    nav = Navigator(BURGER, task_config("default", BURGER, goal_tolerance_m=0.05), prior=WORLD)
    nav.set_goal([3.5, 1.0, math.pi / 2], pose=[0.5, 0.5, 0.0])
    assert not nav.finished(0.0, [3.5, 1.0, 0.0])      # there, but not yet turned
    pose, records = _drive(nav, [0.5, 0.5, 0.0], 900)
    assert records[-1].state == "arrived" and nav.goal_reached
    assert abs(math.remainder(pose[2] - math.pi / 2, 2 * math.pi)) < 0.06


def test_a_heading_goal_is_reached_only_once_the_turn_cannot_carry_the_robot_past_it():
    """Nav2's stopped-goal check: at the goal's position, 1 degree off its heading (within the
    docking's own half tolerance), a robot still turning at 0.7 rad/s: the check's bound, 1
    degree and a control period of that turn, is 5 degrees, past the 3 of the tolerance: not
    reached; once the turn has slowed, reached. The tick says the same as ``finished``. Across
    the wrap at +-pi the error is the short way round; with a command delay the turns still on
    their way count."""
    nav = Navigator(BURGER, task_config("default", BURGER, goal_tolerance_m=0.02), prior=WORLD)
    goal = np.array([1.0, 0.3, 1.2])
    nav.set_goal(goal, pose=[1.0, 0.3, 0.0])
    at = goal - [0.0, 0.0, math.radians(1.0)]
    nav.command_sent(0.0, 0.7, 0.0)
    assert not nav.finished(0.1, at)
    _, rec = nav.compute_velocity_commands(at, None, 0.1)
    assert rec.state == "following"
    nav.command_sent(0.0, 0.05, 0.2)
    assert nav.finished(0.3, at)
    _, rec = nav.compute_velocity_commands(at, None, 0.3)
    assert rec.state == "arrived" and rec.event == "goal reached"

    # a goal heading of pi, the robot 0.6 degrees across the wrap and at rest: reached
    nav = Navigator(BURGER, task_config("default", BURGER, goal_tolerance_m=0.02), prior=WORLD)
    nav.set_goal([1.0, 0.3, math.pi], pose=[1.0, 0.3, 0.0])
    nav.command_sent(0.0, 0.0, 0.0)
    assert nav.finished(0.1, [1.0, 0.3, -math.pi + 0.01])

    # 0.7 rad/s sent until t = 0, a stop at 0.1, 0.3 s of command delay: at 0.15 the wheels turn on
    # until 0.4 (10 degrees past a robot 1 degree short): not reached; once the stop acts, reached
    nav = Navigator(BURGER, task_config("default", BURGER, goal_tolerance_m=0.02, command_delay_s=0.3), prior=WORLD)
    nav.set_goal(goal, pose=[1.0, 0.3, 0.0])
    for k in range(-5, 1):
        nav.command_sent(0.0, 0.7, 0.1 * k)
    nav.command_sent(0.0, 0.0, 0.1)
    assert not nav.finished(0.15, at)
    assert nav.finished(0.45, at)


def test_a_refused_plan_keeps_the_route_being_followed():
    nav = Navigator(BURGER, task_config("default", BURGER), prior=WORLD)
    nav.set_goal([3.5, 1.0], pose=[0.5, 0.5, 0.0])
    route = nav.tracking
    for bad in ([[1.0, 1.0], [1.0, 1.0]], [[0.0, 0.0], [np.nan, 1.0]], [[1e9, 0.0], [0.0, 0.0]]):
        with pytest.raises(ValueError, match="^plan: "):
            nav.set_plan(bad)
        assert nav.tracking is route and nav.goal is not None


def test_cancel_and_reset():
    nav = Navigator(BURGER, task_config("default", BURGER), prior=WORLD)
    nav.set_goal([3.5, 1.0], pose=[0.5, 0.5, 0.0])
    nav.cancel()
    c, rec = nav.compute_velocity_commands([0.5, 0.5, 0.0], None, 0.0)
    assert rec.state == "idle" and (c.v_mps, c.omega_radps) == (0.0, 0.0)
    nav.reset()
    assert nav.pose is None and nav.set_goal([3.5, 1.0]) is None and nav.pending     # kept for the first pose
    _, rec = nav.compute_velocity_commands([0.5, 0.5, 0.0], None, 0.0)
    assert rec.state == "following" and rec.replanned is not None


def test_far_goals_and_poses_are_refused_by_name_not_allocated():
    nav = Navigator(BURGER, task_config("default", BURGER, sensing=SensingConfig(mode="lidar")))
    with pytest.raises(ValueError, match="^goal: must lie within"):
        nav.set_goal([1e18, 0.0], pose=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="^map: covering"):
        nav.set_goal([150.0, 0.0], pose=[0.0, 0.0, 0.0])
        nav.compute_velocity_commands([150.0, 260.0, 0.0], None, 0.1)     # the map would need 5200 x 5400 m


def test_the_map_grows_in_whole_cells_and_keeps_what_it_saw():
    """Without a prior map the robot's map covers pose and goal, a margin wider, and grows when
    the robot drives out of it; what was seen stays at the same world positions."""
    cfg = task_config("default", BURGER, sensing=SensingConfig(mode="lidar", laser=LASER_PRESETS["burger"],
                                                                 map_margin_m=1.0))
    nav = Navigator(BURGER, cfg)
    world = LaserWorld.from_grid(WORLD)
    pose = np.array([0.5, 0.5, 0.0])
    nav.observe_scan(cast_scan(world, pose, LASER_PRESETS["burger"], 0.0, np.random.default_rng(0)), pose, 0.0)
    live = nav.perceiver.live
    before = live.planning_grid()
    occupied_xy = before.cell_center(np.argwhere(before.occupied).astype(float))
    assert len(occupied_xy) > 5
    nav.set_goal([3.5, 1.8])
    assert live.origin_m[0] <= -0.5 and live.origin_m[0] + live.log_odds.shape[0] * live.cell_size_m >= 4.5
    after = live.planning_grid()
    assert np.all(after.occupied[tuple(np.array([after.cell_of(p) for p in occupied_xy]).T)])
    assert np.count_nonzero(after.occupied) == len(occupied_xy)
    grown = LogOddsMap((4, 4), 0.1, [0.0, 0.0])
    assert grown.grown([-0.25, 0.0], [0.4, 0.4], 10**6) and np.allclose(grown.origin_m, [-0.3, 0.0])
    assert not grown.grown([-0.2, 0.1], [0.3, 0.3], 10**6)


@pytest.mark.parametrize("mode, taken_at", [("measured", 3), ("fixed", 1), ("none", 0)])
def test_a_replan_runs_beside_the_loop_and_its_route_is_taken_when_ready(mode, taken_at):
    """A re-plan that took 0.25 s: beside the control loop (Nav2's planner server), its time is
    not the tick's (``beside_time_s``, left out of the latency) and its route is taken at the
    first tick 0.25 s on (measured) or at the next tick (a stated latency); with free
    computation (latency none) at once, as before."""
    from ddmpc.sim.latency import LatencyConfig

    latency = LatencyConfig(mode, 0.01) if mode == "fixed" else LatencyConfig(mode)
    cfg = task_config("default", BURGER, sensing=SensingConfig(mode="lidar"), latency=latency)
    nav = Navigator(BURGER, cfg, prior=WORLD)
    nav.set_goal([3.5, 0.3, 0.0], pose=[0.3, 0.3, 0.0])
    new = nav.plans[-1]
    calls = []

    def replan(t_s, pose, tracking):
        calls.append(t_s)
        if len(calls) > 1:
            return None
        nav.perceiver.replan_times_s.append(0.25)
        return new

    nav.perceiver.step = replan
    taken, beside = [], []
    for k in range(5):
        taken.append(nav.compute_velocity_commands(np.array([0.3, 0.3, 0.0]), None, 0.1 * k)[1].replanned is not None)
        beside.append(nav.beside_time_s)
    assert taken.index(True) == taken_at and sum(taken) == 1
    assert beside == ([0.0] * 5 if mode == "none" else [0.25, 0.0, 0.0, 0.0, 0.0])
    if mode != "none":
        assert len(calls) == 1 + (5 - 1 - taken_at)      # no second re-plan while one is under way
