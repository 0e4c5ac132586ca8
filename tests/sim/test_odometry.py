"""The robot's odometry: wheel encoders and a gyro, integrated, drifting for the reasons a real
robot's does (wheel radius, slip, gyro bias and noise, a skid-steer's scrub), and what
navigation does with it (the map in the odometry frame, the judge on the true pose)."""

import dataclasses

import numpy as np
import pytest

from ddmpc.model import preset, wrap_angle
from ddmpc.navigation import NavConfig, navigate
from ddmpc.sim import ClosedLoop, PlantConfig
from ddmpc.sim.odometry import Odometry, heading_change_rad, wheel_travel_from_poses
from ddmpc.sim.plants import make_plant

BURGER = preset("burger")
JACKAL = preset("jackal")
EXACT_GYRO = {"gyro_bias_std_rad_s": 0.0, "gyro_noise_rad_s_rthz": 0.0}


def drive(plant, commands, seed=1):
    """Reset at a turned pose and apply ``commands`` ``[(u (2,), steps), ...]``."""
    plant.reset([0.5, -0.2, 2.9], seed=seed)
    for u, n in commands:
        for _ in range(n):
            plant.apply(u)
    return plant


#: forward, a left arc, a right arc, a turn in place through +-pi (the heading wraps)
CURVY = [([0.2, 0.2], 40), ([0.1, 0.2], 60), ([0.22, 0.12], 60), ([-0.15, 0.15], 50)]


@pytest.mark.parametrize("heading", ["gyro", "wheels"])
def test_exact_sensors_give_the_true_pose(heading):
    """With a nominal robot, no slip and an exact gyro, the odometry is the truth to 1 mm and
    1 mrad after a curvy 23 s drive (integrated at each step's mid heading, as it must: at the
    step's start heading the error is 6 mm)."""
    plant = drive(make_plant(BURGER, PlantConfig(odometry_heading=heading, **EXACT_GYRO), 0.1, localisation="odometry"), CURVY)
    pos, ang = plant.odometry_drift
    assert pos < 1e-3 and ang < 1e-3, (pos, ang)
    assert np.allclose(plant.measure(), plant.odometry.pose)


def test_a_wheel_larger_than_nominal_makes_the_odometry_count_short():
    """Wheels 4 % larger than the driver thinks: the encoders count 1 / 1.04 of the true path."""
    plant = make_plant(BURGER, PlantConfig(wheel_radius_scale=1.04, **EXACT_GYRO), 0.1, localisation="odometry")
    plant.reset([0, 0, 0], seed=1)
    xs = [plant.state.copy()]
    for u, n in CURVY[:3]:
        for _ in range(n):
            plant.apply(u)
            xs.append(plant.state.copy())
    true_path = np.sum(np.hypot(*np.diff(np.array(xs)[:, :2], axis=0).T))
    assert plant.odometry.distance_m == pytest.approx(true_path / 1.04, rel=2e-3)


def test_the_gyro_bias_turns_the_odometry_at_its_rate():
    """Standing still for 50 s the heading drifts by the run's drawn bias x 50 s (and not at all
    with the truth); the bias is drawn from its seed, so a second reset redraws the same one."""
    cfg = PlantConfig(gyro_bias_std_rad_s=0.002, gyro_noise_rad_s_rthz=0.0)
    plant = drive(make_plant(BURGER, cfg, 0.1, localisation="odometry"), [([0.0, 0.0], 500)], seed=3)
    bias = plant.odometry.bias_rad_s
    assert abs(bias) > 1e-5
    assert wrap_angle(plant.odometry.pose[2] - plant.state[2]) == pytest.approx(bias * 50.0, rel=1e-6)
    plant.reset([0, 0, 0], seed=3)
    assert plant.odometry.bias_rad_s == bias
    plant.reset([0, 0, 0], seed=4)
    assert plant.odometry.bias_rad_s != bias


