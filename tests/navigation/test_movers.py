"""Moving worlds: the movers' motion, the DynaBARN file, the laser and the collision check
against where the movers are then, and the navigation stack among them."""

import json
import math

import numpy as np
import pytest

from ddmpc.model import preset
from ddmpc.navigation import navigate
from ddmpc.navigation.tasks import barn_config, default_dynabarn_file, dynabarn_world_row
from ddmpc.perception import LASER_PRESETS, LaserWorld, cast_scan
from ddmpc.planning import MapError, Movers, OccupancyGrid, load_dynabarn, parse_mover
from ddmpc.sim import LatencyConfig

JACKAL = preset("jackal")
DYNABARN = default_dynabarn_file()
needs_dynabarn = pytest.mark.skipif(DYNABARN is None, reason="../shared/datasets/dynabarn not present")


def test_keyframed_movers_interpolate_loop_and_go_on():
    m = Movers.from_keyframes([(0.5, 4.0, [[0, 0, 0], [2, 2, 0], [3, 2, 1]]),       # loops every 4 s
                               (0.3, math.inf, [[0, 0, 0], [1, 1, 1]])])             # goes on for ever
    s = m.state_at(1.0)
    np.testing.assert_allclose(s[0], [1, 0, 0.5, 1, 0])
    np.testing.assert_allclose(m.state_at(2.5)[0], [2, 0.5, 0.5, 0, 1])
    np.testing.assert_allclose(m.state_at(3.5)[0, :2], [2, 1])                        # held to the period's end
    np.testing.assert_allclose(m.state_at(5.0)[0, :2], [1, 0])                        # and again from the start
    np.testing.assert_allclose(m.state_at(10.0)[1], [10, 10, 0.3, 1, 1])
    np.testing.assert_allclose(Movers.constant_velocity([[1, 2, 0.5, -1, 0.2]]).circles_at(2.0), [[2, 0, 0.2]])


def test_random_walkers_are_seeded_and_keep_their_speed():
    a = Movers.random_walk(3, (0, 5, 0, 5), 1.2, 0.3, seed=4)
    b = Movers.random_walk(3, (0, 5, 0, 5), 1.2, 0.3, seed=4)
    c = Movers.random_walk(3, (0, 5, 0, 5), 1.2, 0.3, seed=5)
    np.testing.assert_array_equal(a.state_at(7.3), b.state_at(7.3))
    assert not np.allclose(a.state_at(7.3), c.state_at(7.3))
    assert np.allclose(np.hypot(*a.state_at(7.3)[:, 3:5].T), 1.2)


@pytest.mark.parametrize("text, field", [("1,2,3", "--add-mover: must be five"), ("a,b,c,d,e", "must be X,Y"),
                                         ("1,2,0,0,0", "radius in"), ("1e9,0,0,0,1", "position within"),
                                         ("nan,0,0,0,1", "five finite")])
def test_a_bad_mover_is_refused_naming_it(text, field):
    with pytest.raises(ValueError, match=field):
        parse_mover(text, "--add-mover")


@pytest.mark.parametrize("mutate, field", [
    (lambda w: w.pop("start"), r"worlds\[300\].start"),
    (lambda w: w["walls"][0].update(size=[-1, 2]), r"walls\[0\].size"),
    (lambda w: w["movers"][0].update(keyframes=[[1, 0, 0], [0, 1, 1]]), r"movers\[0\].keyframes: times must start"),
    (lambda w: w["movers"][0].update(radius_m="x"), r"movers\[0\]: radius_m"),
    (lambda w: w["movers"][0].update(period_s=0.5), r"movers\[0\].period_s"),
])
def test_a_malformed_dynabarn_world_is_refused_naming_the_field(tmp_path, mutate, field):
    world = {"index": 300, "start": [11, 0, 3.14], "goal": [-9, 0],
             "walls": [{"center": [-10, 0], "size": [0.5, 20]}],
             "movers": [{"radius_m": 0.5, "period_s": 10.0, "keyframes": [[0, 0, 0], [5, 1, 1]]}]}
    mutate(world)
    path = tmp_path / "d.json"
    path.write_text(json.dumps({"worlds": [world]}))
    with pytest.raises(MapError, match=field):
        load_dynabarn(path, 300)
    with pytest.raises(MapError, match="map.world: must be one of the file's worlds"):
        load_dynabarn(path, 301)


