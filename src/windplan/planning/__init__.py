"""Planning stage: exact minimum-cost paths, shortcutting, smooth trajectories, plan export.

Typical use::

    plan = plan_flight(cost, occupancy, start, goal, dx=scene.dx, origin=scene.origin,
                       corridor=box, clearance_m=0.1, v_max=0.5, a_max=1.0)
    plan.save_json("plan.json"); plan.save_csv("plan.csv")
    blob = pack_poly4d(plan.poly4d)   # Crazyflie trajectory memory, <= 4096 bytes
"""

from windplan.planning.crazyflie import (
    MAX_PIECES,
    PIECE_BYTES,
    TRAJECTORY_MEMORY_BYTES,
    PieceTrajectory,
    Poly4DPiece,
    evaluate_poly4d,
    fit_poly4d,
    pack_poly4d,
)
from windplan.planning.errors import PlanningError
from windplan.planning.plan import PLAN_FORMAT, PLAN_VERSION, Plan, load_plan, plan_flight
from windplan.planning.provenance import Provenance
from windplan.planning.safety import ClearanceChecker
from windplan.planning.search import PathResult, check_endpoint, find_path, path_cost, polyline_cost
from windplan.planning.shortcut import shortcut
from windplan.planning.trajectory import Trajectory, fit_trajectory, trapezoid_times

__all__ = [
    "MAX_PIECES",
    "PIECE_BYTES",
    "PLAN_FORMAT",
    "PLAN_VERSION",
    "TRAJECTORY_MEMORY_BYTES",
    "ClearanceChecker",
    "PathResult",
    "PieceTrajectory",
    "Plan",
    "PlanningError",
    "Poly4DPiece",
    "Provenance",
    "Trajectory",
    "check_endpoint",
    "evaluate_poly4d",
    "find_path",
    "fit_poly4d",
    "fit_trajectory",
    "load_plan",
    "pack_poly4d",
    "path_cost",
    "plan_flight",
    "polyline_cost",
    "shortcut",
    "trapezoid_times",
]
