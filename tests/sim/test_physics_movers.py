"""Moving obstacles in the physics plant: the movers as mocap bodies moved before every physics
step, their contacts with the chassis, the laser seeing them where they are at the scan's time,
and a navigation among them on the physics Jackal."""

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")

from ddmpc.model import preset  # noqa: E402
from ddmpc.navigation import SensingConfig, navigate  # noqa: E402
from ddmpc.navigation.tasks import barn_config, moving_world_fields  # noqa: E402
from ddmpc.perception import LASER_PRESETS, LaserWorld, cast_scan  # noqa: E402
from ddmpc.planning import Movers, OccupancyGrid  # noqa: E402
from ddmpc.sim import LatencyConfig, PlantConfig  # noqa: E402
from ddmpc.sim.mujoco_plant import MujocoPlant  # noqa: E402
from ddmpc.sim.mujoco_scene import body_spec, scene_mjcf  # noqa: E402

JACKAL = preset("jackal")
PHYSICS = PlantConfig(model="mujoco")
#: the Jackal chassis' half length (m): its front is this far ahead of its centre
HALF_LENGTH_M = 0.254


def test_a_world_without_movers_has_no_mocap_bodies():
    """Static worlds are the scene they were: no mover bodies, the same MJCF text."""
    circles = np.array([[2.0, 0.0, 0.15]])
    spec = body_spec(JACKAL)
    assert scene_mjcf(spec, LaserWorld(circles)) == scene_mjcf(spec, LaserWorld(circles, movers=Movers.none()))
    plant = MujocoPlant(JACKAL, PHYSICS, 0.05, world=LaserWorld(circles))
    assert plant.model.nmocap == 0 and plant.movers is None
    moving = MujocoPlant(JACKAL, PHYSICS, 0.05,
                         world=LaserWorld(circles, movers=Movers.constant_velocity([[3, 1, 0, 0, 0.2]] * 3)))
    assert moving.model.nmocap == 3 and moving.model.geom("mover_2").size[0] == pytest.approx(0.2)


def test_a_mover_driving_into_a_standing_jackal_is_a_contact_named_as_it_at_its_time():
    """A 0.2 m cylinder comes at 1 m/s along -x towards the Jackal standing at the origin (a
    static post off to the side, mover 0 being another, far one): its face meets the chassis'
    front (x = 0.254 m) at t = (2.979 - 0.2 - 0.254) / 1 = 2.525 s, mid-period. The first
    contact is mover 1's, there and then (within two physics steps: a mover moved once a period
    would touch 25 ms late), and the mover, which is not pushed, shoves the robot back."""
    movers = Movers.constant_velocity([[-8.0, 5.0, 0.0, 0.0, 0.3], [2.979, 0.0, -1.0, 0.0, 0.2]])
    world = LaserWorld(np.array([[0.0, 2.0, 0.15]]), movers=movers)
    plant = MujocoPlant(JACKAL, PHYSICS, 0.05, world=world)
    plant.reset([0.0, 0.0, 0.0])
    hit = None
    for k in range(80):
        plant.apply([0.0, 0.0])
        if hit is None and plant.pop_contacts():
            hit = k
    assert hit is not None
    first = plant.contacts[0]
    assert first.obstacle == "mover_1"
    assert first.time_s == pytest.approx((2.979 - 0.2 - HALF_LENGTH_M) / 1.0, abs=2 * plant.timestep_s + 1e-9)
    assert first.x_m == pytest.approx(HALF_LENGTH_M, abs=0.01) and abs(first.y_m) < 0.02
    assert plant.time_s == pytest.approx(80 * 0.05)
    # at 4 s the mover's face is at 2.979 - 0.2 - 4 = -1.221 m: the robot's front is there, the
    # soft contact pressed a few cm in (the braked wheels skid over the floor: 3.4 cm, measured)
    assert plant.state[0] + HALF_LENGTH_M < -1.221 + 0.05
    assert {c.obstacle for c in plant.contacts} == {"mover_1"}


def test_the_physics_laser_sees_a_mover_where_it_is_at_the_scans_time():
    """A 0.2 m cylinder crosses 2 m ahead of the standing Jackal at 1 m/s (-1 m at t = 0, 0 at
    1 s). After 20 periods (1 s) the beam straight ahead meets it 2 - 0.2 - 0.12 (the laser's
    mount) m out; cast as at 0.5 s it is not there. At both times the compiled cast and MuJoCo's
    own (``exact=True``, the mocap bodies moved to the scan's time) agree within a few mm, and
    both match the planar laser's cast at that time."""
    movers = Movers.constant_velocity([[2.0, -1.0, 0.0, 1.0, 0.2]])
    world = LaserWorld(np.array([[4.0, 1.5, 0.3]]), movers=movers)
    laser = LASER_PRESETS["jackal"]
    plant = MujocoPlant(JACKAL, PHYSICS, 0.05, world=world, laser_mount_m=laser.mount_m)
    plant.reset([0.0, 0.0, 0.0])
    for _ in range(20):
        plant.apply([0.0, 0.0])
    ahead = int(np.argmin(np.abs(laser.angles_rad())))
    for t_s, sees in ((plant.time_s, True), (0.5, False)):
        compiled = plant.scan(world, laser, t_s).ranges_m
        exact = plant.scan(world, laser, t_s, exact=True).ranges_m
        planar = cast_scan(world, plant.state, laser, t_s).ranges_m
        assert np.isfinite(compiled[ahead]) == sees and np.isfinite(exact[ahead]) == sees
        if sees:
            assert compiled[ahead] == pytest.approx(2.0 - 0.2 - laser.mount_m[0] - plant.state[0], abs=0.005)
        both = np.isfinite(compiled) & np.isfinite(exact)
        assert np.mean(np.isfinite(compiled) != np.isfinite(exact)) <= 0.01      # a grazing beam or two
        assert both.sum() > 20
        assert np.max(np.abs(compiled[both] - exact[both])) < 0.005
        near = np.isfinite(planar) & both
        assert np.max(np.abs(compiled[near] - planar[near])) < 0.01