def test_a_world_of_walls_is_open_ground_beyond_them_for_the_laser_and_the_judge(tmp_path):
    """DynaBARN's arena is open on the side the robot starts on: the grid reaches past the
    laser's range beyond the start, so a beam out of the arena meets nothing, and a robot
    backing 3 m out of it is clear (the grid's border, 1 m behind the start, was a wall there)."""
    world = {"index": 300, "start": [11, 0, 3.14], "goal": [-9, 0],
             "walls": [{"center": [-10, 0], "size": [0.5, 20]}, {"center": [0, 10], "size": [20, 0.5]}],
             "movers": [{"radius_m": 0.5, "period_s": 10.0, "keyframes": [[0, 0, 5], [5, 1, 5]]}]}
    path = tmp_path / "d.json"
    path.write_text(json.dumps({"worlds": [world]}))
    w = load_dynabarn(path, 300)
    laser = LASER_PRESETS["jackal"]
    x0, x1, y0, y1 = w.grid.extent_m
    assert x1 >= 11.0 + laser.range_max_m and y0 <= -laser.range_max_m and x0 <= -10.25 - laser.range_max_m
    assert w.grid.clearance_at(np.array([[14.0, 0.0]]))[0] > 5.0                 # 3 m behind the start
    scan = cast_scan(LaserWorld.from_grid(w.grid), np.array([11.0, 0.0, 0.0]), laser)   # facing out of the arena
    ahead = np.abs(np.asarray(scan.angles_rad)) < 0.5
    assert np.all(np.isinf(np.asarray(scan.ranges_m)[ahead]))
    assert w.grid.clearance_at(np.array([[-10.0, 0.0]]))[0] == 0.0               # the walls are still walls


@needs_dynabarn
def test_the_dynabarn_worlds_load_with_their_walls_and_movers():
    data = json.loads(DYNABARN.read_text())
    for level, index, speed in (("easy", 300, 0.7), ("medium", 320, 1.2), ("hard", 340, 1.7)):
        w = load_dynabarn(DYNABARN, index)
        raw = next(x for x in data["worlds"] if x["index"] == index)
        assert len(w.movers) == len(raw["movers"]) and abs(w.movers.mean_speed_mps() - speed) < 0.15, level
        assert w.grid.clearance_at(np.array([[-10.0, 0.0]]))[0] == 0.0      # inside the back wall
        assert w.grid.clearance_at(np.array([[0.0, 0.0]]))[0] > 5.0         # the arena's middle is open
        kf = raw["movers"][0]["keyframes"][1]
        np.testing.assert_allclose(w.movers.circles_at(kf[0])[0, :2], kf[1:], atol=1e-9)


def test_the_laser_sees_a_mover_where_it_is_at_the_scans_time():
    world = LaserWorld(np.zeros((0, 3)), movers=Movers.constant_velocity([[3.0, -2.0, 0.0, 1.0, 0.3]]))
    laser = LASER_PRESETS["jackal"]
    ahead = np.argmin(np.abs(laser.angles_rad()))              # the beam straight ahead
    assert not np.isfinite(cast_scan(world, [0, 0, 0], laser, 0.0).ranges_m[ahead])
    r = cast_scan(world, [0, 0, 0], laser, 2.0).ranges_m[ahead]       # in front by then
    assert r == pytest.approx(2.7 - laser.mount_m[0], abs=0.01)


