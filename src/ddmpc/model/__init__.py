"""Robot model: differential-drive kinematics, discretisation and linearisation."""

from ddmpc.model.angles import align_angles, wrap_angle
from ddmpc.model.diffdrive import *  # noqa: F403
from ddmpc.model.diffdrive import __all__ as _diffdrive_all

__all__ = ["wrap_angle", "align_angles", *_diffdrive_all]
