"""Navigation from the laser: re-planning, going round obstacles no map shows, ablations."""

import dataclasses

import numpy as np
import pytest

from ddmpc.model import preset
from ddmpc.navigation import NavConfig, SensingConfig, navigate
from ddmpc.navigation.tasks import barn_run, default_barn_file
from ddmpc.perception import LASER_PRESETS
from ddmpc.planning import from_ascii, load_barn, load_map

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


def test_an_added_obstacle_on_the_route_is_driven_round_in_reasonable_time(rooms):
    """``examples/maps/rooms.txt`` with a post on the route that the known map lacks: reached
    without contact, in at most 1.5 x the clear route's time, never stalled."""
    post = [[9.35, 5.0, 0.2]]     # on the route the 5 cm map plans (it hugs the inner wall)
    clear = _run(rooms, None, SensingConfig(mode="lidar"))
    m = _run(rooms, post, SensingConfig(mode="lidar"))
    assert clear["success"] and m["success"] and not m["collided"], m
    assert m["time_to_goal_s"] <= 1.5 * clear["time_to_goal_s"]
    assert m["min_clearance_m"] > 0.0 and m["replans"] >= 1
    # the re-planning is what goes round it: without it the robot drives into the post (the
    # MPC's constraints hold one obstacle per stage and circle, the nearest, and here that is
    # the wall beside the post; see the README)
    assert _run(rooms, post, SensingConfig(mode="lidar", replan=False))["collided"]


@pytest.mark.skipif(BARN_FILE is None, reason="../shared/datasets/barn not present")
def test_a_barn_world_from_the_laser_alone_and_it_needs_both_parts():
    """BARN world 37 with no map, as the challenge runs it: crossed without contact; with the
    obstacle constraints or the re-planning switched off the Jackal hits a cylinder (on all
    150 worlds: 98 % success with both, 66 % without re-planning, 35 % without the
    constraints; README)."""
    w = load_barn(BARN_FILE, 37)
    robot = preset("jackal")

    def run(**kw):
        run = barn_run(w, SensingConfig(mode="lidar", **kw))
        return navigate(w.grid, w.start_pose, w.goal_xy, robot, run.cfg).metrics

    m = run()
    assert m["success"] and not m["collided"] and m["replans"] >= 1
    assert m["scans"] > 100 and m["closest_scan_m"] < 1.0
    assert run(constraints=False)["collided"]
    assert run(replan=False)["collided"]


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
