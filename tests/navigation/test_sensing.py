"""Navigation from the laser: re-planning, going round obstacles no map shows, ablations."""

import dataclasses
import math

import numpy as np
import pytest

from ddmpc.model import preset
from ddmpc.navigation import NavConfig, SensingConfig, navigate
from ddmpc.navigation.tasks import barn_run, default_barn_file
from ddmpc.perception import LASER_PRESETS
from ddmpc.planning import from_ascii, load_barn, load_map

#: navigation, MuJoCo, Dask, subprocesses: seconds to minutes each; `make test-fast` leaves them out
pytestmark = pytest.mark.slow

BARN_FILE = default_barn_file()
BURGER = preset("burger")
TWO_ROUTES = "\n".join([
    "##############",
    "#S..........G#",
    "#.##########.#",
    "#............#",
    "##############",
])


def _run(grid, extra, sensing, prior="same", **cfg_kw):
    cfg = NavConfig(sensing=sensing, **cfg_kw)
    start = np.array([*grid.cell_center(grid.start_cell), 0.0])
    return navigate(grid, start, grid.cell_center(grid.goal_cell), BURGER, cfg,
                    prior=grid if prior == "same" else prior, extra_obstacles=extra).metrics


def test_a_blocked_corridor_is_seen_and_the_robot_replans_round_by_the_other():
    """The map's short corridor is blocked in the world by a post the map lacks, beyond the
    laser's 2 m at the start: the robot sets off, sees it, re-plans by the long corridor and
    arrives without contact; without re-planning it stalls in front of the post."""
    grid = from_ascii(TWO_ROUTES, 1.0)
    post = [[7.0, 3.5, 0.45]]
    laser = dataclasses.replace(LASER_PRESETS["burger"], range_max_m=2.0)
    m = _run(grid, post, SensingConfig(mode="lidar", laser=laser))
    assert m["success"] and not m["collided"], m
    assert m["replans"] >= 1
    assert m["path_length_m"] > 15.0            # it went by the long corridor
    off = _run(grid, post, SensingConfig(mode="lidar", laser=laser, replan=False))
    assert not off["success"] and not off["collided"] and off["replans"] == 0


@pytest.fixture(scope="module")
def rooms():
    return load_map("examples/maps/rooms.txt")


def _path_distances_m(xy, path_xy):
    """For each point of ``xy`` ``(n, 2)``, its distance (m) to the nearest point of ``path_xy``."""
    return np.min(np.hypot(xy[:, None, 0] - path_xy[None, :, 0], xy[:, None, 1] - path_xy[None, :, 1]), axis=1)


#: a post on the diagonal the clear run drives through the middle room (the run with the
#: laser re-plans and without it follows the first plan; both drive here)
ROOMS_POST = np.array([7.1, 7.8, 0.2])


def test_an_added_obstacle_on_the_route_is_driven_round_in_reasonable_time(rooms):
    """``examples/maps/rooms.txt`` with a post on the route the clear run drives, that the
    known map lacks: the robot sees it and goes round it, so its run differs from the clear
    one (by more than 0.3 m), passes the post within 0.5 m of its surface without contact, and
    arrives in at most 1.5 x the clear run's time; without re-planning it stops in front of
    the post, without contact, and does not arrive."""
    post = ROOMS_POST
    start = np.array([*rooms.cell_center(rooms.start_cell), 0.0])
    goal = rooms.cell_center(rooms.goal_cell)

    def drive(extra, **sensing):
        return navigate(rooms, start, goal, BURGER, NavConfig(sensing=SensingConfig(mode="lidar", **sensing)),
                        prior=rooms, extra_obstacles=extra)

    clear = drive(None)
    assert clear.metrics["success"]
    clear_xy = clear.run.states[:, :2]
    assert np.min(np.hypot(*(clear_xy - post[:2]).T)) < post[2]          # the clear run drives through it
    m = drive([post])
    xy = m.run.states[:, :2]
    assert m.metrics["success"] and not m.metrics["collided"], m.metrics
    assert m.metrics["min_clearance_m"] > 0.0 and m.metrics["replans"] >= 1
    assert m.metrics["time_to_goal_s"] <= 1.5 * clear.metrics["time_to_goal_s"]
    assert np.max(_path_distances_m(xy, clear_xy)) > 0.3                 # it went another way ...
    assert np.min(np.hypot(*(xy - post[:2]).T)) - post[2] < 0.5            # ... round the post
    # the re-planning is what goes round it: without it the MPC's constraints hold the robot
    # short of the post (before the blind zone was fixed it drove into it)
    off = _run(rooms, [post], SensingConfig(mode="lidar", replan=False),
               time_limit_s=1.5 * clear.metrics["time_to_goal_s"])
    assert not off["success"] and not off["collided"] and off["replans"] == 0, off