def test_the_gyro_noise_is_an_angle_random_walk():
    """The heading error's spread after T s is density x sqrt(T) (200 seeded runs, within 15 %)."""
    cfg = PlantConfig(gyro_bias_std_rad_s=0.0, gyro_noise_rad_s_rthz=1e-3)
    errs = []
    for seed in range(200):
        plant = drive(make_plant(BURGER, cfg, 0.1, localisation="odometry"), [([0.1, 0.12], 100)], seed=seed)
        errs.append(wrap_angle(plant.odometry.pose[2] - plant.state[2]))
    assert np.std(errs) == pytest.approx(1e-3 * np.sqrt(10.0), rel=0.15)


def test_truth_runs_are_unchanged_by_the_odometry_and_odometry_runs_are_seeded():
    """The odometry draws from its own stream: a run on the true pose is bit-identical whatever
    the gyro's parameters, and an odometry run repeats exactly with its seed."""
    noisy = {"measurement_noise_std": (0.01, 0.01, 0.01), "wheel_slip_std": 0.05}

    def states(localisation, **gyro):
        plant = drive(make_plant(BURGER, PlantConfig(**noisy, **gyro), 0.1, localisation=localisation), CURVY)
        return plant.state.copy(), plant.measure()

    a = states("truth", gyro_bias_std_rad_s=0.0, gyro_noise_rad_s_rthz=0.0)      # a gyro that draws nothing
    b = states("truth", gyro_bias_std_rad_s=0.05, gyro_noise_rad_s_rthz=0.05)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    c, d = states("odometry"), states("odometry")
    assert np.array_equal(c[1], d[1]) and not np.allclose(c[1], a[1], atol=1e-3)


def test_slip_makes_the_encoders_count_more_than_the_ground():
    """A slipping wheel turns further than the ground moves: the odometry's path is longer than
    the true one."""
    plant = make_plant(BURGER, PlantConfig(wheel_slip_std=0.1, **EXACT_GYRO), 0.1, localisation="odometry")
    plant.reset([0, 0, 0], seed=2)
    xs = [plant.state.copy()]
    for _ in range(100):
        plant.apply([0.2, 0.2])
        xs.append(plant.state.copy())
    true_path = np.sum(np.hypot(*np.diff(np.array(xs)[:, :2], axis=0).T))
    assert plant.odometry.distance_m > 1.03 * true_path


def test_wheel_travel_and_heading_change_of_an_arc():
    """The pieces: an arc of radius 1 m through 90 deg in 20 pieces: the wheels of a 0.5 m track
    roll (pi / 2) (1 -+ 0.25) m; the heading change unwraps across +-pi."""
    h = 0.75 * np.pi + np.linspace(0.0, np.pi / 2, 21)        # heading through pi
    poses = np.column_stack([np.sin(h) - np.sin(h[0]), np.cos(h[0]) - np.cos(h), wrap_angle(h)])
    travel = wheel_travel_from_poses(poses[0], poses[1:], 0.5)
    assert travel == pytest.approx([np.pi / 2 * 0.75, np.pi / 2 * 1.25], rel=2e-3)
    assert heading_change_rad(poses[0], poses[1:]) == pytest.approx(np.pi / 2)


def test_the_compiled_travel_and_turn_is_the_numpy_definition():
    """The plant's compiled pass (``travel_and_turn``) against the two numpy definitions, on
    random walks with turns of up to 3 rad a piece (wrapped) and on one piece."""
    from ddmpc.sim.kernels import travel_and_turn

    rng = np.random.default_rng(3)
    for k in (1, 2, 7, 40):
        start = rng.normal(size=3)
        steps = rng.normal(size=(k, 3)) * [0.1, 0.1, 1.5]
        poses = start + np.cumsum(steps, axis=0)
        poses[:, 2] = wrap_angle(poses[:, 2])
        left, right, turn = travel_and_turn(start, poses, 0.4)
        np.testing.assert_allclose([left, right], wheel_travel_from_poses(start, poses, 0.4), rtol=0, atol=1e-12)
        assert turn == pytest.approx(heading_change_rad(start, poses), abs=1e-12)


