"""References (trajectories and paths) and the tracking modes that window them."""

from ddmpc.reference.tracking import PathTracking, PointTracking, RefWindow, TrackingMode, TrajectoryTracking
from ddmpc.reference.trajectories import (
                                      CircleReference,
                                      CsvTrajectory,
                                      FigureEightReference,
                                      LineReference,
                                      PathTable,
                                      Reference,
                                      SineReference,
                                      TrackedWaypoints,
                                      WaypointReference,
)

__all__ = ["Reference", "SineReference", "CircleReference", "FigureEightReference", "LineReference",
           "WaypointReference", "CsvTrajectory", "PathTable", "TrackedWaypoints", "RefWindow", "TrackingMode",
           "TrajectoryTracking", "PathTracking", "PointTracking"]
