import importlib.util
import json

import numpy as np
import pytest

from ddmpc.adapters.cli import main
from ddmpc.control.lmpc import LmpcConfig
from ddmpc.control.rti import RealTimeNmpc
from ddmpc.model import preset
from ddmpc.navigation import Footprint, NavConfig, Navigator, navigate, parse_hacks
from ddmpc.navigation.tasks import barn_run
from ddmpc.planning import from_ascii, load_barn
from ddmpc.reference import LineReference, PathTracking
from ddmpc.sim import ClosedLoop
from ddmpc.sim.latency import LatencyConfig
from tests.conftest import BARN_FILE

#: navigation, MuJoCo, Dask, subprocesses: seconds to minutes each; `make test-fast` leaves them out
pytestmark = pytest.mark.slow

L_CORRIDOR = """
##########
#S.......#
########.#
########.#
########.#
########G#
##########
"""


def test_corrective_turns_keep_clear_where_plain_tracking_does_not():
    """A fast robot (Jackal speeds) in an L corridor 0.8 m wide: with the corner as a sharp
    grid corner the tracker swings wide and comes closer than 8 cm to the wall; the corrective
    turn (a clearance-bounded arc, slowed into) keeps 8 cm. The MPC's own obstacle constraints
    are off in both runs: this is about the reference."""
    robot = preset("jackal")
    grid = from_ascii(L_CORRIDOR, cell_size_m=0.8)
    start = [*grid.cell_center(grid.start_cell), 0.0]
    goal = grid.cell_center(grid.goal_cell)
    margin = 0.08
    clearance = {}
    for hacks in ((), ("corrective",)):
        cfg = NavConfig(hacks=hacks, obstacle_avoidance=False, cruise_fraction=0.9, inflation_margin_m=0.0,
                        dt_s=0.05, footprint=Footprint.circle(0.3))
        m = navigate(grid, start, goal, robot, cfg).metrics
        assert m["success"]
        clearance[hacks] = m["min_clearance_m"]
    assert clearance[()] < margin, clearance
    assert clearance[("corrective",)] >= margin, clearance


def test_collision_is_detected_and_ends_the_run():
    robot = preset("burger")
    grid = from_ascii("""
..........
....#.....
..........
""", cell_size_m=0.5)
    fp = Footprint.circle(robot.footprint_radius_m)
    ref = LineReference([0.1, 0.75], 0.0, 0.2, 4.5)         # straight through the obstacle
    ctrl = RealTimeNmpc(robot, LmpcConfig(horizon=20, dt_s=0.1))
    loop = ClosedLoop(robot, ctrl, PathTracking(ref, 0.2, robot.wheel_base_m), [0.1, 0.75, 0.0], 40.0,
                      collision=lambda states: any(fp.clearance(s, grid) < 0 for s in states))
    run = loop.run()
    assert run.collided and not run.finished
    assert run.states[-1, 0] < 2.0 + robot.footprint_radius_m   # stopped at the obstacle (x in [2, 2.5])
    assert fp.clearance(run.states[-1], grid) < 0


def test_rectangle_footprint_clearance_is_exact_for_circles():
    grid = from_ascii("....\n....\n", cell_size_m=1.0)
    grid.occupied[:] = False
    grid.circles = np.array([[2.0, 1.0, 0.1]])
    fp = Footprint.rectangle(0.5, 0.4)
    assert fp.clearance([1.0, 1.0, 0.0], grid) == pytest.approx(2.0 - 1.0 - 0.25 - 0.1)
    assert fp.clearance([2.0, 0.5, 0.0], grid) == pytest.approx(0.5 - 0.2 - 0.1)
    assert len(fp.offsets_m) == 3 and fp.radius_m >= 0.2


def test_adaptive_weights_reach_the_nlp_without_rebuild():
    robot = preset("burger")
    grid = from_ascii("""
#######
#S....#
#####.#
#####G#
#######
""", cell_size_m=0.6)
    cfg = NavConfig(controller="nmpc-ms", hacks=("adaptive",), obstacle_avoidance=True)
    result = navigate(grid, [*grid.cell_center(grid.start_cell), 0.0], grid.cell_center(grid.goal_cell), robot, cfg)
    assert result.metrics["success"]
    assert result.metrics["weight_changes"] == result.metrics["steps"]   # set every step ...
    assert result.controller.build_count == 1                           # ... and never rebuilt
    assert not np.allclose(result.controller._stage_weights.q[0], [10, 10, 1])


