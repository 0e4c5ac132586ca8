"""A physics plant: the robot in MuJoCo, driven by wheel-speed commands, among solid obstacles.

The scene (:mod:`ddmpc.sim.mujoco_scene`): a two-wheeled TurtleBot3-like body, or the Jackal's
four-wheeled skid-steer body, on a free joint, with velocity actuators whose torque is
limited (unlimited torque flips the chassis), and the world's obstacles as static geometry.
Details that matter, found while measuring the two-wheeled body:

* the caster's contact has priority and ``condim`` 1, otherwise it takes the floor's friction
  and brakes the turn;
* the wheels' contacts are spheres with elliptic friction cones and ``impratio`` 10: cylinder
  wheels scrub in turns. With these, steady-state speed and turn rate match the unicycle within
  1-2 % (tested). The skid-steer body scrubs by design (measured in its test).

It implements the same :class:`~ddmpc.sim.plant.Plant` contract as the kinematic plant, so
every controller, scenario and metric works on it unchanged. Each physics step's contacts
between the chassis and an obstacle are recorded (:attr:`MujocoPlant.contacts`), and
:meth:`MujocoPlant.scan` casts a laser in the scene from its mounted, tilting pose. A world's
movers are mocap bodies moved, before every physics step, to where they are at that step's
time (the plant's clock: :attr:`MujocoPlant.time_s`); a chassis contact with one is a
collision (``obstacle`` ``mover_<i>``), and the laser sees them where they are at the scan's
time. Needs the ``mujoco`` extra.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ddmpc.model import RobotParams, wrap_angle
from ddmpc.sim.mujoco_scene import MOVER_PREFIX, ROBOT_GROUP, body_spec, scene_mjcf
from ddmpc.sim.plant import Plant, PlantConfig

__all__ = ["MujocoPlant", "Contact", "steady_state", "effective_track_m", "MAX_CONTACTS_KEPT"]

#: contacts kept in :attr:`MujocoPlant.contacts` (a long-running sim pushed against a wall touches
#: in every physics step; later ones are counted in ``contact_steps`` only)
MAX_CONTACTS_KEPT = 1000


@dataclass(frozen=True)
class Contact:
    """A touch of the chassis on an obstacle: when (s), where (world ``x_m``, ``y_m``), what."""

    time_s: float
    x_m: float
    y_m: float
    obstacle: str


class MujocoPlant(Plant):
    """The robot simulated by MuJoCo; commands are wheel rim speeds for the nominal radius.

    ``world``: a :class:`~ddmpc.perception.LaserWorld` whose circles, cells and border become
    solid obstacles and whose movers move in the scene (None: an empty floor).
    ``laser_mount_m``: where the laser site sits on the chassis ``(x, y)``. ``timestep_s``: the
    physics step (default: the body's, see :class:`~ddmpc.sim.mujoco_scene.BodySpec`)."""

    def __init__(self, robot: RobotParams, config: PlantConfig, dt_s: float, timestep_s: float | None = None,
                 world=None, laser_mount_m=(0.0, 0.0), localisation: str = "truth") -> None:
        super().__init__(robot, config, dt_s, localisation)
        import mujoco

        self._mj = mujoco
        self.spec = body_spec(robot, config.wheel_base_scale, config.wheel_radius_scale)
        if timestep_s is None:
            timestep_s = self.spec.timestep_s
        extent = getattr(world, "extent_m", None)
        floor = 50.0 if extent is None else max(50.0, *(abs(v) + 5.0 for v in extent))
        self.model = mujoco.MjModel.from_xml_string(scene_mjcf(self.spec, world, timestep_s, tuple(laser_mount_m),
                                                               floor_half_m=floor))
        self.data = mujoco.MjData(self.model)
        self._steps = max(1, int(round(dt_s / timestep_s)))
        self.timestep_s = timestep_s
        self._r_nominal = robot.wheel_radius_m
        self._r_true = robot.wheel_radius_m * config.wheel_radius_scale
        names = [self.model.actuator(i).name for i in range(self.model.nu)]
        # which command drives each actuator (0 left, 1 right), and each side's wheel joints
        self._side = np.array([0 if n.startswith("left") else 1 for n in names])
        dof = np.array([self.model.joint(n).dofadr[0] for n in names])
        self._dofs = (dof[self._side == 0], dof[self._side == 1])
        # each side's wheel angles, what its encoders count (the odometry's travel)
        qadr = np.array([self.model.joint(n).qposadr[0] for n in names])
        self._angles = (qadr[self._side == 0], qadr[self._side == 1])
        self._angles_start = np.zeros(2)
        self._chassis = self.model.geom("chassis").id
        self._chassis_body = self.model.body("chassis").id
        self._laser_site = self.model.site("laser").id
        self._floor = self.model.geom("floor").id
        self._seen_groups = np.array([g != ROBOT_GROUP for g in range(6)], dtype=np.uint8)
        #: the chassis' contacts with obstacles since the last reset, one per physics step (the
        #: first MAX_CONTACTS_KEPT), and how many steps had one
        self.contacts: list[Contact] = []
        self.contact_steps = 0
        self._new_contacts = 0
        self._t_s = 0.0
        #: the world's movers (a :class:`~ddmpc.planning.Movers`), None if nothing moves, and the
        #: index of each one's mocap body in ``data.mocap_pos``
        self.movers = world.movers if getattr(world, "moving", False) else None
        if self.movers is not None:
            self._mocap = np.array([self.model.body(f"{MOVER_PREFIX}{i}").mocapid[0] for i in range(len(self.movers))])

    @property
    def time_s(self) -> float:
        """The simulated time (s) since the last reset: the start of the next control period (the
        loop's clock, ``periods x dt_s``)."""
        return self._step * self.dt_s

    def _move_movers(self, t_s: float) -> None:
        """Put the movers' mocap bodies where the movers are at ``t_s``."""
        xy = self.movers.circles_at(t_s)[:, :2]
        self.data.mocap_pos[self._mocap, :2] = xy

    @property
    def state(self) -> np.ndarray:
        q = self.data.qpos
        w, x, y, z = q[3:7]
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return np.array([q[0], q[1], yaw])

    def _place(self, state):
        self._mj.mj_resetData(self.model, self.data)
        if self.movers is not None:
            self._move_movers(0.0)
        self.data.qpos[0:3] = [state[0], state[1], self._r_true]
        self.data.qpos[3:7] = [math.cos(0.5 * state[2]), 0.0, 0.0, math.sin(0.5 * state[2])]
        self._mj.mj_forward(self.model, self.data)
        self.contacts = []
        self.contact_steps = 0
        self._new_contacts = 0
        self._t_s = 0.0

    def _perturb(self, delta):
        s = self.state + delta
        self.data.qpos[0:2] = s[:2]
        yaw = wrap_angle(s[2])
        self.data.qpos[3:7] = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
        self._mj.mj_forward(self.model, self.data)

    def render(self, width: int = 320, height: int = 240, camera="track", scene_callback=None) -> np.ndarray:
        """An RGB frame ``(height, width, 3)`` from ``camera`` (a name, or an ``MjvCamera``);
        ``scene_callback(scene)`` may add decorations (rays, the path). Offscreen rendering
        needs ``MUJOCO_GL=egl`` (or ``osmesa``) set before mujoco is imported."""
        key = (width, height)
        if getattr(self, "_renderer_key", None) != key:
            self._renderer = self._mj.Renderer(self.model, height, width)
            self._renderer_key = key
        self._renderer.update_scene(self.data, camera=camera)
        if scene_callback is not None:
            scene_callback(self._renderer.scene)
        return self._renderer.render().copy()

    def _chassis_contacts(self) -> np.ndarray:
        """Indices into ``data.contact`` of the contacts the chassis is in (only obstacles can
        touch it: the contact bits keep it off the floor)."""
        g = self.data.contact.geom[: self.data.ncon]
        return np.flatnonzero((g == self._chassis).any(axis=1))

    def _obstacle_of(self, k: int) -> int:
        """The geom that is not the chassis in contact ``k``."""
        a, b = self.data.contact.geom[k]
        return int(b if a == self._chassis else a)

    def touching(self) -> list[int]:
        """Ids of the obstacle geoms the chassis touches now."""
        return [self._obstacle_of(k) for k in self._chassis_contacts()]

    def pop_contacts(self) -> int:
        """How many steps with a new contact since the last call (the loop's collision check)."""
        n, self._new_contacts = self._new_contacts, 0
        return n

    def _wheel_angles(self) -> np.ndarray:
        """Each side's mean wheel angle ``(2,)`` (rad, unbounded: a hinge's angle accumulates)."""
        q = self.data.qpos
        return np.array([np.mean(q[self._angles[0]]), np.mean(q[self._angles[1]])])

    def _wheel_travel_m(self, start):
        # the encoders count the wheels' turning, for the nominal radius: a scrubbing skid-steer's
        # wheels turn further than its body goes
        return (self._wheel_angles() - self._angles_start) * self._r_nominal

    def _advance(self, targets):
        self._angles_start = self._wheel_angles()
        # poses every few physics steps (about 10 ms apart) for the kinematic collision check
        every = max(1, self._steps // 10)
        path = []
        m, d, step, chassis = self.model, self.data, self._mj.mj_step, self._chassis
        i, start_s = 0, 0.0
        movers, t0 = self.movers, self.time_s
        for duration_s, target in targets:
            # The command is a rim speed for the nominal radius: the motor turns at target / r_nominal
            # (the radius scale was applied by the base class to the rim speed, so undo it here).
            rate = np.asarray(target) / self.config.wheel_radius_scale / self._r_nominal
            self.data.ctrl[:] = rate[self._side]
            start_s += duration_s
            # the physics steps up to this part's end (rounded: a part shorter than half a step has none)
            end = self._steps if start_s >= self.dt_s - 1e-9 else min(self._steps, int(round(start_s / self.timestep_s)))
            while i < end:
                if movers is not None:      # where they are at this physics step's time
                    self._move_movers(t0 + i * self.timestep_s)
                step(m, d)
                n = d.ncon      # every physics step: a brush shorter than a control period still counts
                if n and (d.contact.geom[:n] == chassis).any():
                    self._record_contact(self._t_s + (i + 1) * self.timestep_s)
                if (i + 1) % every == 0 or i == self._steps - 1:
                    path.append(self.state)
                i += 1
        self._t_s += self._steps * self.timestep_s
        if movers is not None:              # and where they are at the period's end (a scan, a frame)
            self._move_movers(t0 + self.dt_s)
        self.substep_states = np.array(path)
        qv = d.qvel
        return np.array([np.mean(qv[self._dofs[0]]), np.mean(qv[self._dofs[1]])]) * self._r_true

    def _record_contact(self, t_s: float) -> None:
        self._new_contacts += 1
        self.contact_steps += 1
        if len(self.contacts) >= MAX_CONTACTS_KEPT:
            return
        c = self.data.contact
        k = int(self._chassis_contacts()[0])
        self.contacts.append(Contact(t_s, float(c.pos[k][0]), float(c.pos[k][1]), self.model.geom(self._obstacle_of(k)).name))

    def laser_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The laser's world position ``(3,)`` and orientation ``(3, 3)`` (columns: its axes)."""
        # a physics step leaves the positions of its start: bring them to the pose it ended at
        self._mj.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self._laser_site].copy(), self.data.site_xmat[self._laser_site].reshape(3, 3).copy()

    def beam_directions(self, angles_rad) -> np.ndarray:
        """World unit vectors ``(n, 3)`` of beams at ``angles_rad`` in the laser's tilted plane."""
        _, rot = self.laser_pose()
        a = np.asarray(angles_rad, dtype=float)
        return (rot @ np.vstack([np.cos(a), np.sin(a), np.zeros_like(a)])).T

    def ray_ranges(self, angles_rad, range_max_m: float, time_s: float | None = None) -> np.ndarray:
        """Ranges (m, ``inf``: no return) of beams at ``angles_rad`` cast by MuJoCo
        (``mj_multiRay``) against every geom of the scene but the robot's, the floor included:
        the exact reference for :meth:`scan`. ``time_s``: the movers are put where they are
        then first (None: where the last physics step left them)."""
        if self.movers is not None and time_s is not None:
            self._move_movers(time_s)
        pos, _ = self.laser_pose()
        vec = np.ascontiguousarray(self.beam_directions(angles_rad)).reshape(-1)
        n = len(vec) // 3
        geomid = np.zeros(n, dtype=np.int32)
        dist = np.zeros(n)
        self._mj.mj_multiRay(self.model, self.data, pos, vec, self._seen_groups, 1, -1, geomid, dist, None, n,
                             float(range_max_m))
        dist[(geomid < 0) | (dist < 0) | (dist > range_max_m)] = np.inf
        return dist

    def scan(self, world, laser, time_s: float, rng=None, exact: bool = False):
        """A scan from the laser's mounted pose in the scene: it moves and tilts with the body.

        The default cast is compiled: the planar cast from the laser's position along its
        heading (:func:`~ddmpc.perception.planar_ranges`; every obstacle is an upright
        prism, so a beam meets it at the planar distance over the cosine of its elevation),
        then each beam's own elevation: it meets the floor first if it is pitched down enough,
        and passes over the obstacles if it climbs above them. The beams' azimuths are the
        untilted ones, an error of the order of the tilt squared (0.2 mm at 5 m for a 0.5 degree
        tilt). It is 20-40 times faster than ``mj_multiRay`` on a BARN world; ``exact=True``
        uses ``mj_multiRay`` (:meth:`ray_ranges`). Movers are cast where they are at ``time_s``
        (``world.at(time_s)``; the mocap bodies moved there for ``mj_multiRay``)."""
        from ddmpc.perception import Scan, measured_ranges, planar_ranges
        from ddmpc.sim.mujoco_scene import OBSTACLE_HEIGHT_M

        angles = laser.angles_rad()
        if exact:
            ranges = self.ray_ranges(angles, laser.range_max_m, time_s)
        else:
            pos, rot = self.laser_pose()
            heading = math.atan2(rot[1, 0], rot[0, 0])
            planar = (planar_ranges(world.at(time_s), pos[:2], heading, laser) if world is not None
                      else np.full(laser.beams, np.inf))
            dz = self.beam_directions(angles)[:, 2]
            flat = np.sqrt(np.maximum(1.0 - dz * dz, 1e-12))
            ranges = planar / flat
            with np.errstate(divide="ignore", invalid="ignore"):
                over = pos[2] + ranges * dz > OBSTACLE_HEIGHT_M           # climbs above the obstacles
                ranges = np.where(over, np.inf, ranges)
                floor = np.where(dz < -1e-9, -pos[2] / dz, np.inf)        # pitched down: the floor
            ranges = np.minimum(ranges, floor)
            ranges[ranges > laser.range_max_m] = np.inf
        return Scan(measured_ranges(ranges, laser, rng), angles, self.state.copy(), float(time_s), laser)


def steady_state(robot: RobotParams, v_mps: float, omega_radps: float, config: PlantConfig | None = None,
                 dt_s: float = 0.05, settle_s: float = 2.0, measure_s: float = 2.0) -> tuple[float, float]:
    """Speed (m/s) and turn rate (rad/s) the physics robot settles at under the wheel speeds of
    the unicycle command ``(v_mps, omega_radps)`` for its nominal track, on an empty floor."""
    from ddmpc.model import twist_to_wheels

    plant = MujocoPlant(robot, config or PlantConfig(model="mujoco"), dt_s)
    plant.reset([0.0, 0.0, 0.0])
    u = twist_to_wheels([v_mps, omega_radps], robot.wheel_base_m)
    for _ in range(int(round(settle_s / dt_s))):
        plant.apply(u)
    xs = [plant.state.copy()]
    for _ in range(int(round(measure_s / dt_s))):
        plant.apply(u)
        xs.append(plant.state.copy())
    xs = np.array(xs)
    speed = float(np.sum(np.hypot(*np.diff(xs[:, :2], axis=0).T)) / measure_s)
    rate = float(np.sum(np.diff(np.unwrap(xs[:, 2]))) / measure_s)
    return speed, rate


@functools.lru_cache(maxsize=16)
def effective_track_m(robot: RobotParams, config: PlantConfig | None = None) -> float:
    """The wheel separation of the unicycle that turns as the physics robot does: the nominal
    one over the measured turn-rate ratio, the mean of a turn in place and of an arc at half
    speed (each at a quarter of the robot's turn-rate limit). This is the calibration a
    skid-steer's driver applies (Clearpath ship the Jackal with 1.5 x its track); a two-wheeler
    gets its own track back, within a per cent or two."""
    w = 0.25 * robot.max_angular_speed_radps
    ratios = [steady_state(robot, v, w, config)[1] / w for v in (0.0, 0.5 * robot.max_linear_speed_mps)]
    return robot.wheel_base_m / float(np.mean(ratios))
