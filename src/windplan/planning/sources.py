"""Plan one source and judge it on the CFD wind: the one function ``plan.py``, the flight study and the
regret bench share (:func:`plan_source`).

A source's cost comes from :meth:`windplan.challenge.spec.ChallengeSpec.source_cost` (which
challenge, which weights, whether to compensate the wind); :func:`plan_source` plans on it with
the planner's settings and records the source and challenge in the plan's provenance. Given a
:class:`Judge` (the selected challenge on the CFD wind), it also prices the plan there and takes
its regret against the CFD-optimal path,

    regret = C_cfd(plan) / C_cfd(optimum) - 1,

the optimum being the exact search on the CFD challenge with the same clearance and corridor
(0 for the CFD plan; no plan can beat it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from windplan.challenge.spec import SourceCost
from windplan.geometry.scene import Box, Scene
from windplan.planning.plan import Plan, plan_flight
from windplan.planning.provenance import Provenance
from windplan.planning.safety import ClearanceChecker
from windplan.planning.search import find_path, path_cost, polyline_cost

#: [s] the trajectory samples a plan's length and its cost on the CFD field are taken at.
SAMPLE_DT_S = 0.02


@dataclass
class Judge:
    """The selected challenge on the CFD wind: prices plans and takes their regret (module docstring).

    Attributes
    ----------
    cost, variation
        Cell cost ``(nx, ny, nz)`` and per-edge term (or None) of the challenge on the CFD wind.
    scene
        The scene (grid, buildings) the plans are on.
    clearance_m
        The planner's clearance [m], which the CFD-optimal search keeps too.
    """

    cost: np.ndarray
    variation: np.ndarray | None
    scene: Scene
    clearance_m: float
    _optima: dict[Any, float] = field(default_factory=dict, repr=False)

    def optimum(self, start: Sequence[float], goal: Sequence[float], corridor: Box | None) -> float:
        """Cost of the CFD-optimal path from ``start`` to ``goal`` [m] inside ``corridor`` (searched once per mission)."""
        key = (tuple(map(float, start)), tuple(map(float, goal)), None if corridor is None else (corridor.lo, corridor.hi))
        if key not in self._optima:
            s = self.scene
            checker = ClearanceChecker(s.occupancy, s.dx, s.origin, self.clearance_m)
            searched = checker.inflate(self.cost) if self.clearance_m > 0 else self.cost
            self._optima[key] = find_path(searched, start, goal, dx=s.dx, origin=s.origin, corridor=corridor,
                                          variation=self.variation).cost
        return self._optima[key]


def plan_row(source: str, plan: Plan, judge: Judge | None = None) -> dict[str, Any]:
    """One comparison row: length [m], flight time [s], own cost, pieces and, with a ``judge``, the cost
    of the grid path and of the trajectory on the CFD challenge, the CFD optimum and the regret."""
    _, pos = plan.trajectory.sample(SAMPLE_DT_S)
    row: dict[str, Any] = {
        "source": source,
        "path_length_m": float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum()),
        "flight_time_s": float(plan.trajectory.duration),
        "cost_own_field": float(plan.costs["grid_path"]),
        "poly4d_pieces": len(plan.poly4d),
    }
    if judge is not None:
        s = judge.scene
        row["cost_on_cfd"] = path_cost(judge.cost, plan.cells, dx=s.dx, variation=judge.variation)
        row["trajectory_cost_on_cfd"] = polyline_cost(judge.cost, pos, dx=s.dx, origin=s.origin,
                                                      variation=judge.variation)
        row["cfd_optimal_cost"] = judge.optimum(plan.start, plan.goal, plan.corridor)
        row["regret"] = row["cost_on_cfd"] / row["cfd_optimal_cost"] - 1.0
    return row


@dataclass(frozen=True)
class SourcePlan:
    """A planned source: what it planned on, the plan, and its comparison row (:func:`plan_row`)."""

    cost: SourceCost
    plan: Plan
    row: dict[str, Any]


def plan_source(cost: SourceCost, scene: Scene, start: Sequence[float], goal: Sequence[float], *,
                corridor: Box | None, planner: Mapping[str, Any], provenance: Provenance | None = None,
                judge: Judge | None = None) -> SourcePlan:
    """Plan ``cost``'s source from ``start`` to ``goal`` [m] and, with a ``judge``, judge it on the CFD wind.

    Parameters
    ----------
    cost
        What the source plans on (:meth:`~windplan.challenge.spec.ChallengeSpec.source_cost`).
    scene, corridor
        The scene and the allowed box [m] (or None).
    planner
        :func:`~windplan.planning.plan_flight`'s settings (``clearance_m``, ``v_max``, ``a_max``, ...).
    provenance
        The plan's record; its ``source`` and ``challenge`` are set from ``cost``.

    Raises
    ------
    PlanningError
        An end point the planner refuses, an unreachable goal, a field it cannot plan on.
    """
    record = (provenance or Provenance()).with_(source=cost.source, challenge=cost.challenge)
    plan = plan_flight(cost.cost, scene.occupancy, start, goal, dx=scene.dx, origin=scene.origin, corridor=corridor,
                       weights=cost.weights, variation=cost.variation, provenance=record, **cost.compensation,
                       **planner)
    return SourcePlan(cost, plan, plan_row(cost.source, plan, judge))
