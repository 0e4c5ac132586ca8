"""The MuJoCo plant against the unicycle, and a closed loop on it."""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("mujoco")

from ddmpc.config import load_scenario  # noqa: E402
from ddmpc.metrics import compute_metrics  # noqa: E402
from ddmpc.model import preset, twist_to_wheels  # noqa: E402
from ddmpc.runner import run_scenario  # noqa: E402
from ddmpc.sim import PlantConfig  # noqa: E402
from ddmpc.sim.mujoco_plant import MujocoPlant  # noqa: E402

#: navigation, MuJoCo, Dask, subprocesses: seconds to minutes each; `make test-fast` leaves them out
pytestmark = pytest.mark.slow

BURGER = preset("burger")


def steady_state(v, omega, settle=30, measure=20, dt=0.1):
    plant = MujocoPlant(BURGER, PlantConfig(model="mujoco"), dt)
    plant.reset([0.0, 0.0, 0.3])
    u = twist_to_wheels([v, omega], BURGER.wheel_base_m)
    for _ in range(settle):
        plant.apply(u)
    xs = [plant.state.copy()]
    for _ in range(measure):
        plant.apply(u)
        xs.append(plant.state.copy())
    xs = np.array(xs)
    speed = np.sum(np.hypot(*np.diff(xs[:, :2], axis=0).T)) / (measure * dt)
    rate = np.sum(np.diff(np.unwrap(xs[:, 2]))) / (measure * dt)
    return speed, rate, plant


def test_straight_line_matches_the_unicycle():
    speed, rate, plant = steady_state(0.2, 0.0)
    assert speed == pytest.approx(0.2, rel=0.02)
    assert abs(rate) < 0.01
    assert abs(plant.data.qpos[2] - BURGER.wheel_radius_m) < 0.002     # upright, on the floor


@pytest.mark.parametrize("v, omega", [(0.1, 1.0), (0.0, 2.0), (0.15, -0.8)])
def test_turn_matches_the_unicycle(v, omega):
    speed, rate, _ = steady_state(v, omega)
    assert rate == pytest.approx(omega, rel=0.02)
    assert speed == pytest.approx(abs(v), abs=0.02 * max(abs(v), 0.05))


@pytest.mark.parametrize("controller", ["lmpc", "nmpc-rti"])
def test_closed_loop_on_physics_tracks_the_sine(controller):
    scenario = load_scenario("sine")
    scenario = dataclasses.replace(scenario, plant=PlantConfig(model="mujoco"),
                                   controller={**scenario.controller, "type": controller})
    m = compute_metrics(run_scenario(scenario))
    assert m["solver_failures"] == 0
    assert m["rms_cross_track_error_m"] < 0.05
    assert m["final_position_error_m"] < 0.02


def test_offscreen_render_to_gif(tmp_path):
    """Rendering needs an offscreen GL (EGL here); the CLI sets MUJOCO_GL=egl in a fresh process."""
    import subprocess
    import sys

    out = tmp_path / "run.gif"
    proc = subprocess.run([sys.executable, "-m", "ddmpc", "run", "sine", "--plant", "mujoco", "--duration", "1",
                           "--render", str(out), "--quiet"], capture_output=True, text=True, timeout=300)
    if proc.returncode != 0 and "GL" in proc.stderr:
        pytest.skip(f"no offscreen GL here: {proc.stderr.strip().splitlines()[-1]}")
    assert proc.returncode == 0, proc.stderr
    from PIL import Image

    gif = Image.open(out)
    assert gif.n_frames == 10 and gif.size == (320, 240)
    gif.seek(5)
    frame = np.asarray(gif.convert("RGB"), dtype=float)
    assert frame.std() > 5.0          # a picture, not a blank frame


def test_render_needs_the_physics_plant(capsys):
    from ddmpc.adapters.cli import main

    assert main(["run", "sine", "--duration", "1", "--render", "x.gif", "--quiet"]) == 2
    assert "--render: needs the physics plant" in capsys.readouterr().err
