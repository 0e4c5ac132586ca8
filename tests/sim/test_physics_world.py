"""The physics plant with a world: the skid-steer Jackal, solid obstacles, contacts, the laser in
the scene, and navigation across a small BARN-format world."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")

from ddmpc.model import preset, twist_to_wheels  # noqa: E402
from ddmpc.perception import LASER_PRESETS, LaserWorld, cast_scan  # noqa: E402
from ddmpc.planning import from_ascii  # noqa: E402
from ddmpc.sim import PlantConfig  # noqa: E402
from ddmpc.sim.mujoco_plant import MujocoPlant, effective_track_m, steady_state  # noqa: E402
from ddmpc.sim.mujoco_scene import body_spec, merge_cells  # noqa: E402
from tests.worlds import corridor_barn_file  # noqa: E402

#: navigation, MuJoCo, Dask, subprocesses: seconds to minutes each; `make test-fast` leaves them out
pytestmark = pytest.mark.slow

JACKAL = preset("jackal")
PHYSICS = PlantConfig(model="mujoco")


def test_skid_steer_drives_straight_at_the_commanded_speed():
    speed, rate = steady_state(JACKAL, 1.5, 0.0)
    assert speed == pytest.approx(1.5, rel=0.01)
    assert abs(rate) < 0.01


@pytest.mark.parametrize("v, omega", [(0.0, 1.0), (0.0, 2.0), (1.0, 1.0)])
def test_skid_steer_scrubs_in_turns(v, omega):
    """A rigid four-wheeled skid-steer turns less than the unicycle of its track: with Coulomb
    friction and equal loads, the moments of the scrubbing wheels balance at a turn-rate ratio
    of b^2 / (a^2 + b^2) = 0.67 (half-track b = 0.188 m, half-wheelbase a = 0.131 m), and a
    contact that grips before it slides lowers it further. The tolerance is that band: the
    ratio must lie in [0.45, 0.70], and the speed must follow the command within 2 %."""
    speed, rate = steady_state(JACKAL, v, omega)
    ratio = rate / omega
    assert 0.45 <= ratio <= 0.70
    assert speed == pytest.approx(v, abs=0.02 * max(v, 0.5))


def test_the_two_wheeler_does_not_scrub():
    burger = preset("burger")
    assert effective_track_m(burger, PHYSICS) == pytest.approx(burger.wheel_base_m, rel=0.03)
    assert effective_track_m(JACKAL, PHYSICS) > 1.3 * JACKAL.wheel_base_m


def test_the_jackal_body_is_clearpaths():
    spec = body_spec(JACKAL)
    assert spec.drive == "skid_steer" and spec.mass_kg == 17.0
    assert spec.chassis_m[:2] == (0.508, 0.430)
    plant = MujocoPlant(JACKAL, PHYSICS, 0.05)
    assert plant.model.nu == 4
    total = sum(plant.model.body_mass)
    assert total == pytest.approx(17.0, rel=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_merged_cells_cover_the_grid_exactly(seed):
    occ = np.random.default_rng(seed).random((23, 17)) < 0.4
    cover = np.zeros(occ.shape, dtype=int)
    for i0, i1, j0, j1 in merge_cells(occ):
        cover[i0:i1, j0:j1] += 1
    assert np.array_equal(cover, occ.astype(int))        # every occupied cell once, nothing else
    assert len(merge_cells(np.ones((40, 40), dtype=bool))) == 1


def drive_into(world, start, speed=1.0, steps=60):
    plant = MujocoPlant(JACKAL, PHYSICS, 0.05, world=world)
    plant.reset(start)
    u = twist_to_wheels([speed, 0.0], JACKAL.wheel_base_m)
    for k in range(steps):
        plant.apply(u)
        if plant.pop_contacts():
            return plant, k
    return plant, None


def test_a_robot_driven_into_a_cylinder_collides_there():
    world = LaserWorld(np.array([[2.0, 0.0, 0.15]]))
    plant, step = drive_into(world, [0.0, 0.0, 0.0])
    assert step is not None
    first = plant.contacts[0]
    assert first.obstacle == "obstacle_0"
    # the chassis front (0.254 m ahead of the centre) meets the cylinder's face at x = 1.85 m
    assert first.x_m == pytest.approx(1.85, abs=0.02) and abs(first.y_m) < 0.02
    assert plant.state[0] == pytest.approx(1.85 - 0.254, abs=0.03)
    assert first.time_s == pytest.approx((step + 1) * 0.05, abs=0.05 + 1e-9)


def test_passing_beside_a_cylinder_is_no_collision():
    world = LaserWorld(np.array([[2.0, 0.40, 0.15]]))      # 0.40 - 0.15 > 0.215: clear of the body
    plant, step = drive_into(world, [0.0, 0.0, 0.0], steps=80)
    assert step is None and plant.contacts == [] and plant.state[0] > 3.0


def test_grid_cells_are_solid_boxes():
    grid = from_ascii("\n".join(["..........", "..........", ".....#....", "..........", ".........."]), 0.5)
    world = LaserWorld.from_grid(grid)
    centre = grid.cell_center((5, 2))
    plant, step = drive_into(world, [centre[0] - 1.5, centre[1], 0.0])
    assert step is not None and plant.contacts[0].obstacle.startswith("cells_")
    assert plant.contacts[0].x_m == pytest.approx(centre[0] - 0.25, abs=0.02)


def pitched(plant, pitch_deg):
    """Pitch the plant's body nose-down by ``pitch_deg`` about its own y axis."""
    half = 0.5 * math.radians(pitch_deg)
    w1, x1, y1, z1 = plant.data.qpos[3:7].copy()
    w2, x2, y2, z2 = math.cos(half), 0.0, math.sin(half), 0.0
    plant.data.qpos[3:7] = [w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2]
    return plant