@pytest.mark.skipif(BARN_FILE is None, reason="../shared/datasets/barn not present")
def test_a_barn_world_from_the_laser_alone_and_it_needs_both_parts():
    """BARN world 37 with no map, as the challenge runs it: crossed without contact; with the
    obstacle constraints switched off the Jackal hits a cylinder, and with the re-planning
    switched off it does not get across (the constraints hold it short of the cylinders on
    the stale route until the time runs out; before the laser's blind zone was fixed it drove
    into one). On all 150 worlds: 98 % success with both, 66 % without re-planning, 35 %
    without the constraints (measured before the blind-zone fix; docs)."""
    w = load_barn(BARN_FILE, 37)
    robot = preset("jackal")

    def run(**kw):
        run = barn_run(w, SensingConfig(mode="lidar", **kw))
        return navigate(w.grid, w.start_pose, w.goal_xy, robot, run.cfg).metrics

    m = run()
    assert m["success"] and not m["collided"] and m["replans"] >= 1
    assert m["scans"] > 100 and m["closest_scan_m"] < 1.0
    assert run(constraints=False)["collided"]
    off = run(replan=False)
    assert not off["success"] and off["replans"] == 0


def test_the_animation_shows_the_map_as_it_grew(tmp_path):
    """``--animate`` with the laser draws the robot's map at each instant: the first frame knows
    less of the world than the last (more of it is no longer the unknown grey)."""
    from PIL import Image

    from ddmpc.adapters.cli import main

    m = tmp_path / "map.txt"
    m.write_text(TWO_ROUTES + "\n")
    gif = tmp_path / "nav.gif"
    assert main(["navigate", "--map", str(m), "--cell-size", "0.5", "--sensing", "lidar", "--lidar-range", "2",
                 "--animate", str(gif), "--quiet"]) == 0
    im = Image.open(gif)
    assert im.n_frames > 10

    def grey_fraction(frame: int) -> float:
        im.seek(frame)
        px = np.asarray(im.convert("L"), dtype=int)
        return float(np.mean(np.abs(px - 0.8 * 255 * 0.85 - 255 * 0.15) < 6))    # the unknown grey over white

    assert grey_fraction(0) > grey_fraction(im.n_frames - 1) + 0.02


def test_each_robot_senses_with_its_own_laser_and_another_is_an_explicit_choice():
    """The robot presets carry their lasers; with no laser given sensing uses the robot's own,
    another robot's laser is refused unless asked for, and a robot without one must be given
    one."""
    from ddmpc.model import PRESETS

    for name, robot in PRESETS.items():
        assert robot.laser is None or robot.laser in LASER_PRESETS, name
    lidar = SensingConfig(mode="lidar")
    assert lidar.laser_for(BURGER) == LASER_PRESETS["burger"]
    assert lidar.laser_for(preset("jackal")) == LASER_PRESETS["jackal"]
    assert lidar.laser_for(preset("waffle")).mount_m == (-0.064, 0.0)
    with pytest.raises(ValueError, match="^sensing.laser: the tiago has no laser of its own"):
        lidar.laser_for(preset("tiago"))
    jackal_on_burger = SensingConfig(mode="lidar", laser=LASER_PRESETS["jackal"])
    with pytest.raises(ValueError, match="^sensing.laser: 'jackal' is not the burger's own laser"):
        jackal_on_burger.laser_for(BURGER)
    chosen = dataclasses.replace(jackal_on_burger, other_laser=True)
    assert chosen.laser_for(BURGER) == LASER_PRESETS["jackal"]
    shorter = dataclasses.replace(LASER_PRESETS["burger"], range_max_m=2.0)     # its own, changed
    assert SensingConfig(mode="lidar", laser=shorter).laser_for(BURGER) is shorter
    # the simulator's run senses with it (and refuses the mismatch by name)
    grid = from_ascii(TWO_ROUTES, 1.0)
    assert _run(grid, None, lidar, time_limit_s=0.5)["sensing"]["laser"] == "burger"
    with pytest.raises(ValueError, match="^sensing.laser:"):
        _run(grid, None, jackal_on_burger, time_limit_s=0.5)


