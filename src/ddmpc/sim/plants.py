"""The plant a :class:`~ddmpc.sim.plant.PlantConfig` names: the kinematic one, or the MuJoCo
physics plant (imported only when asked for, so the kinematic simulator needs no mujoco)."""

from __future__ import annotations

from ddmpc.model import RobotParams
from ddmpc.sim.plant import KinematicPlant, Plant, PlantConfig

__all__ = ["make_plant"]


def make_plant(robot: RobotParams, config: PlantConfig, dt_s: float, world=None,
               laser_mount_m=(0.0, 0.0), localisation: str = "truth") -> Plant:
    """The plant named by ``config.model``. ``world`` (a :class:`~ddmpc.perception.LaserWorld`)
    becomes solid geometry in the physics plant, with a laser site at ``laser_mount_m``; the
    kinematic plant passes through obstacles (its collisions are the loop's footprint check).
    ``localisation``: what its ``measure()`` returns, the odometry or the true pose."""
    if config.model == "mujoco":
        try:
            import mujoco  # noqa: F401
        except ImportError:
            raise ValueError("plant.model: mujoco needs the 'mujoco' extra (pip install 'ddmpc[mujoco]')") from None
        from ddmpc.sim.mujoco_plant import MujocoPlant

        return MujocoPlant(robot, config, dt_s, world=world, laser_mount_m=laser_mount_m, localisation=localisation)
    return KinematicPlant(robot, config, dt_s, localisation)