def test_adaptive_weights_policy_changes_the_weights():
    from ddmpc.control.weights import MpcWeights
    from ddmpc.navigation import AdaptiveWeights

    policy = AdaptiveWeights(MpcWeights(q=(10, 10, 1), r=(0.1, 0.1), r_delta=(0.05, 0.05)), 20, 8.0, 3.0)
    straight, turn = policy.weights_for(0.0), policy.weights_for(2.0)
    assert straight.q[0, 2] == pytest.approx(8.0) and straight.q[0, 0] == pytest.approx(10.0)
    assert turn.q[0, 0] == pytest.approx(30.0) and turn.r_delta[0, 0] > straight.r_delta[0, 0]
    c = RealTimeNmpc(preset("burger"), LmpcConfig(horizon=20, dt_s=0.1))
    qp = c.qp
    c.set_weights(turn)
    assert c.qp is qp and np.allclose(c._stage_weights.q, turn.q)
    # each tick: the window's spread of headings (here 1.0 to 1.5 rad: half a full turn) blends
    # the two sets half way
    from types import SimpleNamespace

    window = SimpleNamespace(states=np.c_[np.zeros((21, 2)), np.linspace(1.0, 1.5, 21)])
    policy(0.0, np.zeros(3), window, c)
    half = policy.weights_for(0.5)
    assert c._stage_weights.q[0, 0] == pytest.approx(20.0) and c._stage_weights.q[0, 2] == pytest.approx(4.5)
    np.testing.assert_allclose(c._stage_weights.r_delta, half.r_delta)


def test_parse_hacks():
    assert parse_hacks("all") == ("resolution", "corrective", "adaptive")
    assert parse_hacks("none") == ()
    assert parse_hacks("corrective,adaptive") == ("corrective", "adaptive")
    with pytest.raises(ValueError, match="navigation.hacks: unknown hack 'turbo'"):
        parse_hacks("turbo")


def test_navigate_cli_writes_the_metrics(tmp_path):
    m = tmp_path / "map.txt"
    m.write_text("#######\n#S....#\n#####.#\n#####G#\n#######\n")
    out = tmp_path / "nav.json"
    assert main(["navigate", "--map", str(m), "--cell-size", "0.5", "--json", str(out),
                 "--plot", str(tmp_path / "nav.png"), "--animate", str(tmp_path / "nav.gif"), "--quiet"]) == 0
    metrics = json.loads(out.read_text())
    for key in ("success", "collided", "timed_out", "time_to_goal_s", "path_length_m", "rms_cross_track_error_m",
                "min_clearance_m", "rms_linear_jerk", "rms_angular_jerk", "mean_speed_mps", "step_time_ms"):
        assert key in metrics
    assert metrics["success"] and not metrics["collided"]
    assert metrics["command_delay_ms"] > 0.0        # measured latency: the stack's own estimate
    assert (tmp_path / "nav.png").stat().st_size > 10_000
    from PIL import Image

    assert 1 < Image.open(tmp_path / "nav.gif").n_frames <= 300


@pytest.mark.parametrize("argv, expected", [
    (["--map", "nowhere.txt"], "--map: no such file"),
    (["--map", "MAP", "--hacks", "turbo"], "--hacks: unknown hack"),
    (["--map", "MAP", "--goal", "9,9"], "goal: (9, 9) is outside the map"),
    (["--map", "BLOCKED"], "cannot be reached"),
    (["--map", "MAP", "--start", "1,2"], "--start: must be 3 comma-separated"),
    (["--map", "MAP", "--command-delay", "2"], "--command-delay: must be in [0, 1]"),
    (["--map", "MAP", "--mover-lookahead", "11"], "--mover-lookahead: must be in [0, 10]"),
])
def test_navigate_cli_bad_input_exits_2(argv, expected, tmp_path, capsys):
    (tmp_path / "m.txt").write_text("#####\n#S.G#\n#####\n")
    (tmp_path / "b.txt").write_text("#####\n#S#G#\n#####\n")
    argv = [a.replace("MAP", str(tmp_path / "m.txt")).replace("BLOCKED", str(tmp_path / "b.txt")) for a in argv]
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["navigate", *argv, "--quiet"]))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err


@pytest.mark.skipif(BARN_FILE is None, reason="../shared/datasets/barn not present")
@pytest.mark.parametrize("world", [0, 57, 123])
def test_barn_worlds_are_crossed_without_collision(world):
    w = load_barn(BARN_FILE, world)
    run = barn_run(w)
    m = navigate(w.grid, w.start_pose, w.goal_xy, run.robot, run.cfg, optimal_path_m=run.optimal_path_m).metrics
    assert m["success"] and not m["collided"]
    assert m["min_clearance_m"] > 0
    assert 0.25 < m["barn_score"] <= 0.5


