"""Perception: what the robot senses of a world it does not know (a simulated planar laser)
and the map it builds from that (an online occupancy grid). Navigation uses this layer;
this layer knows nothing of navigation."""

from ddmpc.perception.laser import (
                                    LASER_PRESETS,
                                    LaserConfig,
                                    LaserWorld,
                                    Scan,
                                    cast_scan,
                                    laser_from_options,
                                    measured_ranges,
                                    planar_ranges,
)
from ddmpc.perception.occupancy import LogOddsConfig, LogOddsMap
from ddmpc.perception.tracking import MoverTracker, Track, TrackerConfig, cluster_returns

__all__ = ["LASER_PRESETS", "LaserConfig", "LaserWorld", "Scan", "cast_scan", "laser_from_options",
           "measured_ranges", "planar_ranges",
           "LogOddsConfig", "LogOddsMap", "MoverTracker", "Track", "TrackerConfig", "cluster_returns"]
