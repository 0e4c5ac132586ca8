"""Conversions between ROS 2 messages and ddmpc's numpy arrays."""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseStamped, Quaternion, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path

__all__ = ["yaw_from_quaternion", "quaternion_from_yaw", "pose_from_odometry", "path_to_array",
           "array_to_path", "make_twist", "odometry_msg"]


def yaw_from_quaternion(q) -> float:
    """Heading (rad) of a planar orientation quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    q = Quaternion()
    q.z = math.sin(0.5 * yaw)
    q.w = math.cos(0.5 * yaw)
    return q


def pose_from_odometry(msg: Odometry) -> np.ndarray:
    """``[x_m, y_m, theta_rad]`` of an Odometry message."""
    p = msg.pose.pose
    return np.array([p.position.x, p.position.y, yaw_from_quaternion(p.orientation)])


def path_to_array(msg: Path) -> np.ndarray:
    """Poses ``(n, 3)`` of a Path message."""
    return np.array([[ps.pose.position.x, ps.pose.position.y, yaw_from_quaternion(ps.pose.orientation)]
                     for ps in msg.poses]).reshape(-1, 3)


def array_to_path(states: np.ndarray, frame_id: str, stamp) -> Path:
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    for x, y, th in np.asarray(states, dtype=float):
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation = quaternion_from_yaw(float(th))
        msg.poses.append(ps)
    return msg


def make_twist(v_mps: float, omega_radps: float, stamped: bool, frame_id: str, stamp):
    twist = Twist()
    twist.linear.x = float(v_mps)
    twist.angular.z = float(omega_radps)
    if not stamped:
        return twist
    msg = TwistStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.twist = twist
    return msg


def odometry_msg(state, v_mps: float, omega_radps: float, frame_id: str, child_frame_id: str, stamp) -> Odometry:
    msg = Odometry()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(state[0]), float(state[1])
    msg.pose.pose.orientation = quaternion_from_yaw(float(state[2]))
    msg.twist.twist.linear.x = float(v_mps)
    msg.twist.twist.angular.z = float(omega_radps)
    return msg
