"""``ddmpc-ros2-sim``: the ddmpc plant as a ROS 2 node, so the whole loop runs on a ROS 2
graph without hardware or Gazebo.

Subscribes ``cmd_vel`` (Twist, or TwistStamped with ``cmd_vel_stamped``), integrates the
kinematic plant (RK4, wheel limits, optional noise and delay) and publishes ``odom``
(nav_msgs/Odometry) at ``rate_hz``. A command older than ``cmd_timeout_s`` counts as zero.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from ddmpc.adapters.ros2.messages import odometry_msg
from ddmpc.adapters.ros2.params import declare, declare_robot
from ddmpc.adapters.ros2.runtime import run_node
from ddmpc.model import twist_to_wheels, wheels_to_twist
from ddmpc.sim import KinematicPlant, PlantConfig

__all__ = ["SimNode", "main"]


class SimNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("ddmpc_sim", **kwargs)
        p = lambda *a, **k: declare(self, *a, **k)  # noqa: E731
        self.robot = declare_robot(self)
        rate = p("rate_hz", 50.0, "odometry rate and integration step (Hz)", lo=1.0, hi=1000.0, read_only=True)
        pose = p("initial_pose", [0.0, 0.0, 0.0], "start pose [x_m, y_m, theta_rad]", read_only=True)
        noise = p("odom_noise_std", [0.0, 0.0, 0.0], "pose noise std [m, m, rad]", read_only=True)
        delay = p("delay_steps", 0, "command delay in integration steps", lo=0, hi=100, read_only=True)
        seed = p("seed", 0, "noise seed", lo=0, hi=2**31 - 1, read_only=True)
        self.cmd_timeout_s = p("cmd_timeout_s", 0.5, "commands older than this count as zero (s)", lo=0.01, hi=10.0)
        self.frame_id = p("frame_id", "odom", "odometry frame", read_only=True)
        self.child_frame_id = p("child_frame_id", "base_footprint", "robot frame", read_only=True)
        stamped = p("cmd_vel_stamped", False, "subscribe TwistStamped instead of Twist", read_only=True)
        self.plant = KinematicPlant(self.robot, PlantConfig(substeps=2, measurement_noise_std=tuple(noise),
                                                            delay_steps=int(delay)), 1.0 / rate)
        self.plant.reset(np.array(pose, dtype=float), seed=int(seed))
        self.command = np.zeros(2)
        self.last_cmd_ns: int | None = None
        self.pub = self.create_publisher(Odometry, "odom", 10)
        self.create_subscription(TwistStamped if stamped else Twist, "cmd_vel", self._on_cmd, 10)
        self.timer = self.create_timer(1.0 / rate, self._tick)

    def _on_cmd(self, msg) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        v, w = twist.linear.x, twist.angular.z
        if not (np.isfinite(v) and np.isfinite(w)):
            self.get_logger().warning("ignoring cmd_vel with NaN/inf", throttle_duration_sec=2.0)
            return
        self.command = twist_to_wheels([v, w], self.robot.wheel_base_m)
        self.last_cmd_ns = self.get_clock().now().nanoseconds

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        fresh = self.last_cmd_ns is not None and (now - self.last_cmd_ns) * 1e-9 <= self.cmd_timeout_s
        wheels = self.plant.apply(self.command if fresh else np.zeros(2))
        v, w = wheels_to_twist(wheels, self.robot.wheel_base_m)
        self.pub.publish(odometry_msg(self.plant.measure(), v, w, self.frame_id, self.child_frame_id,
                                      self.get_clock().now().to_msg()))


def main(argv=None) -> int:
    return run_node(SimNode, "ddmpc-ros2-sim", argv)


if __name__ == "__main__":
    raise SystemExit(main())