def _held_off_clearance_m(points, centre_xy, radius_m: float, body_m: float, bearings_rad) -> float:
    """The least clearance (m) to a circle ``centre_xy``, ``radius_m`` of a robot circle of
    ``body_m`` coming in along each of ``bearings_rad`` (from the circle's centre) until the
    MPC's constraints stop it: its centre kept ``disc + body_m`` from each of ``points``
    ``(k, 3)`` ``[x, y, disc]``."""
    worst = math.inf
    for phi in bearings_rad:
        u = np.array([math.cos(phi), math.sin(phi)])
        lo, hi = 0.0, 1.0               # bisect the distance from the centre where it is stopped
        for _ in range(40):
            t = 0.5 * (lo + hi)
            c = np.asarray(centre_xy) + t * u
            if np.all(np.hypot(*(points[:, :2] - c).T) >= points[:, 2] + body_m):
                hi = t
            else:
                lo = t
        worst = min(worst, hi - radius_m - body_m)
    return worst


@pytest.mark.parametrize("centre", [(2.0, 0.0), (2.013, 0.021), (2.031, 0.037), (2.04, 0.01)])
def test_the_return_discs_cover_the_surface_between_returns(centre):
    """A BARN cylinder (7.5 cm) seen by the Jackal's laser from 1 m: the MPC avoids one point
    per map cell (the mean of its returns, 5 cm apart). A footprint circle of the Jackal held
    off those points by its radius alone would reach 5-10 mm into the cylinder between them;
    held off the default return discs it keeps clear of the whole lit surface (the bearings
    between the outermost returns). Fails with ``return_radius_m`` 0."""
    from ddmpc.navigation import Navigator
    from ddmpc.navigation.tasks import task_config
    from ddmpc.perception import LaserWorld, cast_scan

    jackal, r = preset("jackal"), 0.075
    nav = Navigator(jackal, task_config("default", jackal, sensing=SensingConfig(mode="lidar")))
    laser = LASER_PRESETS["jackal"]
    world = LaserWorld(np.array([[*centre, r]]))
    pose = np.array([centre[0] - 1.0 - laser.mount_m[0], centre[1] + 0.1, 0.0])
    for k in range(5):
        nav.observe_scan(cast_scan(world, pose, laser, 0.05 * k), pose, 0.05 * k)
    points = nav.selector.circles            # the MPC's obstacles, before the footprint's growth
    bearings = np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]) % (2 * math.pi)
    assert len(points) >= 3 and np.all(np.abs(bearings - math.pi) < math.pi / 2)    # the lit side
    body = nav.footprint.radius_m
    assert _held_off_clearance_m(points, centre, r, body, np.linspace(bearings.min(), bearings.max(), 200)) > 0.0


@pytest.mark.skipif(BARN_FILE is None, reason="../shared/datasets/barn not present")
def test_the_mpc_is_handed_only_what_the_laser_has_seen():
    """BARN world 37 with no map and the Jackal's laser cut to 3 m (its 10 m covers the whole
    field from the start): at every tick each obstacle circle the MPC is handed lies within
    the laser's range of where some scan so far was taken, and the MPC is handed some. The
    MPC given the true cylinders (or the map's before they were seen) fails this."""
    w = load_barn(BARN_FILE, 37)
    laser = dataclasses.replace(LASER_PRESETS["jackal"], range_max_m=3.0)
    run = barn_run(w, SensingConfig(mode="lidar", laser=laser, other_laser=True))

    class Watch:
        origins, handed, unseen = [], 0, []

        def start(self, ctx):
            self.pc = ctx["perceiver"]

        def step(self, t_s, info):
            scan = self.pc.last_scan
            if not self.origins or not np.array_equal(scan.origin(), self.origins[-1]):
                self.origins.append(scan.origin())
            c = self.pc.selector.circles
            if not len(c):
                return
            o = np.array(self.origins)
            d = np.min(np.hypot(c[:, None, 0] - o[None, :, 0], c[:, None, 1] - o[None, :, 1]), axis=1) - c[:, 2]
            self.handed = max(self.handed, len(c))
            if np.any(d > laser.range_max_m + 0.05):
                self.unseen.append((t_s, float(d.max())))

    watch = Watch()
    m = navigate(w.grid, w.start_pose, w.goal_xy, run.robot, run.cfg, observer=watch).metrics
    assert m["success"], m
    assert watch.handed > 0 and not watch.unseen, watch.unseen[:5]