def test_odometry_refuses_an_unknown_heading_source_by_name():
    with pytest.raises(ValueError, match="plant.odometry_heading"):
        PlantConfig(odometry_heading="compass")
    with pytest.raises(ValueError, match="plant.gyro_bias_std_rad_s"):
        PlantConfig(gyro_bias_std_rad_s=-1.0)
    with pytest.raises(ValueError, match="navigation.localisation"):
        NavConfig(localisation="gps")
    with pytest.raises(ValueError, match="odometry.heading"):
        Odometry(0.2, heading="compass")


@pytest.mark.slow
def test_a_skid_steer_needs_the_gyro_for_its_heading():
    """The physics Jackal scrubs in turns: the wheels alone over-count its turn by far (its
    wheel speeds differ by more than its body turns), so encoder-only odometry is off by
    tens of degrees after half a turn in place; with the gyro (exact here) it is within 1 deg,
    the encoders still giving the distance (a straight 1 m within 2 %)."""
    pytest.importorskip("mujoco")
    spin = [([-0.3, 0.3], 30)]
    for heading, lo, hi in (("wheels", 0.3, np.inf), ("gyro", 0.0, np.radians(1.0))):
        cfg = PlantConfig(model="mujoco", odometry_heading=heading, **EXACT_GYRO)
        plant = drive(make_plant(JACKAL, cfg, 0.1, localisation="odometry"), spin)
        _, ang = plant.odometry_drift
        assert lo <= ang <= hi, (heading, ang)
    plant = make_plant(JACKAL, PlantConfig(model="mujoco", **EXACT_GYRO), 0.1, localisation="odometry")
    plant.reset([0, 0, 0], seed=0)
    for _ in range(30):
        plant.apply([0.5, 0.5])
    true_m = float(np.hypot(*plant.state[:2]))
    assert true_m > 1.0
    assert plant.odometry.distance_m == pytest.approx(true_m, rel=0.02)


def test_the_closed_loop_feeds_the_controller_its_localisation():
    """The loop's measured poses are the odometry's with localisation='odometry' (drifting under
    a biased gyro), the truth's by default."""
    from ddmpc.config import load_scenario
    from ddmpc.runner import build_controller, build_tracking

    sc = load_scenario("sine")
    cfg = PlantConfig(gyro_bias_std_rad_s=0.02, gyro_noise_rad_s_rthz=0.0)
    runs = {}
    for loc in ("truth", "odometry"):
        loop = ClosedLoop(sc.robot, build_controller(sc.controller, sc.robot, sc.dt_s), build_tracking(sc),
                          np.array(sc.initial_state), 10.0, cfg,
                          localisation=loc)
        runs[loc] = loop.run(seed=0)
    t, o = runs["truth"], runs["odometry"]
    assert np.allclose(t.measured, t.states[:-1])
    gap = np.hypot(*(o.measured[:, :2] - o.states[:-1, :2]).T)
    assert gap[0] == 0.0 and gap[-1] > 0.01