class _Constant:
    """Drives straight at constant wheel speeds: the test is of the loop's check, not a controller."""

    def __init__(self, robot, speed_mps, dt_s):
        from ddmpc.control.base import Controller, Solution

        class Constant(Controller):
            name = "constant"

            def _solve(self, state, ref):
                return Solution(np.full((self.horizon, 2), speed_mps), None)

        self.controller = Constant(robot, dt_s, 5)


def test_a_thin_obstacle_between_two_control_steps_is_a_collision():
    """At 1 m/s and dt 0.2 s the robot's centre jumps 0.2 m a step; a 5 cm wall at x = 0.25-0.30 m
    is clear of the 2 cm body at every control step (x = 0.2 and 0.4) and hit only in between."""
    import dataclasses

    from ddmpc.sim.plant import PlantConfig

    robot = dataclasses.replace(preset("jackal"), max_wheel_speed_mps=1.0, max_wheel_accel_mps2=100.0)
    grid = from_ascii("\n".join(["....." + "#" + "....."] * 3), cell_size_m=0.05)
    grid.origin_m = np.array([0.0, -0.075])
    fp = Footprint.circle(0.02)
    ctrl = _Constant(robot, 1.0, 0.2).controller
    loop = ClosedLoop(robot, ctrl, PathTracking(LineReference([0.0, 0.0], 0.0, 1.0, 1.0), 1.0, robot.wheel_base_m),
                      [0.0, 0.0, 0.0], 1.0, PlantConfig(substeps=8, accel_limit=False),
                      collision=lambda states: any(fp.clearance(s, grid) < 0 for s in states))
    loop.reset()
    loop.step()                                     # 0 -> 0.2 m: clear
    assert not loop._collided
    loop.step()                                     # 0.2 -> 0.4 m: through the wall
    run = loop.result()
    assert all(fp.clearance(s, grid) > 0 for s in run.states)     # a check at control steps sees nothing
    assert run.collided


@pytest.mark.parametrize("name", ["nmpc-rti", "nmpc-ms"])
def test_the_mpc_obstacle_constraints_keep_the_margin_and_without_them_it_touches(name):
    """A straight path that grazes a post 5 cm from its centre line: with the soft obstacle
    constraints the robot keeps its margin (it stops short of a post its path runs into, it
    does not yet go round: that is the laser-navigation issue's work); without them it drives
    through the post."""
    from ddmpc.control.nmpc import NmpcConfig, NonlinearMpc
    from ddmpc.navigation import ObstacleSelector

    robot = preset("burger")
    grid = from_ascii("\n".join(["." * 40] * 20), cell_size_m=0.05)
    grid.origin_m = np.array([0.0, -0.5])
    grid.circles = np.array([[1.0, 0.05, 0.05]])
    fp, margin = Footprint.circle(robot.footprint_radius_m), 0.03
    clearance = {}
    for avoid in (True, False):
        if name == "nmpc-rti":
            c = RealTimeNmpc(robot, LmpcConfig(horizon=20, dt_s=0.1, qp_solver="daqp", obstacle_rows=avoid))
        else:
            c = NonlinearMpc(robot, NmpcConfig(horizon=20, dt_s=0.1, n_obstacles=2 if avoid else 0))
        supervisors = [ObstacleSelector(grid.circles, fp, margin, 2.0, 2)] if avoid else []
        run = ClosedLoop(robot, c, PathTracking(LineReference([0.0, 0.0], 0.0, 0.15, 2.0), 0.15, robot.wheel_base_m),
                         [0.0, 0.0, 0.0], 16.0, supervisors=supervisors).run()
        d = np.hypot(run.states[:, 0] - 1.0, run.states[:, 1] - 0.05) - 0.05 - robot.footprint_radius_m
        clearance[avoid] = float(d.min())
        if not avoid:
            assert run.states[-1, 0] > 1.5             # through the post
    assert clearance[True] >= margin - 0.01, clearance
    assert clearance[False] < 0.0, clearance


