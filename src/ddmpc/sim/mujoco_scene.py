"""MJCF text of the physics scenes: a robot body and the world's obstacles as solid geometry.

Two robot bodies, both driven by wheel-rate velocity actuators whose torque is limited:

* ``two_wheel`` (TurtleBot3, TIAGo's base): two driven wheels and a frictionless caster, a
  unicycle in all but inertia and traction (steady state within 1-2 % of it).
* ``skid_steer`` (the Jackal): four driven wheels, the two on each side driven by that side's
  command, on a 17 kg chassis. It turns by scrubbing its wheels sideways across the ground,
  so a turn-rate command yields less turn than a unicycle of the same track would, and the
  shortfall grows with the scrub. The controllers keep their differential-drive model; that
  mismatch is the point of the plant.

Contacts are filtered by bit masks: the wheels touch the floor only, the chassis touches the
obstacles only, and an obstacle touches the chassis (MuJoCo pairs two geoms when
``contype`` of one and ``conaffinity`` of the other share a bit). A contact between the chassis
and an obstacle is a collision.

The world (:class:`~ddmpc.perception.LaserWorld`): its circles become upright cylinders, the
occupied cells of a grid without circles become boxes (runs of cells merged into rectangles,
so a 200 x 200 room map is a few hundred boxes, not 40 000), and its border becomes four walls.
Its movers (:attr:`~ddmpc.perception.LaserWorld.movers`) become mocap bodies, ``mover_<i>``, an
upright cylinder each with the obstacles' contact bits: kinematic bodies the plant moves to
where they are before every physics step, which push the robot and are not pushed (MuJoCo
pairs no static or mocap geom with another: a mover crossing a wall or a mover touches
nothing). A world without movers has none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ddmpc.model import RobotParams

__all__ = ["BodySpec", "body_spec", "robot_mjcf", "scene_mjcf", "merge_cells", "MAX_OBSTACLE_GEOMS",
           "OBSTACLE_HEIGHT_M", "ROBOT_GROUP", "MOVER_PREFIX"]

#: the most static obstacle pieces a physics scene may have (a bound on the model's size)
MAX_OBSTACLE_GEOMS = 50_000
#: height of every obstacle (m): above any laser of the presets
OBSTACLE_HEIGHT_M = 1.0

#: the name of mover i's body and geom is this prefix and i
MOVER_PREFIX = "mover_"
#: the geom group of the robot's own geoms (a laser does not see them)
ROBOT_GROUP = 1
# contact bits: floor-wheel pairs on bit 0, chassis-obstacle pairs on bit 1
_FLOOR, _OBSTACLE = 1, 2


@dataclass(frozen=True)
class BodySpec:
    """The physical robot. Lengths in m, masses in kg, torques in N m.

    drive : 'two_wheel' or 'skid_steer'.
    track_m : distance between the left and right wheels' centres.
    wheelbase_m : distance between front and rear axles (skid_steer).
    chassis_m : ``(length, width, height)`` of the chassis box; ``chassis_z_m`` its bottom.
    max_torque_nm : stall torque of each wheel's motor.
    friction : wheel-ground Coulomb friction coefficient.
    laser_height_m : height of the laser above the ground.
    max_wheel_rate_radps : the wheels' top rate (sizes the velocity servos' gain).
    armature_kgm2 : the motor's rotor inertia reflected through its gearbox, at the wheel.
    timestep_s : the physics step: 2 ms for a 1 kg two-wheeler on 3 cm wheels; the 17 kg Jackal's
        steady state is the same at 5 ms as at 2 ms (within 1 %, measured), and 2.5 times cheaper.
    """

    drive: str
    wheel_radius_m: float
    track_m: float
    wheelbase_m: float
    mass_kg: float
    wheel_mass_kg: float
    chassis_m: tuple[float, float, float]
    chassis_z_m: float
    max_torque_nm: float
    friction: float
    laser_height_m: float
    max_wheel_rate_radps: float
    armature_kgm2: float = 0.0
    timestep_s: float = 0.002


def body_spec(robot: RobotParams, wheel_base_scale: float = 1.0, wheel_radius_scale: float = 1.0) -> BodySpec:
    """The physical robot of a preset (the Jackal: Clearpath's figures), or a two-wheeled body
    with ``robot``'s geometry; the scales model a geometry mismatch."""
    r = robot.wheel_radius_m * wheel_radius_scale
    track = robot.wheel_base_m * wheel_base_scale
    if robot.name == "jackal":
        # 17 kg, wheelbase 0.262 m, chassis 0.508 x 0.430 x 0.16 m from 4 cm up; the laser 0.25 m up.
        # A turn in place scrubs every wheel sideways: the motors must push mu m g x the wheels'
        # lever (0.23 m) / their arm (0.19 m), about 40 N a wheel, 4 N m at the rim, on top of
        # accelerating the robot and the rotors; 12 N m stalls. The gearbox's reflected rotor
        # inertia (0.1 kg m^2 at the wheel) matters: without it the stiff servo and the scrubbing
        # contacts chatter, the wheels hop, and the turn rate halves (measured).
        return BodySpec("skid_steer", r, track, 0.262, 17.0, 0.6, (0.508, 0.430, 0.16), 0.04, 12.0, 0.8, 0.25,
                        robot.max_wheel_speed_mps / robot.wheel_radius_m, 0.1, 0.005)
    # a TurtleBot3-like body: the torque accelerates it at its wheel acceleration limit x 1.5
    # (the motors, not traction, limit acceleration; more only spins the wheels)
    # (the motors, not traction, limit acceleration; more only spins the wheels). The chassis is
    # the square inscribed in the footprint circle, so a contact is a footprint overlap.
    mass = 1.0 + 2 * 0.05
    torque = 1.5 * mass * robot.max_wheel_accel_mps2 * r / 2.0
    side = math.sqrt(2.0) * robot.footprint_radius_m
    return BodySpec("two_wheel", r, track, 0.0, mass, 0.05, (side, side, 0.14), max(0.25 * r, 0.005), torque, 1.0,
                    0.17 if robot.name == "burger" else 0.2, robot.max_wheel_speed_mps / robot.wheel_radius_m)


def _wheel(name: str, x: float, y: float, spec: BodySpec) -> str:
    return (f'      <body name="wheel_{name}" pos="{x:.6f} {y:.6f} 0">\n'
            f'        <joint name="{name}" type="hinge" axis="0 1 0" damping="0.0001" armature="{spec.armature_kgm2}"/>\n'
            f'        <geom name="wheel_{name}" type="sphere" size="{spec.wheel_radius_m:.6f}" mass="{spec.wheel_mass_kg}"'
            f' rgba="0.1 0.1 0.1 1" group="{ROBOT_GROUP}" contype="{_FLOOR}" conaffinity="{_FLOOR}"/>\n'
            f'      </body>\n')


def robot_mjcf(spec: BodySpec, laser_mount_m: tuple[float, float] = (0.0, 0.0)) -> tuple[str, str]:
    """The robot's ``<body>`` (at the origin, its wheels' axle height up) and its
    ``<actuator>`` entries. Wheels are spheres: a point contact, as a tyre's patch, without
    the edge scrub of a cylinder's contact."""
    r = spec.wheel_radius_m
    half = 0.5 * spec.track_m
    length, width, height = spec.chassis_m
    mass = spec.mass_kg - (4 if spec.drive == "skid_steer" else 2) * spec.wheel_mass_kg
    cz = spec.chassis_z_m + 0.5 * height - r          # the box's centre, relative to the axles
    ballast_x = 0.0 if spec.drive == "skid_steer" else -0.3 * length
    # the skid-steer's mass is its chassis box's (a yaw inertia ten times a point mass's: with
    # less, the scrubbing wheels stick and slip in turns); a two-wheeler's sits on its caster
    ballast = 0.0 if spec.drive == "skid_steer" else 0.9
    body = [f'    <body name="chassis" pos="0 0 {r:.6f}">\n',
            '      <freejoint name="root"/>\n',
            f'      <camera name="track" mode="trackcom" pos="{-3 * length:.3f} {-3 * length:.3f} {3 * length:.3f}"'
            ' xyaxes="1 -1 0 0.5 0.5 1"/>\n',
            f'      <geom name="chassis" type="box" size="{0.5 * length:.6f} {0.5 * width:.6f} {0.5 * height:.6f}"'
            f' pos="0 0 {cz:.6f}" mass="{(1 - ballast) * mass:.4f}" rgba="0.95 0.75 0.1 1" group="{ROBOT_GROUP}"'
            f' contype="{_OBSTACLE}" conaffinity="{_OBSTACLE}"/>\n',
            f'      <site name="laser" pos="{laser_mount_m[0]:.6f} {laser_mount_m[1]:.6f} {spec.laser_height_m - r:.6f}"'
            ' size="0.02" rgba="0.1 0.3 0.9 1"/>\n']
    if ballast > 0:     # most of a two-wheeler's mass sits behind its axle: it rests on its caster
        body.append(f'      <geom name="ballast" type="sphere" size="{0.25 * min(length, width):.6f}" pos="{ballast_x:.6f} 0 '
                    f'{cz:.6f}" mass="{ballast * mass:.4f}" group="{ROBOT_GROUP}" contype="0" conaffinity="0"'
                    ' rgba="0.3 0.3 0.3 1"/>\n')
    if spec.drive == "skid_steer":
        a = 0.5 * spec.wheelbase_m
        wheels = {"left_front": (a, half), "left_rear": (-a, half), "right_front": (a, -half), "right_rear": (-a, -half)}
    else:
        wheels = {"left": (0.0, half), "right": (0.0, -half)}
        caster_r = 0.25 * r
        body.append(f'      <geom name="caster" type="sphere" size="{caster_r:.6f}" pos="{-0.45 * length:.6f} 0 '
                    f'{caster_r - r:.6f}" mass="0.01" condim="1" priority="1" friction="0 0 0" group="{ROBOT_GROUP}"'
                    f' contype="{_FLOOR}" conaffinity="{_FLOOR}"/>\n')
    body += [_wheel(n, x, y, spec) for n, (x, y) in wheels.items()]
    body.append("    </body>\n")
    # stiff velocity servos: little speed droop under load, until the torque limit
    kv = 20.0 * spec.max_torque_nm / spec.max_wheel_rate_radps
    act = [f'    <velocity name="{n}" joint="{n}" kv="{kv:.6f}" forcelimited="true"'
           f' forcerange="-{spec.max_torque_nm:.6f} {spec.max_torque_nm:.6f}"/>\n' for n in wheels]
    return "".join(body), "".join(act)


def merge_cells(occupied: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Occupied cells merged into rectangles ``(i0, i1, j0, j1)`` (half-open cell ranges) that
    cover them exactly: runs along j in each row i, and equal runs of consecutive rows joined."""
    occ = np.asarray(occupied, dtype=bool)
    boxes = []
    open_runs: dict[tuple[int, int], int] = {}      # (j0, j1) -> first row
    for i in range(occ.shape[0] + 1):
        runs = set()
        if i < occ.shape[0]:
            padded = np.concatenate([[False], occ[i], [False]]).astype(np.int8)
            edges = np.flatnonzero(np.diff(padded))
            runs = set(zip(edges[0::2].tolist(), edges[1::2].tolist()))
        for run in list(open_runs):
            if run not in runs:
                boxes.append((open_runs.pop(run), i, run[0], run[1]))
        for run in runs:
            open_runs.setdefault(run, i)
    return boxes


def _obstacles_mjcf(world) -> list[str]:
    h = OBSTACLE_HEIGHT_M
    solid = f'contype="{_OBSTACLE}" conaffinity="{_OBSTACLE}"'
    attrs = f'{solid} rgba="0.55 0.35 0.25 1"'
    geoms = [f'    <geom name="obstacle_{k}" type="cylinder" size="{r:.6f} {0.5 * h}" pos="{x:.6f} {y:.6f} {0.5 * h}" {attrs}/>\n'
             for k, (x, y, r) in enumerate(np.asarray(world.circles, dtype=float).reshape(-1, 3))]
    if world.occupied is not None and np.any(world.occupied):
        c = world.cell_size_m
        gx, gy = world.origin_m
        for k, (i0, i1, j0, j1) in enumerate(merge_cells(world.occupied)):
            if len(geoms) >= MAX_OBSTACLE_GEOMS:
                raise ValueError(f"plant.model: the map needs more than {MAX_OBSTACLE_GEOMS} boxes for the physics plant")
            geoms.append(f'    <geom name="cells_{k}" type="box" size="{0.5 * (i1 - i0) * c:.6f} {0.5 * (j1 - j0) * c:.6f} '
                         f'{0.5 * h}" pos="{gx + 0.5 * (i0 + i1) * c:.6f} {gy + 0.5 * (j0 + j1) * c:.6f} {0.5 * h}" {attrs}/>\n')
    if len(geoms) > MAX_OBSTACLE_GEOMS:
        raise ValueError(f"plant.model: the world has more than {MAX_OBSTACLE_GEOMS} obstacles for the physics plant")
    if world.extent_m is not None:
        x0, x1, y0, y1 = world.extent_m
        t = 0.05
        for name, (x, y, sx, sy) in {"wall_west": (x0 - t, 0.5 * (y0 + y1), t, 0.5 * (y1 - y0) + 2 * t),
                                     "wall_east": (x1 + t, 0.5 * (y0 + y1), t, 0.5 * (y1 - y0) + 2 * t),
                                     "wall_south": (0.5 * (x0 + x1), y0 - t, 0.5 * (x1 - x0), t),
                                     "wall_north": (0.5 * (x0 + x1), y1 + t, 0.5 * (x1 - x0), t)}.items():
            geoms.append(f'    <geom name="{name}" type="box" size="{sx:.6f} {sy:.6f} {0.5 * h}" '
                         f'pos="{x:.6f} {y:.6f} {0.5 * h}" {solid} rgba="0.6 0.6 0.6 0.3"/>\n')
    return geoms


def _movers_mjcf(world) -> list[str]:
    """The world's movers as mocap bodies where they are at time 0 (none without movers)."""
    if not getattr(world, "moving", False):
        return []
    h = OBSTACLE_HEIGHT_M
    return [f'    <body name="{MOVER_PREFIX}{i}" mocap="true" pos="{x:.6f} {y:.6f} {0.5 * h}">\n'
            f'      <geom name="{MOVER_PREFIX}{i}" type="cylinder" size="{r:.6f} {0.5 * h}" contype="{_OBSTACLE}"'
            f' conaffinity="{_OBSTACLE}" rgba="0.85 0.2 0.6 1"/>\n'
            '    </body>\n'
            for i, (x, y, r) in enumerate(np.asarray(world.movers.circles_at(0.0), dtype=float).reshape(-1, 3))]


def scene_mjcf(spec: BodySpec, world=None, timestep_s: float = 0.002,
               laser_mount_m: tuple[float, float] = (0.0, 0.0), floor_half_m: float = 50.0) -> str:
    """The whole scene: floor, light, the robot, and ``world``'s obstacles and movers (a
    :class:`~ddmpc.perception.LaserWorld`, or None for an empty floor)."""
    body, actuators = robot_mjcf(spec, laser_mount_m)
    obstacles = _obstacles_mjcf(world) + _movers_mjcf(world) if world is not None else []
    return f"""<mujoco model="ddmpc_{spec.drive}">
  <option timestep="{timestep_s}" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <default>
    <geom friction="{spec.friction} 0.005 0.0001"/>
  </default>
  <visual>
    <global offwidth="960" offheight="720"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.85 0.85 0.85" rgb2="0.7 0.7 0.7"/>
    <material name="grid" texture="grid" texrepeat="{floor_half_m:.0f} {floor_half_m:.0f}"/>
  </asset>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="{floor_half_m} {floor_half_m} 0.1" material="grid"
          contype="{_FLOOR}" conaffinity="{_FLOOR}"/>
{body}{"".join(obstacles)}  </worldbody>
  <actuator>
{actuators}  </actuator>
</mujoco>
"""