def scene(border=True):
    rng = np.random.default_rng(3)
    circles = np.column_stack([rng.uniform(-4, 4, 25), rng.uniform(-4, 4, 25), np.full(25, 0.1)])
    circles = circles[np.hypot(circles[:, 0], circles[:, 1]) > 0.8]
    world = LaserWorld(circles, extent_m=(-5.0, 5.0, -5.0, 5.0) if border else None)
    laser = LASER_PRESETS["jackal"]
    plant = MujocoPlant(JACKAL, PHYSICS, 0.05, world=world, laser_mount_m=laser.mount_m)
    plant.reset([0.0, 0.0, 0.4])
    return world, laser, plant


@pytest.mark.parametrize("tilt_deg", [0.0, 1.5])
def test_physics_laser_matches_the_kinematic_laser(tilt_deg):
    """On a static scene, level or with the body pitched 1.5 degrees, the compiled cast in the
    scene matches MuJoCo's own ray cast, and both match the planar laser within a
    beam's resolution: each range equals the planar range of the same beam or of a neighbour
    within 1 cm (a beam that grazes a cylinder's edge may hit or miss), the tilt lengthening
    it by 1 / cos(tilt) at most."""
    world, laser, plant = scene()
    pitched(plant, tilt_deg)
    compiled = plant.scan(world, laser, 0.0).ranges_m
    exact = plant.scan(world, laser, 0.0, exact=True).ranges_m
    assert np.array_equal(np.isfinite(compiled), np.isfinite(exact))
    both = np.isfinite(compiled)
    assert both.sum() > 600                  # the border is seen all round
    # The compiled cast keeps the beams' untilted azimuths, off by up to 2e-4 rad at this tilt:
    # 0.6 mm across a cylinder 3 m away, a few mm of range on its flank, and a beam that grazes
    # an edge may hit in one cast and miss in the other (at most 1 % of the beams).
    diff = np.abs(compiled[both] - exact[both])
    assert np.mean(diff < 5e-4) >= 0.75       # without the tilt's 1 / cos(elevation): 53 %
    assert np.mean(diff > (1e-2 if tilt_deg else 1e-4)) <= (0.01 if tilt_deg else 0.0)
    planar = cast_scan(world, plant.state, laser).ranges_m
    slack = 0.01 + (1.0 / math.cos(math.radians(tilt_deg)) - 1.0) * exact
    near = np.min([np.abs(exact - np.roll(planar, shift)) for shift in (-1, 0, 1)], axis=0)
    assert np.mean(near[both] > slack[both] + 1e-9) <= (0.01 if tilt_deg else 0.0)


def test_a_laser_pitched_down_sees_the_floor():
    """Without a border, the beams ahead of a laser 0.25 m up pitched 3 degrees down meet the
    floor 0.25 / sin(3 deg) = 4.8 m out; level, they see nothing there."""
    world, laser, plant = scene(border=False)
    ahead = np.abs(laser.angles_rad()) < math.radians(2)
    free = ~np.isfinite(cast_scan(world, plant.state, laser).ranges_m) & ahead
    assert free.sum() >= 3
    pitched(plant, 3.0)
    _, rot = plant.laser_pose()
    height = plant.laser_pose()[0][2]
    for exact in (False, True):
        r = plant.scan(world, laser, 0.0, exact=exact).ranges_m[free]
        elevation = np.arcsin(plant.beam_directions(laser.angles_rad()[free])[:, 2])
        assert np.allclose(r, height / np.sin(-elevation), atol=2e-3)
        assert np.all((4.5 < r) & (r < 5.1))


#: a stated compute latency (10 ms, about an RTI tick with the laser here) instead of the measured
#: one: the outcome of a run must not depend on how loaded the machine is (a CI run under load
#: once timed out where an idle machine arrives)
STATED_LATENCY = ("--latency", "fixed", "--latency-s", "0.01")


def barn_file(tmp_path):
    """A small BARN-format world: a 6 m corridor of cylinders with a post in the middle."""
    return corridor_barn_file(tmp_path)


