"""A 3-D picture of a navigation run on the physics plant: MuJoCo's offscreen renderer draws
the scene (robot, solid obstacles, floor) from a camera that follows the robot, with the
laser's last scan as rays and the route being driven as a line on the floor.

:class:`PhysicsRender` is a navigation observer (``start(context)``, ``step(t_s, info)``;
see :func:`~ddmpc.navigation.navigate`): frames are taken during the run, every
``frame_every_s`` of simulated time, and :meth:`PhysicsRender.save` writes them as a GIF.
Offscreen rendering needs ``MUJOCO_GL=egl`` (or ``osmesa``) set before mujoco is imported;
the CLI sets it.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["PhysicsRender", "MAX_FRAMES"]

#: the most frames a GIF may hold (a 15 s BARN run at 10 frames a second has 150)
MAX_FRAMES = 2000


class PhysicsRender:
    """Frames of a physics navigation run. ``width`` x ``height`` pixels; ``ray_stride``: draw
    every this many beams of the scan; ``distance_m``: camera distance from the robot."""

    def __init__(self, frame_every_s: float = 0.1, width: int = 480, height: int = 360, ray_stride: int = 8,
                 distance_m: float = 5.0) -> None:
        self.frame_every_s = frame_every_s
        self.width, self.height = width, height
        self.ray_stride = ray_stride
        self.distance_m = distance_m
        self.frames: list[np.ndarray] = []
        self._next_t = 0.0

    def start(self, context: dict) -> None:
        import mujoco

        self._mj = mujoco
        self.loop = context["loop"]
        self.perceiver = context.get("perceiver")
        if not hasattr(self.loop.plant, "render"):
            raise ValueError("--render: needs the physics plant (--plant mujoco)")
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = self.distance_m
        self.camera.elevation = -55.0
        try:
            self._frame()
        except Exception as exc:      # no offscreen OpenGL: MuJoCo raises its own error types
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValueError(f"--render: offscreen rendering failed ({first}); set MUJOCO_GL=egl or osmesa") from None

    def step(self, t_s: float, info: dict) -> None:
        if t_s + 1e-9 >= self._next_t and len(self.frames) < MAX_FRAMES:
            self._frame()

    def _frame(self) -> None:
        plant = self.loop.plant
        x, y, yaw = plant.state
        self.camera.lookat[:] = [x, y, 0.2]
        # behind the robot, a little to its side, so the rays ahead and the route show
        self.camera.azimuth = math.degrees(yaw) + 20.0
        self.frames.append(plant.render(self.width, self.height, camera=self.camera, scene_callback=self._decorate))
        self._next_t += self.frame_every_s

    def _line(self, scene, a, b, rgba, width: float) -> None:
        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        self._mj.mjv_initGeom(g, self._mj.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).reshape(-1),
                              np.asarray(rgba, dtype=np.float32))
        self._mj.mjv_connector(g, self._mj.mjtGeom.mjGEOM_LINE, width, np.asarray(a, dtype=float),
                               np.asarray(b, dtype=float))
        scene.ngeom += 1

    def _decorate(self, scene) -> None:
        path = getattr(self.loop.tracking, "path", None)
        if path is not None:
            xy = path.xy_m[:: max(1, len(path.xy_m) // 150)]
            for a, b in zip(xy[:-1], xy[1:]):
                self._line(scene, [a[0], a[1], 0.01], [b[0], b[1], 0.01], (0.1, 0.7, 0.2, 1.0), 4.0)
        scan = getattr(self.perceiver, "last_scan", None)
        if scan is not None:
            origin, _ = self.loop.plant.laser_pose()
            dirs = self.loop.plant.beam_directions(scan.angles_rad)
            for k in range(0, len(scan.ranges_m), self.ray_stride):
                r = scan.ranges_m[k]
                if np.isfinite(r):
                    self._line(scene, origin, origin + r * dirs[k], (0.9, 0.1, 0.1, 0.8), 1.5)

    def save(self, path: str, fps: float = 10.0) -> int:
        """Write the frames as a looping GIF; returns the number of frames."""
        from PIL import Image

        images = [Image.fromarray(f) for f in self.frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
        return len(images)
