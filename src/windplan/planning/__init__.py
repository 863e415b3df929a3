"""Planning stage: exact minimum-cost paths, shortcutting, smooth trajectories, plan export."""

from windplan.planning.errors import PlanningError
from windplan.planning.search import PathResult, find_path, path_cost, polyline_cost

__all__ = ["PathResult", "PlanningError", "find_path", "path_cost", "polyline_cost"]
