import numpy as np
import pytest

from ddmpc.model import preset
from ddmpc.sim import KinematicPlant, PlantConfig

BURGER = preset("burger")


def test_delay_shifts_commands_by_k_steps():
    plant = KinematicPlant(BURGER, PlantConfig(delay_steps=2, accel_limit=False), 0.1)
    plant.reset([0, 0, 0])
    achieved = [plant.apply([0.1, 0.1])[0] for _ in range(4)]
    assert achieved == [0.0, 0.0, 0.1, 0.1]


def test_saturation_and_acceleration_limit():
    plant = KinematicPlant(BURGER, PlantConfig(), 0.1)
    plant.reset([0, 0, 0])
    w = plant.apply([1.0, -1.0])
    np.testing.assert_allclose(w, [0.2, -0.2])           # 2 m/s^2 for 0.1 s
    for _ in range(5):
        w = plant.apply([1.0, -1.0])
    np.testing.assert_allclose(w, [0.22, -0.22])         # saturated


def test_noise_is_seeded():
    cfg = PlantConfig(measurement_noise_std=(0.01, 0.01, 0.01), process_noise_std=(0.001, 0.001, 0.0))
    runs = []
    for seed in (5, 5, 6):
        plant = KinematicPlant(BURGER, cfg, 0.1)
        plant.reset([0, 0, 0], seed=seed)
        runs.append([np.r_[plant.apply([0.1, 0.12]), plant.measure()] for _ in range(10)])
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])


def test_geometry_mismatch_changes_the_turn_rate():
    turn = {}
    for scale in (1.0, 1.1):
        plant = KinematicPlant(BURGER, PlantConfig(wheel_base_scale=scale, accel_limit=False), 0.1)
        plant.reset([0, 0, 0])
        for _ in range(10):
            plant.apply([-0.05, 0.05])
        turn[scale] = plant.state[2]
    assert turn[1.1] == pytest.approx(turn[1.0] / 1.1, rel=1e-9)


def test_bad_plant_config_names_the_field():
    with pytest.raises(ValueError, match="plant.delay_steps"):
        PlantConfig(delay_steps=-1)
    with pytest.raises(ValueError, match="plant.measurement_noise_std"):
        PlantConfig(measurement_noise_std=(0.0, float("nan"), 0.0))


def test_the_step_record_carries_each_part_of_the_tick():
    from ddmpc.config import load_scenario
    from ddmpc.runner import build_loop

    run = build_loop(load_scenario("sine", {"duration_s": 2.0, "controller": {"type": "nmpc-rti"}})).run()
    parts = run.window_time_s + run.supervise_time_s + run.solve_time_s
    assert np.all(run.window_time_s > 0) and np.all(run.plant_time_s > 0)
    assert np.all(parts <= run.step_time_s + 1e-9)                       # the robot's tick holds its parts
    assert np.all(run.step_time_s + run.plant_time_s + run.check_time_s <= run.tick_time_s + 1e-9)


@pytest.mark.slow
def test_compiled_kernels_are_cached_on_disk_for_the_next_process(tmp_path):
    """By its effect: the first process compiles (cache misses), the second loads (hits, no misses)."""
    import json
    import os
    import subprocess
    import sys

    code = ("import json; from ddmpc.reference import PathTracking, LineReference; "
            "from ddmpc.reference import kernels as k; PathTracking(LineReference([0, 0], 0, 0.1, 1.0), 0.1, 0.16); "
            "print(json.dumps([sum(k.path_window.stats.cache_hits.values()), "
            "sum(k.path_window.stats.cache_misses.values())]))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = [json.loads(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                     check=True, timeout=300).stdout) for _ in range(2)]
    assert out[0][1] > 0                    # compiled in the first process
    assert out[1][0] > 0 and out[1][1] == 0  # loaded from the disk cache in the second


@pytest.mark.parametrize("accel_limit", [True, False])
def test_compiled_plant_substeps_equal_rk4_step(accel_limit):
    from ddmpc.model import preset, rk4_step, wrap_angle
    from ddmpc.sim.plant import KinematicPlant, PlantConfig

    robot = preset("burger")
    plant = KinematicPlant(robot, PlantConfig(substeps=5, accel_limit=accel_limit), 0.1)
    plant.reset([0.2, -0.1, 3.0], seed=0)
    rng = np.random.default_rng(4)
    state, wheels = np.array([0.2, -0.1, 3.0]), np.zeros(2)
    h, max_change = 0.1 / 5, robot.max_wheel_accel_mps2 * 0.1 / 5
    for _ in range(30):
        cmd = rng.uniform(-0.22, 0.22, 2)
        plant.apply(cmd)
        for _ in range(5):
            wheels = wheels + np.clip(cmd - wheels, -max_change, max_change) if accel_limit else cmd
            state = rk4_step(state, wheels, h, robot.wheel_base_m)
        state[2] = wrap_angle(state[2])
        np.testing.assert_allclose(plant.state, state, atol=1e-12)
        np.testing.assert_allclose(plant.wheels, wheels, atol=1e-12)