def test_a_mover_that_runs_into_a_blind_robot_is_a_collision_at_its_time():
    """A robot that knows only the (empty) map drives +x; a cylinder comes down across its path.
    The run ends in a collision at the moment the footprint and the cylinder first meet, and
    the same run without the mover succeeds."""
    grid = OccupancyGrid(np.zeros((120, 40), dtype=bool), 0.1, np.array([-1.0, -2.0]))
    cfg = barn_config(latency=LatencyConfig("none"), time_limit_s=20.0)
    movers = Movers.constant_velocity([[4.0, 1.8, 0.0, -0.6, 0.3]])
    hit = navigate(grid, [0, 0, 0], [9, 0], JACKAL, cfg, movers=movers)
    clear = navigate(grid, [0, 0, 0], [9, 0], JACKAL, cfg)
    assert clear.metrics["success"] and not hit.metrics["success"] and hit.metrics["collided"]
    fp = hit.navigator.footprint
    t_end = hit.run.steps * hit.run.dt_s
    assert fp.clearance_to_circles(hit.run.states[-1], movers.circles_at(t_end)) < 0.0      # touching at the end
    before = hit.run.states[-2]
    assert fp.clearance_to_circles(before, movers.circles_at(t_end - hit.run.dt_s)) > -0.05   # not long before
    assert hit.metrics["min_clearance_m"] < 0.0


@pytest.mark.parametrize("mover, at_fault", [
    ([6.0, 0.0, -1.0, 0.0, 0.3], True),        # head-on: the robot drives into it
    ([-5.0, 0.0, 4.0, 0.0, 0.3], False),       # from behind, faster than the robot: it is run into
])
def test_a_contact_with_a_mover_says_who_moved_into_whom(mover, at_fault):
    """A blind robot drives +x: a cylinder coming head-on is driven into (the robot closes on it
    at speed: at fault); one overtaking it from behind at 4 m/s runs into it (the robot moves
    away from it: not at fault). The first contact's time is the collision's."""
    grid = OccupancyGrid(np.zeros((160, 40), dtype=bool), 0.1, np.array([-6.0, -2.0]))
    cfg = barn_config(latency=LatencyConfig("none"), time_limit_s=20.0)
    m = navigate(grid, [0, 0, 0], [9, 0], JACKAL, cfg, movers=Movers.constant_velocity([mover])).metrics
    contact = m["movers"]["contact"]
    assert m["collided"] and contact is not None and contact["obstacle"] == "mover_0"
    assert contact["robot_at_fault"] is at_fault, contact
    assert abs(contact["time_s"] - m["steps"] * cfg.dt_s) <= cfg.dt_s + 1e-9


@needs_dynabarn
@pytest.mark.slow
def test_a_medium_dynabarn_world_is_crossed_with_tracking_and_not_without():
    """DynaBARN world 320 (1.2 m/s cylinders), the Jackal with its laser, the computation free
    (deterministic): tracked and predicted, the robot reaches the goal without contact; with
    every return taken as static (the ablation) a mover hits it."""
    rows = {t: dynabarn_world_row(str(DYNABARN), 320, tracking=t, latency="none") for t in (True, False)}
    assert rows[True]["success"] and rows[True]["min_clearance_m"] > 0.0, rows[True]["min_clearance_m"]
    assert rows[True]["movers_tracks_born"] > 0 and rows[True]["movers_position_error_m_median"] < 0.15
    assert rows[False]["collided"]


