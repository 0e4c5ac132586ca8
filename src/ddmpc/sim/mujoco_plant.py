"""A physics plant: a TurtleBot3-burger-like robot in MuJoCo, driven by wheel-speed commands.

The model (built from the robot's parameters): a 1 kg chassis on a free joint, two driven
wheels on hinges with velocity actuators whose torque is limited (unlimited torque flips the
chassis), and a frictionless rear caster. Details that matter, found while measuring:

* the caster's contact has priority and ``condim`` 1, otherwise it takes the floor's friction
  and brakes the turn;
* the wheels' contacts are spheres with elliptic friction cones and ``impratio`` 10: cylinder
  wheels scrub in turns. With these, steady-state speed and turn rate match the unicycle within
  1-2 % (tested).

It implements the same :class:`~ddmpc.sim.plant.Plant` contract as the kinematic plant, so
every controller, scenario and metric works on it unchanged. Needs the ``mujoco`` extra.
"""

from __future__ import annotations

import math

import numpy as np

from ddmpc.model import RobotParams, wrap_angle
from ddmpc.sim.plant import Plant, PlantConfig

__all__ = ["MujocoPlant", "robot_mjcf"]


def robot_mjcf(robot: RobotParams, wheel_base_scale: float = 1.0, wheel_radius_scale: float = 1.0,
               timestep_s: float = 0.002, max_torque_nm: float | None = None) -> str:
    """MJCF text of a two-wheeled robot with the geometry of ``robot`` (times the scales).

    The motors' torque limit defaults to 1.5x what accelerates the robot at its wheel
    acceleration limit: the motors, not the traction, limit the acceleration (a stall torque
    far above the traction limit only spins the wheels).
    """
    r = robot.wheel_radius_m * wheel_radius_scale
    if max_torque_nm is None:
        max_torque_nm = 1.5 * 1.11 * robot.max_wheel_accel_mps2 * r / 2.0
    half_track = 0.5 * robot.wheel_base_m * wheel_base_scale
    caster_r = 0.25 * r
    body_len = max(2.2 * half_track, 0.12)
    kv = 20.0 * max_torque_nm / (robot.max_wheel_speed_mps / r)   # stiff: little speed droop under load
    return f"""
<mujoco model="ddmpc_{robot.name}">
  <option timestep="{timestep_s}" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <default>
    <geom friction="1.0 0.005 0.0001"/>
  </default>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.85 0.85 0.85" rgb2="0.7 0.7 0.7"/>
    <material name="grid" texture="grid" texrepeat="40 40"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="50 50 0.1" material="grid"/>
    <body name="chassis" pos="0 0 {r}">
      <freejoint name="root"/>
      <camera name="track" mode="trackcom" pos="{-12 * r} {-12 * r} {12 * r}" xyaxes="1 -1 0 0.5 0.5 1"/>
      <geom name="chassis" type="box" size="{0.5 * body_len} {0.8 * half_track} 0.02" pos="{-0.25 * body_len} 0 0.03"
            mass="1.0" rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0"/>
      <body name="wheel_left" pos="0 {half_track} 0">
        <joint name="left" type="hinge" axis="0 1 0" damping="0.0001"/>
        <geom name="wheel_left" type="sphere" size="{r}" mass="0.05" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="wheel_right" pos="0 {-half_track} 0">
        <joint name="right" type="hinge" axis="0 1 0" damping="0.0001"/>
        <geom name="wheel_right" type="sphere" size="{r}" mass="0.05" rgba="0.1 0.1 0.1 1"/>
      </body>
      <geom name="caster" type="sphere" size="{caster_r}" pos="{-0.8 * body_len} 0 {caster_r - r}" mass="0.01"
            condim="1" priority="1" friction="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="left" joint="left" kv="{kv}" forcelimited="true" forcerange="-{max_torque_nm} {max_torque_nm}"/>
    <velocity name="right" joint="right" kv="{kv}" forcelimited="true" forcerange="-{max_torque_nm} {max_torque_nm}"/>
  </actuator>
</mujoco>
"""


class MujocoPlant(Plant):
    """The robot simulated by MuJoCo; commands are wheel rim speeds for the nominal radius."""

    def __init__(self, robot: RobotParams, config: PlantConfig, dt_s: float, timestep_s: float = 0.002) -> None:
        super().__init__(robot, config, dt_s)
        import mujoco

        self._mj = mujoco
        self.model = mujoco.MjModel.from_xml_string(robot_mjcf(robot, config.wheel_base_scale,
                                                               config.wheel_radius_scale, timestep_s))
        self.data = mujoco.MjData(self.model)
        self._steps = max(1, int(round(dt_s / timestep_s)))
        self._r_nominal = robot.wheel_radius_m
        self._r_true = robot.wheel_radius_m * config.wheel_radius_scale
        self._qvel_wheels = [self.model.joint(n).dofadr[0] for n in ("left", "right")]

    @property
    def state(self) -> np.ndarray:
        q = self.data.qpos
        w, x, y, z = q[3:7]
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return np.array([q[0], q[1], yaw])

    def _place(self, state):
        self._mj.mj_resetData(self.model, self.data)
        self.data.qpos[0:3] = [state[0], state[1], self._r_true]
        self.data.qpos[3:7] = [math.cos(0.5 * state[2]), 0.0, 0.0, math.sin(0.5 * state[2])]
        self._mj.mj_forward(self.model, self.data)

    def _perturb(self, delta):
        s = self.state + delta
        self.data.qpos[0:2] = s[:2]
        yaw = wrap_angle(s[2])
        self.data.qpos[3:7] = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
        self._mj.mj_forward(self.model, self.data)

    def render(self, width: int = 320, height: int = 240) -> np.ndarray:
        """An RGB frame ``(height, width, 3)`` from a camera following the robot. Offscreen
        rendering needs ``MUJOCO_GL=egl`` (or ``osmesa``) set before mujoco is imported."""
        if getattr(self, "_renderer", None) is None:
            self._renderer = self._mj.Renderer(self.model, height, width)
        self._renderer.update_scene(self.data, camera="track")
        return self._renderer.render().copy()

    def _advance(self, target):
        # The command is a rim speed for the nominal radius: the motor turns at target / r_nominal
        # (the radius scale was applied by the base class to the rim speed, so undo it here).
        rate = target / self.config.wheel_radius_scale / self._r_nominal
        self.data.ctrl[:] = rate
        # poses every few physics steps (about 10 ms apart) for the collision check
        every = max(1, self._steps // 10)
        path = []
        for i in range(self._steps):
            self._mj.mj_step(self.model, self.data)
            if (i + 1) % every == 0 or i == self._steps - 1:
                path.append(self.state)
        self.substep_states = np.array(path)
        return np.array([self.data.qvel[i] for i in self._qvel_wheels]) * self._r_true