@pytest.mark.slow
def test_the_judge_looks_at_the_true_pose():
    """An open floor with a goal 6 m ahead, the laser on, a badly biased gyro (seed 1 draws
    about 0.011 rad/s: a broken IMU): the robot believes it arrived; truly it is far off, so
    the run is not a success but 'off_goal'. With the truth the same run succeeds."""
    from ddmpc.navigation import SensingConfig
    from ddmpc.planning import OccupancyGrid

    grid = OccupancyGrid(np.zeros((100, 100), dtype=bool), 0.1, origin_m=(-2.0, -5.0))
    start, goal = np.array([0.0, 0.0, 0.0]), np.array([6.0, 0.0])
    bad = PlantConfig(gyro_bias_std_rad_s=0.02, gyro_noise_rad_s_rthz=0.0)
    cfg = NavConfig(plant=bad, sensing=SensingConfig(mode="lidar"), localisation="odometry")
    biased = navigate(grid, start, goal, BURGER, cfg, seed=1).metrics
    assert biased["odometry_heading_drift_rad"] > 0.2, biased
    assert not biased["collided"]
    assert not biased["success"] and biased["off_goal"] and biased["goal_error_m"] > 0.25, biased
    clear = navigate(grid, start, goal, BURGER, dataclasses.replace(cfg, localisation="truth"), seed=1).metrics
    assert clear["success"] and not clear["off_goal"] and clear["goal_error_m"] < 0.1, clear


@pytest.mark.slow
def test_with_a_known_map_the_laser_keeps_the_robot_on_it():
    """rooms.txt known as a prior map, the laser on, a gyro with a bad bias (seed 1 draws about
    0.011 rad/s): matching each scan to the map keeps the stack's pose within 5 cm of the truth
    and the robot reaches the goal (truly), although its odometry drifted by more than 0.5 m;
    with the matching off the same run does not succeed (the odometry alone)."""
    from ddmpc.navigation import SensingConfig
    from ddmpc.planning import load_map

    rooms = load_map("examples/maps/rooms.txt")
    start = np.array([*rooms.cell_center(rooms.start_cell), 0.0])
    goal = rooms.cell_center(rooms.goal_cell)
    cfg = NavConfig(plant=PlantConfig(gyro_bias_std_rad_s=0.02), sensing=SensingConfig(mode="lidar"))
    on = navigate(rooms, start, goal, BURGER, cfg, seed=1, prior=rooms).metrics
    assert on["odometry_drift_m"] > 0.5 and on["map_localisation"]["matches"] > 100, on
    assert on["success"] and on["pose_error_m"] < 0.05 and on["goal_error_m"] < 0.15, on
    off = navigate(rooms, start, goal, BURGER, dataclasses.replace(cfg, map_localisation=False), seed=1,
                   prior=rooms).metrics
    assert off["map_localisation"] is None and not off["success"], off


def test_the_encoders_do_not_count_a_push():
    """Process noise pushes the robot (1 cm a step): the encoders count the wheels, not the
    push, so the odometry misses it and falls behind the truth (about 1 cm x sqrt(steps))."""
    cfg = PlantConfig(process_noise_std=(0.01, 0.01, 0.0), **EXACT_GYRO)
    plant = drive(make_plant(BURGER, cfg, 0.1, localisation="odometry"), [([0.1, 0.1], 100)], seed=4)
    assert plant.odometry_drift[0] > 0.03, plant.odometry_drift


@pytest.mark.slow
def test_a_benchmarks_referee_ends_the_run_on_the_true_pose():
    """An open floor, the goal 6 m ahead, a referee at 1 m (BARN's rule), the robot's own arrival
    at 0.5 m, a badly biased gyro (seed 1): the run ends, a success, the moment the true pose is
    within 1 m (a referee on the robot's belief ends it where the robot is truly farther off)."""
    from ddmpc.navigation import SensingConfig
    from ddmpc.planning import OccupancyGrid

    grid = OccupancyGrid(np.zeros((100, 100), dtype=bool), 0.1, origin_m=(-2.0, -5.0))
    cfg = NavConfig(plant=PlantConfig(gyro_bias_std_rad_s=0.02, gyro_noise_rad_s_rthz=0.0),
                    sensing=SensingConfig(mode="lidar"), goal_judge_m=1.0, goal_tolerance_m=0.5, arrival_radius_m=0.5)
    r = navigate(grid, np.zeros(3), np.array([6.0, 0.0]), BURGER, cfg, seed=1)
    m = r.metrics
    assert m["success"] and 0.9 < m["goal_error_m"] <= 1.0, m