def test_the_selector_hands_the_controller_each_mover_where_it_is_at_the_tick():
    """A mover estimated at the last scan is advanced to the tick's time (and its margin grown)
    before the controller gets it; a static circle is at rest; one that will come within reach
    over the horizon counts."""
    from ddmpc.control.registry import build_controller
    from ddmpc.navigation.footprint import Footprint
    from ddmpc.navigation.shaping import ObstacleSelector

    mpc = build_controller({"type": "nmpc-rti", "horizon": 20, "obstacle_rows": True, "qp_solver": "daqp"}, JACKAL, 0.05)
    fp = Footprint.for_robot(JACKAL)
    # a post 1.3 m off; a wide disc whose edge is within reach (2 m), its centre not; one far off
    sel = ObstacleSelector(np.array([[1.0, 1.0, 0.1], [0.0, 2.6, 1.0], [10.0, 10.0, 0.1]]), fp, 0.02, reach_m=2.0,
                           limit=None, horizon_s=1.0)
    # 3.2 m off closing at 2 m/s; and one coming along x at 1 m/s
    sel.set_movers(np.array([[0.0, -3.5, 0.3, 0.0, 2.0, 0.1], [3.0, 0.0, 0.2, -1.0, 0.0, 0.0]]), time_s=1.0)
    sel(1.5, np.zeros(3), None, mpc)
    got = mpc._obstacles
    grow = fp.radius_m + 0.02
    # nearest at some time of the horizon first: the first mover (0.15 m soon), the second (at
    # x = 2.5 now, 1.3 m soon), the post (1.31 m), the disc's edge (1.6 m); the far one left out
    assert got.shape == (4, 6), got
    np.testing.assert_allclose(got[0], [0.0, -2.5, 0.3 + 0.05 + grow, 0.0, 2.0, 0.1])
    np.testing.assert_allclose(got[1], [2.5, 0.0, 0.2 + grow, -1.0, 0.0, 0.0])
    np.testing.assert_allclose(got[2], [1.0, 1.0, 0.1 + grow, 0, 0, 0])
    np.testing.assert_allclose(got[3], [0.0, 2.6, 1.0 + grow, 0, 0, 0])


@pytest.mark.slow
def test_the_burger_in_the_corridor_with_people_never_drives_into_one(tmp_path):
    """The built-in corridor (examples/maps/corridor_people.json): four people at 1.0-1.4 m/s,
    five times the burger's top speed, two walking its length, two crossing it; they do not
    give way. Through the CLI, as a user runs it (the computation free, so deterministic), the
    laser's noise seeded 2 and 0: the people are tracked within 10 cm; seed 2 reaches the goal
    without contact; in seed 0 a person walked into the burger, which was backing away (its
    speed towards the person negative), until the reference slowed for crossing movers
    (``mover_lookahead_s``): it now reaches the goal (123.4 s, 0.21 m closest). Either way it is
    never the one that drives into a person. (Over
    seeds 0-5, docs/results/dynabarn.md: 3 of 6 reached the goal with tracking, 3 of 6 with every
    return static; every contact, either way, a person walking into the robot: at a fifth of
    their speed the burger cannot get out of their way, and prediction does not change that.)"""
    import subprocess
    import sys

    def drive(seed):
        out = tmp_path / f"{seed}.json"
        subprocess.run([sys.executable, "-m", "ddmpc", "navigate", "--map", "examples/maps/corridor_people.json",
                        "--sensing", "lidar", "--latency", "none", "--tracking", "--seed", str(seed),
                        "--quiet", "--json", str(out)], check=True, timeout=300)
        return json.loads(out.read_text())

    ok = drive(2)
    assert ok["success"] and ok["min_clearance_m"] > 0.02 and ok["movers"]["count"] == 4, ok
    assert ok["movers"]["position_error_m"]["median"] < 0.1 and ok["movers"]["contact"] is None
    other = drive(0)
    contact = other["movers"]["contact"]
    assert contact is None or (contact["robot_at_fault"] is False and contact["robot_towards_mps"] < 0.0), contact


@pytest.mark.parametrize("delay_s", [0.0, 0.2])
def test_with_a_delay_to_compensate_the_movers_are_handed_over_where_they_will_be_when_the_command_acts(delay_s):
    """The stack plans from where the robot will be after ``command_delay_s``: the stages start
    then, so each mover is advanced to that time too, not only to the tick's."""
    from ddmpc.navigation import NavConfig, Navigator

    grid = OccupancyGrid(np.zeros((80, 80), dtype=bool), 0.1)
    nav = Navigator(JACKAL, NavConfig(command_delay_s=delay_s, latency=LatencyConfig("none")), prior=grid)
    start = np.array([1.0, 4.0, 0.0])
    nav.set_goal([7.0, 4.0, 0.0], start)
    nav.selector.set_movers(np.array([[4.0, 1.0, 0.3, 0.0, 2.0, 0.0]]), time_s=1.0)   # crossing at 2 m/s
    nav.compute_velocity_commands(start, stamp_s=1.0)
    movers = nav.controller._obstacles[nav.controller._obstacles[:, 4] != 0.0]
    assert len(movers) == 1
    np.testing.assert_allclose(movers[0, :2], [4.0, 1.0 + 2.0 * delay_s], atol=1e-9)