@pytest.mark.slow
def test_a_navigation_among_movers_runs_in_physics_with_tracking():
    """The physics Jackal with its laser and the tracker drives 8 m along an empty room while a
    cylinder comes down across its path: the run completes on the physics plant, reports the
    movers (the tracker confirmed a track of it, within 0.3 m of the truth) and touches nothing."""
    grid = OccupancyGrid(np.zeros((120, 40), dtype=bool), 0.1, np.array([-1.0, -2.0]))
    movers = Movers.constant_velocity([[4.0, 1.8, 0.0, -0.6, 0.3]])
    cfg = barn_config(SensingConfig(mode="lidar", tracking=True), "mujoco", latency=LatencyConfig("none"),
                      time_limit_s=25.0, **moving_world_fields(JACKAL))
    result = navigate(grid, [0, 0, 0], [8, 0], JACKAL, cfg, movers=movers)
    m = result.metrics
    assert m["plant"] == "mujoco"
    assert m["movers"]["count"] == 1 and m["movers"]["tracking"]
    assert m["movers"]["tracks_born"] >= 1 and m["movers"]["position_error_m"]["median"] < 0.3
    assert m["contact"] is None and not m["collided"] and m["success"], m
    assert m["min_clearance_m"] > 0.0


@pytest.mark.slow
def test_a_blind_physics_jackal_is_hit_by_a_mover_and_the_run_ends_there():
    """Without the laser (the map only), the same crossing cylinder hits the physics Jackal: the
    run ends as a collision, its contact is the mover's, and the kinematic footprint check agrees
    that they were touching then."""
    grid = OccupancyGrid(np.zeros((120, 40), dtype=bool), 0.1, np.array([-1.0, -2.0]))
    movers = Movers.constant_velocity([[4.0, 1.8, 0.0, -0.6, 0.3]])
    cfg = barn_config("none", "mujoco", latency=LatencyConfig("none"), time_limit_s=20.0)
    hit = navigate(grid, [0, 0, 0], [9, 0], JACKAL, cfg, movers=movers)
    m = hit.metrics
    assert m["collided"] and not m["success"]
    assert m["contact"]["obstacle"] == "mover_0"
    assert m["steps"] * hit.run.dt_s == pytest.approx(m["contact"]["time_s"], abs=hit.run.dt_s + 1e-6)
    fp = hit.navigator.footprint
    t = m["contact"]["time_s"]
    assert fp.clearance_to_circles(hit.run.states[-1], movers.circles_at(t)) < 0.02


@pytest.mark.slow
def test_navigate_on_the_physics_plant_takes_movers(tmp_path):
    """``--add-mover`` with ``--plant mujoco`` runs (it was refused): the movers are reported."""
    from ddmpc.adapters.cli import main

    out = tmp_path / "m.json"
    assert main(["navigate", "--map", "examples/maps/rooms.txt", "--sensing", "lidar", "--add-mover", "2.5,1.5,0,0.3,0.3",
                 "--plant", "mujoco", "--time-limit", "2", "--latency", "none", "--quiet", "--json", str(out)]) == 0
    m = json.loads(out.read_text())
    assert m["plant"] == "mujoco" and m["movers"]["count"] == 1 and m["movers"]["tracking"]


_RENDER = """
import os, sys
os.environ["MUJOCO_GL"] = "egl"
import numpy as np
from ddmpc.model import preset
from ddmpc.perception import LaserWorld
from ddmpc.planning import Movers
from ddmpc.sim import PlantConfig
from ddmpc.sim.mujoco_plant import MujocoPlant
movers = Movers.constant_velocity([[1.0, -2.0, 0.0, 1.0, 0.3]])       # beside the robot at t = 2 s
plant = MujocoPlant(preset("jackal"), PlantConfig(model="mujoco"), 0.05, world=LaserWorld(np.zeros((0, 3)), movers=movers))
plant.reset([0.0, 0.0, 0.0])
counts = []
for _ in range(2):
    f = plant.render(320, 240).astype(int)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    counts.append(int(((r > 60) & (r > 2 * g) & (b > 1.5 * g)).sum()))      # the movers' magenta, lit or shaded
    for _ in range(40):
        plant.apply([0.0, 0.0])
print(*counts)
"""


@pytest.mark.slow
def test_the_3d_render_shows_the_movers_where_they_are():
    """The renderer draws the mocap bodies (magenta) where the plant moved them: out of the
    tracking camera's view at t = 0 (2 m off), beside the robot at 2 s."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _RENDER], capture_output=True, text=True, timeout=300)
    if proc.returncode != 0 and "GL" in proc.stderr:
        pytest.skip(f"no offscreen GL here: {proc.stderr.strip().splitlines()[-1]}")
    assert proc.returncode == 0, proc.stderr
    before, after = map(int, proc.stdout.split())
    assert before < 50 and after > 3000