def test_a_solver_that_takes_few_obstacles_gets_the_post_ahead_beside_a_wall():
    """NMPC-MS takes a fixed number of obstacles (6): beside a wall of posts 0.4 m to the left,
    the post 1.2 m ahead on the reference is among them (the nearest to the robot, then the
    nearest to points along the reference), although the six nearest are all wall; and they
    are handed nearest first."""
    from ddmpc.navigation import ObstacleSelector
    from ddmpc.reference import RefWindow

    wall = np.column_stack([np.linspace(-1.0, 1.5, 26), np.full(26, 0.4), np.full(26, 0.05)])
    post = np.array([[1.2, 0.0, 0.1]])

    class Sink:
        def set_obstacles(self, rows):
            self.rows = rows

    sink = Sink()
    ref = np.column_stack([np.linspace(0.0, 2.0, 21), np.zeros(21), np.zeros(21)])
    window = RefWindow(ref, np.zeros((20, 2)))
    ObstacleSelector(np.vstack([wall, post]), Footprint.circle(0.1), 0.02, 5.0, 6)(0.0, np.zeros(3), window, sink)
    assert len(sink.rows) == 6
    assert np.any(np.all(np.isclose(sink.rows[:, :2], post[0, :2]), axis=1)), sink.rows[:, :2]
    d = np.hypot(sink.rows[:, 0], sink.rows[:, 1]) - sink.rows[:, 2]
    assert np.all(np.diff(d) >= -1e-12)
    # with room for all, all are taken
    ObstacleSelector(np.vstack([wall, post]), Footprint.circle(0.1), 0.02, 5.0, 30)(0.0, np.zeros(3), window, sink)
    assert len(sink.rows) == 27


def _jackal_through_the_l_corridor(**fields):
    """The Jackal along the L corridor with corrective turns, no obstacle constraints (the
    tracking itself), every 0.05 s, ``fields`` of NavConfig changed; it must arrive."""
    robot = preset("jackal")
    grid = from_ascii(L_CORRIDOR, cell_size_m=0.8)
    start = [*grid.cell_center(grid.start_cell), 0.0]
    cfg = NavConfig(hacks=("corrective",), obstacle_avoidance=False, cruise_fraction=0.9, inflation_margin_m=0.0,
                    dt_s=0.05, footprint=Footprint.circle(0.3), **fields)
    r = navigate(grid, start, grid.cell_center(grid.goal_cell), robot, cfg)
    assert r.metrics["success"], r.metrics
    return r


def test_the_controllers_acceleration_bound_is_the_configured_one():
    """``model_wheel_accel_mps2`` bounds what the MPC commands from one tick to the next (the
    commands it computed, before any plant clips them); without it the robot's own bound
    (the Jackal's 4 m/s^2) is reached in the same L corridor."""
    largest = {}
    for accel in (None, 1.0):
        r = _jackal_through_the_l_corridor(model_wheel_accel_mps2=accel)
        largest[accel] = float(np.abs(np.diff(r.run.commands, axis=0)).max()) / 0.05
    assert largest[1.0] <= 1.0 + 1e-6, largest
    assert largest[None] > 2.0, largest


def test_the_controllers_turn_rate_bound_is_the_configured_one():
    """``model_max_turn_rate_radps`` bounds the turn rate the MPC commands (what it computed,
    before any plant clips it) and the route's corners are slowed for it; without it the
    Jackal turns faster in the same L corridor. On the physics plant a skid-steer is held to
    SKID_STEER_TURN_RATE_RADPS, a two-wheeler keeps its own bound."""
    from ddmpc.navigation.config import SKID_STEER_TURN_RATE_RADPS, for_physics
    from ddmpc.sim.plant import PlantConfig

    robot = preset("jackal")
    fastest, corner_speed = {}, {}
    for turn in (None, 0.8):
        r = _jackal_through_the_l_corridor(model_max_turn_rate_radps=turn)
        # the MPC's own plans' first inputs: the commands are clipped to the model's bounds after it
        fastest[turn] = float(np.abs(r.run.planned[:, 1] - r.run.planned[:, 0]).max()) / robot.wheel_base_m
        corner_speed[turn] = float(np.percentile(r.plan.speed_mps, 5))     # the route's corner (0.6 m/s unbound)
    assert fastest[0.8] <= 0.8 + 1e-6, fastest
    assert fastest[None] > 1.2, fastest
    assert corner_speed[0.8] < 0.5 * corner_speed[None], corner_speed
    if importlib.util.find_spec("mujoco") is not None:
        physics = NavConfig(plant=PlantConfig(model="mujoco"))
        assert for_physics(physics, robot).model_max_turn_rate_radps == SKID_STEER_TURN_RATE_RADPS
        assert for_physics(physics, preset("burger")).model_max_turn_rate_radps is None