def test_the_reference_slows_for_a_mover_that_will_cross_the_route_and_not_for_one_that_will_not():
    """A cylinder coming up at 1.6 m/s to cross the route 4 m ahead just when the robot at its
    top speed would be there: the reference speed is capped (the robot arrives after it has
    crossed), and at the cap the route stays clear of it over the look-ahead; one crossing
    far behind the robot, or none, leaves the route's speed as it is."""
    from ddmpc.navigation import NavConfig, Navigator
    from ddmpc.navigation.shaping import mover_speed_cap

    s = np.linspace(0.0, 10.0, 101)
    route = np.c_[s, np.zeros_like(s)]
    crossing = np.array([[4.0, -3.2, 0.5, 0.0, 1.6, 0.1]])      # at y = 0 at t = 2 s, the robot at 2 m/s too
    cap = mover_speed_cap(s, route, 0.0, 2.0, 2.0, 4.0, crossing, 0.45, 3.0)
    assert cap is not None and cap < 2.0
    t = np.arange(1, 31) * 0.1
    x = np.minimum(2.0 * t, cap * t + (2.0 - cap) ** 2 / 8.0)          # braking at 4 m/s^2, then at the cap
    gap = np.hypot(x - 4.0, -3.2 + 1.6 * t) - (0.5 + 0.1 * t + 0.45)
    assert gap.min() > -0.05, gap.min()
    behind = crossing.copy()
    behind[0, 0] = -3.0
    assert mover_speed_cap(s, route, 0.0, 2.0, 2.0, 4.0, behind, 0.45, 3.0) is None
    assert mover_speed_cap(s, route, 0.0, 2.0, 2.0, 4.0, np.zeros((0, 6)), 0.45, 3.0) is None

    # in the navigator: the window handed to the MPC is capped with the mover, not without
    grid = OccupancyGrid(np.zeros((120, 80), dtype=bool), 0.1)
    top = {}
    for with_mover in (False, True):
        nav = Navigator(JACKAL, NavConfig(dt_s=0.05, horizon=30, latency=LatencyConfig("none")), prior=grid)
        start = np.array([1.0, 4.0, 0.0])
        nav.set_goal([11.0, 4.0, 0.0], start)
        if with_mover:         # at y = 4 at t = 2 s, 4 m ahead: where the robot would be at its top speed
            nav.selector.set_movers(np.array([[5.0, 0.8, 0.5, 0.0, 1.6, 0.1]]), time_s=0.0)
        _, rec = nav.compute_velocity_commands(start, stamp_s=0.0)
        top[with_mover] = float(np.max(rec.window.wheels.mean(axis=1)))
    cap = nav.mover_speed_cap_mps
    assert cap is not None and top[True] <= cap + 1e-9 and top[False] > cap + 0.2, (cap, top)


def test_the_jackal_lets_a_crossing_cylinder_pass_rather_than_race_it():
    """Closed loop, the laser and the tracker: a 0.5 m cylinder at 1.6 m/s crosses the route 5 m
    ahead just as the Jackal at speed would reach it. It slows and passes behind with room
    (without the speed cap it raced it and cleared it by 0.26 m, 0.74 m with it; fixed 10 ms
    latency, deterministic)."""
    from ddmpc.navigation.tasks import dynabarn_config

    grid = OccupancyGrid(np.zeros((140, 140), dtype=bool), 0.1, np.array([-2.0, -7.0]))
    cfg = dynabarn_config(latency=LatencyConfig("fixed", 0.01), time_limit_s=30.0)
    m = navigate(grid, [0, 0, 0], [10, 0], JACKAL, cfg,
                 movers=Movers.constant_velocity([[5.0, -4.9, 0.0, 1.6, 0.5]])).metrics
    assert m["success"] and m["movers"]["contact"] is None
    assert m["min_clearance_m"] > 0.5, m["min_clearance_m"]
