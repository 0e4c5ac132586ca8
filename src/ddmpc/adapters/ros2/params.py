"""Declaring ROS 2 parameters with descriptions and ranges, in one place for both nodes."""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

__all__ = ["declare", "declare_robot"]


def declare(node, name: str, default, description: str, *, lo=None, hi=None, read_only: bool = False):
    """Declare ``name`` on ``node`` with a description, an optional range and read-only flag;
    returns its value."""
    desc = ParameterDescriptor(description=description, read_only=read_only)
    if lo is not None and isinstance(default, bool) is False:
        if isinstance(default, int):
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        elif isinstance(default, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    from rclpy.exceptions import ParameterException

    try:
        return node.declare_parameter(name, default, desc).value
    except ParameterException as exc:
        # a bad -p value at start-up: one line naming the parameter and what it allows
        if lo is not None and not isinstance(default, bool):
            allowed = f"must be in [{lo:g}, {hi:g}]"
        else:
            allowed = f"must be of type {type(default).__name__}"
        kind = "wrong type" if "Type" in type(exc).__name__ else "out of range"
        raise ValueError(f"{name}: {allowed} ({kind})") from None


def declare_robot(node):
    """Declare the read-only ``robot`` preset parameter (default burger); returns its
    :class:`~ddmpc.model.RobotParams`, or raises ValueError naming the allowed presets."""
    from ddmpc.model import PRESETS, preset

    name = declare(node, "robot", "burger", f"robot preset: {', '.join(PRESETS)}", read_only=True)
    return preset(name)      # raises "robot: unknown preset ..., allowed: ..."