def test_a_known_delay_is_compensated_by_planning_from_where_the_robot_will_be():
    """Computation that costs 0.1 s (twice the control period, stated): the Jackal's commands
    act late, and the tracker swung into the wall of the L corridor's corner; planned from
    where the previous command takes it meanwhile (the stack's default knows the stated
    latency), it keeps the 8 cm that it keeps when computing is free. The MPC's own obstacle
    constraints are off: this is the tracking itself."""
    robot = preset("jackal")
    grid = from_ascii(L_CORRIDOR, cell_size_m=0.8)
    start = [*grid.cell_center(grid.start_cell), 0.0]
    goal = grid.cell_center(grid.goal_cell)
    metrics = {}
    for delay in (0.0, None):
        cfg = NavConfig(hacks=("corrective",), obstacle_avoidance=False, cruise_fraction=0.9, inflation_margin_m=0.0,
                        dt_s=0.05, footprint=Footprint.circle(0.3), latency=LatencyConfig("fixed", 0.1),
                        command_delay_s=delay)
        metrics[delay] = navigate(grid, start, goal, robot, cfg).metrics
    assert metrics[0.0]["collided"], metrics[0.0]
    assert metrics[None]["success"] and metrics[None]["min_clearance_m"] >= 0.08, metrics[None]


def test_the_delay_the_stack_expects_is_the_configured_the_stated_or_its_own_measured_one():
    robot = preset("burger")
    assert Navigator(robot, NavConfig(latency=LatencyConfig("fixed", 0.03))).command_delay_s() == 0.03
    assert Navigator(robot, NavConfig(latency=LatencyConfig("fixed", 0.03), command_delay_s=0.0)).command_delay_s() == 0.0
    assert Navigator(robot, NavConfig(latency=LatencyConfig("none"))).command_delay_s() == 0.0
    nav = Navigator(robot, NavConfig(latency=LatencyConfig("measured")))
    assert nav.command_delay_s() == 0.0                     # nothing measured yet
    grid = from_ascii(L_CORRIDOR, cell_size_m=0.8)
    nav.observe_map(grid)
    pose = np.array([*grid.cell_center(grid.start_cell), 0.0])
    nav.set_goal([*grid.cell_center(grid.goal_cell), 0.0], pose)
    for k in range(5):
        nav.compute_velocity_commands(pose, stamp_s=0.1 * k)
    assert 0.0 < nav.command_delay_s() < 0.5


def test_the_command_delay_option_is_the_stacks_delay(tmp_path):
    out = tmp_path / "nav.json"
    (tmp_path / "m.txt").write_text("#######\n#S...G#\n#######\n")
    assert main(["navigate", "--map", str(tmp_path / "m.txt"), "--cell-size", "0.5", "--command-delay", "0.05",
                 "--json", str(out), "--quiet"]) == 0
    assert json.loads(out.read_text())["command_delay_ms"] == pytest.approx(50.0)


def test_the_robot_is_rolled_forward_through_every_command_still_on_its_way():
    """A delay of two control periods: the command sent one period ago acts for the second half
    of it, the one before for the first half; a stop the front end sent itself counts too."""
    nav = Navigator(preset("jackal"), NavConfig(command_delay_s=0.1))
    nav.command_sent(1.0, 0.0, 0.0)       # 1 m/s ahead, acting from 0.1 s
    nav.command_sent(0.0, 0.0, 0.05)      # a stop (stale odometry, say), acting from 0.15 s
    pose = nav._where_it_will_be(np.zeros(3), 0.1, 0.1)
    np.testing.assert_allclose(pose, [0.05, 0.0, 0.0], atol=1e-12)
    nav.command_sent(0.0, 1.0, 0.1)       # the next tick's command acts after this plan: not in it
    np.testing.assert_allclose(nav._where_it_will_be(np.zeros(3), 0.1, 0.1), [0.05, 0.0, 0.0], atol=1e-12)
    nav.reset()
    np.testing.assert_allclose(nav._where_it_will_be(np.zeros(3), 0.1, 0.1), np.zeros(3), atol=1e-12)


def test_the_commands_remembered_are_those_the_longest_delay_can_still_need():
    nav = Navigator(preset("jackal"), NavConfig(command_delay_s=1.0))
    for k in range(200):                  # 10 s of 20 Hz ticks, each a new command
        nav.command_sent(0.01 * k, 0.0, 0.05 * k)
    assert len(nav._sent) <= 22           # the last second's, and the one acting before them
    # a second's delay still rolls through all of them: 0.9 m/s ... 1.94 m/s, one 0.05 s each
    expected = sum(0.05 * 0.01 * k for k in range(180, 200))
    np.testing.assert_allclose(nav._where_it_will_be(np.zeros(3), 0.05 * 200, 1.0)[0], expected, rtol=1e-9)