def test_a_short_barn_world_is_crossed_in_physics_with_the_laser(tmp_path):
    out = tmp_path / "m.json"
    proc = subprocess.run([sys.executable, "-m", "ddmpc", "navigate", "--map", str(barn_file(tmp_path)), "--world", "0",
                           "--sensing", "lidar", "--plant", "mujoco", *STATED_LATENCY, "--json", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(out.read_text())
    assert m["plant"] == "mujoco"
    assert m["success"] and not m["collided"] and m["contact"] is None
    assert m["replans"] >= 1             # the post was seen, not known


def test_render_of_a_navigation_needs_the_physics_plant(tmp_path):
    from ddmpc.adapters.cli import main

    code = main(["navigate", "--map", str(barn_file(tmp_path)), "--world", "0", "--render", str(tmp_path / "x.gif"),
                 "--quiet"])
    assert code == 2


@pytest.mark.parametrize("prior", [True, False], ids=["prior map", "no map"])
def test_the_burger_in_physics_drives_round_a_post_its_map_lacks(tmp_path, prior):
    """TurtleBot3 with its LDS-01 in physics: ``rooms.txt`` with a post that no map shows on the
    route the clear run drives (the kinematic test checks that it does), with the rooms as the
    prior map or with nothing known (a laser blind to the post drives into it); the laser sees the post (and
    the rooms), the route is re-planned, the goal is reached and the body never touches
    anything. Without a map the re-planned routes start beside walls: they once ran along a wall
    within the MPC's margin, and the robot stalled at a corner until the time ran out. It
    navigates on its odometry, which in physics drifts by 1-2 % of the path (the wheels slip).
    With the prior map each scan is matched to it: the robot truly arrives (within 15 cm).
    Without a map its own map is built in the odometry's frame: it arrives where it believes
    the goal is, truly within 0.5 m of it after 18 m (its 10 cm tolerance is beyond odometry
    alone), and the drift is reported. Without a map the route is found by exploring (dead ends
    are discovered on the way): the drive is 20-41 m and 140-360 s, depending on small
    differences (latencies from 0 to 30 ms were tried, all arrived, none touched), which is near the
    default limit (three times the route on the true map at cruise speed); the claim here is arrival
    without contact, not speed, so the limit is 600 s."""
    out = tmp_path / "m.json"
    maps = ["--prior-map", "examples/maps/rooms.txt"] if prior else []
    proc = subprocess.run([sys.executable, "-m", "ddmpc", "navigate", "--map", "examples/maps/rooms.txt",
                           "--sensing", "lidar", *maps, "--add-obstacle", "7.1,7.8,0.2", "--plant", "mujoco",
                           *STATED_LATENCY, "--time-limit", "600",
                           "--json", str(out), "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(out.read_text())
    assert (m["success"] or m["off_goal"]) and m["contact"] is None and m["replans"] >= 1, m
    assert m["goal_error_m"] < 0.5 and m["localisation"] == "odometry" and 0.0 < m["odometry_drift_m"] < 0.5, m
    if prior:
        assert m["success"] and m["goal_error_m"] < 0.15 and m["map_localisation"]["matches"] >= 10, m
    assert m["min_clearance_m"] > 0.0


def test_a_robot_pressed_against_a_post_keeps_a_bounded_contact_list():
    from ddmpc.sim.mujoco_plant import MAX_CONTACTS_KEPT

    world = LaserWorld(np.array([[1.0, 0.0, 0.15]]))
    plant = MujocoPlant(JACKAL, PHYSICS, 0.05, world=world)
    plant.reset([0.0, 0.0, 0.0])
    u = twist_to_wheels([0.5, 0.0], JACKAL.wheel_base_m)
    for _ in range(int(8.0 / 0.05)):          # 8 s, mostly pushing against the post
        plant.apply(u)
    assert plant.contact_steps > MAX_CONTACTS_KEPT
    assert len(plant.contacts) == MAX_CONTACTS_KEPT
    assert plant.state[0] < 1.0 - 0.15 - 0.254 + 0.03      # held by the post, not through it


def test_a_navigation_that_hits_a_post_in_physics_fails_with_the_contact(tmp_path):
    """Blind to the post (a 1 m laser that does not see it at the start, no re-planning, no
    obstacle constraints), the Jackal drives the first straight route into it: the run ends as
    a collision, with the contact's time and place."""
    out = tmp_path / "m.json"
    proc = subprocess.run([sys.executable, "-m", "ddmpc", "navigate", "--map", str(barn_file(tmp_path)), "--world", "0",
                           "--sensing", "lidar", "--lidar-range", "1", "--no-replan", "--no-obstacle-avoidance",
                           "--plant", "mujoco",
                           "--json", str(out), "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(out.read_text())
    assert m["collided"] and not m["success"]
    c = m["contact"]
    assert c["obstacle"].startswith("obstacle_") and abs(c["x_m"] - 2.0) < 0.2 and c["time_s"] > 0.5
    assert m["steps"] * 0.05 == pytest.approx(c["time_s"], abs=0.06)      # the run ended there
