"""Planning on grid maps: occupancy grids, A*, shortcutting, waypoints and speed profiles."""

from ddmpc.planning.grid import (
                                 MAX_MAP_CELLS,
                                 BarnWorld,
                                 MapError,
                                 OccupancyGrid,
                                 cell_circles,
                                 from_array,
                                 from_ascii,
                                 from_png,
                                 load_barn,
                                 random_grid,
                                 square_distances,
)
from ddmpc.planning.mapfile import load_map
from ddmpc.planning.movers import Movers, dynabarn_level, load_dynabarn, parse_mover
from ddmpc.planning.search import PlanningError, astar, line_of_sight, shortcut
from ddmpc.planning.waypoints import (
                                 corners,
                                 polyline_path,
                                 rounded_path,
                                 speed_profile,
                                 turn_angles,
                                 uniform_resolution,
                                 variable_resolution,
)

__all__ = ["MAX_MAP_CELLS", "OccupancyGrid", "cell_circles", "square_distances", "BarnWorld", "MapError", "from_array",
           "from_ascii", "from_png", "load_barn", "load_map", "random_grid", "Movers", "dynabarn_level", "load_dynabarn",
           "parse_mover", "PlanningError", "astar", "line_of_sight", "shortcut", "corners",
           "polyline_path", "rounded_path", "speed_profile", "turn_angles", "uniform_resolution", "variable_resolution"]
